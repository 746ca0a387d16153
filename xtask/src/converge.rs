//! `cargo xtask converge SCENE... | --all [--methods ppm,sppm,pppm,pm,pt,bdpt,vcm,mlt]
//! [--seconds T] [--photons N] [--out DIR] [--report FILE]`: what accuracy
//! costs in time.
//!
//! For each method it records the relative MSE against the scene's reference
//! at doubling times up to `T` (ppm, sppm, pppm and pt take snapshots of one
//! run; pm, which is not progressive, is run afresh with doubling photon
//! counts), writes the measurements as CSV, plots error against seconds on
//! log-log axes, puts the same crop of every method's image at `T` side by
//! side, and tabulates the seconds each method needs to reach a relative MSE
//! of 0.1, 0.03 and 0.01. `--all` does every reference scene and writes
//! `docs/convergence.md`; `--report FILE` writes the report of the scenes
//! measured to `FILE` instead, so that a run on a few scenes or methods does
//! not replace the report of all of them.

use crate::common::{self, take_flag, take_value, SuiteScene};
use anyhow::{anyhow, bail, Context, Result};
use caustic_render::{Image, Integrator, Observer, PassReport, RadiusRule, RenderOptions, Silent};
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// The errors of the time-to-error table.
const LEVELS: [f64; 3] = [0.1, 0.03, 0.01];
/// Snapshots at T / 2^k for k from this down to 0.
const DOUBLINGS: i32 = 7;
/// The smallest pm photon map tried; each next one doubles it.
const PM_FIRST_PHOTONS: u64 = 1 << 17;

#[derive(Clone, Debug)]
struct Sample {
    seconds: f64,
    cpu_seconds: f64,
    photons: u64,
    paths: u64,
    passes: u64,
    relmse: f64,
    /// The render's own estimate of its relMSE (`--error-output`), where it has one.
    estimated: Option<f64>,
}

struct MethodRun {
    method: String,
    samples: Vec<Sample>,
    /// The image with the most time not above `T`, for the crops.
    image: Image,
    image_seconds: f64,
}

struct SceneResult {
    name: String,
    runs: Vec<MethodRun>,
    plot: PathBuf,
    crops: PathBuf,
    csv: PathBuf,
}

pub fn run(args: &[String]) -> Result<()> {
    // The report names the command that made it, as it was typed.
    let command = format!("cargo xtask converge {}", args.join(" "));
    // Taken before the run, whose CSVs and plots change the work tree.
    let commit = common::commit();
    let mut args = args.to_vec();
    let all = take_flag(&mut args, "--all");
    let methods: Vec<String> = take_value(&mut args, "--methods")?
        .unwrap_or_else(|| "ppm,sppm,pppm,pm,pt,bdpt,vcm,mlt".into())
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    for m in &methods {
        let (integrator, _) = parse_method(m)?;
        // The report compares methods, so each must name one.
        if integrator == Integrator::Auto {
            bail!("--methods names the methods to compare; `auto` is not one");
        }
    }
    let seconds: f64 = take_value(&mut args, "--seconds")?.map(|s| s.parse()).transpose()?.unwrap_or(60.0);
    if !(seconds > 0.0 && seconds.is_finite()) {
        bail!("--seconds must be positive");
    }
    let photons: u64 = take_value(&mut args, "--photons")?.map(|s| s.parse()).transpose()?.unwrap_or(200_000);
    let out = take_value(&mut args, "--out")?
        .map(PathBuf::from)
        .unwrap_or_else(|| common::root().join("docs").join("convergence"));
    let report_file = take_value(&mut args, "--report")?.map(PathBuf::from);
    common::reject_options(&args)?;
    if all != args.is_empty() {
        bail!("name the scenes to measure, or give --all for every reference scene");
    }
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    register_font()?;
    let mut results = Vec::new();
    for scene in common::suite_scenes(&args)? {
        results.push(measure_scene(&scene, &methods, seconds, photons, &out)?);
    }
    let report_file = report_file.or_else(|| all.then(|| common::root().join("docs").join("convergence.md")));
    if let Some(path) = report_file {
        let text = report(&results, &methods, &command, &commit, seconds, photons, &path)?;
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))?;
        eprintln!("report written to {}", path.display());
    }
    Ok(())
}

/// Snapshots at doubling times, each compared with the reference at once.
struct Snapshots<'a> {
    reference: &'a Image,
    targets: Vec<f64>,
    samples: Vec<Sample>,
    cpu_start: f64,
    /// CPU time spent on snapshots, which the render's clock leaves out too.
    cpu_excluded: f64,
    cpu_at_request: f64,
    last: Option<Image>,
    last_seconds: f64,
    limit: f64,
}

impl Observer for Snapshots<'_> {
    fn pass_done(&mut self, _report: &PassReport) {}

    fn wants_image(&mut self, r: &PassReport) -> bool {
        let due = self.targets.first().is_some_and(|&t| r.elapsed >= t);
        if due {
            self.cpu_at_request = common::cpu_seconds();
            while self.targets.first().is_some_and(|&t| r.elapsed >= t) {
                self.targets.remove(0);
            }
        }
        due
    }

    fn image(&mut self, r: &PassReport, image: &Image) {
        let relmse = common::relmse(image, self.reference).unwrap_or(f64::NAN);
        self.samples.push(Sample {
            seconds: r.elapsed,
            cpu_seconds: self.cpu_at_request - self.cpu_start - self.cpu_excluded,
            photons: r.photons,
            paths: r.paths,
            passes: r.pass,
            relmse,
            estimated: r.estimated_relmse,
        });
        if r.elapsed <= self.limit * 1.05 || self.last.is_none() {
            self.last = Some(image.clone());
            self.last_seconds = r.elapsed;
        }
        self.cpu_excluded += common::cpu_seconds() - self.cpu_at_request;
    }
}

fn measure_scene(
    scene: &SuiteScene,
    methods: &[String],
    seconds: f64,
    photons: u64,
    out: &Path,
) -> Result<SceneResult> {
    let reference = scene.reference()?;
    let loaded = scene.load()?;
    let mut runs = Vec::new();
    for method in methods {
        let (integrator, variant) = parse_method(method)?;
        eprintln!("{}: {method} for {seconds} s ...", scene.name);
        let run = if integrator == Integrator::Pm {
            measure_pm(&loaded, &reference, seconds)?
        } else {
            // Every method estimates its own error too, so that it can be set beside the measured one.
            // mlt has none: its passes are correlated by its chains.
            let estimate = integrator != Integrator::Mlt;
            let mut options = RenderOptions {
                integrator,
                time: Some(seconds),
                seed: 1,
                error_estimate: estimate,
                ..Default::default()
            };
            options.photon_mapping.photons_per_pass = photons;
            variant.apply(&mut options.photon_mapping);
            let targets = (0..=DOUBLINGS).rev().map(|k| seconds / 2f64.powi(k)).collect();
            let mut obs = Snapshots {
                reference: &reference,
                targets,
                samples: Vec::new(),
                cpu_start: common::cpu_seconds(),
                cpu_excluded: 0.0,
                cpu_at_request: 0.0,
                last: None,
                last_seconds: 0.0,
                limit: seconds,
            };
            let result =
                caustic_render::render(&loaded, &options, &mut obs, &AtomicBool::new(false)).map_err(|e| anyhow!(e))?;
            // The pass that crossed T also counts, at the time it ended.
            let done = obs.samples.last().map_or(0, |s| s.passes);
            if result.stats.passes > done {
                obs.samples.push(Sample {
                    seconds: result.stats.seconds,
                    cpu_seconds: common::cpu_seconds() - obs.cpu_start - obs.cpu_excluded,
                    photons: result.stats.photons_emitted,
                    paths: result.stats.paths_traced,
                    passes: result.stats.passes,
                    relmse: common::relmse(&result.image, &reference)?,
                    estimated: result.error.as_ref().map(|e| e.relmse(&result.image)),
                });
            }
            let (image, image_seconds) = match obs.last.take() {
                Some(i) => (i, obs.last_seconds),
                None => (result.image, result.stats.seconds),
            };
            MethodRun { method: method.clone(), samples: obs.samples, image, image_seconds }
        };
        for s in &run.samples {
            let estimated = s.estimated.map_or("-".into(), |e| format!("{e:.5}"));
            eprintln!(
                "  {method}: {:.1} s, {} passes: relMSE {:.5}, estimated {estimated}",
                s.seconds, s.passes, s.relmse
            );
        }
        runs.push(run);
    }
    let csv = out.join(format!("{}.csv", scene.name));
    write_csv(&csv, &runs)?;
    let plot = out.join(format!("{}.png", scene.name));
    plot_errors(&plot, &scene.name, &runs, seconds)?;
    let crops = out.join(format!("{}-crops.png", scene.name));
    crop_panel(&crops, scene.suite.crop, &reference, &runs)?;
    Ok(SceneResult { name: scene.name.clone(), runs, plot, crops, csv })
}

/// pm is not progressive: each photon count is a render of its own.
fn measure_pm(scene: &caustic_scene::Scene, reference: &Image, seconds: f64) -> Result<MethodRun> {
    let mut samples = Vec::new();
    let mut best: Option<(Image, f64)> = None;
    let mut photons = PM_FIRST_PHOTONS;
    loop {
        let mut options = RenderOptions { integrator: Integrator::Pm, seed: 1, ..Default::default() };
        options.photon_mapping.pm_photons = photons;
        // Batches that divide every photon count tried, so none overshoots.
        options.photon_mapping.photons_per_pass = photons.min(1 << 20);
        let cpu0 = common::cpu_seconds();
        let result =
            caustic_render::render(scene, &options, &mut Silent, &AtomicBool::new(false)).map_err(|e| anyhow!(e))?;
        let s = &result.stats;
        samples.push(Sample {
            seconds: s.seconds,
            cpu_seconds: common::cpu_seconds() - cpu0,
            photons: s.photons_emitted,
            paths: s.paths_traced,
            passes: s.passes,
            relmse: common::relmse(&result.image, reference)?,
            estimated: None,
        });
        if s.seconds <= seconds * 1.05 || best.is_none() {
            best = Some((result.image.clone(), s.seconds));
        }
        // Stop past the budget, or when the photon map could not grow.
        let capped = s.photons_emitted < photons;
        if s.seconds > seconds || capped {
            break;
        }
        photons *= 2;
    }
    let (image, image_seconds) = best.expect("at least one pm render");
    Ok(MethodRun { method: "pm".into(), samples, image, image_seconds })
}

fn write_csv(path: &Path, runs: &[MethodRun]) -> Result<()> {
    let mut s = String::from("method,seconds,cpu_seconds,photons,paths,passes,relmse,estimated_relmse\n");
    for r in runs {
        for x in &r.samples {
            let estimated = x.estimated.map_or(String::new(), |e| format!("{e:.6e}"));
            writeln!(
                s,
                "{},{:.3},{:.3},{},{},{},{:.6e},{estimated}",
                r.method, x.seconds, x.cpu_seconds, x.photons, x.paths, x.passes, x.relmse
            )?;
        }
    }
    std::fs::write(path, s).with_context(|| format!("cannot write {}", path.display()))
}

/// Plotters needs a font for its labels; DejaVu Sans is in Debian's
/// `fonts-dejavu-core`.
pub(crate) fn register_font() -> Result<()> {
    let candidates = [
        "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/dejavu/DejaVuSans.ttf",
        "/usr/share/fonts/TTF/DejaVuSans.ttf",
    ];
    let Some(bytes) = candidates.iter().find_map(|p| std::fs::read(p).ok()) else {
        bail!("no DejaVu Sans font for the plots' labels; install it with `apt-get install fonts-dejavu-core`");
    };
    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).map_err(|_| anyhow!("unreadable font"))?;
    Ok(())
}

pub(crate) fn colour(method: &str) -> RGBColor {
    match method {
        "ppm" => RGBColor(214, 39, 40),
        "ppm-footprint" | "ppm-footprint-spp4" => RGBColor(227, 119, 194),
        "ppm-merged" | "ppm-unmerged" | "ppm-spp4-unmerged" => RGBColor(127, 127, 127),
        "ppm-merged-spp8" => RGBColor(0, 0, 0),
        "pppm" => RGBColor(255, 127, 14),
        "pm" => RGBColor(44, 160, 44),
        "pt" => RGBColor(31, 119, 180),
        "sppm" => RGBColor(148, 103, 189),
        "bdpt" => RGBColor(140, 86, 75),
        "vcm" => RGBColor(23, 190, 207),
        "mlt" => RGBColor(188, 189, 34),
        _ => RGBColor(100, 100, 100),
    }
}

pub(crate) fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("cannot draw the plot: {e:?}")
}

/// The chart of a [`log_log_plot`].
pub(crate) type LogLogChart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<LogCoord<f64>, LogCoord<f64>>>;

/// Writes to `path` a plot of relMSE against seconds on log-log axes over `x` and `y`, with the axes and labels
/// every plot of these tasks has; `draw` adds the series, and their labels make the legend.
pub(crate) fn log_log_plot(
    path: &Path,
    caption: &str,
    x: (f64, f64),
    y: (f64, f64),
    draw: impl FnOnce(&mut LogLogChart<'_, '_>) -> Result<()>,
) -> Result<()> {
    let (w, h) = (900u32, 560u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(caption, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d((x.0..x.1).log_scale(), (y.0..y.1).log_scale())
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("seconds (2 threads)")
            .x_labels(8)
            .y_labels(8)
            .y_desc("relMSE")
            .label_style(("sans-serif", 15))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()
            .map_err(plot_err)?;
        draw(&mut chart)?;
        chart
            .configure_series_labels()
            .label_font(("sans-serif", 16))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(plot_err)?;
        root.present().map_err(plot_err)?;
    }
    image::save_buffer(path, &buf, w, h, image::ExtendedColorType::Rgb8)
        .with_context(|| format!("cannot write {}", path.display()))
}

fn plot_errors(path: &Path, name: &str, runs: &[MethodRun], seconds: f64) -> Result<()> {
    let points = || runs.iter().flat_map(|r| r.samples.iter()).filter(|s| s.relmse > 0.0 && s.seconds > 0.0);
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, seconds, f64::MAX, 0.1f64);
    for s in points() {
        x0 = x0.min(s.seconds);
        x1 = x1.max(s.seconds);
        y0 = y0.min(s.relmse);
        y1 = y1.max(s.relmse);
    }
    if x0 == f64::MAX {
        bail!("{name}: no measurements to plot");
    }
    let (x0, x1) = (x0 / 1.3, x1 * 1.3);
    let (y0, y1) = (y0.min(0.01) / 1.5, y1 * 1.5);
    let caption = format!("{name}: relative MSE against render time");
    log_log_plot(path, &caption, (x0, x1), (y0, y1), |chart| {
        for level in LEVELS {
            if level > y0 && level < y1 {
                chart
                    .draw_series(LineSeries::new([(x0, level), (x1, level)], RGBColor(190, 190, 190).stroke_width(1)))
                    .map_err(plot_err)?;
            }
        }
        for r in runs {
            let c = colour(&r.method);
            let pts: Vec<(f64, f64)> =
                r.samples.iter().filter(|s| s.relmse > 0.0 && s.seconds > 0.0).map(|s| (s.seconds, s.relmse)).collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                .map_err(plot_err)?
                .label(r.method.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3)));
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled()))).map_err(plot_err)?;
        }
        Ok(())
    })
}

/// An 8-bit sRGB value, as the PNG writer encodes it; non-finite values are black.
fn srgb8(v: f32) -> u8 {
    let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
    (caustic_render::output::srgb_encode(v) * 255.0 + 0.5) as u8
}

/// An exposure that maps the reference's 98th-percentile luminance to 1.
fn exposure(reference: &Image) -> f32 {
    let mut l: Vec<f32> = reference.pixels.iter().map(|p| p.luminance()).filter(|v| v.is_finite()).collect();
    if l.is_empty() {
        return 1.0;
    }
    l.sort_by(f32::total_cmp);
    let p = l[(l.len() - 1) * 98 / 100];
    if p > 0.0 {
        (1.0 / p).clamp(0.05, 20.0)
    } else {
        1.0
    }
}

fn crop_panel(path: &Path, crop: [u32; 4], reference: &Image, runs: &[MethodRun]) -> Result<()> {
    let [cx, cy, cw, ch] = crop;
    if cx + cw > reference.width || cy + ch > reference.height || cw == 0 || ch == 0 {
        bail!("crop {crop:?} does not fit in the {}x{} reference", reference.width, reference.height);
    }
    let scale = (256 / cw.max(ch)).clamp(1, 4);
    let (tw, th) = (cw * scale, ch * scale);
    let pad = 8;
    let label_h = 44;
    let n = runs.len() as u32 + 1;
    let (w, h) = (n * tw + (n + 1) * pad, th + 2 * pad + label_h);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let exp = exposure(reference);
    let mut tiles: Vec<(&Image, String, String)> = vec![(reference, "reference".into(), String::new())];
    for r in runs {
        let err = common::relmse(&r.image, reference).unwrap_or(f64::NAN);
        tiles.push((
            &r.image,
            format!("{} {:.0} s", r.method, r.image_seconds),
            format!("relMSE {}", common::figure(err, 4)),
        ));
    }
    for (i, (img, _, _)) in tiles.iter().enumerate() {
        let ox = pad + i as u32 * (tw + pad);
        for y in 0..th {
            for x in 0..tw {
                let p = img.get(cx + x / scale, cy + y / scale);
                let o = (((pad + y) * w + ox + x) * 3) as usize;
                buf[o] = srgb8(p.r * exp);
                buf[o + 1] = srgb8(p.g * exp);
                buf[o + 2] = srgb8(p.b * exp);
            }
        }
    }
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let style = ("sans-serif", 16).into_font().color(&BLACK);
        for (i, (_, a, b)) in tiles.iter().enumerate() {
            let x = (pad + i as u32 * (tw + pad)) as i32;
            let y = (pad + th + 4) as i32;
            root.draw_text(a, &style, (x, y)).map_err(plot_err)?;
            root.draw_text(b, &style, (x, y + 20)).map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    image::save_buffer(path, &buf, w, h, image::ExtendedColorType::Rgb8)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Seconds at which the error first falls to `level`, interpolated on
/// log-log axes between the two measurements around the crossing.
fn time_to(samples: &[Sample], level: f64) -> Option<f64> {
    let first = samples.first()?;
    if first.relmse <= level {
        return Some(first.seconds);
    }
    for w in samples.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if b.relmse <= level && a.relmse > level {
            let (la, lb, l) = (a.relmse.ln(), b.relmse.ln(), level.ln());
            let f = ((la - l) / (la - lb)).clamp(0.0, 1.0);
            return Some((a.seconds.ln() + f * (b.seconds.ln() - a.seconds.ln())).exp());
        }
    }
    None
}

/// `path` as a link from a file in `dir`.
fn relative(path: &Path, dir: &Path) -> String {
    let abs = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let (path, dir) = (abs(path), abs(dir));
    path.strip_prefix(&dir).map_or_else(|_| path.display().to_string(), |p| p.display().to_string())
}

/// A method of the report: an integrator, and what it changes of the defaults.
#[derive(Clone, Copy, Debug, Default)]
struct Variant {
    rule: Option<RadiusRule>,
    merge_samples: Option<bool>,
    spp: Option<u32>,
}

impl Variant {
    fn apply(&self, pm: &mut caustic_render::PhotonMappingSettings) {
        if let Some(rule) = self.rule {
            pm.radius_rule = rule;
        }
        if let Some(merge) = self.merge_samples {
            pm.merge_samples = merge;
        }
        if let Some(spp) = self.spp {
            pm.spp = spp;
        }
    }
}

/// An integrator's name, or one of ppm's variants: `ppm-footprint` (the footprint rule's radii), `ppm-merged` (4
/// samples per pixel, merged), `ppm-unmerged` (8, every one its own point), `ppm-merged-spp8` (merged, 8 samples per
/// pixel, the default), `ppm-spp4-unmerged` (4 samples per pixel unmerged, the default before) and
/// `ppm-footprint-spp4` (the footprint rule's radii at 4 samples per pixel unmerged, the defaults before both).
fn parse_method(method: &str) -> Result<(Integrator, Variant)> {
    let v = Variant::default();
    let variant = match method {
        "ppm-footprint" => Variant { rule: Some(RadiusRule::Footprint), ..v },
        "ppm-merged" => Variant { merge_samples: Some(true), spp: Some(4), ..v },
        "ppm-spp4-unmerged" => Variant { merge_samples: Some(false), spp: Some(4), ..v },
        "ppm-footprint-spp4" => Variant { rule: Some(RadiusRule::Footprint), merge_samples: Some(false), spp: Some(4) },
        "ppm-unmerged" => Variant { merge_samples: Some(false), ..v },
        "ppm-merged-spp8" => Variant { merge_samples: Some(true), spp: Some(8), ..v },
        m => return Ok((m.parse().map_err(|e: String| anyhow!(e))?, v)),
    };
    Ok((Integrator::Ppm, variant))
}

/// What the report says of each method.
fn describe_method(method: &str, photons: u64) -> String {
    match method {
        "ppm" => format!(
            "`ppm` (progressive photon mapping, alpha 0.7, {photons} photons per pass at 8 samples per pixel merged where they land on one patch of surface, initial radii \
             by the density rule)"
        ),
        "ppm-footprint" => "`ppm-footprint` (ppm with the initial radii of the footprint rule, two pixel footprints, \
                            ppm's default before the density rule)"
            .into(),
        "ppm-merged" => "`ppm-merged` (ppm at 4 samples per pixel merged where they land on one patch of surface, \
                         `--spp 4 --merge-samples on`)"
            .into(),
        "ppm-unmerged" => "`ppm-unmerged` (ppm with every camera sample its own point, `--merge-samples off`)".into(),
        "ppm-spp4-unmerged" => "`ppm-spp4-unmerged` (ppm at 4 samples per pixel, every one its own point, \
                                `--spp 4 --merge-samples off`: the default before 2026-12-24)"
            .into(),
        "ppm-merged-spp8" => "`ppm-merged-spp8` (ppm at 8 samples per pixel, merged, `--spp 8 --merge-samples on`)".into(),
        "ppm-footprint-spp4" => "`ppm-footprint-spp4` (ppm with the footprint rule's radii at 4 samples per pixel, every \
                                 one its own point, `--radius-rule footprint --spp 4 --merge-samples off`: the defaults \
                                 before the density rule and the merged samples)"
            .into(),
        "sppm" => format!(
            "`sppm` (stochastic PPM, alpha 0.7, {photons} photons per pass and one new camera path per pixel every pass)"
        ),
        "pppm" => format!(
            "`pppm` (probabilistic PPM, one global radius per pass, {photons} photons per pass at 8 samples per pixel, merged)"
        ),
        "pm" => "`pm` (one photon map of doubling size, a separate render each)".into(),
        "pt" => "`pt` (path tracing with next-event estimation and MIS)".into(),
        "bdpt" => "`bdpt` (bidirectional path tracing: every connection strategy, light tracing onto the film included, \
                   combined by the power heuristic; one light and one camera path per pixel a pass)"
            .into(),
        "vcm" => "`vcm` (vertex connection and merging: bdpt plus merging with every light vertex of the pass at each \
                  camera vertex, the radius shrinking as pppm's)"
            .into(),
        "mlt" => "`mlt` (Metropolis light transport in primary sample space over bdpt's strategies, one strategy and \
                  path length per state, multiplexed; 30% large steps, about one mutation per pixel a pass)"
            .into(),
        m => format!("`{m}`"),
    }
}

fn report(
    results: &[SceneResult],
    methods: &[String],
    command: &str,
    commit: &str,
    seconds: f64,
    photons: u64,
    path: &Path,
) -> Result<String> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut s = String::new();
    writeln!(s, "# What accuracy costs in time\n")?;
    writeln!(
        s,
        "Made by `{}` at commit {}, {}, on this project's 2-core build machine (2 threads). \
Each method renders each scene for {seconds} s; the error is measured at doubling times.\n",
        command.trim_end(),
        commit,
        common::now()
    )?;
    let described: Vec<String> = methods.iter().map(|m| describe_method(m, photons)).collect();
    writeln!(
        s,
        "- **Error:** relMSE, the mean over pixels of the mean over channels of (a - b)^2 / (b^2 + 0.01), leaving out the 0.1% of pixels \
with the largest errors (`docs/regression.md`), where b is the scene's reference \
(`scenes/<name>/reference.exr`, made by `cargo xtask refs`; see its `reference.json`). The 0.01 keeps near-black pixels from dominating. \
The reference has noise of its own, so a measured relMSE far below the reference's own error (listed in each scene's section) means little.\n\
- **Methods:** {}.\n\
- **Time:** the renders' own wall-clock seconds, leaving out the time taken to compare snapshots. The CSV beside each plot also has \
the process CPU seconds, which depend less on other load on the machine.\n",
        described.join(", ")
    )?;
    writeln!(s, "## Time to reach each error\n")?;
    writeln!(s, "Seconds until the relMSE first falls to each level (interpolated between snapshots); `-` means not reached in {seconds} s.\n")?;
    write!(s, "| scene | error |")?;
    for m in methods {
        write!(s, " {m} |")?;
    }
    writeln!(s)?;
    writeln!(s, "|---|---:|{}", "---:|".repeat(methods.len()))?;
    for r in results {
        for level in LEVELS {
            write!(s, "| {} | {level} |", r.name)?;
            for m in &r.runs {
                match time_to(&m.samples, level) {
                    Some(t) => write!(s, " {t:.1} |")?,
                    None => write!(s, " - |")?,
                }
            }
            writeln!(s)?;
        }
    }
    writeln!(s, "\n## Error at equal time\n")?;
    writeln!(s, "relMSE after {seconds} s, and each method's error as a multiple of ppm's.\n")?;
    write!(s, "| scene |")?;
    for m in methods {
        write!(s, " {m} |")?;
    }
    writeln!(s)?;
    writeln!(s, "|---|{}", "---:|".repeat(methods.len()))?;
    for r in results {
        let at_t = |m: &MethodRun| {
            m.samples.iter().rfind(|x| x.seconds <= seconds * 1.05).or(m.samples.first()).map(|x| x.relmse)
        };
        let ppm = r.runs.iter().find(|m| m.method == "ppm").and_then(at_t);
        write!(s, "| {} |", r.name)?;
        for m in &r.runs {
            match (at_t(m), ppm) {
                (Some(e), Some(p)) if m.method != "ppm" && p > 0.0 => {
                    write!(s, " {} ({:.1}x) |", common::figure(e, 4), e / p)?
                }
                (Some(e), _) => write!(s, " {} |", common::figure(e, 4))?,
                (None, _) => write!(s, " - |")?,
            }
        }
        writeln!(s)?;
    }
    for r in results {
        writeln!(s, "\n## {}\n", r.name)?;
        let refjson = common::root().join("scenes").join(&r.name).join("reference.json");
        if let Ok(text) = std::fs::read_to_string(&refjson) {
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) {
                writeln!(
                    s,
                    "Reference: {} for {} s ({} passes, {} photons, {} camera paths).{}\n",
                    v["method"].as_str().unwrap_or("?"),
                    v["seconds"],
                    v["passes"],
                    v["photons"],
                    v["paths"],
                    v.get("cross_check").map_or(String::new(), |c| format!(
                        " Cross-check: {} for {} s, relMSE {:.4} against the reference.",
                        c["method"].as_str().unwrap_or("?"),
                        c["seconds"],
                        c["relmse_to_reference"].as_f64().unwrap_or(f64::NAN)
                    ))
                )?;
            }
        }
        writeln!(s, "![{} error against time]({})\n", r.name, relative(&r.plot, dir))?;
        writeln!(s, "![{} crops at equal time]({})\n", r.name, relative(&r.crops, dir))?;
        let csv = relative(&r.csv, dir);
        writeln!(s, "Measurements: [{csv}]({csv}).\n")?;
    }
    Ok(s)
}
