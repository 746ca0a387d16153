//! The photon pass: photons leave the lights in proportion to their power,
//! scatter through every material in the importance transport mode, and
//! are handed over at every non-specular hit.

use crate::{russian_roulette, scatter, Carrier, Shading};
use caustic_materials::{Bsdf, TransportMode};
use caustic_math::{gamma, spawn_ray, Ray, Rgb, Vec3};
use caustic_sampling::{PathRng, Sampler};
use caustic_scene::Scene;
use rayon::prelude::*;

/// Photons traced per parallel work item. Fixed, so that the order of the
/// deposits does not depend on the number of threads.
pub const PHOTON_CHUNK: u64 = 4096;
/// Key that separates the photons' random streams from the eye pass's.
const PHOTON_STREAM: u64 = 0x9407_0f07_0f07_0f07;

/// A photon arriving at a non-specular surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhotonHit {
    pub p: Vec3,
    /// Unit direction towards where the photon came from.
    pub wi: Vec3,
    /// Unit geometric normal on the side the photon arrived from.
    pub n: Vec3,
    /// Flux carried, in watts, for this photon of the pass.
    pub flux: Rgb,
}

/// Settings of the photon pass.
#[derive(Clone, Copy, Debug)]
pub struct PhotonSettings {
    pub photons_per_pass: u64,
    pub max_depth: u32,
    /// Bounces before Russian roulette starts.
    pub rr_depth: u32,
    pub seed: u64,
}

/// Counts from one photon pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct PhotonPassStats {
    pub emitted: u64,
    pub deposited: u64,
    pub nonfinite: u64,
}

/// Traces photon passes, reusing its per-chunk buffers from pass to pass.
#[derive(Debug)]
pub struct PhotonTracer<T> {
    chunks: Vec<Vec<T>>,
}

impl<T> Default for PhotonTracer<T> {
    fn default() -> Self {
        Self { chunks: Vec::new() }
    }
}

impl<T: Send> PhotonTracer<T> {
    /// Traces pass `pass` and writes every deposit, converted by `make`, to
    /// `out` in photon order (cleared first). Photon `j` of pass `p` draws
    /// from the stream `(seed, p, j)`. Photons carry RGB.
    pub fn trace(
        &mut self,
        scene: &Scene,
        s: &PhotonSettings,
        pass: u64,
        out: &mut Vec<T>,
        make: impl Fn(&PhotonHit) -> T + Sync,
    ) -> PhotonPassStats {
        self.trace_with::<Rgb>(scene, s, pass, out, make)
    }

    /// [`PhotonTracer::trace`] with photons that carry `C`; with
    /// [`crate::Spectral`] they cross glass at a wavelength each, and their
    /// deposits are still RGB.
    pub fn trace_with<C: Carrier>(
        &mut self,
        scene: &Scene,
        s: &PhotonSettings,
        pass: u64,
        out: &mut Vec<T>,
        make: impl Fn(&PhotonHit) -> T + Sync,
    ) -> PhotonPassStats {
        let stats = self.trace_chunks_with::<C>(scene, s, pass, make);
        out.clear();
        out.reserve(stats.deposited as usize);
        for buf in &mut self.chunks {
            out.append(buf);
        }
        stats
    }
}

impl<T: Send> PhotonTracer<T> {
    /// Traces pass `pass` like [`PhotonTracer::trace_with`], but leaves the
    /// deposits in the tracer's per-chunk buffers, [`PhotonTracer::chunks`],
    /// instead of copying them into one vector.
    pub fn trace_chunks_with<C: Carrier>(
        &mut self,
        scene: &Scene,
        s: &PhotonSettings,
        pass: u64,
        make: impl Fn(&PhotonHit) -> T + Sync,
    ) -> PhotonPassStats {
        let n_chunks = s.photons_per_pass.div_ceil(PHOTON_CHUNK) as usize;
        self.chunks.resize_with(n_chunks, Vec::new);
        let stats: PhotonPassStats = self
            .chunks
            .par_iter_mut()
            .enumerate()
            .map(|(c, buf)| {
                buf.clear();
                let mut st = PhotonPassStats::default();
                let lo = c as u64 * PHOTON_CHUNK;
                let hi = (lo + PHOTON_CHUNK).min(s.photons_per_pass);
                for j in lo..hi {
                    trace_photon::<C>(scene, s, pass, j, &mut st, &mut |h| buf.push(make(h)));
                }
                st.emitted = hi - lo;
                st
            })
            .reduce(PhotonPassStats::default, |a, b| PhotonPassStats {
                emitted: a.emitted + b.emitted,
                deposited: a.deposited + b.deposited,
                nonfinite: a.nonfinite + b.nonfinite,
            });
        stats
    }

    /// The deposits of the last pass traced by [`PhotonTracer::trace_chunks_with`], in photon order: chunk c holds
    /// those of photons c * PHOTON_CHUNK up to the next chunk's first.
    pub fn chunks(&self) -> &[Vec<T>] {
        &self.chunks
    }

    /// Frees the per-chunk buffers; the next pass allocates them again.
    pub fn release(&mut self) {
        self.chunks = Vec::new();
    }
}

/// Traces photon `j` of a pass: emission by power, then scattering with
/// the flux update `phi *= f |cos| / pdf` and Russian roulette.
#[inline]
fn trace_photon<C: Carrier>(
    scene: &Scene,
    s: &PhotonSettings,
    pass: u64,
    j: u64,
    st: &mut PhotonPassStats,
    deposit: &mut impl FnMut(&PhotonHit),
) {
    let mut rng = PathRng::new(s.seed ^ PHOTON_STREAM, pass, j);
    let (li, pmf, _) = scene.light_distribution.sample(rng.next_1d());
    let light = &scene.lights.lights[li];
    let (u_pick, u_pos, u_dir) = (rng.next_1d(), rng.next_2d(), rng.next_2d());
    let Some(e) = scene.lights.sample_le(light, u_pick, u_pos, u_dir) else { return };
    let mut flux = C::start(e.flux / pmf);
    if !(flux.is_valid() && e.origin.is_finite() && e.direction.is_finite()) {
        st.nonfinite += 1;
        return;
    }
    let mut ray = if e.normal == Vec3::ZERO {
        Ray::new(e.origin, e.direction)
    } else {
        spawn_ray(e.origin, Vec3::splat(e.origin.abs().max_element() * gamma(7)), e.normal, e.direction)
    };
    let textured = scene.textured || scene.normal_mapped;
    for depth in 0..s.max_depth {
        let Some(hit) = scene.intersect(&ray) else { return };
        if let Some(tr) = scene.absorption(&hit, ray.o) {
            let w = flux.weight(tr);
            *flux.rgb_mut() *= w;
        }
        let sh = Shading::with_carrier(scene, &hit, ray.d, &mut flux, &mut rng);
        let wi = -ray.d;
        if let Bsdf::Diffuse(d) = sh.bsdf {
            // A textured surface keeps its photons where a texel is black: they light the points around it.
            let textures = if textured { scene.textures.of(hit.material.0) } else { None };
            if !d.reflectance.is_black() || textures.is_some() {
                let front = wi.dot(hit.ng) >= 0.0;
                let n = if front { hit.ng } else { -hit.ng };
                if !flux.is_valid() {
                    st.nonfinite += 1;
                    return;
                }
                let mut phi = flux.rgb();
                // Under a normal map a Lambertian surface reflects the irradiance through its mapped normal: the
                // photon's flux, per area of the geometric surface, is scaled by |wi . ns| / |wi . ng|, which
                // the point's density estimate cannot apply since photons keep no direction.
                if textures.is_some_and(|t| t.normal.is_some()) {
                    let cos_s = if front { wi.dot(hit.ns) } else { -wi.dot(hit.ns) };
                    phi *= cos_s.max(0.0) / wi.dot(hit.ng).abs().max(1e-8);
                }
                deposit(&PhotonHit { p: hit.p, wi, n, flux: phi });
                st.deposited += 1;
            }
        }
        let Some(sc) = scatter(&hit, &sh, ray.d, TransportMode::Importance, &mut rng) else { return };
        // Roulette on this bounce's weight (the albedo seen by the photon):
        // survivors are divided by their survival probability, so photons
        // keep roughly the power they were emitted with.
        let mut beta = flux.weight(sc.weight);
        if !russian_roulette(&mut beta, depth + 1, s.rr_depth, &mut rng) {
            return;
        }
        *flux.rgb_mut() *= beta;
        ray = sc.ray;
    }
}
