//! Integrators and the pass loop: the API boundary between the kernels and
//! the command line. A render is a sequence of passes; after any pass the
//! image of all completed passes is available, so a render can stop on a
//! budget, a deadline or a Ctrl-C without losing finished work.

mod bdpt;
mod mlt;
pub use bdpt::BdptStrategy;
pub mod checkpoint;
pub mod error;
mod film;
pub mod output;
mod photon_mapping;
mod pt;
mod sppm;
mod stats;

pub use checkpoint::{fingerprint, Checkpoint, CheckpointHeader, CheckpointSettings, CHECKPOINT_FORMAT};
pub use error::{forecast_seconds, ErrorImage, MIN_ESTIMATE_PASSES};
pub use film::{ExactSum, Film, Image};
use photon_mapping::initial_radius2;
pub use photon_mapping::{
    initial_radii, smooth_pixels, PhotonMappingSettings, RadiusRule, DENSITY_GROW, DENSITY_GROW_SMOOTH, DENSITY_SHRINK,
    DENSITY_TARGET_PHOTONS, PILOT_SCALE, RADIUS_FOOTPRINTS, RADIUS_MAX_FRACTION, RADIUS_MIN_FRACTION, SMOOTH_REACH,
    SMOOTH_SIGMAS, SMOOTH_STEP, SMOOTH_TOLERANCE,
};
pub use pt::PtSettings;
pub use stats::{peak_rss_bytes, RenderStats};

use caustic_sampling::PathRng;
use caustic_scene::Scene;
use rayon::prelude::*;
use std::borrow::Cow;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// The light-transport algorithms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// Progressive photon mapping (Hachisuka, Ogaki and Jensen 2008).
    Ppm,
    /// Probabilistic progressive photon mapping (Knaus and Zwicker 2011).
    Pppm,
    /// Standard two-pass photon mapping with a memory-capped photon map.
    Pm,
    /// Unidirectional path tracing with next-event estimation and MIS.
    Pt,
    /// Bidirectional path tracing with every connection strategy and MIS (Veach 1997).
    Bdpt,
    /// Vertex connection and merging (Georgiev et al. 2012): bdpt's connections and photon merging at every
    /// camera vertex, combined by MIS, the merging radius shrinking as pppm's.
    Vcm,
    /// Primary-sample-space Metropolis light transport (Kelemen et al. 2002) over bdpt's strategies, multiplexed
    /// over path lengths and strategies (Hachisuka, Kaplanyan and Dachsbacher 2014).
    Mlt,
    /// Stochastic progressive photon mapping (Hachisuka and Jensen 2009).
    Sppm,
    /// ppm when its measurement points would all be exact (no glossy
    /// material, pinhole camera), sppm otherwise; see [`Integrator::resolve`].
    Auto,
}

impl Integrator {
    pub fn name(self) -> &'static str {
        match self {
            Integrator::Ppm => "ppm",
            Integrator::Pppm => "pppm",
            Integrator::Pm => "pm",
            Integrator::Pt => "pt",
            Integrator::Bdpt => "bdpt",
            Integrator::Vcm => "vcm",
            Integrator::Mlt => "mlt",
            Integrator::Sppm => "sppm",
            Integrator::Auto => "auto",
        }
    }

    /// The integrator that renders `scene`: `Auto` becomes ppm or sppm by
    /// the scene's needs ([`caustic_scene::SceneFeatures::sppm_reasons`]),
    /// and every other choice stays as it is.
    pub fn resolve(self, scene: &Scene) -> Integrator {
        match self {
            Integrator::Auto if caustic_scene::SceneFeatures::of(scene).sppm_reasons().is_empty() => Integrator::Ppm,
            Integrator::Auto => Integrator::Sppm,
            other => other,
        }
    }
}

impl std::str::FromStr for Integrator {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "ppm" => Ok(Integrator::Ppm),
            "pppm" => Ok(Integrator::Pppm),
            "pm" => Ok(Integrator::Pm),
            "pt" => Ok(Integrator::Pt),
            "bdpt" => Ok(Integrator::Bdpt),
            "vcm" => Ok(Integrator::Vcm),
            "mlt" => Ok(Integrator::Mlt),
            "sppm" => Ok(Integrator::Sppm),
            "auto" => Ok(Integrator::Auto),
            other => {
                Err(format!("unknown integrator `{other}` (expected auto, ppm, sppm, pppm, pm, pt, bdpt, vcm or mlt)"))
            }
        }
    }
}

/// What photons and camera paths carry.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Transport {
    /// Spectral when the scene has dispersive glass, RGB otherwise; see
    /// [`Transport::resolve`].
    Auto,
    /// Three channels per path, with glass at its index for the d line.
    Rgb,
    /// One wavelength per path through glass (`docs/spectral.md`), for the
    /// photons of every photon-mapping integrator and the camera paths of
    /// sppm. The eye pass of ppm, pppm and pm and the path tracer stay RGB.
    Spectral,
}

impl Transport {
    pub fn name(self) -> &'static str {
        match self {
            Transport::Auto => "auto",
            Transport::Rgb => "rgb",
            Transport::Spectral => "spectral",
        }
    }

    /// The transport of `scene`: `Auto` becomes spectral exactly when a
    /// material of the scene disperses.
    pub fn resolve(self, scene: &Scene) -> Transport {
        match self {
            Transport::Auto if caustic_scene::SceneFeatures::of(scene).needs_spectral() => Transport::Spectral,
            Transport::Auto => Transport::Rgb,
            other => other,
        }
    }
}

impl std::str::FromStr for Transport {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Transport::Auto),
            "rgb" => Ok(Transport::Rgb),
            "spectral" => Ok(Transport::Spectral),
            other => Err(format!("unknown transport `{other}` (expected auto, rgb or spectral)")),
        }
    }
}

/// Everything that controls a render besides the scene.
#[derive(Clone, Debug)]
pub struct RenderOptions {
    pub integrator: Integrator,
    /// Number of passes (for pt: samples per pixel).
    pub passes: Option<u64>,
    /// Wall-clock budget in seconds, counted from `started`. A pass starts
    /// only if the last one, taken again, would end within the budget (the
    /// first pass always runs), so a render ends before its deadline rather
    /// than a pass after it.
    pub time: Option<f64>,
    /// When the budget started counting: the caller's own start (the `caustic`
    /// binary passes the start of the process, so that loading the scene and
    /// building its BVH count), or else when [`render`] is called, so that the
    /// eye pass counts.
    pub started: Option<Instant>,
    pub seed: u64,
    /// Worker threads; 0 uses every core.
    pub threads: usize,
    pub max_depth: u32,
    /// Write `<prefix>-<pass>.exr` every this many passes.
    pub snapshot_every: Option<u64>,
    pub snapshot_prefix: PathBuf,
    /// Settings of ppm, pppm and pm.
    pub photon_mapping: PhotonMappingSettings,
    /// Index of the first pass. Pass `i` draws its random numbers from
    /// streams keyed by `i`, so renders of disjoint pass ranges are
    /// independent: pppm images of ranges can be merged by averaging them
    /// weighted by their pass counts, and pt images likewise.
    pub first_pass: u64,
    /// What the paths carry; `Auto` by default.
    pub transport: Transport,
    /// Estimate the error of the image after every pass ([`RenderOutput::error`],
    /// [`RenderStats::estimated_relmse`]); costs nothing when off.
    pub error_estimate: bool,
    /// Stop once the estimated relMSE has fallen to this, after at least
    /// [`MIN_ESTIMATE_PASSES`] passes; needs `error_estimate`.
    pub target_error: Option<f64>,
    /// Write the render's whole state here, now and then and after the last pass ([`checkpoint`]).
    pub checkpoint: Option<CheckpointSettings>,
    /// Continue the render this checkpoint holds instead of starting afresh: its options and scene must be these
    /// ([`check_resume`]); `passes` then counts every pass, those of the checkpoint included.
    pub resume: Option<std::sync::Arc<Checkpoint>>,
    /// The caller's identity of the scene (for example a hash of its file), kept in checkpoints and compared on
    /// resume.
    pub scene_id: String,
    /// bdpt renders this one strategy alone, for checking the strategies one by one ([`BdptStrategy`]).
    pub bdpt_strategy: Option<BdptStrategy>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            integrator: Integrator::Auto,
            photon_mapping: PhotonMappingSettings::default(),
            first_pass: 0,
            transport: Transport::Auto,
            error_estimate: false,
            target_error: None,
            checkpoint: None,
            resume: None,
            scene_id: String::new(),
            bdpt_strategy: None,
            passes: None,
            time: None,
            started: None,
            seed: 0,
            threads: 0,
            max_depth: 64,
            snapshot_every: None,
            snapshot_prefix: PathBuf::from("caustic"),
        }
    }
}

/// Default number of passes when neither `passes` nor `time` is given.
pub fn default_passes(integrator: Integrator) -> u64 {
    match integrator {
        Integrator::Ppm | Integrator::Pppm | Integrator::Sppm | Integrator::Auto => DEFAULT_PHOTON_PASSES,
        Integrator::Pm => u64::MAX,
        Integrator::Pt => 256,
        Integrator::Bdpt | Integrator::Vcm | Integrator::Mlt => 64,
    }
}

/// Default number of photon passes of ppm, sppm and pppm.
pub const DEFAULT_PHOTON_PASSES: u64 = 32;

/// Work done by one pass.
#[derive(Clone, Copy, Debug, Default)]
struct PassWork {
    paths: u64,
    photons: u64,
}

/// Passes over which a time-budgeted ppm render grows its photons to a full
/// pass: pass k < RAMP_PASSES has full / 2^(RAMP_PASSES - k) photons, so the
/// first image comes after a sixteenth of a pass and the ramp costs the
/// fixed part of four passes.
pub const RAMP_PASSES: u64 = 4;

/// The smallest pass a budget trims to, as a fraction of a full pass: a
/// smaller one would cost more in its fixed part than its photons add.
pub const MIN_PASS_FRACTION: u64 = 64;

/// Photons of pass `pass` (from 0) of a time-budgeted ppm render whose full
/// pass has `full` photons: a fixed schedule, doubling from full / 16 to
/// full over the first [`RAMP_PASSES`] passes.
pub fn ramp_photons(pass: u64, full: u64) -> u64 {
    let shift = RAMP_PASSES.saturating_sub(pass);
    (full >> shift).max(1).min(full)
}

/// The cost of a pass as a + b photons, fitted to the passes run so far, for
/// sizing passes to a budget.
#[derive(Clone, Debug, Default)]
pub struct PassModel {
    /// (photons, seconds) of the most recent pass, and of the most recent
    /// pass of a different size.
    last: Option<(u64, f64)>,
    other: Option<(u64, f64)>,
}

impl PassModel {
    /// Records a pass of `photons` photons that took `seconds`.
    pub fn add(&mut self, photons: u64, seconds: f64) {
        if let Some(last) = self.last {
            if last.0 != photons {
                self.other = Some(last);
            }
        }
        self.last = Some((photons, seconds));
    }

    /// Seconds of the last pass, 0 before the first.
    pub fn last_seconds(&self) -> f64 {
        self.last.map_or(0.0, |l| l.1)
    }

    /// The fixed cost a and the cost per photon b: the line through the last
    /// two passes of different sizes, or through the origin and the last pass
    /// when there is no such pair or the line would have a negative part.
    pub fn coefficients(&self) -> Option<(f64, f64)> {
        let (p1, t1) = self.last?;
        let proportional = (0.0, t1 / p1.max(1) as f64);
        let Some((p0, t0)) = self.other else { return Some(proportional) };
        let b = (t1 - t0) / (p1 as f64 - p0 as f64);
        let a = t1 - b * p1 as f64;
        if b > 0.0 && a >= 0.0 && a.is_finite() {
            Some((a, b))
        } else {
            Some(proportional)
        }
    }

    /// Predicted seconds of a pass of `photons` photons (0 before any pass).
    pub fn predict(&self, photons: u64) -> f64 {
        self.coefficients().map_or(0.0, |(a, b)| a + b * photons as f64)
    }
}

/// The photons of the next pass of a budgeted render: `planned` when the
/// model says it ends within `remaining` seconds, else as many as fit, down
/// to full / [`MIN_PASS_FRACTION`]; `None` when not even that fits. Before
/// any pass, the planned size.
pub fn fit_pass(model: &PassModel, planned: u64, full: u64, remaining: f64) -> Option<u64> {
    let Some((a, b)) = model.coefficients() else { return Some(planned) };
    if a + b * planned as f64 <= remaining {
        return Some(planned);
    }
    let fit = ((remaining - a) / b).floor();
    let smallest = (full / MIN_PASS_FRACTION).max(1);
    (fit >= smallest as f64).then(|| (fit as u64).min(planned))
}

/// Progress of a render, reported after every pass.
#[derive(Clone, Debug)]
pub struct PassReport {
    pub pass: u64,
    pub total_passes: Option<u64>,
    pub elapsed: f64,
    pub time_limit: Option<f64>,
    /// Paths (pt) or photons (photon mapping) per second so far.
    pub rate: f64,
    pub rate_unit: &'static str,
    /// Photons emitted and camera paths traced so far.
    pub photons: u64,
    pub paths: u64,
    /// The estimated relMSE of the image so far, when the render estimates its error and has enough passes.
    pub estimated_relmse: Option<f64>,
    /// The target of `--target-error`, and the forecast seconds until the estimate reaches it.
    pub target_error: Option<f64>,
    pub forecast_seconds: Option<f64>,
}

/// Receives progress; the command line draws a bar with it.
pub trait Observer {
    fn pass_done(&mut self, report: &PassReport);
    /// A message worth showing (snapshots written, samples dropped).
    fn note(&mut self, _message: &str) {}
    /// Asked after every pass: true to receive the image so far through
    /// [`Observer::image`]. The time spent making that image is left out of
    /// `elapsed` and of the time budget, so an observer can sample the
    /// render's progress without changing what it measures.
    fn wants_image(&mut self, _report: &PassReport) -> bool {
        false
    }
    /// The image after the pass `report` describes, when `wants_image` asked for it.
    fn image(&mut self, _report: &PassReport, _image: &Image) {}
    /// True when the time spent in [`Observer::image`] counts in the time
    /// budget after all, as it does for a caller that writes the image to
    /// disk while the budget runs.
    fn images_count_in_budget(&self) -> bool {
        false
    }
    /// Seconds the caller will need after the render returns and before its
    /// budget ends (writing the final image); passes end that much earlier.
    fn finishing_seconds(&self) -> f64 {
        0.0
    }
}

/// An observer that ignores everything.
#[derive(Debug, Default)]
pub struct Silent;

impl Observer for Silent {
    fn pass_done(&mut self, _report: &PassReport) {}
}

/// The final image and what it took.
#[derive(Clone, Debug)]
pub struct RenderOutput {
    pub image: Image,
    pub stats: RenderStats,
    /// The estimated error of `image`, when the render estimated it.
    pub error: Option<ErrorImage>,
}

/// One progressive algorithm: passes, and the image of the passes so far.
trait Progressive {
    /// Runs pass number `pass` (from 0) and returns the paths and photons it traced.
    fn run_pass(&mut self, pass: u64) -> PassWork;
    fn image(&self) -> Image;
    fn finish_stats(&self, _stats: &mut RenderStats) {}
    fn rate_unit(&self) -> &'static str;
    /// True when further passes would add nothing (pm after its gather).
    fn done(&self) -> bool {
        false
    }
    /// Completes work the image needs when the budget ends (pm gathers its
    /// photon map, however full, if it has not yet).
    fn finish(&mut self) {}
    /// Photons of a full pass when the integrator can run a pass of any
    /// number of photons (ppm), so that a time budget can grow its first
    /// passes and trim its last; `None` otherwise.
    fn sized_passes(&self) -> Option<u64> {
        None
    }
    /// Sets the photons of the next pass, for an integrator with
    /// [`Progressive::sized_passes`].
    fn set_pass_photons(&mut self, _photons: u64) {}
    /// The estimated error of [`Progressive::image`], when the integrator was
    /// asked to estimate it and has passes enough; see [`error`].
    fn error_estimate(&self) -> Option<ErrorImage> {
        None
    }

    /// [`Progressive::error_estimate`] and [`Progressive::image`] together, which an integrator may compute at once.
    fn error_estimate_with_image(&self) -> Option<(ErrorImage, Image)> {
        let e = self.error_estimate()?;
        Some((e, self.image()))
    }

    /// [`ErrorImage::relmse`] of [`Progressive::error_estimate`] for [`Progressive::image`], which an integrator
    /// may compute without the error image's layers or the image; what the render asks for after every pass.
    fn estimated_relmse(&self) -> Option<f64> {
        let (e, image) = self.error_estimate_with_image()?;
        Some(e.relmse(&image))
    }

    /// Writes the state that [`Progressive::restore_state`] needs to continue after the passes run so far.
    fn save_state(&self, out: &mut dyn std::io::Write) -> Result<(), postcard::Error>;

    /// Continues from a state [`Progressive::save_state`] wrote, into an integrator just made with the same scene
    /// and options.
    fn restore_state(&mut self, state: &[u8]) -> Result<(), String>;
}

/// Checks that `options.resume` can continue a render of `scene` with `options`: the same scene and every
/// option that decides the image ([`fingerprint`]) the same. Nothing to check without a checkpoint.
pub fn check_resume(scene: &Scene, options: &RenderOptions) -> Result<(), String> {
    let Some(ck) = &options.resume else { return Ok(()) };
    let h = &ck.header;
    if h.scene_id != options.scene_id {
        return Err(format!(
            "{}: the checkpoint is of another scene, or the scene file has changed since ({} then, {} now)",
            ck.path.display(),
            h.scene_id,
            options.scene_id
        ));
    }
    let first = h.progress.ranges.first().map_or(options.first_pass, |r| r.0);
    if first != options.first_pass && checkpoint::contiguous(&h.progress.ranges) {
        return Err(format!(
            "{}: the checkpoint's passes start at {first}, and this render's at {}",
            ck.path.display(),
            options.first_pass
        ));
    }
    let now = fingerprint(scene, options);
    if h.fingerprint != now {
        return Err(format!(
            "{}: the checkpoint is of a render with other options\n  checkpoint:  {}\n  this render: {now}",
            ck.path.display(),
            h.fingerprint
        ));
    }
    Ok(())
}

/// Sizes rayon's global pool to `threads` (0: every core), so that `--threads` also bounds the work done outside a
/// render's own pool: the scene loader's BVH build and the writes of the final outputs. Only the first call in a
/// process takes effect; a render's passes always run in a pool of their own ([`render`]).
pub fn init_global_threads(threads: usize) {
    // An error means the pool exists already (a second call, or a library user's own pool), which stays as it is.
    let _ = rayon::ThreadPoolBuilder::new().num_threads(threads).build_global();
}

/// Renders `scene`. Checks `cancel` between passes; on cancellation the
/// image of every completed pass is returned.
pub fn render(
    scene: &Scene,
    options: &RenderOptions,
    observer: &mut (dyn Observer + Send),
    cancel: &AtomicBool,
) -> Result<RenderOutput, String> {
    let start = options.started.unwrap_or_else(Instant::now);
    let threads = if options.threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        options.threads
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| format!("cannot start threads: {e}"))?;
    // `auto` is decided here, once per render, so that nothing downstream
    // tests the scene's effects again.
    let resolved = RenderOptions {
        integrator: options.integrator.resolve(scene),
        transport: options.transport.resolve(scene),
        ..options.clone()
    };
    let options = &resolved;
    if options.target_error.is_some() && !options.error_estimate {
        return Err("a target error needs the error estimate (RenderOptions::error_estimate)".into());
    }
    if options.integrator == Integrator::Mlt && options.error_estimate {
        return Err("mlt has no error estimate: the passes of its Markov chains are correlated".into());
    }
    check_resume(scene, options)?;
    pool.install(|| {
        // A time budget's first image may come from a preview; a render that continues a checkpoint has its image.
        let mut preview = options
            .time
            .filter(|&t| t >= PREVIEW_MIN_BUDGET && options.resume.is_none())
            .map(|budget| Preview { observer: &mut *observer, budget, start, total_passes: options.passes });
        let pm = &options.photon_mapping;
        let mut integrator: Box<dyn Progressive + Send> = match options.integrator {
            Integrator::Pt => Box::new(PtRender::new(scene, options)),
            Integrator::Bdpt => Box::new(bdpt::BdptRender::new(scene, options)),
            Integrator::Vcm => Box::new(bdpt::BdptRender::vcm(scene, options)),
            Integrator::Mlt => Box::new(mlt::MltRender::new(scene, options)),
            Integrator::Ppm => Box::new(photon_mapping::Ppm::new(scene, options, pm, preview.as_mut())),
            Integrator::Pppm => Box::new(photon_mapping::Pppm::new(scene, options, pm, preview.as_mut())),
            Integrator::Pm => Box::new(photon_mapping::Pm::new(scene, options, &options.photon_mapping)),
            Integrator::Sppm => Box::new(sppm::Sppm::new(scene, options, &options.photon_mapping)),
            Integrator::Auto => unreachable!("resolved above"),
        };
        run_passes(scene, options, integrator.as_mut(), observer, cancel, threads, start)
    })
}

/// Of a time budget, the share by which the first image should exist.
pub const FIRST_IMAGE_SHARE: f64 = 0.1;

/// The shortest time budget that takes a preview ([`Preview`]): below it the first pass's image comes within about
/// a second anyway, and the preview's cost (0.15-0.19 s on `scenes/cornell-point`) would be a larger share of the
/// budget.
pub const PREVIEW_MIN_BUDGET: f64 = 10.0;

/// The first image of a photon-mapping render with a time budget of at least [`PREVIEW_MIN_BUDGET`], shown before
/// the eye pass ends where the first pass's image would come after [`FIRST_IMAGE_SHARE`] of the budget.
///
/// The eye pass traces the first camera sample of every pixel ahead of the others; from the seconds that took,
/// the rest of it takes about `spp - 1` times as long, and the first pass and its write about twice as long again
/// (measured on `scenes/cornell-point` at 512 x 512 with 8 samples: the first samples 0.10 s, the others 0.70 s, the
/// first pass of the budget's ramp and its write 0.3 s). When that projection ends past the share, the observer is
/// shown a preview made from the first samples ([`photon_mapping`]'s `preview_image`), if it wants an image.
pub(crate) struct Preview<'o> {
    observer: &'o mut (dyn Observer + Send),
    budget: f64,
    start: Instant,
    total_passes: Option<u64>,
}

impl Preview<'_> {
    /// The report the preview is shown with: before the first pass.
    fn report(&self) -> PassReport {
        PassReport {
            pass: 0,
            total_passes: self.total_passes,
            elapsed: self.start.elapsed().as_secs_f64(),
            time_limit: Some(self.budget),
            rate: 0.0,
            rate_unit: "photons/s",
            photons: 0,
            paths: 0,
            estimated_relmse: None,
            target_error: None,
            forecast_seconds: None,
        }
    }

    /// Whether a preview is worth making, the first samples of an eye pass of `spp` samples per pixel having taken
    /// `first_seconds`: the first pass's image would come after [`FIRST_IMAGE_SHARE`] of the budget, and the
    /// observer wants an image.
    pub(crate) fn worth(&mut self, first_seconds: f64, spp: u32) -> bool {
        let projected = self.start.elapsed().as_secs_f64() + first_seconds * f64::from(spp + 2);
        projected > FIRST_IMAGE_SHARE * self.budget && {
            let report = self.report();
            self.observer.wants_image(&report)
        }
    }

    /// Shows the preview to the observer.
    pub(crate) fn show(&mut self, image: &Image) {
        let report = self.report();
        self.observer.image(&report, image);
        self.observer.note("first image: a preview from one camera sample per pixel");
    }
}

fn run_passes(
    scene: &Scene,
    options: &RenderOptions,
    integrator: &mut (dyn Progressive + Send),
    observer: &mut (dyn Observer + Send),
    cancel: &AtomicBool,
    threads: usize,
    start: Instant,
) -> Result<RenderOutput, String> {
    let total = match (options.passes, options.time) {
        // A target error alone runs until it is reached.
        (None, None) if options.target_error.is_none() => Some(default_passes(options.integrator)),
        (p, _) => p,
    };
    let mut stats = RenderStats {
        integrator: options.integrator.name().into(),
        width: scene.camera.width,
        height: scene.camera.height,
        seed: options.seed,
        threads,
        setup_seconds: start.elapsed().as_secs_f64(),
        ..Default::default()
    };
    if options.transport == Transport::Spectral {
        stats.extra.insert("transport".into(), "spectral".into());
    }
    let mut pass = 0u64;
    // What earlier processes did, when this render continues a checkpoint.
    let mut before = checkpoint::Progress::default();
    if let Some(ck) = &options.resume {
        integrator.restore_state(ck.state()).map_err(|e| format!("{}: {e}", ck.path.display()))?;
        before = ck.header.progress.clone();
        pass = before.passes;
        stats.passes = pass;
        stats.photons_emitted = before.photons_emitted;
        stats.paths_traced = before.paths_traced;
        stats.pass_seconds = before.pass_seconds.clone();
        stats.estimated_relmse = before.estimated_relmse.clone();
        stats.extra.insert("resumed_at_pass".into(), pass.into());
    }
    // Time spent making images for the observer, which is not render time.
    let mut excluded = std::time::Duration::ZERO;
    let render_time = |excluded: std::time::Duration| start.elapsed().saturating_sub(excluded).as_secs_f64();
    let counts_images = observer.images_count_in_budget();
    let budget_time = |excluded: std::time::Duration| {
        if counts_images {
            start.elapsed().as_secs_f64()
        } else {
            render_time(excluded)
        }
    };
    let full = integrator.sized_passes().filter(|_| options.time.is_some());
    let mut model = PassModel::default();
    // (seconds, estimated relMSE) after every pass with an estimate.
    let mut history: Vec<(f64, f64)> = std::mem::take(&mut before.history);
    let mut reached_target = false;
    // Seconds spent on the error image and its relMSE after the passes.
    let mut error_image_seconds = before.error_image_seconds;
    let mut last_checkpoint = (Instant::now(), pass);
    // Seconds spent writing checkpoints, and on the last one: a budget keeps room for one more after the last pass.
    let (mut checkpoint_seconds, mut last_write_seconds) = (0.0, 0.0);
    let write_checkpoint = |integrator: &(dyn Progressive + Send),
                            stats: &RenderStats,
                            history: &[(f64, f64)],
                            error_image_seconds: f64,
                            render_seconds: f64|
     -> Result<f64, String> {
        let Some(c) = &options.checkpoint else { return Ok(0.0) };
        let t0 = Instant::now();
        let ranges = if checkpoint::contiguous(&before.ranges) {
            vec![(options.first_pass, options.first_pass + stats.passes)]
        } else {
            before.ranges.clone()
        };
        let header = checkpoint::CheckpointHeader {
            caustic_version: env!("CARGO_PKG_VERSION").into(),
            scene_id: options.scene_id.clone(),
            fingerprint: fingerprint(scene, options),
            integrator: options.integrator.name().into(),
            context: c.context.clone(),
            progress: checkpoint::Progress {
                ranges,
                passes: stats.passes,
                render_seconds: before.render_seconds + render_seconds,
                photons_emitted: stats.photons_emitted,
                paths_traced: stats.paths_traced,
                pass_seconds: stats.pass_seconds.clone(),
                estimated_relmse: stats.estimated_relmse.clone(),
                history: history.to_vec(),
                error_image_seconds,
            },
        };
        checkpoint::write(&c.path, &header, |out| integrator.save_state(out))?;
        Ok(t0.elapsed().as_secs_f64())
    };
    // A merge of slices with gaps between them is an image, but no next pass continues it.
    let gapped = !checkpoint::contiguous(&before.ranges);
    if gapped && total.is_none_or(|t| pass < t) {
        observer.note("the checkpoint's passes have gaps between them: its image is written, and no pass is added");
    }
    loop {
        if total.is_some_and(|t| pass >= t)
            || cancel.load(Ordering::Relaxed)
            || integrator.done()
            || reached_target
            || gapped
        {
            break;
        }
        if let Some(t) = options.time {
            let remaining = t - budget_time(excluded) - observer.finishing_seconds() - last_write_seconds;
            match full {
                // `fit_pass` gives the first pass its planned size, so the first pass always runs.
                Some(full) => match fit_pass(&model, ramp_photons(pass, full), full, remaining) {
                    Some(n) => integrator.set_pass_photons(n),
                    None => break,
                },
                // The next pass is predicted to take as long as the last one.
                None if pass > 0 && model.last_seconds() > remaining => break,
                None => {}
            }
        }
        let t0 = Instant::now();
        let work = integrator.run_pass(options.first_pass + pass);
        // The estimate counts as part of the pass: it is work the render does every pass.
        let mut estimated = None;
        if options.error_estimate {
            let t1 = Instant::now();
            estimated = integrator.estimated_relmse();
            error_image_seconds += t1.elapsed().as_secs_f64();
        }
        let seconds = t0.elapsed().as_secs_f64();
        model.add(work.photons, seconds);
        stats.paths_traced += work.paths;
        stats.photons_emitted += work.photons;
        stats.pass_seconds.push(seconds);
        pass += 1;
        stats.passes = pass;
        let elapsed = render_time(excluded);
        let traced = if integrator.rate_unit() == "photons/s" { stats.photons_emitted } else { stats.paths_traced };
        if options.error_estimate {
            stats.estimated_relmse.push(estimated);
        }
        let mut forecast = None;
        if let Some(e) = estimated.filter(|_| pass >= MIN_ESTIMATE_PASSES) {
            history.push((before.render_seconds + elapsed, e));
            if let Some(target) = options.target_error {
                reached_target = e <= target;
                forecast = forecast_seconds(&history, target);
            }
        }
        let report = PassReport {
            pass,
            total_passes: total,
            elapsed,
            time_limit: options.time,
            rate: traced as f64 / elapsed.max(1e-9),
            rate_unit: integrator.rate_unit(),
            photons: stats.photons_emitted,
            paths: stats.paths_traced,
            estimated_relmse: estimated,
            target_error: options.target_error,
            forecast_seconds: forecast,
        };
        observer.pass_done(&report);
        if observer.wants_image(&report) {
            let t0 = Instant::now();
            let image = integrator.image();
            observer.image(&report, &image);
            excluded += t0.elapsed();
        }
        if let Some(every) = options.snapshot_every {
            if every > 0 && pass % every == 0 {
                let path = PathBuf::from(format!("{}-{pass:06}.exr", options.snapshot_prefix.display()));
                output::write_exr(&path, &integrator.image())?;
                observer.note(&format!("snapshot written to {}", path.display()));
            }
        }
        if options.checkpoint.as_ref().is_some_and(|c| last_checkpoint.0.elapsed().as_secs_f64() >= c.every_seconds) {
            last_write_seconds =
                write_checkpoint(integrator, &stats, &history, error_image_seconds, render_time(excluded))?;
            checkpoint_seconds += last_write_seconds;
            last_checkpoint = (Instant::now(), pass);
        }
    }
    // The last passes are kept whatever the interval, so that a render that ends (or is stopped) can be continued.
    if last_checkpoint.1 != pass {
        checkpoint_seconds +=
            write_checkpoint(integrator, &stats, &history, error_image_seconds, render_time(excluded))?;
    }
    integrator.finish();
    // `None` when the render had too few passes to estimate its error.
    let error = if options.error_estimate { integrator.error_estimate() } else { None };
    stats.seconds = before.render_seconds + render_time(excluded);
    integrator.finish_stats(&mut stats);
    if options.checkpoint.is_some() {
        stats.extra.insert("checkpoint_seconds".into(), checkpoint_seconds.into());
    }
    if options.error_estimate {
        stats.extra.insert("error_image_seconds".into(), error_image_seconds.into());
    }
    if reached_target {
        stats.extra.insert("stopped_at_target_error".into(), true.into());
    }
    stats.peak_rss_bytes = peak_rss_bytes();
    Ok(RenderOutput { image: integrator.image(), stats, error })
}

/// Path tracing as a progressive algorithm: one sample per pixel per pass.
struct PtRender<'a> {
    scene: &'a Scene,
    film: Film,
    settings: PtSettings,
    seed: u64,
    passes: u64,
    nonfinite: u64,
    /// Per pixel, the series of samples, and this pass's samples, for the error estimate.
    errors: Option<(caustic_estimator::PassSeries, Vec<[f64; 3]>)>,
}

impl<'a> PtRender<'a> {
    fn new(scene: &'a Scene, options: &RenderOptions) -> Self {
        let c = &scene.camera;
        Self {
            scene,
            film: Film::new(c.width, c.height),
            settings: PtSettings { max_depth: options.max_depth, ..Default::default() },
            seed: options.seed,
            passes: 0,
            nonfinite: 0,
            errors: options.error_estimate.then(|| {
                let n = (c.width * c.height) as usize;
                (caustic_estimator::PassSeries::new(n, false), vec![[0.0; 3]; n])
            }),
        }
    }
}

impl Progressive for PtRender<'_> {
    /// Adds one sample to every pixel; pixel `i` of pass `p` draws its
    /// numbers from the stream `(seed, p, i)`, so the image is independent
    /// of the thread count.
    fn run_pass(&mut self, pass: u64) -> PassWork {
        let (scene, settings, seed) = (self.scene, self.settings, self.seed);
        let width = self.film.width as usize;
        let mut no_samples = Vec::new();
        let samples = self.errors.as_mut().map_or(&mut no_samples, |e| &mut e.1);
        let height = self.film.height as usize;
        let mut rows_of_samples: Vec<Option<&mut [[f64; 3]]>> = if samples.is_empty() {
            (0..height).map(|_| None).collect()
        } else {
            samples.chunks_mut(width).map(Some).collect()
        };
        let dropped: u64 = self
            .film
            .sum
            .par_chunks_mut(width)
            .zip(rows_of_samples.par_iter_mut())
            .enumerate()
            .map(|(y, (row, kept))| {
                let mut dropped = 0;
                for (x, acc) in row.iter_mut().enumerate() {
                    let index = (y * width + x) as u64;
                    let mut rng = PathRng::new(seed, pass, index);
                    let ray = pt::camera_ray(scene, x as u32, y as u32, &mut rng);
                    let l = pt::radiance(scene, ray, &settings, &mut rng);
                    let v = if l.is_valid() {
                        [l.r as f64, l.g as f64, l.b as f64]
                    } else {
                        dropped += 1;
                        [0.0; 3]
                    };
                    for c in 0..3 {
                        acc[c].add(v[c]);
                    }
                    if let Some(k) = kept.as_mut() {
                        k[x] = v;
                    }
                }
                dropped
            })
            .sum();
        if let Some((series, samples)) = &mut self.errors {
            let samples = &*samples;
            series.add_pass(1.0, |i| caustic_estimator::PassSample { x: samples[i], r2: 0.0, u: 1.0 });
        }
        self.nonfinite += dropped;
        self.passes += 1;
        PassWork { paths: (self.film.width * self.film.height) as u64, photons: 0 }
    }

    fn image(&self) -> Image {
        self.film.to_image(self.passes as f64)
    }

    fn finish_stats(&self, stats: &mut RenderStats) {
        stats.nonfinite_samples = self.nonfinite;
    }

    fn rate_unit(&self) -> &'static str {
        "paths/s"
    }

    fn error_estimate(&self) -> Option<ErrorImage> {
        let (series, _) = self.errors.as_ref()?;
        sppm::series_error_image(series, self.film.width, self.film.height)
    }

    fn save_state(&self, out: &mut dyn std::io::Write) -> Result<(), postcard::Error> {
        save_film_state(out, &self.film, self.passes, self.nonfinite, self.errors.as_ref().map(|e| &e.0))
    }

    fn restore_state(&mut self, state: &[u8]) -> Result<(), String> {
        restore_film_state(
            state,
            &mut self.film,
            &mut self.passes,
            &mut self.nonfinite,
            self.errors.as_mut().map(|e| &mut e.0),
        )
    }
}

/// Writes the state of a film integrator (pt, bdpt): its exact sums, passes, non-finite samples and error series.
fn save_film_state(
    out: &mut dyn std::io::Write,
    film: &Film,
    passes: u64,
    nonfinite: u64,
    series: Option<&caustic_estimator::PassSeries>,
) -> Result<(), postcard::Error> {
    let state = PtState { sum: Cow::Borrowed(&film.sum), passes, nonfinite, series: series.map(Cow::Borrowed) };
    checkpoint::encode(out, &state)
}

/// Restores what [`save_film_state`] wrote into a film integrator made with the same options.
fn restore_film_state(
    state: &[u8],
    film: &mut Film,
    passes: &mut u64,
    nonfinite: &mut u64,
    series: Option<&mut caustic_estimator::PassSeries>,
) -> Result<(), String> {
    let s: PtState = checkpoint::decode(state)?;
    let series_fit = match (&s.series, &series) {
        (None, None) => true,
        (Some(a), Some(b)) => a.len() == b.len(),
        _ => false,
    };
    if s.sum.len() != film.sum.len() || !series_fit {
        return Err("the checkpoint's film does not match this render's".into());
    }
    film.sum = s.sum.into_owned();
    (*passes, *nonfinite) = (s.passes, s.nonfinite);
    if let (Some(e), Some(saved)) = (series, s.series) {
        *e = saved.into_owned();
    }
    Ok(())
}

/// Merges the encoded states of slices into `out`.
type MergeStates = fn(&[&[u8]], &mut dyn std::io::Write) -> Result<(), String>;

/// The states of pt slices of one render merged, as [`photon_mapping::merge_pppm_states`] does for pppm.
fn merge_pt_states(states: &[&[u8]], out: &mut dyn std::io::Write) -> Result<(), String> {
    let mut merged: Option<PtState> = None;
    for state in states {
        let s: PtState = checkpoint::decode(state)?;
        if s.series.is_some() {
            return Err(photon_mapping::SLICES_WITH_ERRORS.into());
        }
        let Some(m) = merged.as_mut() else {
            merged = Some(s);
            continue;
        };
        if s.sum.len() != m.sum.len() {
            return Err("the slices' films differ in size".into());
        }
        crate::film::merge_sums(m.sum.to_mut(), &s.sum);
        m.passes += s.passes;
        m.nonfinite += s.nonfinite;
    }
    let merged = merged.ok_or("nothing to merge")?;
    checkpoint::encode(out, &merged).map_err(|e| e.to_string())
}

/// Merges checkpoints of slices of one pppm, pt, bdpt or vcm render (the same scene and options, disjoint pass ranges) into
/// the checkpoint `out` of one render of all their passes, which `render` with it as `resume` turns into that
/// render's image, bit for bit. A gap between the ranges is an error naming the missing passes unless
/// `allow_gaps`; the merged checkpoint then has several ranges, and can be merged again with the missing slices.
/// Its context is `context` of the merged progress and the context of the slice with the earliest passes.
pub fn merge(
    parts: &[Checkpoint],
    out: &std::path::Path,
    allow_gaps: bool,
    context: impl FnOnce(&checkpoint::Progress, &str) -> Result<String, String>,
) -> Result<checkpoint::CheckpointHeader, String> {
    let first = parts.first().ok_or("no slices to merge")?;
    let h0 = &first.header;
    for p in parts {
        let h = &p.header;
        let differ = |what: &str, a: &str, b: &str| {
            Err(format!(
                "{} and {} are slices of different renders: their {what} differ\n  {}: {a}\n  {}: {b}",
                first.path.display(),
                p.path.display(),
                first.path.display(),
                p.path.display()
            ))
        };
        if h.scene_id != h0.scene_id {
            return differ("scenes", &h0.scene_id, &h.scene_id);
        }
        if h.fingerprint != h0.fingerprint {
            return differ("options", &h0.fingerprint, &h.fingerprint);
        }
    }
    let merge_states: MergeStates = match h0.integrator.as_str() {
        "pppm" => photon_mapping::merge_pppm_states,
        "pt" | "bdpt" | "vcm" => merge_pt_states,
        other => {
            return Err(format!(
                "{}: a {other} render cannot be merged: each of its passes depends on the ones before; only pppm, pt, bdpt and vcm slices are independent",
                first.path.display()
            ))
        }
    };
    // Every range with the part it came from, in pass order, to find overlaps and gaps.
    let mut ranges: Vec<((u64, u64), usize)> =
        parts.iter().enumerate().flat_map(|(i, p)| p.header.progress.ranges.iter().map(move |&r| (r, i))).collect();
    ranges.sort();
    let mut union: Vec<(u64, u64)> = Vec::new();
    let mut missing = Vec::new();
    for w in ranges.windows(2) {
        let (((a0, a1), i), ((b0, b1), j)) = (w[0], w[1]);
        if b0 < a1 {
            return Err(format!(
                "passes {}..{} are in both {} ({a0}..{a1}) and {} ({b0}..{b1}): slices must be disjoint",
                b0,
                a1.min(b1),
                parts[i].path.display(),
                parts[j].path.display()
            ));
        }
        if b0 > a1 {
            missing.push(format!("{a1}..{b0}"));
        }
    }
    for &((a, b), _) in &ranges {
        match union.last_mut() {
            Some(last) if last.1 == a => last.1 = b,
            _ => union.push((a, b)),
        }
    }
    if !missing.is_empty() && !allow_gaps {
        return Err(format!(
            "passes {} are missing: merge their slices too, or ask for a partial result (caustic merge --partial)",
            missing.join(", ")
        ));
    }
    // Progress in pass order of the parts.
    let mut order: Vec<usize> = (0..parts.len()).collect();
    order.sort_by_key(|&i| parts[i].header.progress.ranges.first().copied());
    let mut progress = checkpoint::Progress { ranges: union, ..Default::default() };
    for &i in &order {
        let p = &parts[i].header.progress;
        progress.passes += p.passes;
        progress.render_seconds += p.render_seconds;
        progress.photons_emitted += p.photons_emitted;
        progress.paths_traced += p.paths_traced;
        progress.pass_seconds.extend_from_slice(&p.pass_seconds);
    }
    let context = context(&progress, &parts[order[0]].header.context)?;
    let header = checkpoint::CheckpointHeader { progress, context, ..h0.clone() };
    let states: Vec<&[u8]> = order.iter().map(|&i| parts[i].state()).collect();
    let mut failure = None;
    checkpoint::write(out, &header, |w| {
        merge_states(&states, w).map_err(|e| {
            failure = Some(e);
            postcard::Error::SerializeBufferFull
        })
    })
    .map_err(|e| failure.take().unwrap_or(e))?;
    Ok(header)
}

/// What a path-tracing render carries from pass to pass.
#[derive(serde::Serialize, serde::Deserialize)]
struct PtState<'a> {
    sum: Cow<'a, [[ExactSum; 3]]>,
    passes: u64,
    nonfinite: u64,
    series: Option<Cow<'a, caustic_estimator::PassSeries>>,
}
