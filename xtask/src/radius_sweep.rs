//! `cargo xtask converge --radius-sweep SCENE... | --all [--seconds T] [--seeds N] [--density-scales K,...]
//! [--report FILE]`: whether the automatic initial radius of ppm needs tuning.
//!
//! For every reference scene that ppm renders (the scenes whose automatic integrator is ppm), it renders ppm for `T`
//! seconds (20 by default) with the footprint rule's radius scaled by 0.25, 0.5, 1, 2 and 4, and with the density
//! rule, the default, and tabulates the relMSE of each final image against the scene's reference, with only the pixels
//! that see a light left out (the figure the rule is held to), with none left out, and with the regression suite's
//! 0.1% left out; with `--seeds N`,
//! the mean relMSE of the renders of seeds 1 to N, since one seed's figure moves by several percent with the passes
//! the machine completes.
//! The density rule should be the best of them, or within 10% of the best, on every scene.
//! `--all` writes `docs/convergence-radius.md`.

use crate::common::{self, take_flag, take_value};
use anyhow::{anyhow, bail, Context, Result};
use caustic_render::{Integrator, RadiusRule, RenderOptions, Silent};
use std::fmt::Write as _;
use std::sync::atomic::AtomicBool;

/// The factors on the footprint rule's radius that the sweep tries.
const SCALES: [f64; 5] = [0.25, 0.5, 1.0, 2.0, 4.0];

pub fn run(args: &[String]) -> Result<()> {
    let command = format!("cargo xtask converge {}", args.join(" "));
    let mut args = args.to_vec();
    take_flag(&mut args, "--radius-sweep");
    let all = take_flag(&mut args, "--all");
    let seconds: f64 = take_value(&mut args, "--seconds")?.map(|s| s.parse()).transpose()?.unwrap_or(20.0);
    if !(seconds > 0.0 && seconds.is_finite()) {
        bail!("--seconds must be positive");
    }
    let report_file = take_value(&mut args, "--report")?.map(std::path::PathBuf::from);
    let seeds: u64 = take_value(&mut args, "--seeds")?.map(|s| s.parse()).transpose().context("--seeds")?.unwrap_or(1);
    if seeds == 0 {
        bail!("--seeds must be at least 1");
    }
    // Extra factors on the density rule's radius, to see whether its target photon count is right.
    let density_scales: Vec<f64> = match take_value(&mut args, "--density-scales")? {
        Some(v) => v.split(',').map(|x| x.trim().parse()).collect::<Result<_, _>>().context("--density-scales")?,
        None => vec![1.0],
    };
    common::reject_options(&args)?;
    if all != args.is_empty() {
        bail!("name the scenes to measure, or give --all for every reference scene");
    }
    let mut rows = Vec::new();
    let mut skipped = Vec::new();
    for scene in common::suite_scenes(&args)? {
        let loaded = scene.load()?;
        if Integrator::Auto.resolve(&loaded) != Integrator::Ppm {
            skipped.push(scene.name.clone());
            continue;
        }
        let reference = scene.reference()?;
        let mut errors = Vec::new();
        let mut settings: Vec<(String, RadiusRule, f64)> =
            SCALES.iter().map(|&k| (format!("footprint x {k}"), RadiusRule::Footprint, k)).collect();
        for &k in &density_scales {
            let label = if k == 1.0 { "density".to_string() } else { format!("density x {k}") };
            settings.push((label, RadiusRule::Density, k));
        }
        for (label, rule, scale) in settings {
            let mut sum = [0.0; 3];
            for seed in 1..=seeds {
                let mut options =
                    RenderOptions { integrator: Integrator::Ppm, time: Some(seconds), seed, ..Default::default() };
                options.photon_mapping.radius_rule = rule;
                options.photon_mapping.radius_scale = scale;
                let out = caustic_render::render(&loaded, &options, &mut Silent, &AtomicBool::new(false))
                    .map_err(|e| anyhow!(e))?;
                let unlit = common::relmse_unlit(&out.image, &reference)?;
                let all = common::relmse_trimmed(&out.image, &reference, 0.0)?;
                let trimmed = common::relmse(&out.image, &reference)?;
                eprintln!(
                    "{}: {label}: seed {seed}: relMSE {unlit:.5} with seen lights left out, {all:.5} with none, \
                     {trimmed:.5} with 0.1% ({} passes, {:.1} s)",
                    scene.name, out.stats.passes, out.stats.seconds
                );
                for (s, e) in sum.iter_mut().zip([unlit, all, trimmed]) {
                    *s += e;
                }
            }
            errors.push(sum.map(|e| e / seeds as f64));
        }
        rows.push((scene.name.clone(), errors));
    }
    let text = report(&rows, &skipped, &command, seconds, seeds, &density_scales)?;
    print!("{text}");
    let report_file = report_file.or_else(|| all.then(|| common::root().join("docs").join("convergence-radius.md")));
    if let Some(path) = report_file {
        std::fs::write(&path, &text).with_context(|| format!("cannot write {}", path.display()))?;
        eprintln!("report written to {}", path.display());
    }
    Ok(())
}

/// Per scene, per setting, the relMSE with the pixels that see a light left out, with none left out and with 0.1% left
/// out.
type Rows = [(String, Vec<[f64; 3]>)];

fn report(
    rows: &Rows,
    skipped: &[String],
    command: &str,
    seconds: f64,
    seeds: u64,
    density_scales: &[f64],
) -> Result<String> {
    let seeds = if seeds == 1 {
        "seed 1".to_string()
    } else {
        format!("seeds 1 to {seeds}, each figure the mean of their relMSE")
    };
    let mut s = String::new();
    writeln!(s, "# The initial radius of ppm")?;
    writeln!(s)?;
    writeln!(s, "Written by `{command}` at commit {} on {}.", common::commit(), common::now())?;
    writeln!(s)?;
    writeln!(
        s,
        "Every reference scene that ppm renders, rendered with ppm for {seconds} s ({seeds}, a million photons per full pass, \
         `--time` as `caustic` runs it, so the passes grow over the first four and the last is trimmed), with the footprint \
         rule's initial radius (two pixel footprints at each point) scaled from 0.25 to 4, and with the density rule, the \
         default; relMSE of each final image against the scene's reference, the mean over pixels and channels of \
         (a - b)^2 / (b^2 + 0.01)."
    )?;
    writeln!(
        s,
        "The first table leaves out only the pixels that see a light, those at least {} times as bright as the \
         reference's median pixel in the image or in the reference (`relmse_unlit` in `xtask/src/common.rs`): their \
         value is the share of their camera samples that fell on the light, which no radius changes, and one of them \
         on a light's edge can outweigh the rest of the image. It is the table the rule is held to.",
        common::SEEN_LIGHT_FACTOR
    )?;
    writeln!(
        s,
        "The second leaves no pixel out; the third leaves out the 0.1% of pixels with the largest errors, as the \
         regression suite does (`docs/regression.md`), which hides the pixels where a radius's bias shows most (the edge \
         of a caustic) and so favours larger radii."
    )?;
    writeln!(
        s,
        "The last columns give the best fixed scale's error, that scale, and the density rule's error relative to it."
    )?;
    for (which, title) in [(0, "Seen lights left out"), (1, "No pixel left out"), (2, "0.1% of pixels left out")] {
        writeln!(s)?;
        writeln!(s, "### {title}")?;
        writeln!(s)?;
        table(&mut s, rows, which, density_scales)?;
    }
    if !skipped.is_empty() {
        writeln!(s)?;
        writeln!(
            s,
            "Not swept, since their automatic integrator is sppm, whose radius is the footprint rule's: {}.",
            skipped.join(", ")
        )?;
    }
    Ok(s)
}

/// The sweep's table of the relMSE `which` (0 with seen lights left out, 1 with no pixel left out, 2 with 0.1%).
fn table(s: &mut String, rows: &Rows, which: usize, density_scales: &[f64]) -> Result<()> {
    write!(s, "| scene |")?;
    for k in SCALES {
        write!(s, " footprint x {k} |")?;
    }
    for &k in density_scales {
        if k == 1.0 {
            write!(s, " density |")?;
        } else {
            write!(s, " density x {k} |")?;
        }
    }
    writeln!(s, " best fixed | best scale | density / best |")?;
    writeln!(s, "|---|{}---:|---|---:|", "---:|".repeat(SCALES.len() + density_scales.len()))?;
    for (name, errors) in rows {
        let errors: Vec<f64> = errors.iter().map(|e| e[which]).collect();
        let (best_k, best) = SCALES
            .iter()
            .zip(&errors)
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map(|(k, e)| (*k, *e))
            .unwrap_or((1.0, f64::NAN));
        write!(s, "| {name} |")?;
        for e in &errors {
            write!(s, " {} |", common::figure(*e, 5))?;
        }
        let at_one = density_scales.iter().position(|&k| k == 1.0).map(|p| SCALES.len() + p);
        let density = at_one.and_then(|p| errors.get(p)).copied().unwrap_or(f64::NAN);
        writeln!(s, " {} | x {best_k} | {:.2} |", common::figure(best, 5), density / best)?;
    }
    Ok(())
}
