//! `cargo xtask errors [SCENE... | --all] [--methods ppm,sppm,pppm,pt]
//! [--seconds T] [--targets 0.01,0.003] [--confidence P] [--report FILE]`:
//! how well the renderer knows its own error.
//!
//! For every reference scene and method it renders for T seconds with the
//! error estimate on, and after every pass compares the estimated relMSE
//! with the one measured against the scene's reference; at the end it
//! counts the pixels whose error stays below the per-pixel bound at
//! confidence P. Then it renders each scene with its default integrator
//! and `--target-error` at each target (capped at 4 T) and measures the
//! error where the render stopped. It plots both errors against time per
//! scene and writes the tables to `docs/error-estimation.md` (with `--all`)
//! or `--report FILE`.

use crate::common::{self, take_flag, take_value, SuiteScene};
use crate::converge::{colour, log_log_plot, plot_err, register_font};
use anyhow::{anyhow, bail, Context, Result};
use caustic_render::{Image, Integrator, Observer, PassReport, RenderOptions, MIN_ESTIMATE_PASSES};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// The accepted range of estimated / measured relMSE.
const RATIO_RANGE: (f64, f64) = (0.5, 2.0);
/// The most a render stopped by a target may measure, as a multiple of the target.
const TARGET_SLACK: f64 = 1.5;

#[derive(Clone, Copy, Debug)]
struct Point {
    seconds: f64,
    passes: u64,
    estimated: f64,
    measured: f64,
}

struct MethodRun {
    method: String,
    points: Vec<Point>,
    /// Fraction of pixel channels whose error is within the bound, at the end.
    coverage: Option<f64>,
    /// The estimate's camera-sample part at the end, which the reference has about as much of.
    sampling: Option<f64>,
    pixels: usize,
}

struct TargetRun {
    target: f64,
    method: String,
    reached: bool,
    seconds: f64,
    passes: u64,
    estimated: f64,
    measured: f64,
}

/// The cost of the estimate on one scene: the median pass with it off and on, over interleaved renders, and the
/// median over the pairs of renders (one off, then one on) of the ratio of their median passes, which a slow change
/// of the machine's load moves less; and the same for the CPU time of the process's threads per pass, which time
/// the host gives to other machines does not inflate.
struct Cost {
    scene: String,
    off: f64,
    on: f64,
    pair_ratio: f64,
    cpu_off: f64,
    cpu_on: f64,
    cpu_pair_ratio: f64,
    passes: u64,
    reps: usize,
}

impl Cost {
    /// The cost in percent of a pass, from the median passes and from the median of the pairs' ratios.
    fn percentages(&self) -> (f64, f64) {
        (100.0 * (self.on / self.off - 1.0), 100.0 * (self.pair_ratio - 1.0))
    }

    /// The same in CPU time.
    fn cpu_percentages(&self) -> (f64, f64) {
        (100.0 * (self.cpu_on / self.cpu_off - 1.0), 100.0 * (self.cpu_pair_ratio - 1.0))
    }
}

/// Nanoseconds that every thread of this process has run on a CPU, from `/proc/self/task/*/schedstat` (Linux); the
/// scheduler does not count time stolen by the hypervisor in it.
fn process_cpu_ns() -> Option<u64> {
    let mut total = 0u64;
    for task in std::fs::read_dir("/proc/self/task").ok()? {
        let path = task.ok()?.path().join("schedstat");
        // A thread may end between the listing and the read; it has then no time left to count here.
        if let Ok(text) = std::fs::read_to_string(path) {
            total += text.split_whitespace().next()?.parse::<u64>().ok()?;
        }
    }
    Some(total)
}

/// Records the process's CPU time at the end of every pass.
#[derive(Default)]
struct CpuClock {
    at_pass: Vec<u64>,
}

impl Observer for CpuClock {
    fn pass_done(&mut self, _report: &PassReport) {
        if let Some(ns) = process_cpu_ns() {
            self.at_pass.push(ns);
        }
    }
}

/// Scenes on which the cost of the estimate is measured.
const COST_SCENES: [&str; 2] = ["cornell-area", "torus-glass-cube"];

/// Full ppm passes per render of the cost measurement, and renders per setting.
const COST_PASSES: u64 = 9;
const COST_REPS: usize = 5;

/// Renders ppm with the estimate off and on, alternating, and takes the median of every render's passes after the
/// first: the same passes, so the difference is what the estimate costs.
fn measure_cost(scene: &SuiteScene) -> Result<Cost> {
    let loaded = scene.load()?;
    let (mut off, mut on) = (Vec::new(), Vec::new());
    let (mut cpu_off, mut cpu_on) = (Vec::new(), Vec::new());
    let mut ratios = Vec::new();
    let mut cpu_ratios = Vec::new();
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    for rep in 0..COST_REPS {
        let mut pair = [0.0; 2];
        let mut cpu_pair = [0.0; 2];
        for estimate in [false, true] {
            eprintln!(
                "{}: cost, render {} of {}, estimate {}",
                scene.name,
                rep + 1,
                COST_REPS,
                if estimate { "on" } else { "off" }
            );
            let options = RenderOptions {
                integrator: Integrator::Ppm,
                passes: Some(COST_PASSES),
                seed: 1,
                error_estimate: estimate,
                ..Default::default()
            };
            let mut clock = CpuClock::default();
            let result = caustic_render::render(&loaded, &options, &mut clock, &AtomicBool::new(false))
                .map_err(|e| anyhow!(e))?;
            let target = if estimate { &mut on } else { &mut off };
            target.extend_from_slice(&result.stats.pass_seconds[1..]);
            pair[usize::from(estimate)] = median(&mut result.stats.pass_seconds[1..].to_vec());
            // The CPU time of every pass after the first, from one pass's end to the next one's.
            let mut cpu: Vec<f64> = clock.at_pass.windows(2).map(|w| (w[1] - w[0]) as f64 * 1e-9).collect();
            if cpu.is_empty() {
                bail!("the CPU time of the passes is unknown (no /proc/self/task/*/schedstat)");
            }
            let target = if estimate { &mut cpu_on } else { &mut cpu_off };
            target.extend_from_slice(&cpu);
            cpu_pair[usize::from(estimate)] = median(&mut cpu);
        }
        ratios.push(pair[1] / pair[0]);
        cpu_ratios.push(cpu_pair[1] / cpu_pair[0]);
    }
    Ok(Cost {
        scene: scene.name.clone(),
        off: median(&mut off),
        on: median(&mut on),
        pair_ratio: median(&mut ratios),
        cpu_off: median(&mut cpu_off),
        cpu_on: median(&mut cpu_on),
        cpu_pair_ratio: median(&mut cpu_ratios),
        passes: COST_PASSES,
        reps: COST_REPS,
    })
}

struct SceneResult {
    name: String,
    /// The reference's own estimated relMSE, recorded in its `reference.json` by `cargo xtask refs`.
    reference_error: Option<f64>,
    runs: Vec<MethodRun>,
    targets: Vec<TargetRun>,
    plot: PathBuf,
}

/// Compares the estimate with the reference after every pass that has one.
struct Compare<'a> {
    reference: &'a Image,
    points: Vec<Point>,
}

impl Observer for Compare<'_> {
    fn pass_done(&mut self, _report: &PassReport) {}

    fn wants_image(&mut self, r: &PassReport) -> bool {
        r.estimated_relmse.is_some() && r.pass >= MIN_ESTIMATE_PASSES
    }

    fn image(&mut self, r: &PassReport, image: &Image) {
        if let (Some(e), Ok(m)) = (r.estimated_relmse, common::relmse(image, self.reference)) {
            self.points.push(Point { seconds: r.elapsed, passes: r.pass, estimated: e, measured: m });
        }
    }
}

pub fn run(args: &[String]) -> Result<()> {
    let command = format!("cargo xtask errors {}", args.join(" "));
    let mut args = args.to_vec();
    let all = take_flag(&mut args, "--all");
    let methods: Vec<String> = take_value(&mut args, "--methods")?
        .unwrap_or_else(|| "ppm,sppm,pppm,pt".into())
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    for m in &methods {
        let i: Integrator = m.parse().map_err(|e: String| anyhow!(e))?;
        if i == Integrator::Auto {
            bail!("--methods names the methods to check; `auto` is not one");
        }
    }
    let seconds: f64 = take_value(&mut args, "--seconds")?.map(|s| s.parse()).transpose()?.unwrap_or(60.0);
    if !(seconds > 0.0 && seconds.is_finite()) {
        bail!("--seconds must be positive");
    }
    let targets: Vec<f64> = take_value(&mut args, "--targets")?
        .unwrap_or_else(|| "0.01,0.003".into())
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| s.trim().parse::<f64>().map_err(|e| anyhow!("--targets: `{s}`: {e}")))
        .collect::<Result<_>>()?;
    let confidence: f64 = take_value(&mut args, "--confidence")?.map(|s| s.parse()).transpose()?.unwrap_or(0.9);
    if !(confidence > 0.0 && confidence < 1.0) {
        bail!("--confidence must lie in (0, 1)");
    }
    let report_path = take_value(&mut args, "--report")?.map(PathBuf::from);
    let cost_only = take_flag(&mut args, "--cost");
    let out = common::root().join("docs/error-estimation");
    common::reject_options(&args)?;
    if all && !args.is_empty() {
        bail!("give scene names or --all, not both");
    }
    if !all && args.is_empty() && !cost_only {
        bail!("name the scenes to measure, or pass --all");
    }
    let mut costs = Vec::new();
    if all || cost_only {
        for s in common::suite_scenes(&COST_SCENES.map(String::from))? {
            costs.push(measure_cost(&s)?);
        }
        for c in &costs {
            let (cost, pairs) = c.percentages();
            let (cpu, cpu_pairs) = c.cpu_percentages();
            eprintln!(
                "{}: median pass {:.3} s without the estimate, {:.3} s with it ({cost:+.1}%; median of the pairs' ratios {pairs:+.1}%); CPU time {:.3} s and {:.3} s ({cpu:+.1}%; {cpu_pairs:+.1}%)",
                c.scene, c.off, c.on, c.cpu_off, c.cpu_on
            );
        }
        if cost_only {
            return Ok(());
        }
    }
    let scenes: Vec<SuiteScene> = common::suite_scenes(&args)?;
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    register_font()?;
    let mut results = Vec::new();
    for scene in &scenes {
        results.push(measure_scene(scene, &methods, seconds, &targets, confidence, &out)?);
    }
    let path = match report_path {
        Some(p) => p,
        None if all => common::root().join("docs/error-estimation.md"),
        None => common::root().join("target/error-estimation.md"),
    };
    let text = report(&results, &costs, &command, seconds, confidence, &path)?;
    std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

fn measure_scene(
    scene: &SuiteScene,
    methods: &[String],
    seconds: f64,
    targets: &[f64],
    confidence: f64,
    out: &Path,
) -> Result<SceneResult> {
    let reference = scene.reference()?;
    let loaded = scene.load()?;
    let mut runs = Vec::new();
    for method in methods {
        let integrator: Integrator = method.parse().map_err(|e: String| anyhow!(e))?;
        eprintln!("{}: {method} for {seconds} s ...", scene.name);
        let options =
            RenderOptions { integrator, time: Some(seconds), seed: 1, error_estimate: true, ..Default::default() };
        let mut obs = Compare { reference: &reference, points: Vec::new() };
        let result =
            caustic_render::render(&loaded, &options, &mut obs, &AtomicBool::new(false)).map_err(|e| anyhow!(e))?;
        let coverage = result.error.as_ref().map(|e| {
            let bound = e.bound(confidence);
            let mut inside = 0usize;
            for ((a, b), k) in result.image.pixels.iter().zip(&reference.pixels).zip(&bound) {
                for (x, (y, k)) in a.to_array().iter().zip(b.to_array().iter().zip(k.to_array())) {
                    inside += usize::from((x - y).abs() <= k);
                }
            }
            inside as f64 / (3 * bound.len()).max(1) as f64
        });
        let sampling = result.error.as_ref().map(|e| e.relmse_parts(&result.image).1);
        if let Some(p) = obs.points.last() {
            eprintln!(
                "  {method}: {} passes, estimated {:.3e}, measured {:.3e}, bound holds in {:.1}%",
                p.passes,
                p.estimated,
                p.measured,
                100.0 * coverage.unwrap_or(f64::NAN)
            );
        }
        runs.push(MethodRun {
            method: method.clone(),
            points: obs.points,
            coverage,
            sampling,
            pixels: reference.pixels.len(),
        });
    }
    let mut target_runs = Vec::new();
    for &target in targets {
        let options = RenderOptions {
            time: Some(4.0 * seconds),
            seed: 2,
            error_estimate: true,
            target_error: Some(target),
            ..Default::default()
        };
        let method = options.integrator.resolve(&loaded).name().to_string();
        eprintln!("{}: {method} to an estimated relMSE of {target} ...", scene.name);
        let result = caustic_render::render(&loaded, &options, &mut caustic_render::Silent, &AtomicBool::new(false))
            .map_err(|e| anyhow!(e))?;
        let measured = common::relmse(&result.image, &reference)?;
        let estimated = result.stats.estimated_relmse.last().copied().flatten().unwrap_or(f64::NAN);
        let reached = result.stats.extra.get("stopped_at_target_error").is_some();
        eprintln!(
            "  stopped after {:.1} s ({} passes, {}): estimated {estimated:.3e}, measured {measured:.3e}",
            result.stats.seconds,
            result.stats.passes,
            if reached { "target reached" } else { "time cap" }
        );
        target_runs.push(TargetRun {
            target,
            method,
            reached,
            seconds: result.stats.seconds,
            passes: result.stats.passes,
            estimated,
            measured,
        });
    }
    let plot = out.join(format!("{}.png", scene.name));
    plot_scene(&plot, &scene.name, &runs)?;
    let reference_error = std::fs::read_to_string(scene.dir.join("reference.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["estimated_relmse"].as_f64());
    Ok(SceneResult { name: scene.name.clone(), reference_error, runs, targets: target_runs, plot })
}

fn plot_scene(path: &Path, name: &str, runs: &[MethodRun]) -> Result<()> {
    let all = || runs.iter().flat_map(|r| r.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, 0.0f64, f64::MAX, 0.0f64);
    for p in all() {
        for v in [p.estimated, p.measured] {
            if v > 0.0 {
                y0 = y0.min(v);
                y1 = y1.max(v);
            }
        }
        x0 = x0.min(p.seconds);
        x1 = x1.max(p.seconds);
    }
    if x0 == f64::MAX || y0 == f64::MAX {
        bail!("{name}: no estimates to plot");
    }
    let (x, y) = ((x0 / 1.2, x1 * 1.2), (y0 / 1.5, y1 * 1.5));
    log_log_plot(path, &format!("{name}: estimated (dashed) and measured relMSE"), x, y, |chart| {
        for r in runs {
            let c = colour(&r.method);
            let measured: Vec<(f64, f64)> =
                r.points.iter().filter(|p| p.measured > 0.0).map(|p| (p.seconds, p.measured)).collect();
            let estimated: Vec<(f64, f64)> =
                r.points.iter().filter(|p| p.estimated > 0.0).map(|p| (p.seconds, p.estimated)).collect();
            chart
                .draw_series(LineSeries::new(measured, c.stroke_width(2)))
                .map_err(plot_err)?
                .label(r.method.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
            chart.draw_series(DashedLineSeries::new(estimated, 6, 4, c.stroke_width(2))).map_err(plot_err)?;
        }
        Ok(())
    })
}

/// The smallest and largest ratio estimated / measured over the points from pass `MIN_ESTIMATE_PASSES` on.
fn ratio_range(points: &[Point]) -> Option<(f64, f64)> {
    let ratios: Vec<f64> = points
        .iter()
        .filter(|p| p.measured > 0.0)
        .map(|p| p.estimated / p.measured)
        .filter(|r| r.is_finite())
        .collect();
    if ratios.is_empty() {
        return None;
    }
    Some((ratios.iter().copied().fold(f64::INFINITY, f64::min), ratios.iter().copied().fold(0.0, f64::max)))
}

fn report(
    results: &[SceneResult],
    costs: &[Cost],
    command: &str,
    seconds: f64,
    confidence: f64,
    path: &Path,
) -> Result<String> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut s = String::new();
    writeln!(s, "# How well Caustic knows its own error\n")?;
    writeln!(
        s,
        "Made by `{}` at commit {}, {}, on this project's 2-core build machine (2 threads).",
        command.trim_end(),
        common::commit(),
        common::now()
    )?;
    writeln!(
        s,
        "Each method renders each reference scene for {seconds} s with its error estimate on (`--error-output`); after every pass from the {MIN_ESTIMATE_PASSES}th the estimated relMSE is compared with the relMSE measured against the scene's reference (`docs/regression.md`)."
    )?;
    writeln!(s, "The estimator is described in `docs/photon-mapping.md`, \"Error estimates\".")?;
    writeln!(
        s,
        "The references have noise of their own, which the measured relMSE includes and the estimate does not: where the measured error nears the reference's own (listed in `docs/convergence.md`), the ratio falls below 1 for that reason alone.\n"
    )?;
    writeln!(s, "## Estimated against measured relMSE\n")?;
    writeln!(
        s,
        "Ratio: estimated / measured, its smallest and largest value over the passes; accepted within [{}, {}].",
        RATIO_RANGE.0, RATIO_RANGE.1
    )?;
    writeln!(
        s,
        "Camera samples: the part of the final estimate that is the spread of ppm's and pppm's fixed camera samples. Reference: the reference's own estimated relMSE, which its render recorded (`docs/references.md`; `-` for a reference made before it did); the errors of the image and of the reference add, so the last column divides the final estimate by the measured relMSE less the reference's.\n"
    )?;
    writeln!(
        s,
        "Bound: the fraction of pixel channels of the final image whose error against the reference stays below the per-pixel bound at confidence {confidence} (the `bound` layer).\n"
    )?;
    writeln!(
        s,
        "| scene | method | passes | estimated | measured | ratio min | ratio max | bound holds | verdict | camera samples | reference | ratio, less the reference's error |"
    )?;
    writeln!(s, "|---|---|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|")?;
    let less_reference =
        |measured: f64, reference: Option<f64>| reference.filter(|&a| measured > a).map(|a| measured - a);
    for r in results {
        for m in &r.runs {
            let last = m.points.last();
            let range = ratio_range(&m.points);
            // The binomial spread of the coverage if pixels were independent; neighbours are not, so this is a floor.
            let spread = 3.0 * (confidence * (1.0 - confidence) / (3 * m.pixels).max(1) as f64).sqrt();
            let ratio_ok = range.is_some_and(|(lo, hi)| lo >= RATIO_RANGE.0 && hi <= RATIO_RANGE.1);
            let bound_ok = m.coverage.is_some_and(|c| c >= confidence - spread);
            let verdict = match (ratio_ok, bound_ok) {
                (true, true) => "ok",
                (false, true) => "ratio out of range",
                (true, false) => "bound too tight",
                (false, false) => "ratio out of range, bound too tight",
            };
            let corrected = last
                .and_then(|p| less_reference(p.measured, r.reference_error).map(|m| p.estimated / m))
                .map_or("-".into(), |v| format!("{v:.2}"));
            let reference = r.reference_error.map_or("-".into(), |a| format!("{a:.2e}"));
            writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {verdict} | {} | {reference} | {corrected} |",
                r.name,
                m.method,
                last.map_or("-".into(), |p| p.passes.to_string()),
                last.map_or("-".into(), |p| format!("{:.2e}", p.estimated)),
                last.map_or("-".into(), |p| format!("{:.2e}", p.measured)),
                range.map_or("-".into(), |r| format!("{:.2}", r.0)),
                range.map_or("-".into(), |r| format!("{:.2}", r.1)),
                m.coverage.map_or("-".into(), |c| format!("{:.1}%", 100.0 * c)),
                m.sampling.map_or("-".into(), |a| format!("{a:.2e}")),
            )?;
        }
    }
    writeln!(s, "\n## Stopping at a target error\n")?;
    writeln!(
        s,
        "Each scene with its default integrator and `--target-error E`, capped at {} s; accepted when the measured relMSE where it stopped is at most {TARGET_SLACK} E.\n",
        4.0 * seconds
    )?;
    writeln!(
        s,
        "| scene | method | target | stopped | seconds | passes | estimated | measured | measured / target | verdict | measured less the reference's error, / target |"
    )?;
    writeln!(s, "|---|---|---:|---|---:|---:|---:|---:|---:|---|---:|")?;
    for r in results {
        for t in &r.targets {
            let verdict = if !t.reached {
                "not reached in time"
            } else if t.measured <= TARGET_SLACK * t.target {
                "ok"
            } else {
                "error above target"
            };
            let corrected =
                less_reference(t.measured, r.reference_error).map_or("-".into(), |m| format!("{:.2}", m / t.target));
            writeln!(
                s,
                "| {} | {} | {} | {} | {:.1} | {} | {:.2e} | {:.2e} | {:.2} | {verdict} | {corrected} |",
                r.name,
                t.method,
                t.target,
                if t.reached { "at target" } else { "at time cap" },
                t.seconds,
                t.passes,
                t.estimated,
                t.measured,
                t.measured / t.target
            )?;
        }
    }
    if !costs.is_empty() {
        writeln!(s, "\n## What the estimate costs\n")?;
        writeln!(
            s,
            "ppm with its default settings, {} full passes per render, renders with the estimate off and on alternating ({} of each); the median of all their passes but the first, side by side in one run, and the median over the pairs of renders (one off, then one on) of the ratio of their median passes; in wall time and in the CPU time of the process's threads, which time the host gives to other machines does not inflate.\n",
            costs[0].passes, costs[0].reps
        )?;
        writeln!(
            s,
            "| scene | pass without | pass with | cost | cost, median of pairs | CPU without | CPU with | CPU cost | CPU cost, median of pairs |"
        )?;
        writeln!(s, "|---|---:|---:|---:|---:|---:|---:|---:|---:|")?;
        for c in costs {
            let (cost, pairs) = c.percentages();
            let (cpu, cpu_pairs) = c.cpu_percentages();
            writeln!(
                s,
                "| {} | {:.3} s | {:.3} s | {cost:+.1}% | {pairs:+.1}% | {:.3} s | {:.3} s | {cpu:+.1}% | {cpu_pairs:+.1}% |",
                c.scene, c.off, c.on, c.cpu_off, c.cpu_on
            )?;
        }
    }
    writeln!(s, "\n## Plots\n")?;
    for r in results {
        let rel = r.plot.strip_prefix(dir).unwrap_or(&r.plot).display().to_string();
        writeln!(s, "![{}: estimated and measured relMSE against time]({rel})\n", r.name)?;
    }
    Ok(s)
}
