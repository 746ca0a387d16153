//! The photon-mapping integrators, sharing one eye pass, one photon tracer
//! and one estimator core:
//!
//! - `ppm`: progressive photon mapping (Hachisuka, Ogaki and Jensen 2008);
//!   per-point statistics N, R, tau updated after every photon pass.
//! - `pppm`: probabilistic PPM (Knaus and Zwicker 2011); one global radius
//!   per pass shrinking as r_{i+1}^2 = r_i^2 (i + alpha) / (i + 1), passes
//!   independent, the image the average of the per-pass images.
//! - `pm`: standard photon mapping; one photon map of all photons, as many
//!   as the memory cap allows, gathered once with a fixed radius.

use crate::{
    checkpoint, ErrorImage, ExactSum, Image, PassWork, Preview, Progressive, RenderOptions, RenderStats, Transport,
};
use caustic_estimator::{
    pppm_pass_radiance, pppm_radius2, Gatherer, PassSample, PassSeries, Photon, PixelError, ProgressiveStats,
};
use caustic_math::{Rgb, Vec3};
use caustic_scene::Scene;
use caustic_tracer::{
    band_pixels, trace_first_samples, trace_measurement_points, EyeSettings, MeasurementPoints, PhotonHit,
    PhotonSettings, PhotonTracer, Spectral, PIXEL_BANDS,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// Default initial radius in pixel footprints at the point.
pub const RADIUS_FOOTPRINTS: f32 = 2.0;
/// The initial radius never exceeds this fraction of the scene's bounding radius.
pub const RADIUS_MAX_FRACTION: f32 = 0.02;
/// Nor falls below this fraction (it would hold no photon for a long time).
pub const RADIUS_MIN_FRACTION: f32 = 1e-5;

/// How ppm chooses the initial radius of each measurement point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RadiusRule {
    /// From the photon density at the point, measured by the first pass:
    /// the radius that holds [`DENSITY_TARGET_PHOTONS`] photons of a full
    /// pass, within [1/4, 2] times the footprint rule's radius; where the
    /// first pass found no photon near the point, the footprint rule's.
    Density,
    /// [`RADIUS_FOOTPRINTS`] pixel footprints at the point.
    Footprint,
}

impl RadiusRule {
    pub fn name(self) -> &'static str {
        match self {
            RadiusRule::Density => "density",
            RadiusRule::Footprint => "footprint",
        }
    }
}

impl std::str::FromStr for RadiusRule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "density" => Ok(RadiusRule::Density),
            "footprint" => Ok(RadiusRule::Footprint),
            other => Err(format!("unknown radius rule `{other}` (expected density or footprint)")),
        }
    }
}

/// Photons of a full pass that the density rule's initial radius holds.
pub const DENSITY_TARGET_PHOTONS: f64 = 512.0;

/// The density rule measures the density in the first pass with this many
/// times the footprint rule's radius, so that the pilot holds enough photons.
pub const PILOT_SCALE: f64 = 2.0;

/// The density rule's radius is at least the footprint rule's divided by
/// this, where photons are dense (a caustic)...
pub const DENSITY_SHRINK: f64 = 4.0;

/// ... and at most the footprint rule's times this, where they are sparse:
/// a larger radius lowers the noise of a dim region, but blurs light across
/// the edge of a shadow or a caustic into the dark side, so it grows less
/// than it shrinks.
pub const DENSITY_GROW: f64 = 2.0;

/// ... or this, where the pilot's density around the point's pixel is smooth ([`smooth_pixels`]): there no edge of
/// light is near for a larger radius to blur, and the noise it saves is all gain.
pub const DENSITY_GROW_SMOOTH: f64 = 3.0;

/// A pixel's pilot density is smooth when the density of every 3 x 3 window whose centre is within
/// [`SMOOTH_REACH`] pixels of it (every [`SMOOTH_STEP`]-th pixel across and down) differs from its own window's by at
/// most this fraction of it...
pub const SMOOTH_TOLERANCE: f64 = 0.2;

/// ... plus this many standard deviations of the difference, from the photon counts of the two windows (Poisson),
/// so that a first pass of a few photons a point is not taken for an edge by its noise alone.
pub const SMOOTH_SIGMAS: f64 = 2.0;

/// How far, in pixels, [`smooth_pixels`] looks for a change of density around a pixel.
pub const SMOOTH_REACH: usize = 4;

/// The spacing of the windows [`smooth_pixels`] compares: every other pixel, so that the 3 x 3 windows overlap and
/// leave no pixel within the reach unseen.
pub const SMOOTH_STEP: usize = 2;

/// Settings shared by the photon-mapping integrators.
#[derive(Clone, Copy, Debug)]
pub struct PhotonMappingSettings {
    pub spp: u32,
    pub photons_per_pass: u64,
    pub alpha: f64,
    /// Initial radius in scene units; `None` for the automatic rule.
    pub radius: Option<f64>,
    /// How ppm chooses each point's initial radius when `radius` is `None`.
    pub radius_rule: RadiusRule,
    /// Merge the points of a pixel's camera samples that lie on one patch of surface
    /// ([`caustic_tracer::MeasurementPoints::merge_pixel_samples`]).
    pub merge_samples: bool,
    /// Factor on the automatic initial radius (either rule).
    pub radius_scale: f64,
    pub max_depth: u32,
    /// Memory for the `pm` photon map in bytes.
    pub max_photon_memory: u64,
    /// Total photons for `pm` (capped by the memory).
    pub pm_photons: u64,
}

impl Default for PhotonMappingSettings {
    fn default() -> Self {
        Self {
            spp: 8,
            photons_per_pass: 1_000_000,
            alpha: 0.7,
            radius: None,
            radius_rule: RadiusRule::Density,
            merge_samples: true,
            radius_scale: 1.0,
            max_depth: 64,
            max_photon_memory: 1 << 30,
            pm_photons: 20_000_000,
        }
    }
}

/// The squared initial radius of each point, automatic unless `radius` is given: [`RADIUS_FOOTPRINTS`] pixel
/// footprints at the point (the footprint grows with the length of the
/// camera path, through mirrors and glass), clamped to
/// `[RADIUS_MIN_FRACTION, RADIUS_MAX_FRACTION]` of the scene radius.
pub fn initial_radii(scene: &Scene, points: &MeasurementPoints, radius: Option<f64>) -> Vec<f64> {
    let sr = scene.radius();
    points.footprint.iter().map(|&fp| initial_radius2(sr, fp, radius)).collect()
}

/// [`initial_radii`] with `--radius-scale` applied to the automatic radii.
fn scaled_radii(scene: &Scene, points: &MeasurementPoints, s: &PhotonMappingSettings) -> Vec<f64> {
    let mut r2 = initial_radii(scene, points, s.radius);
    if s.radius.is_none() {
        let scale2 = s.radius_scale * s.radius_scale;
        r2.iter_mut().for_each(|r| *r *= scale2);
    }
    r2
}

/// The squared initial radius of one point with pixel footprint `fp` in a
/// scene of bounding radius `scene_radius` (see [`initial_radii`]).
pub(crate) fn initial_radius2(scene_radius: f32, fp: f32, radius: Option<f64>) -> f64 {
    let sr = scene_radius.max(1e-30);
    match radius {
        Some(r) => r * r,
        None => {
            let r = (RADIUS_FOOTPRINTS * fp).clamp(RADIUS_MIN_FRACTION * sr, RADIUS_MAX_FRACTION * sr) as f64;
            r * r
        }
    }
}

fn to_photon(h: &PhotonHit) -> Photon {
    Photon { p: h.p, n: h.n, flux: h.flux.to_array() }
}

/// State common to the three: the measurement points and the photon tracer.
struct Core<'a> {
    scene: &'a Scene,
    points: MeasurementPoints,
    /// Traces the photons of a pass and holds them, in chunks, until the next.
    tracer: PhotonTracer<Photon>,
    photon_settings: PhotonSettings,
    /// Photons carry one wavelength through glass. The eye pass, traced
    /// once, stays RGB and sees glass at its d-line index.
    spectral: bool,
    gatherer: Gatherer,
    n_emitted: u64,
    nonfinite: u64,
    /// Of `nonfinite`, the eye pass's.
    eye_nonfinite: u64,
    deposited: u64,
    eye_paths: u64,
    dropped_branches: u64,
    /// Seconds spent tracing photons, and estimating (grid, gather, update), over all passes.
    trace_seconds: f64,
    estimate_seconds: f64,
    /// Of `estimate_seconds`, the seconds spent on the error estimate's per-pixel pass series.
    error_series_seconds: f64,
    /// Seconds spent making the preview ([`preview_image`]), when one was shown.
    preview_seconds: Option<f64>,
}

impl<'a> Core<'a> {
    /// The core, and every point's automatic initial radius squared ([`scaled_radii`]); the pixel footprints they
    /// come from are then dropped, and so are the points' sample indices unless the error estimate needs them.
    ///
    /// With `preview`, the eye pass traces the first camera sample of every pixel ahead of the others, and where
    /// `preview` judges that the first pass's image would come late, shows it an image made from them
    /// ([`preview_image`]) before tracing the others. The points are the same either way.
    fn new(
        scene: &'a Scene,
        options: &RenderOptions,
        s: &PhotonMappingSettings,
        preview: Option<&mut Preview<'_>>,
    ) -> (Self, Vec<f64>) {
        let eye = EyeSettings {
            spp: s.spp,
            max_depth: s.max_depth,
            seed: options.seed,
            keep_sample_direct: options.error_estimate,
            merge_samples: s.merge_samples,
        };
        let mut preview_seconds = None;
        let (mut points, eye_stats) = match preview {
            Some(preview) if s.spp > 1 => {
                let t0 = std::time::Instant::now();
                let first = trace_first_samples(scene, &eye);
                if preview.worth(t0.elapsed().as_secs_f64(), s.spp) {
                    let t1 = std::time::Instant::now();
                    let image = preview_image(scene, &first.points(), options, s);
                    preview.show(&image);
                    preview_seconds = Some(t1.elapsed().as_secs_f64());
                }
                first.finish(scene)
            }
            _ => trace_measurement_points(scene, &eye),
        };
        points.sort_spatially();
        let radii = scaled_radii(scene, &points, s);
        points.footprint = Vec::new();
        if !options.error_estimate {
            points.sample = Vec::new();
        }
        let photon_settings = PhotonSettings {
            photons_per_pass: s.photons_per_pass,
            max_depth: s.max_depth,
            rr_depth: 0,
            seed: options.seed,
        };
        let core = Self {
            scene,
            points,
            tracer: PhotonTracer::default(),
            photon_settings,
            spectral: options.transport == Transport::Spectral,
            gatherer: Gatherer::new(),
            n_emitted: 0,
            nonfinite: eye_stats.nonfinite,
            eye_nonfinite: eye_stats.nonfinite,
            deposited: 0,
            eye_paths: eye_stats.camera_paths,
            dropped_branches: eye_stats.dropped_branches,
            trace_seconds: 0.0,
            estimate_seconds: 0.0,
            error_series_seconds: 0.0,
            preview_seconds,
        };
        (core, radii)
    }

    /// The counters a checkpoint keeps; the points are made again from the seed.
    fn state(&self) -> CoreState {
        CoreState {
            points: self.points.position.len() as u64,
            n_emitted: self.n_emitted,
            nonfinite: self.nonfinite,
            eye_nonfinite: self.eye_nonfinite,
            deposited: self.deposited,
            dropped_branches: self.dropped_branches,
            trace_seconds: self.trace_seconds,
            estimate_seconds: self.estimate_seconds,
            error_series_seconds: self.error_series_seconds,
        }
    }

    fn restore(&mut self, s: &CoreState) -> Result<(), String> {
        if s.points != self.points.position.len() as u64 {
            return Err(format!(
                "the checkpoint has {} measurement points and this render {}",
                s.points,
                self.points.position.len()
            ));
        }
        (self.n_emitted, self.nonfinite, self.deposited) = (s.n_emitted, s.nonfinite, s.deposited);
        self.dropped_branches = s.dropped_branches;
        (self.trace_seconds, self.estimate_seconds) = (s.trace_seconds, s.estimate_seconds);
        self.error_series_seconds = s.error_series_seconds;
        Ok(())
    }

    /// Traces photon pass `pass` into the tracer's chunks, [`Core::photons`].
    fn trace_pass(&mut self, pass: u64) -> u64 {
        let t0 = std::time::Instant::now();
        let st = if self.spectral {
            self.tracer.trace_chunks_with::<Spectral>(self.scene, &self.photon_settings, pass, to_photon)
        } else {
            self.tracer.trace_chunks_with::<Rgb>(self.scene, &self.photon_settings, pass, to_photon)
        };
        self.n_emitted += st.emitted;
        self.nonfinite += st.nonfinite;
        self.deposited += st.deposited;
        self.trace_seconds += t0.elapsed().as_secs_f64();
        st.emitted
    }

    /// The photons of the last pass, in photon order, in the tracer's chunks.
    fn photons(&self) -> &[Vec<Photon>] {
        self.tracer.chunks()
    }

    /// The image: per pixel, the directly seen emission plus the weighted
    /// radiance estimates of its points.
    fn image(&self, radiance: impl Fn(usize) -> [f64; 3]) -> Image {
        points_image(&self.points, radiance)
    }

    /// Adds one pass to the error estimate's series: per pixel, the pass's estimate sum_j w_j l_j over the pixel's
    /// points to `errors.noise` (or, for a pass of another size than the full one, counted without being fitted,
    /// when `fitted` is false) and its bias estimate sum_j w_j b_j to `errors.bias`, both with weight `w` in the
    /// progressive estimate; l = [`pppm_pass_radiance`] and b = [`pass_bias`] of each point's flux sum `phi[j]` and
    /// moment sum `moment[j]` gathered with the squared radius `r2(j)` from the pass's `photons`, and the pixel's
    /// variance weight u = R^2 M (the photons its discs collect, to which both variances are inversely
    /// proportional), R^2 the mean of its points' squared radii weighted by their throughput.
    ///
    /// With `radiance` (point j's radiance after the pass), the same stream through the points also sums the image
    /// and its camera samples for the [`Core::relmse`] that follows the pass ([`Core::pixel_sums`]), which
    /// then need not stream through the points again.
    #[allow(clippy::too_many_arguments)]
    fn add_pass_errors(
        &self,
        errors: &mut PointErrors,
        phi: &[[f64; 3]],
        moment: &[[f64; 3]],
        r2: impl Fn(usize) -> f64 + Sync,
        photons: u64,
        w: f64,
        fitted: bool,
        radiance: Option<&(dyn Fn(usize) -> [f64; 3] + Sync)>,
    ) {
        let p = &self.points;
        let m = photons as f64;
        let n = p.direct.len();
        let mut pass = std::mem::take(&mut errors.pass);
        // Sized once; each band clears its own pixels below, in parallel.
        pass.resize(n, PixelPass::default());
        let scratch = errors.relmse_scratch.get_mut().unwrap_or_else(|e| e.into_inner());
        let spp = self.spread_samples();
        let image = radiance.is_some();
        scratch.fresh = image;
        scratch.current = image;
        let RelmseScratch { sums, samples, position_sums, share, shares_fresh, .. } = scratch;
        self.start_pixel_sums(spp, image, sums, samples, position_sums);
        let sample_bands = Self::split_bands(samples, spp, n);
        let sum_bands = Self::split_bands(sums, 1, n);
        let position_bands = Self::split_bands(position_sums, 1, n);
        let pass_bands = Self::split_bands(&mut pass, 1, n);
        (pass_bands, sum_bands, position_bands, sample_bands).into_par_iter().enumerate().for_each(
            |(b, (out, acc, pos, y))| {
                let lo = band_pixels(b, n).start;
                out.fill(PixelPass::default());
                if image {
                    self.start_band(lo, spp, acc, pos, y);
                }
                for j in p.band_points(b) {
                    let px = p.pixel[j] as usize - lo;
                    let q = &mut out[px];
                    let v = p.weight[j];
                    let w = [v.r as f64, v.g as f64, v.b as f64];
                    let r2 = r2(j);
                    let l = pppm_pass_radiance(phi[j], r2, photons);
                    let b = pass_bias(phi[j], moment[j], r2, photons);
                    for c in 0..3 {
                        q.x[c] += w[c] * l[c];
                        q.beta[c] += w[c] * b[c];
                    }
                    let wsum = w[0] + w[1] + w[2];
                    q.r2w += wsum * r2;
                    q.lw += wsum;
                    if let Some(radiance) = radiance {
                        let sums = PointSums { acc: &mut acc[px], position: pos.get_mut(px), y: &mut y[..] };
                        Self::add_point_sums(p, j, radiance(j), sums, px * spp, spp);
                    }
                }
            },
        );
        // Both series take the pass in one loop over the pixels; with the image's sums, each pixel's share of the
        // relMSE for the [`Core::relmse`] that follows is found right after its series are, from them in cache.
        let shares = image && errors.noise.fitted_passes() + u64::from(fitted) >= 3;
        *shares_fresh = shares;
        share.resize(if shares { n } else { 0 }, 0.0);
        let noise = errors.noise.pass_chunks(w, fitted, SERIES_CHUNK);
        let bias = errors.bias.pass_chunks(w, true, SERIES_CHUNK);
        let mut share_chunks = Self::pixel_bands(share, SERIES_CHUNK, 1, n);
        let (sums, samples, position_sums) = (&sums[..], &samples[..], &position_sums[..]);
        (noise, bias, share_chunks.par_iter_mut()).into_par_iter().enumerate().for_each(
            |(chunk, (mut noise, mut bias, share))| {
                let lo = chunk * SERIES_CHUNK;
                for k in 0..noise.len() {
                    let i = lo + k;
                    let (x, b) = pass[i].samples(m);
                    noise.add(k, x);
                    bias.add(k, b);
                    if shares {
                        let sums = (sums, samples, position_sums);
                        share[k] = self.pixel_share(i, noise.pixel(k), bias.pixel(k), spp, sums);
                    }
                }
            },
        );
        errors.pass = pass;
    }

    /// Every pixel's value, its direct emission plus sum_j w_j L_j over its points (`radiance(j)` = L_j), in
    /// `sums[i]`, and with `spp` > 0 the same per camera sample in `samples[i * spp..(i + 1) * spp]`.
    ///
    /// Every pixel's sums add its points in point order, as one serial loop over the points would, whatever the
    /// number of threads: the pixels are split into the fixed bands of [`caustic_tracer::pixel_band`], whose points
    /// [`MeasurementPoints::sort_spatially`] keeps together, and each band streams through its own points. Within a
    /// band the points are ordered in space, not by pixel: reading every pixel's points out of order through a list
    /// per pixel took 1.5 times as long as streaming for the pass samples ([`Core::add_pass_errors`], which streams
    /// the same way) on torus-glass-cube, 4 points a pixel.
    fn pixel_sums(
        &self,
        radiance: &(impl Fn(usize) -> [f64; 3] + Sync),
        spp: usize,
        sums: &mut Vec<[f64; 3]>,
        samples: &mut Vec<[f32; 3]>,
        position_sums: &mut Vec<[f64; 3]>,
    ) {
        let p = &self.points;
        self.start_pixel_sums(spp, true, sums, samples, position_sums);
        let pixels = sums.len();
        let sample_bands = Self::split_bands(samples, spp, pixels);
        let position_bands = Self::split_bands(position_sums, 1, pixels);
        let sum_bands = Self::split_bands(sums, 1, pixels);
        (sum_bands, position_bands, sample_bands).into_par_iter().enumerate().for_each(|(b, (acc, pos, y))| {
            let lo = band_pixels(b, pixels).start;
            self.start_band(lo, spp, acc, pos, y);
            for j in p.band_points(b) {
                let px = p.pixel[j] as usize - lo;
                let sums = PointSums { acc: &mut acc[px], position: pos.get_mut(px), y: &mut y[..] };
                Self::add_point_sums(p, j, radiance(j), sums, px * spp, spp);
            }
        });
    }

    /// Sizes the sums of [`Core::pixel_sums`] (when `image`; otherwise empties them), which each band of pixels
    /// then starts at its pixels' and camera samples' direct emission ([`Core::start_band`]), in parallel. A
    /// buffer kept from pass to pass is only written there, once a pass.
    fn start_pixel_sums(
        &self,
        spp: usize,
        image: bool,
        sums: &mut Vec<[f64; 3]>,
        samples: &mut Vec<[f32; 3]>,
        position_sums: &mut Vec<[f64; 3]>,
    ) {
        let p = &self.points;
        let n = p.direct.len();
        let (samples_len, position_len) = if image {
            (if spp > 0 { p.sample_direct.len() } else { 0 }, if self.position_spread() { n } else { 0 })
        } else {
            (0, 0)
        };
        sums.resize(if image { n } else { 0 }, [0.0; 3]);
        samples.resize(samples_len, [0.0f32; 3]);
        position_sums.resize(position_len, [0.0; 3]);
    }

    /// Starts the sums of the band of pixels from `lo`: its pixels' values `acc` and camera samples `y` at their
    /// direct emission, and their position sums `pos` (when taken) at zero.
    fn start_band(&self, lo: usize, spp: usize, acc: &mut [[f64; 3]], pos: &mut [[f64; 3]], y: &mut [[f32; 3]]) {
        let p = &self.points;
        let f64s = |d: &Rgb| [d.r as f64, d.g as f64, d.b as f64];
        for (a, d) in acc.iter_mut().zip(&p.direct[lo..]) {
            *a = f64s(d);
        }
        if !y.is_empty() {
            for (a, d) in y.iter_mut().zip(&p.sample_direct[lo * spp..]) {
                *a = [d.r, d.g, d.b];
            }
        }
        pos.fill([0.0; 3]);
    }

    /// Whether some point's position in its pixel is not represented by a spread of camera samples, so that the
    /// position error is taken from the image's gradient ([`Core::position_variance`]): every point with one camera
    /// sample per pixel, and the merged points of `--merge-samples`.
    fn position_spread(&self) -> bool {
        let p = &self.points;
        p.spp == 1 || !p.members.is_empty()
    }

    /// The sums of each of the [`PIXEL_BANDS`] bands of pixels ([`band_pixels`]), `per_pixel` of them a pixel (a
    /// pixel's value and position sums, or its camera samples'), or an empty slice per band when there are none.
    fn split_bands<T>(values: &mut [T], per_pixel: usize, pixels: usize) -> Vec<&mut [T]> {
        let mut rest = values;
        (0..PIXEL_BANDS)
            .map(|b| {
                let len = if rest.is_empty() { 0 } else { band_pixels(b, pixels).len() * per_pixel };
                let (band, tail) = std::mem::take(&mut rest).split_at_mut(len);
                rest = tail;
                band
            })
            .collect()
    }

    /// The values of each chunk of `band` pixels, `per_pixel` of them a pixel, or an empty slice per chunk when
    /// there are none.
    fn pixel_bands<T>(values: &mut [T], band: usize, per_pixel: usize, pixels: usize) -> Vec<&mut [T]> {
        if per_pixel > 0 && !values.is_empty() {
            values.chunks_mut(band * per_pixel).collect()
        } else {
            (0..pixels.div_ceil(band)).map(|_| &mut [][..]).collect()
        }
    }

    /// Adds point j's w_j L_j, `l` = L_j, to its pixel's sum `acc` and, with `spp` > 0, to its camera sample's, of
    /// the band's sample sums `y` whose pixel starts at `at`.
    ///
    /// With a pixel's `position` sum (see [`Core::position_spread`]), a point with one camera sample per pixel, or a
    /// merged point of k samples, adds (w_j L_j)^2 / k to it.
    #[inline]
    fn add_point_sums(p: &MeasurementPoints, j: usize, l: [f64; 3], sums: PointSums<'_>, at: usize, spp: usize) {
        let PointSums { acc, position, y } = sums;
        let w = p.weight[j];
        let wl = [w.r as f64 * l[0], w.g as f64 * l[1], w.b as f64 * l[2]];
        (acc[0], acc[1], acc[2]) = (acc[0] + wl[0], acc[1] + wl[1], acc[2] + wl[2]);
        // The camera samples a merged point stands for; `None` for a point that stands for its own.
        let members = match p.member_range.get(j) {
            Some(&(a, b)) if b > a => Some(&p.members[a as usize..b as usize]),
            _ => None,
        };
        if let Some(q) = position {
            let samples = match members {
                Some(m) => Some(m.len() as f64),
                None if p.spp == 1 => Some(1.0),
                None => None,
            };
            if let Some(k) = samples {
                for c in 0..3 {
                    q[c] += wl[c] * wl[c] / k;
                }
            }
        }
        if spp > 0 {
            let mut add = |k: u16, wl: [f64; 3]| {
                // The index is below spp but for more than 2^16 samples a pixel; the test saves a division.
                let k = usize::from(k);
                let s = &mut y[at + if k < spp { k } else { k % spp }];
                (s[0], s[1], s[2]) = (s[0] + wl[0] as f32, s[1] + wl[1] as f32, s[2] + wl[2] as f32);
            };
            // A merged point adds each of its camera samples' part, w_k L.
            match members {
                Some(m) => {
                    for &(k, w) in m {
                        add(k, [w.r as f64 * l[0], w.g as f64 * l[1], w.b as f64 * l[2]]);
                    }
                }
                None => add(p.sample[j], wl),
            }
        }
    }

    /// The variance of pixel `i`'s value from the positions of its points that no spread of camera samples
    /// represents ([`Core::position_spread`]), from the image's sums `sums` and the sums of
    /// [`Core::add_point_sums`]'s `position`.
    ///
    /// Such a point, of k camera samples jittered uniformly over the pixel, stands where their mean lands, whose
    /// offset has a variance of 1 / (12 k) pixels squared per axis; where the radiance has the relative gradient g
    /// per pixel, the point's w L then varies by a variance of (w L)^2 |g|^2 / (12 k). The gradient is the pixel's
    /// indirect value's (its value less its direct emission), per axis the monotonized central difference of its
    /// two neighbours: the mean of the two one-sided differences, at most twice the smaller of them, and zero where
    /// they differ in sign, so that a jump beside the pixel counts little unless the pixel lies on the slope itself;
    /// at the image's border the one difference there is.
    fn position_variance(&self, sums: &[[f64; 3]], position_sums: &[[f64; 3]], i: usize) -> [f64; 3] {
        if position_sums.is_empty() {
            return [0.0; 3];
        }
        let p = &self.points;
        let (w, h) = (p.width as usize, p.height as usize);
        let (x, y) = (i % w, i / w);
        let indirect = |k: usize| {
            let d = p.direct[k];
            [sums[k][0] - d.r as f64, sums[k][1] - d.g as f64, sums[k][2] - d.b as f64]
        };
        let q = position_sums[i];
        if q == [0.0; 3] {
            return [0.0; 3];
        }
        let here = indirect(i);
        // The monotonized central difference of the differences a (back) and b (ahead).
        let central = |a: f64, b: f64| {
            if a * b > 0.0 {
                a.signum() * (0.5 * (a + b).abs()).min(2.0 * a.abs()).min(2.0 * b.abs())
            } else {
                0.0
            }
        };
        let slope = |before: Option<[f64; 3]>, after: Option<[f64; 3]>| match (before, after) {
            (Some(u), Some(v)) => [0, 1, 2].map(|c| central(here[c] - u[c], v[c] - here[c])),
            (Some(u), None) => [0, 1, 2].map(|c| here[c] - u[c]),
            (None, Some(v)) => [0, 1, 2].map(|c| v[c] - here[c]),
            (None, None) => [0.0; 3],
        };
        let gx = slope((x > 0).then(|| indirect(i - 1)), (x + 1 < w).then(|| indirect(i + 1)));
        let gy = slope((y > 0).then(|| indirect(i - w)), (y + 1 < h).then(|| indirect(i + w)));
        [0, 1, 2].map(|c| {
            if here[c] > 0.0 {
                q[c] * (gx[c] * gx[c] + gy[c] * gy[c]) / (12.0 * here[c] * here[c])
            } else {
                0.0
            }
        })
    }

    /// Pixel `i`'s error, as [`Core::error_and_image`] describes it, from the sums of its camera samples `y` (empty
    /// when their spread is not taken).
    fn pixel_error(errors: &PointErrors, i: usize, y: &[[f32; 3]], position: [f64; 3]) -> PixelErrorF32 {
        Self::pixel_error_of(errors.noise.pixel(i), errors.bias.pixel(i), y, position)
    }

    /// [`Core::pixel_error`] from the pixel's errors of the noise series and of the bias series.
    fn pixel_error_of(
        noise: Option<PixelError>,
        bias: Option<PixelError>,
        y: &[[f32; 3]],
        position: [f64; 3],
    ) -> PixelErrorF32 {
        let mut e = PixelErrorF32::default();
        if let Some(pe) = noise {
            e.bias = pe.bias.map(|x| x as f32);
            e.variance = pe.variance.map(|x| x as f32);
            e.bias_variance = pe.bias_variance.map(|x| x as f32);
        }
        if let Some(pe) = bias {
            e.bias = pe.mean.map(|v| v as f32);
            e.bias_variance = pe.variance.map(|v| v as f32);
        }
        if !y.is_empty() {
            // Per channel, the samples' mean and then their squared deviations, each summed in sample order; the
            // three channels in one loop over the samples.
            let k = y.len() as f64;
            let mut mean = [0.0f64; 3];
            for s in y {
                for c in 0..3 {
                    mean[c] += f64::from(s[c]);
                }
            }
            mean = mean.map(|m| m / k);
            let mut ss = [0.0f64; 3];
            for s in y {
                for c in 0..3 {
                    ss[c] += (k * (f64::from(s[c]) - mean[c])).powi(2);
                }
            }
            for c in 0..3 {
                e.sampling_variance[c] = (ss[c] / (k * (k - 1.0))) as f32;
            }
        }
        for c in 0..3 {
            e.sampling_variance[c] += position[c] as f32;
            e.variance[c] += e.sampling_variance[c];
        }
        e
    }

    /// Camera samples per pixel whose spread the error estimate takes, or zero when it takes none (one sample per
    /// pixel, whose spread is unknown).
    fn spread_samples(&self) -> usize {
        let p = &self.points;
        let spp = p.spp as usize;
        if spp >= 2 && p.sample_direct.len() == p.direct.len() * spp {
            spp
        } else {
            0
        }
    }

    /// The error image of ppm, pppm and pm, and the image [`Core::image`]: the pass series' bias and noise, plus the
    /// spread of each pixel's fixed camera samples, sum_s (Y_s - mean Y)^2 / (S (S - 1)) over its S samples,
    /// Y_s = S times the sample's emission plus its points' w_j L_j (zero with one sample per pixel: the spread is
    /// then unknown). Each point's radiance is evaluated once, and every sum adds as a serial loop's would.
    fn error_and_image(
        &self,
        errors: &PointErrors,
        radiance: impl Fn(usize) -> [f64; 3] + Sync,
    ) -> Option<(ErrorImage, Image)> {
        let p = &self.points;
        if errors.noise.fitted_passes() < 3 {
            return None;
        }
        let spp = self.spread_samples();
        let (mut sums, mut samples, mut position_sums) = (Vec::new(), Vec::new(), Vec::new());
        self.pixel_sums(&radiance, spp, &mut sums, &mut samples, &mut position_sums);
        let position = |i: usize| self.position_variance(&sums, &position_sums, i);
        let mut e = ErrorImage::zero(p.width, p.height);
        e.noise_dof = errors.noise.noise_dof();
        if spp > 0 {
            e.sampling_dof = spp as f64 - 1.0;
        }
        let y = |i: usize| if spp > 0 { &samples[i * spp..(i + 1) * spp] } else { &[][..] };
        (
            e.bias.par_iter_mut(),
            e.variance.par_iter_mut(),
            e.bias_variance.par_iter_mut(),
            e.sampling_variance.par_iter_mut(),
        )
            .into_par_iter()
            .enumerate()
            .for_each(|(i, (b, v, bv, sv))| {
                let pe = Self::pixel_error(errors, i, y(i), position(i));
                (*b, *v, *bv, *sv) = (pe.bias, pe.variance, pe.bias_variance, pe.sampling_variance);
            });
        let image = Image { width: p.width, height: p.height, pixels: sums.iter().map(pixel_value).collect() };
        Some((e, image))
    }

    /// The estimated relMSE of the image, [`ErrorImage::relmse`] of [`Core::error_and_image`], without the error
    /// image's layers or the image: each pixel's error is reduced to its share of the relMSE as it is found, in
    /// buffers kept from pass to pass. The image's sums stay in them for [`Core::cached_image`].
    fn relmse(&self, errors: &PointErrors, radiance: impl Fn(usize) -> [f64; 3] + Sync) -> Option<f64> {
        let p = &self.points;
        if errors.noise.fitted_passes() < 3 {
            return None;
        }
        let spp = self.spread_samples();
        let mut guard = errors.relmse_scratch.lock().unwrap_or_else(|e| e.into_inner());
        let RelmseScratch { sums, samples, position_sums, share, fresh, current, shares_fresh } = &mut *guard;
        // The sums of the pass just added, when it summed them; otherwise they are summed here.
        if !std::mem::take(fresh) {
            self.pixel_sums(&radiance, spp, sums, samples, position_sums);
            *current = true;
            *shares_fresh = false;
        }
        // The pixels' shares, when the pass just added found them.
        if std::mem::take(shares_fresh) && share.len() == p.direct.len() {
            return Some(crate::error::relmse_of_pixels(share));
        }
        share.resize(p.direct.len(), 0.0);
        let sums = (&sums[..], &samples[..], &position_sums[..]);
        share.par_iter_mut().enumerate().for_each(|(i, e)| {
            *e = self.pixel_share(i, errors.noise.pixel(i), errors.bias.pixel(i), spp, sums);
        });
        Some(crate::error::relmse_of_pixels(share))
    }

    /// Pixel `i`'s share of the relMSE ([`crate::error::pixel_relmse`]) from its errors of the noise and bias
    /// series and the image's sums, camera-sample sums and position sums of [`Core::pixel_sums`].
    fn pixel_share(
        &self,
        i: usize,
        noise: Option<PixelError>,
        bias: Option<PixelError>,
        spp: usize,
        (sums, samples, position_sums): PixelSumsRef<'_>,
    ) -> f64 {
        let y = if spp > 0 { &samples[i * spp..(i + 1) * spp] } else { &[][..] };
        let pe = Self::pixel_error_of(noise, bias, y, self.position_variance(sums, position_sums, i));
        crate::error::pixel_relmse(pe.bias, pe.bias_variance, pe.variance, pixel_value(&sums[i]))
    }

    /// The image from the sums [`Core::add_pass_errors`] or [`Core::relmse`] kept, when they are those of the image
    /// now (the same as [`Core::image`]'s, which adds every pixel's points in the same order).
    fn cached_image(&self, errors: &PointErrors) -> Option<Image> {
        let p = &self.points;
        let guard = errors.relmse_scratch.lock().unwrap_or_else(|e| e.into_inner());
        (guard.current && guard.sums.len() == p.direct.len()).then(|| Image {
            width: p.width,
            height: p.height,
            pixels: guard.sums.iter().map(pixel_value).collect(),
        })
    }

    /// Frees the last pass's photons and the gather's copy of them, once no more passes will run.
    fn release_photons(&mut self) {
        self.tracer.release();
        self.gatherer.release();
    }

    fn finish_stats(&self, stats: &mut RenderStats) {
        stats.photons_emitted = self.n_emitted;
        stats.nonfinite_samples = self.nonfinite;
        stats.extra.insert("measurement_points".into(), (self.points.position.len() as u64).into());
        stats.extra.insert("camera_paths".into(), self.eye_paths.into());
        stats.extra.insert("photons_deposited".into(), self.deposited.into());
        stats.extra.insert("dropped_eye_branches".into(), self.dropped_branches.into());
        stats.extra.insert("photon_trace_seconds".into(), self.trace_seconds.into());
        stats.extra.insert("estimate_seconds".into(), self.estimate_seconds.into());
        if self.error_series_seconds > 0.0 {
            stats.extra.insert("error_series_seconds".into(), self.error_series_seconds.into());
        }
        if let Some(t) = self.preview_seconds {
            stats.extra.insert("preview_seconds".into(), t.into());
        }
    }
}

/// The image of `p`: per pixel, the directly seen emission plus the weighted radiance estimates `radiance(i)` of
/// its points.
fn points_image(p: &MeasurementPoints, radiance: impl Fn(usize) -> [f64; 3]) -> Image {
    let mut acc = vec![[0.0f64; 3]; p.direct.len()];
    for (a, d) in acc.iter_mut().zip(&p.direct) {
        *a = [d.r as f64, d.g as f64, d.b as f64];
    }
    for i in 0..p.position.len() {
        let l = radiance(i);
        let w = p.weight[i];
        let a = &mut acc[p.pixel[i] as usize];
        a[0] += w.r as f64 * l[0];
        a[1] += w.g as f64 * l[1];
        a[2] += w.b as f64 * l[2];
    }
    Image {
        width: p.width,
        height: p.height,
        pixels: acc.iter().map(|a| Rgb::new(a[0] as f32, a[1] as f32, a[2] as f32)).collect(),
    }
}

/// The photon pass of a preview ([`preview_image`]): a stream of random numbers that no pass of a render uses.
const PREVIEW_PASS: u64 = u64::MAX;

/// A preview of the scene from the first camera sample of every pixel (`first`, [`caustic_tracer::FirstSamples`])
/// and one photon pass of its own, the size of a time budget's first pass ([`crate::ramp_photons`]), gathered at
/// the density rule's pilot radii ([`PILOT_SCALE`] times the footprint rule's, or `--radius`), which hold enough of
/// those photons for a first look: L = Phi / (pi R^2 N) per point, the pixel the sum of its points' w L and of the
/// emission seen, times the samples per pixel (the points are one sample in `spp`).
/// It costs the photon pass, one gather of a point per pixel and branch, and its write, none of which the render
/// then uses: the points are traced once, for the preview and the render alike.
fn preview_image(
    scene: &Scene,
    first: &MeasurementPoints,
    options: &RenderOptions,
    s: &PhotonMappingSettings,
) -> Image {
    let photons = crate::ramp_photons(0, s.photons_per_pass.max(1));
    let settings =
        PhotonSettings { photons_per_pass: photons, max_depth: s.max_depth, rr_depth: 0, seed: options.seed };
    let mut tracer = PhotonTracer::default();
    let st = if options.transport == Transport::Spectral {
        tracer.trace_chunks_with::<Spectral>(scene, &settings, PREVIEW_PASS, to_photon)
    } else {
        tracer.trace_chunks_with::<Rgb>(scene, &settings, PREVIEW_PASS, to_photon)
    };
    let mut r2 = scaled_radii(scene, first, s);
    if s.radius.is_none() {
        r2.iter_mut().for_each(|r| *r *= PILOT_SCALE * PILOT_SCALE);
    }
    let n = first.position.len();
    let (mut m, mut phi) = (vec![0u32; n], vec![[0.0f64; 3]; n]);
    Gatherer::new().gather(&first.position, &first.normal, &r2, &first.f, tracer.chunks(), &mut m, &mut phi);
    let emitted = st.emitted.max(1) as f64;
    let radiance = |i: usize| {
        let k = if r2[i] > 0.0 && r2[i].is_finite() { 1.0 / (std::f64::consts::PI * r2[i] * emitted) } else { 0.0 };
        phi[i].map(|v| v * k)
    };
    let mut image = points_image(first, radiance);
    let spp = first.spp.max(1) as f32;
    image.pixels.iter_mut().for_each(|p| *p *= spp);
    image
}

/// The sums of one pixel that [`Core::add_point_sums`] adds a point to: its value, the sum of
/// [`Core::position_variance`] (when taken) and its camera samples' sums (empty when their spread is not taken).
struct PointSums<'s> {
    acc: &'s mut [f64; 3],
    position: Option<&'s mut [f64; 3]>,
    y: &'s mut [[f32; 3]],
}

/// One pixel's sums over its points of one pass's estimates, for the error estimate.
#[derive(Clone, Copy, Debug, Default)]
struct PixelPass {
    /// The pass's estimate, sum_j w_j l_j.
    x: [f64; 3],
    /// The pass's bias estimate, sum_j w_j b_j.
    beta: [f64; 3],
    /// Throughput-weighted sum of the points' squared radii, and the sum of the weights.
    r2w: f64,
    lw: f64,
}

impl PixelPass {
    /// The pixel's pass estimate and bias estimate, each with weight u = R^2 M (the photons its discs collect,
    /// to which both variances are inversely proportional).
    fn samples(&self, photons: f64) -> (PassSample, PassSample) {
        let r2 = if self.lw > 0.0 { self.r2w / self.lw } else { 0.0 };
        let u = r2 * photons;
        (PassSample { x: self.x, r2, u }, PassSample { x: self.beta, r2: 0.0, u })
    }
}

/// One pixel's error estimate, as [`ErrorImage`] stores it.
#[derive(Clone, Copy, Debug, Default)]
struct PixelErrorF32 {
    bias: [f32; 3],
    variance: [f32; 3],
    bias_variance: [f32; 3],
    sampling_variance: [f32; 3],
}

/// The buffers of [`Core::relmse`], kept from pass to pass: per pixel its value, per camera sample its
/// sum, and per pixel its share of the relMSE.
#[derive(Debug, Default)]
struct RelmseScratch {
    sums: Vec<[f64; 3]>,
    samples: Vec<[f32; 3]>,
    /// Per pixel, the sums of [`Core::add_point_sums`]'s `position` (empty unless [`Core::position_spread`]).
    position_sums: Vec<[f64; 3]>,
    share: Vec<f64>,
    /// Whether `sums` and `samples` are those of the image after the last pass, summed with its pass samples
    /// ([`Core::add_pass_errors`]) and not yet used by [`Core::relmse`].
    fresh: bool,
    /// Whether `sums` are those of the image now, for [`Core::cached_image`].
    current: bool,
    /// Whether `share` holds the pixels' shares of the relMSE after the last pass, found with its series
    /// ([`Core::add_pass_errors`]) and not yet used by [`Core::relmse`].
    shares_fresh: bool,
}

/// The image's sums, the camera samples' sums and the position sums of [`Core::pixel_sums`], read together.
type PixelSumsRef<'a> = (&'a [[f64; 3]], &'a [[f32; 3]], &'a [[f64; 3]]);

/// Pixels per parallel work item of the series' update in [`Core::add_pass_errors`].
const SERIES_CHUNK: usize = 4096;

/// A pixel's value from its f64 sum.
fn pixel_value(a: &[f64; 3]) -> Rgb {
    Rgb::new(a[0] as f32, a[1] as f32, a[2] as f32)
}

/// The bias of one point's pass estimate l = Phi / (pi R^2 M), to leading order R^2 / 8 times the Laplacian of the
/// radiance, estimated from the same photons: E[sum flux (d^2 - R^2 / 2)] = (pi R^6 / 48) M Laplacian, so
/// b = 6 / (pi R^4 M) (S2 - R^2 Phi / 2), S2 the moment of [`caustic_estimator::Gatherer::gather_moments`]
/// (Phi times the photons' mean squared distance from the point).
pub(crate) fn pass_bias(phi: [f64; 3], moment: [f64; 3], r2: f64, photons: u64) -> [f64; 3] {
    if r2.is_nan() || r2 <= 0.0 || photons == 0 {
        return [0.0; 3];
    }
    let k = 6.0 / (std::f64::consts::PI * r2 * r2 * photons as f64);
    [0, 1, 2].map(|c| k * (moment[c] - 0.5 * r2 * phi[c]))
}

/// The counters of [`Core`] a checkpoint keeps, and the number of points, to check against the points made again.
#[derive(Serialize, Deserialize)]
struct CoreState {
    points: u64,
    n_emitted: u64,
    nonfinite: u64,
    eye_nonfinite: u64,
    deposited: u64,
    dropped_branches: u64,
    trace_seconds: f64,
    estimate_seconds: f64,
    error_series_seconds: f64,
}

/// True when `s` holds `n` points in each of its arrays.
pub(crate) fn stats_fit(s: &ProgressiveStats, n: usize) -> bool {
    s.n.len() == n && s.r2.len() == n && s.tau.len() == n
}

/// The series of [`PointErrors`], as a checkpoint keeps them.
type SeriesState<'a> = Option<(Cow<'a, PassSeries>, Cow<'a, PassSeries>)>;

fn series_state(e: &Option<PointErrors>) -> SeriesState<'_> {
    e.as_ref().map(|e| (Cow::Borrowed(&e.noise), Cow::Borrowed(&e.bias)))
}

/// Puts the series of a checkpoint back into `e`, which must estimate the error exactly when the checkpoint did.
fn restore_series(e: &mut Option<PointErrors>, s: SeriesState<'_>) -> Result<(), String> {
    match (e, s) {
        (None, None) => Ok(()),
        (Some(e), Some((noise, bias))) if noise.len() == e.noise.len() && bias.len() == e.bias.len() => {
            (e.noise, e.bias) = (noise.into_owned(), bias.into_owned());
            Ok(())
        }
        _ => Err("the checkpoint's error estimate does not match this render's".into()),
    }
}

/// What ppm and pppm keep for the error estimate: per pixel the series of pass estimates, for the noise, and of
/// pass bias estimates, for the bias.
struct PointErrors {
    noise: PassSeries,
    bias: PassSeries,
    /// Per pixel, the sums of the pass being added, kept from pass to pass.
    pass: Vec<PixelPass>,
    /// Per point, this pass's moment sums (pppm, pm).
    moment: Vec<[f64; 3]>,
    relmse_scratch: std::sync::Mutex<RelmseScratch>,
}

impl PointErrors {
    fn new(points: &MeasurementPoints) -> Self {
        let pixels = points.direct.len();
        Self {
            noise: PassSeries::new(pixels, true),
            bias: PassSeries::new(pixels, false),
            pass: Vec::new(),
            moment: Vec::new(),
            relmse_scratch: std::sync::Mutex::new(RelmseScratch::default()),
        }
    }
}

/// Progressive photon mapping.
pub struct Ppm<'a> {
    core: Core<'a>,
    stats: ProgressiveStats,
    alpha: f64,
    /// Photons of a full pass.
    full_pass: u64,
    /// The square of `--radius-scale`, which the density rule applies too.
    scale2: f64,
    /// The footprint rule's squared radii, kept until the density rule has
    /// chosen the initial radii from the first pass.
    pilot: Option<Vec<f64>>,
    errors: Option<PointErrors>,
}

impl<'a> Ppm<'a> {
    /// The render, with the eye pass traced for `preview` where given ([`Core::new`]).
    pub fn new(
        scene: &'a Scene,
        options: &RenderOptions,
        s: &PhotonMappingSettings,
        preview: Option<&mut Preview<'_>>,
    ) -> Self {
        let (core, mut r2) = Core::new(scene, options, s, preview);
        let pilot = (s.radius.is_none() && s.radius_rule == RadiusRule::Density).then(|| r2.clone());
        if pilot.is_some() {
            r2.iter_mut().for_each(|r| *r *= PILOT_SCALE * PILOT_SCALE);
        }
        let stats = ProgressiveStats::from_radii(r2);
        let scale2 = s.radius_scale * s.radius_scale;
        let errors = options.error_estimate.then(|| PointErrors::new(&core.points));
        Self { core, stats, alpha: s.alpha, full_pass: s.photons_per_pass, scale2, pilot, errors }
    }

    /// The density rule: gathers the first pass's photons at the pilot radii,
    /// estimates the photon density per emitted photon at each point from
    /// the photons of its pixel and the 8 around it, rho = M / (A P_pass),
    /// and sets R^2 = K / (pi rho P_full), K =
    /// [`DENSITY_TARGET_PHOTONS`], clamped to [1/4, 2] times the footprint
    /// rule's radius ([1/4, 3] where the density around the point's pixel is
    /// smooth, [`smooth_pixels`]) and to [1e-5, 0.06] of the scene radius. A point whose
    /// window holds no photon keeps the footprint rule's radius: nothing
    /// says its density is low rather than zero beside something bright.
    /// Counting a pixel's neighbours makes the estimate hold about 36
    /// points' photons, so its noise is a few percent.
    fn choose_radii(&mut self, footprint_r2: &[f64], emitted: u64) {
        let c = &mut self.core;
        let n = c.points.position.len();
        let (w, h) = (c.points.width as usize, c.points.height as usize);
        // One point per pixel counts: the first of the pixel's points in their order. The window of 9 pixels still
        // holds hundreds of a pass's photons where a pass finds a few per point, and the pilot costs a gather of one
        // point per pixel instead of one of every point.
        let mut taken = vec![false; w * h];
        let pilots: Vec<usize> =
            (0..n).filter(|&i| !std::mem::replace(&mut taken[c.points.pixel[i] as usize], true)).collect();
        let centres: Vec<Vec3> = pilots.iter().map(|&i| c.points.position[i]).collect();
        let normals: Vec<Vec3> = pilots.iter().map(|&i| c.points.normal[i]).collect();
        let radii: Vec<f64> = pilots.iter().map(|&i| self.stats.r2[i]).collect();
        let mut m = vec![0u32; pilots.len()];
        c.gatherer.gather_counts(&centres, &normals, &radii, c.tracer.chunks(), &mut m);
        let mut count = vec![0.0f64; w * h];
        let mut area = vec![0.0f64; w * h];
        for (k, &i) in pilots.iter().enumerate() {
            let px = c.points.pixel[i] as usize;
            count[px] = f64::from(m[k]);
            area[px] = std::f64::consts::PI * radii[k];
        }
        // Every pixel's 3 x 3 window sums, once per pixel rather than once per point, in parallel; each sum adds in
        // the same order either way.
        let window = |v: &[f64], px: usize| {
            let (x, y) = (px % w, px / w);
            let mut sum = 0.0;
            for yy in y.saturating_sub(1)..(y + 2).min(h) {
                for xx in x.saturating_sub(1)..(x + 2).min(w) {
                    sum += v[yy * w + xx];
                }
            }
            sum
        };
        let windows: Vec<(f64, f64)> =
            (0..w * h).into_par_iter().map(|px| (window(&area, px), window(&count, px))).collect();
        let smooth = smooth_pixels(&windows, w, h);
        let full = self.full_pass.max(1) as f64;
        let emitted = emitted.max(1) as f64;
        let shrink2 = DENSITY_SHRINK * DENSITY_SHRINK;
        let sr = f64::from(c.scene.radius().max(1e-30));
        let lo = (RADIUS_MIN_FRACTION as f64 * sr).powi(2);
        let hi = (RADIUS_MAX_FRACTION as f64 * DENSITY_GROW_SMOOTH.max(DENSITY_GROW) * sr).powi(2);
        let scale2 = self.scale2;
        let pixel = &c.points.pixel;
        self.stats.r2.par_iter_mut().zip(footprint_r2.par_iter()).enumerate().for_each(|(i, (r2, &fp))| {
            let (a, found) = windows[pixel[i] as usize];
            *r2 = if a > 0.0 && fp > 0.0 && found > 0.0 {
                let density = found / (a * emitted);
                let r2 = scale2 * DENSITY_TARGET_PHOTONS / (std::f64::consts::PI * density * full);
                let grow = if smooth[pixel[i] as usize] { DENSITY_GROW_SMOOTH } else { DENSITY_GROW };
                r2.clamp(fp / shrink2, fp * grow * grow).clamp(lo.min(fp), hi.max(fp))
            } else {
                fp
            };
        });
    }
}

/// Per pixel of a `w` x `h` image, whether the pilot's density around it is smooth, from every pixel's 3 x 3 window
/// sums `(area, photons)`: a pixel is smooth when its window found photons and the density of every window centred
/// [`SMOOTH_STEP`] pixels apart within [`SMOOTH_REACH`] of it is within [`SMOOTH_TOLERANCE`] of its own, plus
/// [`SMOOTH_SIGMAS`] standard deviations of the difference (Poisson, from the two windows' counts; a window of no
/// photon counts as one, over at least the pixel's own area, so that it is not taken for exactly dark).
/// A window that holds no point (all sky) differs by the whole density, so a pixel that compares one is not smooth.
pub fn smooth_pixels(windows: &[(f64, f64)], w: usize, h: usize) -> Vec<bool> {
    let reach = SMOOTH_REACH as isize;
    (0..w * h)
        .into_par_iter()
        .map(|px| {
            let (a, m) = windows[px];
            if a <= 0.0 || m <= 0.0 {
                return false;
            }
            let d = m / a;
            let (x, y) = ((px % w) as isize, (px / w) as isize);
            let offsets = (-reach..=reach).step_by(SMOOTH_STEP);
            offsets.clone().all(|dy| {
                offsets.clone().all(|dx| {
                    let (xx, yy) = (x + dx, y + dy);
                    if xx < 0 || yy < 0 || xx as usize >= w || yy as usize >= h {
                        return true;
                    }
                    let (aq, mq) = windows[yy as usize * w + xx as usize];
                    let dq = if aq > 0.0 { mq / aq } else { 0.0 };
                    let sd = (m / (a * a) + mq.max(1.0) / (aq.max(a) * aq.max(a))).sqrt();
                    (dq - d).abs() <= SMOOTH_TOLERANCE * d + SMOOTH_SIGMAS * sd
                })
            })
        })
        .collect()
}

impl Progressive for Ppm<'_> {
    /// One refinement pass: trace photons, then for every point with M new
    /// photons of BRDF-weighted flux Phi within R apply N' = N + alpha M,
    /// R'^2 = R^2 (N + alpha M)/(N + M), tau' = (tau + Phi) R'^2/R^2.
    fn run_pass(&mut self, pass: u64) -> PassWork {
        let emitted = self.core.trace_pass(pass);
        let t0 = std::time::Instant::now();
        if let Some(footprint_r2) = self.pilot.take() {
            self.choose_radii(&footprint_r2, emitted);
        }
        let c = &mut self.core;
        let f = &c.points.f;
        match &mut self.errors {
            None => c.gatherer.accumulate_pass(
                &c.points.position,
                &c.points.normal,
                f,
                &mut self.stats,
                c.tracer.chunks(),
                self.alpha,
            ),
            Some(e) => {
                c.gatherer.accumulate_pass_moments(
                    &c.points.position,
                    &c.points.normal,
                    f,
                    &mut self.stats,
                    c.tracer.chunks(),
                    self.alpha,
                );
                // This pass's estimate at each point, l = Phi / (pi R^2 M), at the radius it gathered with, and
                // its bias; ppm's estimate is the photon-weighted mean of these (caustic_estimator's `error`).
                // A pass of a time budget's ramp, or one trimmed to the time left, is counted without being
                // fitted: fitted beside the full passes it biased the fit (the pixel's mean radius follows its
                // points' radii poorly while some of them still find no photon in a small pass), so its noise is
                // taken from the model.
                let t1 = std::time::Instant::now();
                let (r2, phi, moment) = c.gatherer.last_pass();
                let full = emitted == self.full_pass;
                let (stats, n_emitted) = (&self.stats, c.n_emitted);
                let radiance = |j: usize| stats.radiance(j, n_emitted);
                c.add_pass_errors(e, phi, moment, |j| r2[j], emitted, emitted as f64, full, Some(&radiance));
                c.error_series_seconds += t1.elapsed().as_secs_f64();
            }
        }
        c.estimate_seconds += t0.elapsed().as_secs_f64();
        PassWork { paths: 0, photons: emitted }
    }

    /// L = tau / (pi R^2 N_emitted) per point, plus the direct emission.
    fn image(&self) -> Image {
        let cached = self.errors.as_ref().and_then(|e| self.core.cached_image(e));
        cached.unwrap_or_else(|| self.core.image(|i| self.stats.radiance(i, self.core.n_emitted)))
    }

    fn finish(&mut self) {
        self.core.release_photons();
    }

    fn finish_stats(&self, stats: &mut RenderStats) {
        self.core.finish_stats(stats);
        stats.paths_traced = self.core.eye_paths;
        let count = self.stats.r2.len();
        if count > 0 {
            let mean = self.stats.r2.iter().map(|r2| r2.sqrt()).sum::<f64>() / count as f64;
            stats.extra.insert("mean_radius".into(), mean.into());
            let n_mean = self.stats.n.iter().sum::<f64>() / count as f64;
            stats.extra.insert("mean_photon_count".into(), n_mean.into());
        }
    }

    fn rate_unit(&self) -> &'static str {
        "photons/s"
    }

    fn sized_passes(&self) -> Option<u64> {
        Some(self.full_pass)
    }

    fn set_pass_photons(&mut self, photons: u64) {
        self.core.photon_settings.photons_per_pass = photons;
    }

    fn error_estimate(&self) -> Option<ErrorImage> {
        self.error_estimate_with_image().map(|(e, _)| e)
    }

    fn error_estimate_with_image(&self) -> Option<(ErrorImage, Image)> {
        let e = self.errors.as_ref()?;
        self.core.error_and_image(e, |i| self.stats.radiance(i, self.core.n_emitted))
    }

    fn estimated_relmse(&self) -> Option<f64> {
        let e = self.errors.as_ref()?;
        self.core.relmse(e, |i| self.stats.radiance(i, self.core.n_emitted))
    }

    fn save_state(&self, out: &mut dyn std::io::Write) -> Result<(), postcard::Error> {
        let state = PpmState {
            core: self.core.state(),
            stats: Cow::Borrowed(&self.stats),
            radii_chosen: self.pilot.is_none(),
            errors: series_state(&self.errors),
        };
        checkpoint::encode(out, &state)
    }

    fn restore_state(&mut self, state: &[u8]) -> Result<(), String> {
        let s: PpmState = checkpoint::decode(state)?;
        self.core.restore(&s.core)?;
        if !stats_fit(&s.stats, self.core.points.position.len()) {
            return Err("the checkpoint's statistics do not match this render's points".into());
        }
        restore_series(&mut self.errors, s.errors)?;
        self.stats = s.stats.into_owned();
        if s.radii_chosen {
            self.pilot = None;
        }
        Ok(())
    }
}

/// What ppm carries from pass to pass besides its points.
#[derive(Serialize, Deserialize)]
struct PpmState<'a> {
    core: CoreState,
    stats: Cow<'a, ProgressiveStats>,
    /// The density rule has chosen the initial radii (or was not asked to).
    radii_chosen: bool,
    errors: SeriesState<'a>,
}

/// Probabilistic progressive photon mapping.
pub struct Pppm<'a> {
    core: Core<'a>,
    /// The radius of the first pass (global: the median of the automatic radii).
    r0_2: f64,
    alpha: f64,
    /// Sum over passes of each point's per-pass radiance estimate, exact, so that slices of passes merge to the
    /// same bits.
    sum: Vec<[ExactSum; 3]>,
    pass_stats: ProgressiveStats,
    m: Vec<u32>,
    phi: Vec<[f64; 3]>,
    passes: u64,
    errors: Option<PointErrors>,
}

impl<'a> Pppm<'a> {
    /// The render, with the eye pass traced for `preview` where given ([`Core::new`]).
    pub fn new(
        scene: &'a Scene,
        options: &RenderOptions,
        s: &PhotonMappingSettings,
        preview: Option<&mut Preview<'_>>,
    ) -> Self {
        let (core, mut radii) = Core::new(scene, options, s, preview);
        let errors = options.error_estimate.then(|| PointErrors::new(&core.points));
        let r0_2 = if radii.is_empty() {
            1.0
        } else {
            let mid = radii.len() / 2;
            *radii.select_nth_unstable_by(mid, f64::total_cmp).1
        };
        let n = core.points.position.len();
        Self {
            core,
            r0_2,
            alpha: s.alpha,
            sum: vec![[ExactSum::default(); 3]; n],
            pass_stats: ProgressiveStats::new(r0_2, n),
            m: vec![0; n],
            phi: vec![[0.0; 3]; n],
            passes: 0,
            errors,
        }
    }
}

impl Progressive for Pppm<'_> {
    /// Pass i (from 1) is an independent photon-mapping estimate with the
    /// global radius r_i^2 = r_1^2 prod_{k<i} (k + alpha)/(k + 1):
    /// L_i = Phi / (pi r_i^2 N_pass). Any set of passes can be averaged.
    fn run_pass(&mut self, pass: u64) -> PassWork {
        let emitted = self.core.trace_pass(pass);
        let r2 = pppm_radius2(self.r0_2, pass + 1, self.alpha);
        self.pass_stats.r2.iter_mut().for_each(|x| *x = r2);
        let c = &mut self.core;
        let f = &c.points.f;
        let (centres, normals, r2s) = (&c.points.position, &c.points.normal, &self.pass_stats.r2);
        match &mut self.errors {
            None => c.gatherer.gather(centres, normals, r2s, f, c.tracer.chunks(), &mut self.m, &mut self.phi),
            Some(e) => {
                e.moment.resize(centres.len(), [0.0; 3]);
                let chunks = c.tracer.chunks();
                c.gatherer.gather_moments(centres, normals, r2s, f, chunks, &mut self.m, &mut self.phi, &mut e.moment);
            }
        }
        for (s, phi) in self.sum.iter_mut().zip(&self.phi) {
            let l = pppm_pass_radiance(*phi, r2, emitted);
            for c in 0..3 {
                s[c].add(l[c]);
            }
        }
        if let Some(e) = &mut self.errors {
            // The image is the plain mean of the pass images: every pass weighs 1.
            let moment = std::mem::take(&mut e.moment);
            // The image after this pass, which the pass count below reaches.
            let (sum, inv) = (&self.sum, 1.0 / (self.passes + 1) as f64);
            let radiance = |j: usize| sum[j].map(|v| v.value() * inv);
            c.add_pass_errors(e, &self.phi, &moment, |_| r2, emitted, 1.0, true, Some(&radiance));
            e.moment = moment;
        }
        self.passes += 1;
        PassWork { paths: 0, photons: emitted }
    }

    fn finish(&mut self) {
        self.core.release_photons();
    }

    fn image(&self) -> Image {
        let inv = if self.passes > 0 { 1.0 / self.passes as f64 } else { 0.0 };
        let cached = self.errors.as_ref().and_then(|e| self.core.cached_image(e));
        cached.unwrap_or_else(|| self.core.image(|i| self.sum[i].map(|v| v.value() * inv)))
    }

    fn error_estimate(&self) -> Option<ErrorImage> {
        self.error_estimate_with_image().map(|(e, _)| e)
    }

    fn error_estimate_with_image(&self) -> Option<(ErrorImage, Image)> {
        let e = self.errors.as_ref()?;
        let inv = if self.passes > 0 { 1.0 / self.passes as f64 } else { 0.0 };
        self.core.error_and_image(e, |i| self.sum[i].map(|v| v.value() * inv))
    }

    fn estimated_relmse(&self) -> Option<f64> {
        let e = self.errors.as_ref()?;
        let inv = if self.passes > 0 { 1.0 / self.passes as f64 } else { 0.0 };
        self.core.relmse(e, |i| self.sum[i].map(|v| v.value() * inv))
    }

    fn finish_stats(&self, stats: &mut RenderStats) {
        self.core.finish_stats(stats);
        stats.paths_traced = self.core.eye_paths;
        stats.extra.insert("radius".into(), pppm_radius2(self.r0_2, self.passes.max(1), self.alpha).sqrt().into());
        stats.extra.insert("initial_radius".into(), self.r0_2.sqrt().into());
    }

    fn rate_unit(&self) -> &'static str {
        "photons/s"
    }

    fn save_state(&self, out: &mut dyn std::io::Write) -> Result<(), postcard::Error> {
        let state = PppmState {
            core: self.core.state(),
            sum: Cow::Borrowed(&self.sum),
            passes: self.passes,
            errors: series_state(&self.errors),
        };
        checkpoint::encode(out, &state)
    }

    fn restore_state(&mut self, state: &[u8]) -> Result<(), String> {
        let s: PppmState = checkpoint::decode(state)?;
        self.core.restore(&s.core)?;
        if s.sum.len() != self.sum.len() {
            return Err("the checkpoint's sums do not match this render's points".into());
        }
        restore_series(&mut self.errors, s.errors)?;
        self.sum = s.sum.into_owned();
        self.passes = s.passes;
        Ok(())
    }
}

impl CoreState {
    /// The counters of slices of one render merged: their passes' counts added, the eye pass, which every slice
    /// traced alike, counted once.
    fn merge(&mut self, other: &CoreState) -> Result<(), String> {
        if other.points != self.points || other.eye_nonfinite != self.eye_nonfinite {
            return Err("the slices' measurement points differ".into());
        }
        self.n_emitted += other.n_emitted;
        self.nonfinite += other.nonfinite - other.eye_nonfinite.min(other.nonfinite);
        self.deposited += other.deposited;
        self.trace_seconds += other.trace_seconds;
        self.estimate_seconds += other.estimate_seconds;
        self.error_series_seconds += other.error_series_seconds;
        Ok(())
    }
}

/// The states of pppm slices of one render (disjoint sets of passes) merged into the state of one render of all
/// their passes; the sums are exact, so it is the same bits whatever the slices.
pub(crate) fn merge_pppm_states(states: &[&[u8]], out: &mut dyn std::io::Write) -> Result<(), String> {
    let mut merged: Option<PppmState> = None;
    for state in states {
        let s: PppmState = checkpoint::decode(state)?;
        if s.errors.is_some() {
            return Err(SLICES_WITH_ERRORS.into());
        }
        let Some(m) = merged.as_mut() else {
            merged = Some(s);
            continue;
        };
        m.core.merge(&s.core)?;
        if s.sum.len() != m.sum.len() {
            return Err("the slices' measurement points differ".into());
        }
        crate::film::merge_sums(m.sum.to_mut(), &s.sum);
        m.passes += s.passes;
    }
    let merged = merged.ok_or("nothing to merge")?;
    checkpoint::encode(out, &merged).map_err(|e| e.to_string())
}

/// Why slices with an error estimate do not merge.
pub(crate) const SLICES_WITH_ERRORS: &str =
    "the slices estimated their error, and the estimate's per-pixel series do not add up across slices: render them without --error-output and --target-error";

/// What pppm carries from pass to pass: the sums of its pass estimates.
#[derive(Serialize, Deserialize)]
struct PppmState<'a> {
    core: CoreState,
    sum: Cow<'a, [[ExactSum; 3]]>,
    passes: u64,
    errors: SeriesState<'a>,
}

/// Standard photon mapping with a memory-capped photon map.
pub struct Pm<'a> {
    core: Core<'a>,
    map: Vec<Photon>,
    total_photons: u64,
    max_photons_stored: usize,
    radius_stats: ProgressiveStats,
    tau: Vec<[f64; 3]>,
    truncated: bool,
    gathered: bool,
    /// Where each traced batch ends in the map, and the photons it emitted.
    batches: Vec<(usize, u64)>,
    errors: Option<PointErrors>,
}

impl<'a> Pm<'a> {
    pub fn new(scene: &'a Scene, options: &RenderOptions, s: &PhotonMappingSettings) -> Self {
        let (core, radii) = Core::new(scene, options, s, None);
        let errors = options.error_estimate.then(|| PointErrors::new(&core.points));
        let max_photons_stored = (s.max_photon_memory / std::mem::size_of::<Photon>() as u64) as usize;
        // One fixed radius per point: the automatic initial radius shrunk
        // as PPM's would be after the same number of photons, so that pm
        // and ppm compare at the same bandwidth.
        let passes_equiv = (s.pm_photons as f64 / s.photons_per_pass.max(1) as f64).max(1.0);
        let shrink = passes_equiv.powf(s.alpha - 1.0);
        let r2: Vec<f64> = radii.iter().map(|r| r * shrink).collect();
        let n = r2.len();
        Self {
            core,
            map: Vec::new(),
            total_photons: s.pm_photons,
            max_photons_stored,
            radius_stats: ProgressiveStats::from_radii(r2),
            tau: vec![[0.0; 3]; n],
            truncated: false,
            gathered: false,
            batches: Vec::new(),
            errors,
        }
    }
}

impl Pm<'_> {
    /// Point `i`'s radiance once the map is gathered, tau / (pi r^2 N_emitted).
    fn radiance(&self, i: usize) -> [f64; 3] {
        let k = 1.0 / (std::f64::consts::PI * self.radius_stats.r2[i] * self.core.n_emitted.max(1) as f64);
        self.tau[i].map(|t| t * k)
    }

    /// The single gather of standard photon mapping:
    /// tau_i = sum over the map's photons within r_i of f Phi.
    fn gather(&mut self) {
        let c = &mut self.core;
        let f = &c.points.f;
        let n = c.points.position.len();
        let mut m = vec![0u32; n];
        let mut phi = vec![[0.0f64; 3]; n];
        let r2 = &self.radius_stats.r2;
        // Gather in slices of the map so that the sorted copy stays bounded by one slice, not by the whole map;
        // with the error estimate, one slice per traced batch, each an estimate of its own at the same radius.
        let slices: Vec<(usize, usize, u64)> = match &self.errors {
            None => (0..self.map.len()).step_by(1 << 22).map(|a| (a, (a + (1 << 22)).min(self.map.len()), 0)).collect(),
            Some(_) => {
                let mut start = 0;
                self.batches
                    .iter()
                    .map(|&(end, emitted)| {
                        let s = (start, end, emitted);
                        start = end;
                        s
                    })
                    .collect()
            }
        };
        for (a, b, emitted) in slices {
            let slice = &self.map[a..b];
            match &mut self.errors {
                None => c.gatherer.gather(
                    &c.points.position,
                    &c.points.normal,
                    r2,
                    f,
                    std::slice::from_ref(&slice),
                    &mut m,
                    &mut phi,
                ),
                Some(e) => {
                    e.moment.resize(n, [0.0; 3]);
                    let (centres, normals) = (&c.points.position, &c.points.normal);
                    let photons = std::slice::from_ref(&slice);
                    c.gatherer.gather_moments(centres, normals, r2, f, photons, &mut m, &mut phi, &mut e.moment);
                    // The batch's estimate and bias at every point, at the fixed radius: pm's estimate is their
                    // photon-weighted mean, as ppm's is of its passes'.
                    let moment = std::mem::take(&mut e.moment);
                    c.add_pass_errors(e, &phi, &moment, |j| r2[j], emitted, emitted as f64, true, None);
                    e.moment = moment;
                }
            }
            for (t, p) in self.tau.iter_mut().zip(&phi) {
                t[0] += p[0];
                t[1] += p[1];
                t[2] += p[2];
            }
        }
        self.gathered = true;
    }
}

impl Progressive for Pm<'_> {
    /// Pass k traces one batch of photons into the map; when the total is
    /// reached or the map is full, the same pass gathers once:
    /// L = sum f Phi / (pi r^2 N_emitted).
    fn run_pass(&mut self, pass: u64) -> PassWork {
        if self.gathered {
            return PassWork::default();
        }
        let emitted = self.core.trace_pass(pass);
        let mut work = PassWork { paths: 0, photons: emitted };
        let deposits: usize = self.core.photons().iter().map(Vec::len).sum();
        if self.map.len() + deposits > self.max_photons_stored {
            // The batch that would overflow the map is discarded whole, so
            // the map holds exactly the photons of the batches kept.
            self.truncated = true;
            self.core.n_emitted -= emitted;
            work.photons = 0;
        } else {
            for chunk in self.core.photons() {
                self.map.extend_from_slice(chunk);
            }
            self.batches.push((self.map.len(), emitted));
        }
        if self.truncated || self.core.n_emitted >= self.total_photons {
            self.gather();
        }
        work
    }

    fn finish(&mut self) {
        if !self.gathered {
            self.gather();
        }
    }

    fn image(&self) -> Image {
        let n_e = self.core.n_emitted.max(1) as f64;
        self.core.image(|i| {
            let r2 = self.radius_stats.r2[i];
            let t = self.tau[i];
            let k = 1.0 / (std::f64::consts::PI * r2 * n_e);
            if self.gathered {
                [t[0] * k, t[1] * k, t[2] * k]
            } else {
                [0.0; 3]
            }
        })
    }

    fn finish_stats(&self, stats: &mut RenderStats) {
        self.core.finish_stats(stats);
        stats.paths_traced = self.core.eye_paths;
        stats.extra.insert("photon_map_photons".into(), (self.map.len() as u64).into());
        stats.extra.insert("photon_map_bytes".into(), ((self.map.len() * std::mem::size_of::<Photon>()) as u64).into());
        stats.extra.insert("photon_map_truncated_by_memory".into(), self.truncated.into());
    }

    fn rate_unit(&self) -> &'static str {
        "photons/s"
    }

    fn done(&self) -> bool {
        self.gathered
    }

    /// Once the map is gathered: the spread of its batches' estimates at the fixed radius, and their bias.
    fn error_estimate(&self) -> Option<ErrorImage> {
        self.error_estimate_with_image().map(|(e, _)| e)
    }

    fn error_estimate_with_image(&self) -> Option<(ErrorImage, Image)> {
        let e = self.errors.as_ref().filter(|_| self.gathered)?;
        self.core.error_and_image(e, |i| self.radiance(i))
    }

    fn estimated_relmse(&self) -> Option<f64> {
        let e = self.errors.as_ref().filter(|_| self.gathered)?;
        self.core.relmse(e, |i| self.radiance(i))
    }

    fn save_state(&self, out: &mut dyn std::io::Write) -> Result<(), postcard::Error> {
        let state = PmState {
            core: self.core.state(),
            map: Cow::Borrowed(&self.map),
            batches: Cow::Borrowed(&self.batches),
            tau: Cow::Borrowed(&self.tau),
            truncated: self.truncated,
            gathered: self.gathered,
            errors: series_state(&self.errors),
        };
        checkpoint::encode(out, &state)
    }

    fn restore_state(&mut self, state: &[u8]) -> Result<(), String> {
        let s: PmState = checkpoint::decode(state)?;
        self.core.restore(&s.core)?;
        let batches_fit = s.batches.iter().all(|b| b.0 <= s.map.len());
        if s.tau.len() != self.tau.len() || !batches_fit {
            return Err("the checkpoint's photon map does not match this render's points".into());
        }
        restore_series(&mut self.errors, s.errors)?;
        self.map = s.map.into_owned();
        self.batches = s.batches.into_owned();
        self.tau = s.tau.into_owned();
        (self.truncated, self.gathered) = (s.truncated, s.gathered);
        Ok(())
    }
}

/// What pm carries from pass to pass: its photon map, and once gathered, the gathered flux.
#[derive(Serialize, Deserialize)]
struct PmState<'a> {
    core: CoreState,
    map: Cow<'a, [Photon]>,
    batches: Cow<'a, [(usize, u64)]>,
    tau: Cow<'a, [[f64; 3]]>,
    truncated: bool,
    gathered: bool,
    errors: SeriesState<'a>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The smooth pixels of a `w` x `h` image whose every window has area 1 and the photons `count(x, y)`.
    fn smooth_of(w: usize, h: usize, count: impl Fn(usize, usize) -> f64) -> Vec<bool> {
        let windows: Vec<(f64, f64)> = (0..w * h).map(|px| (1.0, count(px % w, px / w))).collect();
        smooth_pixels(&windows, w, h)
    }

    #[test]
    fn a_uniform_density_is_smooth_everywhere() {
        assert!(smooth_of(32, 24, |_, _| 1000.0).iter().all(|&s| s));
    }

    #[test]
    fn only_pixels_farther_than_the_reach_from_an_edge_of_light_are_smooth() {
        // Densities 1000 and 2000 either side of x = 16: the difference, 1000, is far above 20% of 1000 plus two
        // standard deviations (2 sqrt(3000), about 110), so a pixel is smooth exactly when every window it compares
        // is on its own side: x + 4 < 16 or x - 4 >= 16.
        let (w, h) = (32, 16);
        let smooth = smooth_of(w, h, |x, _| if x < 16 { 1000.0 } else { 2000.0 });
        for px in 0..w * h {
            let x = px % w;
            let expected = x + SMOOTH_REACH < 16 || x >= 16 + SMOOTH_REACH;
            assert_eq!(smooth[px], expected, "pixel ({x}, {})", px / w);
        }
    }

    #[test]
    fn the_noise_of_a_few_photons_is_not_taken_for_an_edge_but_the_same_ratio_of_many_is() {
        // Windows alternating between 14 and 26 photons (a mean of 20, each about 1.3 standard deviations of a count
        // of 20 from it) differ by 12, inside 20% of 14 plus 2 sqrt(14 + 26) = 15.4: smooth. The same ratio at a
        // hundred times the photons, 1400 and 2600, differs by 1200, far outside 280 + 2 sqrt(4000) = 406.
        let few = smooth_of(16, 16, |x, y| if (x / 2 + y / 2) % 2 == 0 { 14.0 } else { 26.0 });
        assert!(few.iter().all(|&s| s));
        let many = smooth_of(16, 16, |x, y| if (x / 2 + y / 2) % 2 == 0 { 1400.0 } else { 2600.0 });
        assert!(many.iter().all(|&s| !s));
    }

    #[test]
    fn a_pixel_without_photons_or_beside_an_empty_window_is_not_smooth() {
        // Row 0's windows hold no point (the sky): rows 0, 2 and 4 compare them (offsets -4, -2, 0, 2 and 4), the
        // others do not.
        let (w, h) = (12, 12);
        let windows: Vec<(f64, f64)> =
            (0..w * h).map(|px| if px / w == 0 { (0.0, 0.0) } else { (1.0, 500.0) }).collect();
        let smooth = smooth_pixels(&windows, w, h);
        for px in 0..w * h {
            let y = px / w;
            let compares_row_0 = y <= SMOOTH_REACH && y % SMOOTH_STEP == 0;
            assert_eq!(smooth[px], !compares_row_0, "pixel ({}, {y})", px % w);
        }
        // A window that found no photon says nothing of the density there.
        let dark = smooth_of(8, 8, |_, _| 0.0);
        assert!(dark.iter().all(|&s| !s));
    }
}
