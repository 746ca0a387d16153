//! `cargo xtask refs [SCENE...] [--seconds S] [--keep-cross-check]`: renders
//! the reference image of each scene with the long budget its `suite.json`
//! names, writes it as a half-float EXR beside the scene, and records how it
//! was made, and the render's own estimate of its error, in `reference.json`.
//! With `--keep-cross-check` the cross-check image already beside the scene
//! is measured against the new reference instead of being rendered again.

use crate::common::{self, take_value, Budget, SuiteScene};
use anyhow::{anyhow, Result};
use caustic_render::{Image, Observer, PassReport, RenderStats};
use serde_json::json;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

pub fn run(args: &[String]) -> Result<()> {
    let mut args = args.to_vec();
    let seconds: Option<f64> = take_value(&mut args, "--seconds")?.map(|s| s.parse()).transpose()?;
    let keep_cross = common::take_flag(&mut args, "--keep-cross-check");
    common::reject_options(&args)?;
    for scene in common::suite_scenes(&args)? {
        make_reference(&scene, seconds, keep_cross)?;
    }
    write_index()
}

/// `docs/references.md`: how every reference was made, from each scene's
/// `reference.json`.
pub fn write_index() -> Result<()> {
    use std::fmt::Write as _;
    let mut s = String::from(
        "# Reference images\n\nEach reference scene keeps a long render beside it, `scenes/<name>/reference.exr` (half-float, PIZ-compressed), \
made by `cargo xtask refs [SCENE]` with the budget in the scene's `suite.json`; `reference.json` records how. \
The regression suite (`cargo xtask regress`) and the convergence report (`cargo xtask converge`) measure every image against it. \
The estimated relMSE is the render's own estimate of its error (`docs/photon-mapping.md`, \"Error estimates\"): a measured relMSE far below it says nothing about the image measured. \
This table is written by `cargo xtask refs`.\n\n\
| scene | method | samples per pixel | passes | photons | camera paths | seconds | threads | estimated relMSE | commit | cross-check |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---|---|\n",
    );
    for scene in common::suite_scenes(&[])? {
        let path = scene.dir.join("reference.json");
        let Ok(text) = std::fs::read_to_string(&path) else {
            writeln!(s, "| {} | (not made yet) | | | | | | | | | |", scene.name)?;
            continue;
        };
        let v: serde_json::Value = serde_json::from_str(&text)?;
        let cross = v.get("cross_check").map_or("-".to_string(), |c| {
            format!(
                "{} for {} s ({} paths, {} photons): relMSE {:.4} to the reference, {:.5} over 8x8-pixel blocks",
                c["method"].as_str().unwrap_or("?"),
                c["seconds"],
                c["paths"],
                c["photons"],
                c["relmse_to_reference"].as_f64().unwrap_or(f64::NAN),
                c["relmse_8x8_blocks_to_reference"].as_f64().unwrap_or(f64::NAN)
            )
        });
        let pixels = v["resolution"][0].as_f64().unwrap_or(0.0) * v["resolution"][1].as_f64().unwrap_or(0.0);
        let spp =
            v["paths"].as_f64().filter(|_| pixels > 0.0).map_or("?".to_string(), |p| format!("{:.0}", p / pixels));
        let estimated = v["estimated_relmse"].as_f64().map_or("-".to_string(), |e| format!("{e:.2e}"));
        writeln!(
            s,
            "| {} | {} | {spp} | {} | {} | {} | {} | {} | {estimated} | {} | {cross} |",
            scene.name,
            v["method"].as_str().unwrap_or("?"),
            v["passes"],
            v["photons"],
            v["paths"],
            v["seconds"],
            v["threads"],
            v["commit"].as_str().unwrap_or("?"),
        )?;
    }
    let out = common::root().join("docs").join("references.md");
    std::fs::write(&out, s)?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// Prints a line of progress at most every 20 seconds.
pub struct Progress {
    pub label: String,
    last: Instant,
}

impl Progress {
    pub fn new(label: impl Into<String>) -> Self {
        Self { label: label.into(), last: Instant::now() }
    }
}

impl Observer for Progress {
    fn pass_done(&mut self, r: &PassReport) {
        if self.last.elapsed().as_secs_f64() >= 20.0 {
            self.last = Instant::now();
            eprintln!(
                "  {}: pass {}, {:.0} s, {} photons, {} paths",
                self.label, r.pass, r.elapsed, r.photons, r.paths
            );
        }
    }
}

fn render_budget(
    scene: &SuiteScene,
    budget: &Budget,
    seconds: Option<f64>,
    estimate: bool,
) -> Result<(Image, RenderStats)> {
    let loaded = scene.load()?;
    // A seed no regression check or convergence run uses, so that no image
    // shares its camera samples with the reference.
    let mut options = budget.options(0x0005_eed0_f2ef)?;
    if let Some(s) = seconds {
        options.time = Some(s);
        options.passes = None;
    }
    options.error_estimate = estimate;
    let mut progress = Progress::new(format!("{} {}", scene.name, budget.method));
    let out =
        caustic_render::render(&loaded, &options, &mut progress, &AtomicBool::new(false)).map_err(|e| anyhow!(e))?;
    Ok((out.image, out.stats))
}

fn make_reference(scene: &SuiteScene, seconds: Option<f64>, keep_cross: bool) -> Result<()> {
    let recipe = &scene.suite.reference;
    eprintln!("{}: reference by {} ...", scene.name, recipe.budget.describe());
    let (image, stats) = render_budget(scene, &recipe.budget, seconds, true)?;
    let estimated = stats.estimated_relmse.iter().rev().find_map(|e| *e);
    let path = scene.reference_file();
    caustic_render::output::write_exr_half(&path, &image).map_err(|e| anyhow!(e))?;
    let mut record = json!({
        "image": recipe.image,
        "method": stats.integrator,
        "passes": stats.passes,
        "photons": stats.photons_emitted,
        "paths": stats.paths_traced,
        "seconds": (stats.seconds * 10.0).round() / 10.0,
        "threads": stats.threads,
        "seed": stats.seed,
        "resolution": [stats.width, stats.height],
        "nonfinite_samples": stats.nonfinite_samples,
        "estimated_relmse": estimated,
        "commit": common::commit(),
        "date": common::now(),
        "budget": recipe.budget,
    });
    eprintln!(
        "{}: wrote {} ({:.0} s, {} passes, estimated relMSE {})",
        scene.name,
        path.display(),
        stats.seconds,
        stats.passes,
        estimated.map_or("-".to_string(), |e| format!("{e:.2e}"))
    );
    let old_record: Option<serde_json::Value> =
        std::fs::read_to_string(scene.dir.join("reference.json")).ok().and_then(|t| serde_json::from_str(&t).ok());
    let kept = old_record.as_ref().and_then(|r| r.get("cross_check")).cloned();
    if let (true, Some(cross), Some(mut kept)) = (keep_cross, &scene.suite.cross_check, kept) {
        let other_path = scene.dir.join(&cross.image);
        let other = caustic_render::output::read_exr(&other_path).map_err(|e| anyhow!("{e}"))?;
        let err = common::relmse(&other, &image)?;
        let block_err = common::relmse(&common::downsample(&other, 8), &common::downsample(&image, 8))?;
        eprintln!(
            "{}: kept {} against the new reference: relMSE {err:.5}, over 8x8 blocks {block_err:.5}",
            scene.name,
            other_path.display()
        );
        kept["relmse_to_reference"] = json!(err);
        kept["relmse_8x8_blocks_to_reference"] = json!(block_err);
        kept["reference_mean_luminance"] = json!(image.mean().luminance());
        record["cross_check"] = kept;
    } else if let Some(cross) = &scene.suite.cross_check {
        eprintln!("{}: cross-check by {} ...", scene.name, cross.budget.describe());
        let (other, other_stats) = render_budget(scene, &cross.budget, seconds, false)?;
        let other_path = scene.dir.join(&cross.image);
        caustic_render::output::write_exr_half(&other_path, &other).map_err(|e| anyhow!(e))?;
        let err = common::relmse(&other, &image)?;
        let block_err = common::relmse(&common::downsample(&other, 8), &common::downsample(&image, 8))?;
        let (m0, m1) = (image.mean(), other.mean());
        eprintln!(
            "{}: {} against {}: relMSE {err:.5}, over 8x8 blocks {block_err:.5}, mean {:.4} against {:.4}",
            scene.name,
            other_stats.integrator,
            stats.integrator,
            m1.luminance(),
            m0.luminance()
        );
        record["cross_check"] = json!({
            "image": cross.image,
            "method": other_stats.integrator,
            "passes": other_stats.passes,
            "photons": other_stats.photons_emitted,
            "paths": other_stats.paths_traced,
            "seconds": (other_stats.seconds * 10.0).round() / 10.0,
            "relmse_to_reference": err,
            "relmse_8x8_blocks_to_reference": block_err,
            "mean_luminance": m1.luminance(),
            "reference_mean_luminance": m0.luminance(),
            "budget": cross.budget,
        });
    }
    let json_path = scene.dir.join("reference.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&record)? + "\n")?;
    Ok(())
}
