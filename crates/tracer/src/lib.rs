//! Ray tracing against a scene: shading at a hit, scattering with the
//! geometric side checks every integrator needs, Russian roulette, the eye
//! pass that stores measurement points, the camera pass of sppm that finds
//! one visible point per pixel and pass, and the photon pass that deposits
//! photons.

mod carrier;
mod eye;
mod photon;
mod visible;

pub use carrier::{Carrier, Spectral};
pub use eye::{
    band_pixels, pixel_band, trace_first_samples, trace_measurement_points, EyePassStats, EyeSettings, FirstSamples,
    MeasurementPoints, BRANCH_CUTOFF, PIXEL_BANDS,
};
pub use photon::{PhotonHit, PhotonPassStats, PhotonSettings, PhotonTracer, PHOTON_CHUNK};
pub use visible::{trace_visible_points, trace_visible_points_with, VisiblePassStats, VisiblePoints, VisibleSettings};

use caustic_materials::{Bsdf, Material, TransportMode};
use caustic_math::{spawn_ray, Frame, Ray, Rgb, Vec3};
use caustic_sampling::Sampler;
use caustic_scene::{Scene, SurfaceHit};

/// The local shading context at a hit: frame around the shading normal,
/// `wo` in that frame, and the BSDF of the side the ray arrived on.
#[derive(Clone, Copy, Debug)]
pub struct Shading {
    pub frame: Frame,
    pub wo: Vec3,
    pub bsdf: Bsdf,
}

impl Shading {
    /// Shading at `hit` for a ray travelling along `dir`.
    #[inline]
    pub fn at(scene: &Scene, hit: &SurfaceHit, dir: Vec3) -> Self {
        if scene.textured {
            Self::of(&scene.material_at(hit), hit, dir)
        } else {
            Self::of(scene.material(hit.material), hit, dir)
        }
    }
}

impl Shading {
    /// Shading at `hit` for a ray travelling along `dir`, with the material already looked up
    /// (`Scene::material_at`), so that a textured hit is looked up once.
    #[inline]
    pub fn of(material: &Material, hit: &SurfaceHit, dir: Vec3) -> Self {
        let frame = Frame::from_normal(hit.ns);
        let wo = frame.to_local(-dir);
        Self { frame, wo, bsdf: material.bsdf(hit.front) }
    }

    /// [`Shading::with_carrier`] with the material already looked up.
    #[inline]
    pub fn of_with_carrier<C: Carrier, S: Sampler>(
        material: &Material,
        hit: &SurfaceHit,
        dir: Vec3,
        carrier: &mut C,
        sampler: &mut S,
    ) -> Self {
        let frame = Frame::from_normal(hit.ns);
        let wo = frame.to_local(-dir);
        Self { frame, wo, bsdf: carrier.bsdf(material, hit.front, sampler) }
    }

    /// Shading at `hit` for a path carrying `carrier`, which decides how
    /// glass refracts (and, for a spectral path meeting its first glass,
    /// draws the wavelength from `sampler`).
    #[inline]
    pub fn with_carrier<C: Carrier, S: Sampler>(
        scene: &Scene,
        hit: &SurfaceHit,
        dir: Vec3,
        carrier: &mut C,
        sampler: &mut S,
    ) -> Self {
        if scene.textured {
            Self::of_with_carrier(&scene.material_at(hit), hit, dir, carrier, sampler)
        } else {
            Self::of_with_carrier(scene.material(hit.material), hit, dir, carrier, sampler)
        }
    }
}

/// A scattered ray and what it carries.
#[derive(Clone, Copy, Debug)]
pub struct Scatter {
    pub ray: Ray,
    /// `f |cos| / pdf`, including the adjoint shading-normal correction for
    /// photons.
    pub weight: Rgb,
    pub pdf: f32,
    pub delta: bool,
}

/// Samples the BSDF at `hit` and spawns the continuation ray.
///
/// Shading normals make a direction look like reflection to the BSDF while
/// it crosses the geometric surface (or the reverse); such samples would
/// leak light through surfaces, so they are rejected. For photons
/// (importance transport) the weight carries the adjoint correction
/// `|wo . ns| |wi . ng| / (|wo . ng| |wi . ns|)` of Veach's thesis (5.3.2).
#[inline]
pub fn scatter<S: Sampler>(
    hit: &SurfaceHit,
    sh: &Shading,
    dir: Vec3,
    mode: TransportMode,
    sampler: &mut S,
) -> Option<Scatter> {
    let u_lobe = sampler.next_1d();
    let u = sampler.next_2d();
    let s = sh.bsdf.sample(sh.wo, u_lobe, u, mode)?;
    let wi = sh.frame.to_world(s.wi);
    let wo_world = -dir;
    let (cos_o_g, cos_i_g) = (wo_world.dot(hit.ng), wi.dot(hit.ng));
    let reflect_local = s.wi.z * sh.wo.z > 0.0;
    let reflect_geom = cos_o_g * cos_i_g > 0.0;
    if reflect_local != reflect_geom || cos_i_g == 0.0 {
        return None;
    }
    let mut weight = s.weight;
    if mode == TransportMode::Importance && hit.ns != hit.ng {
        let num = sh.wo.z.abs() * cos_i_g.abs();
        let den = cos_o_g.abs() * s.wi.z.abs();
        if den <= 0.0 {
            return None;
        }
        weight *= num / den;
    }
    if !weight.is_valid() || weight.is_black() {
        return None;
    }
    Some(Scatter { ray: spawn_ray(hit.p, hit.p_err, hit.ng, wi), weight, pdf: s.pdf, delta: s.delta })
}

/// Russian roulette after `min_depth` bounces: survive with probability
/// `min(max(beta), 0.95)` and divide by it, which keeps the estimate
/// unbiased. Returns false when the path ends. A zero throughput ends the
/// path before the division (0/0 would be NaN).
#[inline]
pub fn russian_roulette<S: Sampler>(beta: &mut Rgb, depth: u32, min_depth: u32, sampler: &mut S) -> bool {
    let m = beta.max_component();
    if m <= 0.0 || !m.is_finite() {
        return false;
    }
    if depth < min_depth {
        return true;
    }
    let q = m.min(0.95);
    if sampler.next_1d() >= q {
        return false;
    }
    *beta = *beta / q;
    true
}
