//! Stochastic progressive photon mapping (Hachisuka and Jensen 2009).
//!
//! The statistics N, R and tau belong to pixels, not to measurement points:
//! every pass traces a new camera path per pixel (new position in the
//! pixel, new lens point, a new random choice at every mirror, glass or
//! glossy surface) to a visible point on a diffuse surface, gathers that
//! pass's photons there and folds them into the pixel's statistics:
//!
//! ```text
//! N'   = N + alpha M
//! R'^2 = R^2 (N + alpha M) / (N + M)
//! tau' = (tau + Phi) R'^2 / R^2,    Phi = sum over the M photons of beta f flux
//! ```
//!
//! where `beta` is this pass's camera throughput to the visible point. The
//! pixel then converges to its average radiance over the pixel area, the
//! lens and the glossy lobes, which a fixed set of measurement points (ppm)
//! cannot. Emission seen by the camera paths is averaged over the passes:
//! `L = L_direct / passes + tau / (pi R^2 N_emitted)`.

use crate::{
    initial_radius2, ErrorImage, Image, PassWork, PhotonMappingSettings, Progressive, RenderOptions, RenderStats,
    Transport,
};
use caustic_estimator::{Gatherer, PassSample, PassSeries, Photon, ProgressiveStats};
use caustic_math::Rgb;
use caustic_scene::Scene;
use caustic_tracer::{
    trace_visible_points, trace_visible_points_with, PhotonHit, PhotonSettings, PhotonTracer, Spectral, VisiblePoints,
    VisibleSettings,
};
use std::borrow::Cow;

fn to_photon(h: &PhotonHit) -> Photon {
    Photon { p: h.p, n: h.n, flux: h.flux.to_array() }
}

/// Stochastic progressive photon mapping.
pub struct Sppm<'a> {
    scene: &'a Scene,
    visible_settings: VisibleSettings,
    photon_settings: PhotonSettings,
    /// Set once from the resolved transport; each pass picks the
    /// monomorphised tracers by it, so no path ever tests it.
    spectral: bool,
    visible: VisiblePoints,
    tracer: PhotonTracer<Photon>,
    photons: Vec<Photon>,
    gatherer: Gatherer,
    /// Per pixel N, R^2, tau, persisting across passes.
    stats: ProgressiveStats,
    /// Per pixel, this pass's gather radius: the pixel's R^2 when it has a
    /// visible point, 0 (never gathers) otherwise.
    pass_r2: ProgressiveStats,
    m: Vec<u32>,
    phi: Vec<[f64; 3]>,
    /// Per pixel, the sum over passes of the emission its paths saw.
    direct: Vec<[f64; 3]>,
    alpha: f64,
    radius: Option<f64>,
    /// The square of `--radius-scale` for the automatic radius, 1 with `radius`.
    radius_scale2: f64,
    passes: u64,
    n_emitted: u64,
    camera_paths: u64,
    deposited: u64,
    nonfinite: u64,
    /// For the error estimate, per pixel: the series of pass estimates x_k = direct_k + Phi_k / (pi R_k^2 M_k),
    /// whose spread is the pixel's noise, and the series of the passes' bias estimates.
    /// The third member is this pass's moment sums per pixel.
    errors: Option<(PassSeries, PassSeries, Vec<[f64; 3]>)>,
}

impl<'a> Sppm<'a> {
    pub fn new(scene: &'a Scene, options: &RenderOptions, s: &PhotonMappingSettings) -> Self {
        let n = (scene.camera.width * scene.camera.height) as usize;
        Self {
            scene,
            visible_settings: VisibleSettings { max_depth: s.max_depth, rr_depth: 3, seed: options.seed },
            photon_settings: PhotonSettings {
                photons_per_pass: s.photons_per_pass,
                max_depth: s.max_depth,
                rr_depth: 0,
                seed: options.seed,
            },
            spectral: options.transport == Transport::Spectral,
            visible: VisiblePoints::default(),
            tracer: PhotonTracer::default(),
            photons: Vec::new(),
            gatherer: Gatherer::new(),
            stats: ProgressiveStats::new(0.0, n),
            pass_r2: ProgressiveStats::new(0.0, n),
            m: vec![0; n],
            phi: vec![[0.0; 3]; n],
            direct: vec![[0.0; 3]; n],
            alpha: s.alpha,
            radius: s.radius,
            radius_scale2: if s.radius.is_some() { 1.0 } else { s.radius_scale * s.radius_scale },
            passes: 0,
            n_emitted: 0,
            camera_paths: 0,
            deposited: 0,
            nonfinite: 0,
            errors: options.error_estimate.then(|| (PassSeries::new(n, false), PassSeries::new(n, false), Vec::new())),
        }
    }

    /// Sets this pass's radius of every pixel. A pixel that has gathered no
    /// photon yet (N = 0, so tau = 0 too) takes the initial radius at its
    /// current visible point, since nothing depends on the old one.
    fn set_pass_radii(&mut self) {
        let sr = self.scene.radius();
        let v = &self.visible;
        for i in 0..v.has_point.len() {
            if !v.has_point[i] {
                self.pass_r2.r2[i] = 0.0;
                continue;
            }
            if self.stats.n[i] == 0.0 {
                self.stats.r2[i] = initial_radius2(sr, v.footprint[i], self.radius) * self.radius_scale2;
            }
            self.pass_r2.r2[i] = self.stats.r2[i];
        }
    }
}

impl Progressive for Sppm<'_> {
    /// One pass: new visible points, new photons, the gather of the photons
    /// at this pass's points, and the per-pixel update of N, R, tau.
    fn run_pass(&mut self, pass: u64) -> PassWork {
        let vs = if self.spectral {
            trace_visible_points_with::<Spectral>(self.scene, &self.visible_settings, pass, &mut self.visible)
        } else {
            trace_visible_points(self.scene, &self.visible_settings, pass, &mut self.visible)
        };
        self.camera_paths += vs.camera_paths;
        self.nonfinite += vs.nonfinite;
        for (d, l) in self.direct.iter_mut().zip(&self.visible.direct) {
            d[0] += l.r as f64;
            d[1] += l.g as f64;
            d[2] += l.b as f64;
        }
        self.set_pass_radii();
        let st = if self.spectral {
            self.tracer.trace_with::<Spectral>(self.scene, &self.photon_settings, pass, &mut self.photons, to_photon)
        } else {
            self.tracer.trace(self.scene, &self.photon_settings, pass, &mut self.photons, to_photon)
        };
        self.n_emitted += st.emitted;
        self.deposited += st.deposited;
        self.nonfinite += st.nonfinite;
        let v = &self.visible;
        let wf = &v.weight_f;
        let photons = std::slice::from_ref(&self.photons);
        match self.errors.as_mut().map(|e| &mut e.2) {
            None => {
                self.gatherer.gather(&v.position, &v.normal, &self.pass_r2.r2, wf, photons, &mut self.m, &mut self.phi)
            }
            Some(moment) => {
                moment.resize(v.position.len(), [0.0; 3]);
                let r2 = &self.pass_r2.r2;
                self.gatherer.gather_moments(
                    &v.position,
                    &v.normal,
                    r2,
                    wf,
                    photons,
                    &mut self.m,
                    &mut self.phi,
                    moment,
                );
            }
        }
        if let Some((noise, bias, moment)) = &mut self.errors {
            // sppm's pixel is the mean of these pass estimates (its passes have equal photons), each from a new
            // camera sample, so the series' spread holds the pixel's sampling too; passes weigh alike (u = 1).
            let (v, phi, pass_r2) = (&self.visible, &self.phi, &self.pass_r2.r2);
            let k = 1.0 / (std::f64::consts::PI * st.emitted.max(1) as f64);
            noise.add_pass(1.0, |i| {
                let d = v.direct[i];
                let mut x = [d.r as f64, d.g as f64, d.b as f64];
                if pass_r2[i] > 0.0 {
                    for c in 0..3 {
                        x[c] += phi[i][c] * k / pass_r2[i];
                    }
                }
                PassSample { x, r2: 0.0, u: 1.0 }
            });
            // A pass without a visible point adds no bias; its zero counts in the mean like its estimate does.
            bias.add_pass(1.0, |i| PassSample {
                x: crate::photon_mapping::pass_bias(phi[i], moment[i], pass_r2[i], st.emitted),
                r2: 0.0,
                u: 1.0,
            });
        }
        // Pixels without a visible point gathered M = 0, which leaves their
        // statistics alone.
        self.stats.update_all(&self.m, &self.phi, self.alpha);
        self.passes += 1;
        PassWork { paths: vs.camera_paths, photons: st.emitted }
    }

    /// L = L_direct / passes + tau / (pi R^2 N_emitted) per pixel.
    fn image(&self) -> Image {
        let (w, h) = (self.scene.camera.width, self.scene.camera.height);
        let inv = if self.passes > 0 { 1.0 / self.passes as f64 } else { 0.0 };
        let pixels = (0..(w * h) as usize)
            .map(|i| {
                let l = if self.stats.n[i] > 0.0 { self.stats.radiance(i, self.n_emitted) } else { [0.0; 3] };
                let d = self.direct[i];
                Rgb::new((d[0] * inv + l[0]) as f32, (d[1] * inv + l[1]) as f32, (d[2] * inv + l[2]) as f32)
            })
            .collect();
        Image { width: w, height: h, pixels }
    }

    fn finish_stats(&self, stats: &mut RenderStats) {
        stats.photons_emitted = self.n_emitted;
        stats.paths_traced = self.camera_paths;
        stats.nonfinite_samples = self.nonfinite;
        stats.extra.insert("photons_deposited".into(), self.deposited.into());
        let gathered: Vec<usize> = (0..self.stats.len()).filter(|&i| self.stats.n[i] > 0.0).collect();
        if !gathered.is_empty() {
            let k = gathered.len() as f64;
            let mean_r = gathered.iter().map(|&i| self.stats.r2[i].sqrt()).sum::<f64>() / k;
            let mean_n = gathered.iter().map(|&i| self.stats.n[i]).sum::<f64>() / k;
            stats.extra.insert("mean_radius".into(), mean_r.into());
            stats.extra.insert("mean_photon_count".into(), mean_n.into());
        }
    }

    fn rate_unit(&self) -> &'static str {
        "photons/s"
    }

    fn error_estimate(&self) -> Option<ErrorImage> {
        let (noise, bias, _) = self.errors.as_ref()?;
        let mut e = series_error_image(noise, self.scene.camera.width, self.scene.camera.height)?;
        set_bias(&mut e, bias);
        Some(e)
    }

    fn save_state(&self, out: &mut dyn std::io::Write) -> Result<(), postcard::Error> {
        let state = SppmState {
            stats: Cow::Borrowed(&self.stats),
            direct: Cow::Borrowed(&self.direct),
            passes: self.passes,
            n_emitted: self.n_emitted,
            camera_paths: self.camera_paths,
            deposited: self.deposited,
            nonfinite: self.nonfinite,
            errors: self.errors.as_ref().map(|(noise, bias, _)| (Cow::Borrowed(noise), Cow::Borrowed(bias))),
        };
        crate::checkpoint::encode(out, &state)
    }

    fn restore_state(&mut self, state: &[u8]) -> Result<(), String> {
        let s: SppmState = crate::checkpoint::decode(state)?;
        let n = self.direct.len();
        let series_fit = match (&s.errors, &self.errors) {
            (None, None) => true,
            (Some((noise, bias)), Some(_)) => noise.len() == n && bias.len() == n,
            _ => false,
        };
        if !crate::photon_mapping::stats_fit(&s.stats, n) || s.direct.len() != n || !series_fit {
            return Err("the checkpoint's pixels do not match this render's".into());
        }
        self.stats = s.stats.into_owned();
        self.direct = s.direct.into_owned();
        (self.passes, self.n_emitted, self.camera_paths) = (s.passes, s.n_emitted, s.camera_paths);
        (self.deposited, self.nonfinite) = (s.deposited, s.nonfinite);
        if let (Some(e), Some((noise, bias))) = (&mut self.errors, s.errors) {
            (e.0, e.1) = (noise.into_owned(), bias.into_owned());
        }
        Ok(())
    }
}

/// What sppm carries from pass to pass: the visible points, photons and gather sums are made anew every pass.
#[derive(serde::Serialize, serde::Deserialize)]
struct SppmState<'a> {
    stats: Cow<'a, ProgressiveStats>,
    direct: Cow<'a, [[f64; 3]]>,
    passes: u64,
    n_emitted: u64,
    camera_paths: u64,
    deposited: u64,
    nonfinite: u64,
    errors: Option<(Cow<'a, PassSeries>, Cow<'a, PassSeries>)>,
}

/// Sets the bias of `e` from a series of per-pass bias estimates: the bias is their mean, weighted as the image's
/// estimate weighs its passes, and its variance that of the mean.
pub(crate) fn set_bias(e: &mut ErrorImage, bias: &PassSeries) {
    use rayon::prelude::*;
    e.bias.par_iter_mut().zip(e.bias_variance.par_iter_mut()).enumerate().for_each(|(i, (b, bv))| {
        if let Some(pe) = bias.pixel(i) {
            *b = pe.mean.map(|v| v as f32);
            *bv = pe.variance.map(|v| v as f32);
        }
    });
}

/// The error image of a per-pixel pass series alone (sppm, pt).
pub(crate) fn series_error_image(series: &PassSeries, width: u32, height: u32) -> Option<ErrorImage> {
    use rayon::prelude::*;
    if series.fitted_passes() < 3 {
        return None;
    }
    let mut e = ErrorImage::zero(width, height);
    e.noise_dof = series.noise_dof();
    (e.bias.par_iter_mut(), e.variance.par_iter_mut(), e.bias_variance.par_iter_mut())
        .into_par_iter()
        .enumerate()
        .for_each(|(i, (b, v, bv))| {
            if let Some(pe) = series.pixel(i) {
                *b = pe.bias.map(|x| x as f32);
                *v = pe.variance.map(|x| x as f32);
                *bv = pe.bias_variance.map(|x| x as f32);
            }
        });
    Some(e)
}
