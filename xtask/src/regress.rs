//! `cargo xtask regress [--quick] [SCENE...]`: renders every reference scene
//! with the small fixed budgets of its `suite.json`, compares each image with
//! the reference by relative MSE, and fails when one exceeds its threshold.
//!
//! `--calibrate` first renders each check with `--seeds N` other seeds and
//! sets its threshold to the mean plus five standard deviations of their
//! relative MSE: the run-to-run spread, measured rather than guessed.

use crate::common::{self, take_flag, take_value, Calibration, Check, SuiteScene};
use anyhow::{anyhow, bail, Result};
use caustic_render::{Image, Silent};
use caustic_scene::Scene;
use std::fmt::Write as _;
use std::sync::atomic::AtomicBool;

/// Standard deviations above the mean at which a check fails.
const SIGMAS: f64 = 5.0;

pub fn run(args: &[String]) -> Result<()> {
    let mut args = args.to_vec();
    let quick = take_flag(&mut args, "--quick");
    let calibrate = take_flag(&mut args, "--calibrate");
    let seeds: usize = take_value(&mut args, "--seeds")?.map(|s| s.parse()).transpose()?.unwrap_or(5);
    let markdown = take_value(&mut args, "--markdown")?
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| common::root().join("target").join("regress.md"));
    common::reject_options(&args)?;
    if calibrate && seeds < 2 {
        bail!("--seeds must be at least 2 to measure a spread");
    }
    let scenes = common::suite_scenes(&args)?;
    let mut rows = Vec::new();
    let mut failed = 0;
    for mut scene in scenes {
        let reference = scene.reference()?;
        // Loading builds the BVH, which is the same for every check and seed.
        let loaded = scene.load()?;
        let mut changed = false;
        for i in 0..scene.suite.checks.len() {
            if quick && !scene.suite.checks[i].quick {
                continue;
            }
            if calibrate {
                let c = calibration(&scene, &loaded, &scene.suite.checks[i], &reference, seeds)?;
                let check = &mut scene.suite.checks[i];
                check.threshold = Some(round_up(c.mean + SIGMAS * c.std_dev));
                check.calibration = Some(c);
                changed = true;
            }
            let check = &scene.suite.checks[i];
            let (image, seconds, nonfinite) = render(&loaded, check, check.seed)?;
            let err = common::relmse(&image, &reference)?;
            let verdict = match check.threshold {
                _ if nonfinite > 0 => format!("FAIL ({nonfinite} non-finite samples)"),
                Some(t) if err <= t => "pass".to_string(),
                Some(_) => "FAIL".to_string(),
                None => "FAIL (no threshold: run --calibrate)".to_string(),
            };
            if verdict != "pass" {
                failed += 1;
            }
            let threshold = check.threshold.map_or("-".to_string(), |t| common::figure(t, 5));
            let row = format!(
                "| {} | {} | {} | {seconds:.1} | {} | {threshold} | {verdict} |",
                scene.name,
                check.budget.method,
                check.budget.describe(),
                common::figure(err, 5),
            );
            eprintln!("{row}");
            rows.push(row);
        }
        if changed {
            scene.save_suite()?;
            eprintln!("{}: thresholds written to {}", scene.name, scene.suite_file().display());
        }
    }
    let mut table = String::new();
    writeln!(table, "| scene | method | budget | seconds | relMSE | threshold | verdict |")?;
    writeln!(table, "|---|---|---|---:|---:|---:|---|")?;
    for r in &rows {
        writeln!(table, "{r}")?;
    }
    println!("{table}");
    if let Some(dir) = markdown.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let title = if quick { "Regression suite (quick)" } else { "Regression suite" };
    let text = format!(
        "# {title}\n\nCommit {}, {}. relMSE is the mean over pixels of the per-pixel error, the mean over channels of (a - b)^2 / (b^2 + 0.01) against the scene's reference, leaving out the 0.1% of pixels with the largest errors (docs/regression.md).\n\n{table}",
        common::commit(),
        common::now()
    );
    std::fs::write(&markdown, text)?;
    eprintln!("table written to {}", markdown.display());
    if failed > 0 {
        bail!("{failed} of {} checks failed", rows.len());
    }
    Ok(())
}

fn render(scene: &Scene, check: &Check, seed: u64) -> Result<(Image, f64, u64)> {
    let options = check.budget.options(seed)?;
    let out = caustic_render::render(scene, &options, &mut Silent, &AtomicBool::new(false)).map_err(|e| anyhow!(e))?;
    Ok((out.image, out.stats.seconds, out.stats.nonfinite_samples))
}

fn calibration(
    scene: &SuiteScene,
    loaded: &Scene,
    check: &Check,
    reference: &Image,
    seeds: usize,
) -> Result<Calibration> {
    // Seeds far from any check's own, so the check's image is not among them.
    let seeds: Vec<u64> = (0..seeds as u64).map(|i| 1000 + i).collect();
    let mut values = Vec::new();
    for &seed in &seeds {
        let (image, _, _) = render(loaded, check, seed)?;
        let v = common::relmse(&image, reference)?;
        eprintln!("  {} {} seed {seed}: relMSE {}", scene.name, check.budget.describe(), common::figure(v, 5));
        values.push(v);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0);
    Ok(Calibration { seeds, relmse: values, mean, std_dev: var.sqrt(), commit: common::commit() })
}

/// Rounds up to three significant digits, so the JSON stays readable.
fn round_up(v: f64) -> f64 {
    if v <= 0.0 {
        return v;
    }
    let scale = 10f64.powi(2 - v.log10().floor() as i32);
    (v * scale).ceil() / scale
}

#[cfg(test)]
mod tests {
    use super::round_up;
    use crate::common::figure;

    #[test]
    fn small_errors_keep_three_significant_digits() {
        assert_eq!(figure(0.00443, 5), "0.00443");
        assert_eq!(figure(5.848e-6, 5), "5.85e-6");
        assert_eq!(figure(1.414e-5, 4), "1.41e-5");
        assert_eq!(figure(0.0, 5), "0.00000");
        assert_eq!(round_up(6.2106e-6), 6.22e-6);
    }
}
