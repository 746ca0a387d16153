//! The camera pass of stochastic progressive photon mapping: every pass,
//! one new camera path per pixel (new position in the pixel, new lens
//! point) is traced through mirrors, glass and glossy surfaces, choosing one
//! scattering direction at random at each, to its first diffuse hit, where
//! the pixel's visible point of that pass is stored.

use crate::{russian_roulette, scatter, Carrier, Shading};
use caustic_materials::{Bsdf, TransportMode};
use caustic_math::{Rgb, Vec2, Vec3};
use caustic_sampling::{PathRng, Sampler};
use caustic_scene::Scene;
use rayon::prelude::*;

/// Key that separates the camera paths' random streams from the photons'
/// and the eye pass's.
const VISIBLE_STREAM: u64 = 0x5bb3_5bb3_5bb3_5bb3;

/// Settings of the camera pass.
#[derive(Clone, Copy, Debug)]
pub struct VisibleSettings {
    /// Longest camera path, in hits.
    pub max_depth: u32,
    /// Bounces before Russian roulette starts.
    pub rr_depth: u32,
    pub seed: u64,
}

/// One visible point per pixel (structure of arrays, in pixel order), for
/// one pass. A pixel whose path found no diffuse surface has a zero
/// `weight_f` and `has_point` false.
#[derive(Clone, Debug, Default)]
pub struct VisiblePoints {
    pub position: Vec<Vec3>,
    /// Unit geometric normal, oriented to the side the camera path arrived from.
    pub normal: Vec<Vec3>,
    /// Path throughput times the Lambertian BSDF value at the point,
    /// `beta reflectance / pi`: the factor of every photon's flux.
    pub weight_f: Vec<Rgb>,
    /// World size of one pixel's footprint at the point (for the initial radius).
    pub footprint: Vec<f32>,
    pub has_point: Vec<bool>,
    /// Emission seen by this pass's path, directly or through scattering.
    pub direct: Vec<Rgb>,
}

/// Counts from one camera pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct VisiblePassStats {
    pub camera_paths: u64,
    pub points: u64,
    pub nonfinite: u64,
}

/// What one camera path found.
#[derive(Clone, Copy, Debug, Default)]
struct PathResult {
    position: Vec3,
    normal: Vec3,
    weight_f: Rgb,
    footprint: f32,
    has_point: bool,
    direct: Rgb,
    nonfinite: bool,
}

/// Follows the camera path of pixel `(x, y)` in pass `pass`:
/// `L_direct = sum over hits of beta L_e`, and at the first diffuse hit the
/// visible point with `beta f`, where `beta` is the product of the
/// `f |cos| / pdf` of the scattering events before it.
#[inline]
fn trace_path<C: Carrier>(scene: &Scene, s: &VisibleSettings, pass: u64, x: u32, y: u32) -> PathResult {
    let pixel = y as u64 * scene.camera.width as u64 + x as u64;
    let mut rng = PathRng::new(s.seed ^ VISIBLE_STREAM, pass, pixel);
    let film = Vec2::new(x as f32, y as f32) + rng.next_2d();
    let camera = scene.camera.projection();
    let mut ray = camera.generate_ray(film, rng.next_2d());
    let mut beta = C::start(Rgb::WHITE);
    let mut distance = 0.0f32;
    let mut out = PathResult::default();
    for depth in 0..s.max_depth {
        let Some(hit) = scene.intersect(&ray) else {
            // As in the eye pass: the environment seen through specular surfaces, or straight from the camera.
            out.direct += beta.rgb() * beta.weight(scene.lights.environment_radiance(ray.d));
            break;
        };
        distance += hit.t;
        if let Some(tr) = scene.absorption(&hit, ray.o) {
            let w = beta.weight(tr);
            *beta.rgb_mut() *= w;
        }
        let mat = scene.material_at(&hit);
        let le = mat.emitted(hit.front);
        if !le.is_black() {
            out.direct += beta.rgb() * beta.weight(le);
        }
        let sh = Shading::of_with_carrier(&mat, &hit, ray.d, &mut beta, &mut rng);
        if let Bsdf::Diffuse(d) = sh.bsdf {
            if d.reflectance.is_black() {
                break;
            }
            let wo = -ray.d;
            let weight_f = beta.rgb() * beta.weight(d.reflectance) * caustic_math::INV_PI;
            if !(beta.is_valid() && weight_f.is_finite() && hit.p.is_finite()) {
                out.nonfinite = true;
                break;
            }
            out.position = hit.p;
            out.normal = if wo.dot(hit.ng) >= 0.0 { hit.ng } else { -hit.ng };
            out.weight_f = weight_f;
            out.footprint = camera.pixel_footprint(distance);
            out.has_point = true;
            break;
        }
        let Some(sc) = scatter(&hit, &sh, ray.d, TransportMode::Radiance, &mut rng) else { break };
        let w = beta.weight(sc.weight);
        *beta.rgb_mut() *= w;
        if !russian_roulette(beta.rgb_mut(), depth + 1, s.rr_depth, &mut rng) {
            break;
        }
        ray = sc.ray;
    }
    let valid = if C::NON_NEGATIVE { out.direct.is_valid() } else { out.direct.is_finite() };
    if !valid {
        out.direct = Rgb::BLACK;
        out.nonfinite = true;
    }
    out
}

/// Traces one camera path per pixel for pass `pass` into `out`, replacing
/// its contents. Rows are traced in parallel, each pixel from its own
/// stream `(seed, pass, pixel)`, so the result does not depend on the
/// number of threads. Camera paths carry RGB.
pub fn trace_visible_points(
    scene: &Scene,
    s: &VisibleSettings,
    pass: u64,
    out: &mut VisiblePoints,
) -> VisiblePassStats {
    trace_visible_points_with::<Rgb>(scene, s, pass, out)
}

/// [`trace_visible_points`] with camera paths that carry `C`; with
/// [`crate::Spectral`] each path crosses glass at a wavelength of its own,
/// drawn anew every pass, and its throughput becomes the RGB filter of that
/// wavelength, by which the RGB photon flux at its visible point is
/// multiplied channel by channel.
pub fn trace_visible_points_with<C: Carrier>(
    scene: &Scene,
    s: &VisibleSettings,
    pass: u64,
    out: &mut VisiblePoints,
) -> VisiblePassStats {
    let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
    let mut results = vec![PathResult::default(); w * h];
    results.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, r) in row.iter_mut().enumerate() {
            *r = trace_path::<C>(scene, s, pass, x as u32, y as u32);
        }
    });
    out.position.clear();
    out.normal.clear();
    out.weight_f.clear();
    out.footprint.clear();
    out.has_point.clear();
    out.direct.clear();
    let mut st = VisiblePassStats { camera_paths: (w * h) as u64, ..Default::default() };
    for r in &results {
        out.position.push(r.position);
        out.normal.push(r.normal);
        out.weight_f.push(r.weight_f);
        out.footprint.push(r.footprint);
        out.has_point.push(r.has_point);
        out.direct.push(r.direct);
        st.points += r.has_point as u64;
        st.nonfinite += r.nonfinite as u64;
    }
    st
}
