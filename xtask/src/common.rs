//! What the reference, regression and convergence tasks share: the list of
//! reference scenes, each scene's `suite.json`, the error metric, and
//! process CPU time.

use anyhow::{bail, Context, Result};
use caustic_render::{Image, Integrator, RenderOptions};
use caustic_scene::{LoadOptions, Scene};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("xtask lives in the workspace").to_path_buf()
}

/// A reference scene: a directory `scenes/<name>/` holding `scene.toml` and `suite.json`.
#[derive(Clone, Debug)]
pub struct SuiteScene {
    pub name: String,
    pub dir: PathBuf,
    pub suite: Suite,
}

impl SuiteScene {
    pub fn scene_file(&self) -> PathBuf {
        self.dir.join("scene.toml")
    }

    pub fn suite_file(&self) -> PathBuf {
        self.dir.join("suite.json")
    }

    pub fn reference_file(&self) -> PathBuf {
        self.dir.join(&self.suite.reference.image)
    }

    pub fn load(&self) -> Result<Scene> {
        caustic_scene::load(&self.scene_file(), &LoadOptions::default()).map_err(|e| anyhow::anyhow!("{e}"))
    }

    pub fn reference(&self) -> Result<Image> {
        let path = self.reference_file();
        if !path.exists() {
            bail!("{}: no reference image; make it with `cargo xtask refs {}`", path.display(), self.name);
        }
        caustic_render::output::read_exr(&path).map_err(|e| anyhow::anyhow!("{e}"))
    }

    pub fn save_suite(&self) -> Result<()> {
        let text = serde_json::to_string_pretty(&self.suite)? + "\n";
        std::fs::write(self.suite_file(), text).with_context(|| format!("cannot write {}", self.suite_file().display()))
    }
}

/// `scenes/<name>/suite.json`: how the scene's reference is made, and the
/// regression checks with their thresholds.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Suite {
    pub reference: ReferenceRecipe,
    /// A second long render by another method that must agree with the reference.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cross_check: Option<ReferenceRecipe>,
    /// The region `[x, y, width, height]` shown in the equal-time panel.
    pub crop: [u32; 4],
    pub checks: Vec<Check>,
}

/// A long render kept as a reference image.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceRecipe {
    pub image: String,
    pub budget: Budget,
}

/// What one render does: the method and its budget. Budgets are counts, not
/// seconds, so the same code gives the same image on any machine.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Budget {
    pub method: String,
    /// Passes (for pt, samples per pixel). With `seconds`, the passes of the
    /// reference run are chosen by time instead.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub passes: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub photons_per_pass: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spp: Option<u32>,
    /// Total photons of a `pm` render.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pm_photons: Option<u64>,
}

impl Budget {
    pub fn options(&self, seed: u64) -> Result<RenderOptions> {
        let integrator: Integrator = self.method.parse().map_err(|e: String| anyhow::anyhow!(e))?;
        let mut o = RenderOptions { integrator, seed, passes: self.passes, time: self.seconds, ..Default::default() };
        if let Some(p) = self.photons_per_pass {
            o.photon_mapping.photons_per_pass = p;
        }
        if let Some(s) = self.spp {
            o.photon_mapping.spp = s;
        }
        if let Some(n) = self.pm_photons {
            o.photon_mapping.pm_photons = n;
        }
        Ok(o)
    }

    /// A short description for tables: `ppm 8 x 250k`, `pt 64 spp`.
    pub fn describe(&self) -> String {
        let count = |n: u64| {
            if n >= 1_000_000 && n % 1_000_000 == 0 {
                format!("{}M", n / 1_000_000)
            } else if n >= 1000 && n % 1000 == 0 {
                format!("{}k", n / 1000)
            } else {
                n.to_string()
            }
        };
        let passes = self.passes.map_or_else(|| format!("{} s", self.seconds.unwrap_or(0.0)), count);
        match self.method.as_str() {
            "pt" => format!("pt {passes} spp"),
            "bdpt" | "vcm" | "mlt" => format!("{} {passes} passes", self.method),
            "pm" => format!("pm {} photons", count(self.pm_photons.unwrap_or(20_000_000))),
            m => format!("{m} {passes} x {}", count(self.photons_per_pass.unwrap_or(1_000_000))),
        }
    }
}

/// One regression check: a small render compared with the reference.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Check {
    /// `quick` checks run in CI; the others only in the full suite.
    pub quick: bool,
    pub budget: Budget,
    pub seed: u64,
    /// Fails above this relative MSE; set by `cargo xtask regress --calibrate`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threshold: Option<f64>,
    /// The measurements the threshold was set from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<Calibration>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    pub seeds: Vec<u64>,
    pub relmse: Vec<f64>,
    pub mean: f64,
    pub std_dev: f64,
    pub commit: String,
}

/// Every reference scene (a directory of `scenes/` with a `suite.json`),
/// sorted by name, or those named in `only`.
pub fn suite_scenes(only: &[String]) -> Result<Vec<SuiteScene>> {
    let dir = root().join("scenes");
    let mut out = Vec::new();
    for entry in std::fs::read_dir(&dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let path = entry?.path();
        let suite_file = path.join("suite.json");
        if !suite_file.exists() {
            continue;
        }
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let text = std::fs::read_to_string(&suite_file)?;
        let suite: Suite =
            serde_json::from_str(&text).with_context(|| format!("{}: not a valid suite file", suite_file.display()))?;
        out.push(SuiteScene { name, dir: path, suite });
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    for name in only {
        if !out.iter().any(|s| &s.name == name) {
            let names: Vec<_> = out.iter().map(|s| s.name.as_str()).collect();
            bail!("no reference scene `{name}`; the scenes are {}", names.join(", "));
        }
    }
    if !only.is_empty() {
        out.retain(|s| only.contains(&s.name));
    }
    Ok(out)
}

/// Fraction of pixels, those with the largest errors, left out of [`relmse`].
pub const OUTLIER_FRACTION: f64 = 0.001;

/// A relMSE for a table: `decimals` decimals, or three significant digits for one below 0.001 (a scene that is
/// mostly black, such as prism, has errors of 1e-5).
pub fn figure(v: f64, decimals: usize) -> String {
    if v != 0.0 && v.abs() < 1e-3 {
        format!("{v:.2e}")
    } else {
        format!("{v:.decimals$}")
    }
}

/// Relative mean squared error of `image` against `reference`: the per-pixel
/// error is the mean over the three channels of (a - b)^2 / (b^2 + 0.01), and
/// relMSE is its mean over the pixels, leaving out the 0.1% of pixels with
/// the largest errors. The 0.01 keeps dark pixels from dominating; leaving
/// out the outliers keeps a handful of pixels (the edge of a light seen
/// through glass, whose value depends on where the camera samples fell, or
/// one firefly) from deciding the figure. `docs/regression.md` defines it
/// for readers.
pub fn relmse(image: &Image, reference: &Image) -> Result<f64> {
    relmse_trimmed(image, reference, OUTLIER_FRACTION)
}

/// An error unless the image and the reference have the same size.
fn same_size(image: &Image, reference: &Image) -> Result<()> {
    if (image.width, image.height) != (reference.width, reference.height) {
        bail!(
            "image is {}x{} but the reference is {}x{}",
            image.width,
            image.height,
            reference.width,
            reference.height
        );
    }
    Ok(())
}

/// One pixel's error against the reference's: the mean over the channels of (a - b)^2 / (b^2 + 0.01), a non-finite
/// channel counting as a difference of 1000.
fn pixel_error(a: &caustic_math::Rgb, b: &caustic_math::Rgb) -> f64 {
    let mut e = 0.0;
    for (x, y) in [(a.r, b.r), (a.g, b.g), (a.b, b.b)] {
        let (x, y) = (x as f64, y as f64);
        let d = if x.is_finite() { x - y } else { 1e3 };
        e += d * d / (y * y + 0.01);
    }
    e / 3.0
}

/// [`relmse`] leaving out the `trim` fraction of pixels with the largest errors (none at 0).
pub fn relmse_trimmed(image: &Image, reference: &Image, trim: f64) -> Result<f64> {
    same_size(image, reference)?;
    let mut errors: Vec<f64> = image.pixels.iter().zip(&reference.pixels).map(|(a, b)| pixel_error(a, b)).collect();
    let keep = errors.len() - (errors.len() as f64 * trim).floor() as usize;
    if keep < errors.len() {
        errors.select_nth_unstable_by(keep, f64::total_cmp);
        errors.truncate(keep);
    }
    Ok(errors.iter().sum::<f64>() / keep.max(1) as f64)
}

/// A pixel at least this many times as bright as the reference's median pixel, in the image or in the reference, is
/// taken to see a light ([`relmse_unlit`]).
pub const SEEN_LIGHT_FACTOR: f32 = 30.0;

/// [`relmse`] with no pixel left out but those that see a light: pixels whose mean over channels is at least
/// [`SEEN_LIGHT_FACTOR`] times the reference's median, in the image or in the reference.
/// Such a pixel's value is the fraction of its camera samples that fell on the light times the light's radiance,
/// which no estimator of the reflected light changes; with nothing left out, a single one of them on a light's edge
/// (120 in the image against 0.6 in the reference) can outweigh the rest of the image a hundredfold.
pub fn relmse_unlit(image: &Image, reference: &Image) -> Result<f64> {
    same_size(image, reference)?;
    let mut levels: Vec<f32> = reference.pixels.iter().map(|p| p.average()).collect();
    let mid = levels.len() / 2;
    let median = if levels.is_empty() { 0.0 } else { *levels.select_nth_unstable_by(mid, f32::total_cmp).1 };
    let bright = SEEN_LIGHT_FACTOR * median;
    let (mut sum, mut n) = (0.0, 0usize);
    for (a, b) in image.pixels.iter().zip(&reference.pixels) {
        // A non-finite image pixel is never left out, so that it cannot hide.
        let level = a.average();
        if level.is_finite() && (level >= bright || b.average() >= bright) && bright > 0.0 {
            continue;
        }
        sum += pixel_error(a, b);
        n += 1;
    }
    Ok(sum / n.max(1) as f64)
}

/// The image averaged over `k` x `k` blocks (partial blocks at the edges
/// are dropped), for comparing two noisy images where noise would hide a
/// difference in the mean.
pub fn downsample(image: &Image, k: u32) -> Image {
    let (w, h) = (image.width / k, image.height / k);
    let mut out = Image::new(w, h);
    for by in 0..h {
        for bx in 0..w {
            let mut sum = [0.0f64; 3];
            for y in 0..k {
                for x in 0..k {
                    let p = image.get(bx * k + x, by * k + y);
                    sum[0] += p.r as f64;
                    sum[1] += p.g as f64;
                    sum[2] += p.b as f64;
                }
            }
            let n = (k * k) as f64;
            out.pixels[(by * w + bx) as usize] =
                caustic_math::Rgb::new((sum[0] / n) as f32, (sum[1] / n) as f32, (sum[2] / n) as f32);
        }
    }
    out
}

/// CPU seconds this process has used (user and system), from `/proc/self/stat`.
pub fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return 0.0 };
    // Fields after the parenthesised command name; utime and stime are the
    // 14th and 15th fields of the whole line, in clock ticks of 1/100 s.
    let Some(rest) = stat.rfind(')').map(|i| &stat[i + 1..]) else { return 0.0 };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// The commit the work tree is at, with `-dirty` when it has changes.
pub fn commit() -> String {
    let out = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .current_dir(root())
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let Some(head) = out(&["rev-parse", "--short=12", "HEAD"]) else { return "unknown".into() };
    let dirty = out(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    if dirty {
        format!("{head}-dirty")
    } else {
        head
    }
}

/// Today's date and time in UTC, as `date -u` prints it in ISO form.
pub fn now() -> String {
    std::process::Command::new("date")
        .args(["-u", "+%Y-%m-%dT%H:%M:%SZ"])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}

/// Reads `--name value` from `args`, removing both.
pub fn take_value(args: &mut Vec<String>, name: &str) -> Result<Option<String>> {
    if let Some(i) = args.iter().position(|a| a == name) {
        if i + 1 >= args.len() {
            bail!("{name} needs a value");
        }
        let v = args.remove(i + 1);
        args.remove(i);
        return Ok(Some(v));
    }
    Ok(None)
}

/// Reads the flag `name` from `args`, removing it.
pub fn take_flag(args: &mut Vec<String>, name: &str) -> bool {
    if let Some(i) = args.iter().position(|a| a == name) {
        args.remove(i);
        true
    } else {
        false
    }
}

/// Fails on any option left in `args`.
pub fn reject_options(args: &[String]) -> Result<()> {
    if let Some(a) = args.iter().find(|a| a.starts_with('-')) {
        bail!("unknown option `{a}`");
    }
    Ok(())
}
