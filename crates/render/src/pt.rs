//! The unit-weight path tracer: next-event estimation with multiple
//! importance sampling (power heuristic) for area and spherical lights,
//! Russian roulette, and the radiance transport mode. It is unbiased and is
//! the cross-check for photon mapping wherever it converges.

use caustic_materials::TransportMode;
use caustic_math::{spawn_ray, spawn_ray_to, Ray, Rgb, Vec2, Vec3};
use caustic_sampling::Sampler;
use caustic_scene::{LightId, Scene, SurfaceHit};
use caustic_tracer::{russian_roulette, scatter, Shading};

/// Settings of the path tracer.
#[derive(Clone, Copy, Debug)]
pub struct PtSettings {
    pub max_depth: u32,
    pub rr_depth: u32,
}

impl Default for PtSettings {
    fn default() -> Self {
        Self { max_depth: 64, rr_depth: 3 }
    }
}

/// The power heuristic with exponent 2 (Veach 1997).
#[inline]
fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 {
        a2 / (a2 + b2)
    } else {
        0.0
    }
}

/// Density with which next-event estimation would have chosen the point
/// `hit` on light `light` from `from`: the light's selection probability
/// times its solid-angle density.
#[inline]
fn light_pdf(scene: &Scene, light: LightId, from: Vec3, hit: &SurfaceHit) -> f32 {
    let l = &scene.lights.lights[light.0 as usize];
    scene.light_distribution.pmf(light.0 as usize) * scene.lights.pdf_li(l, from, hit.p, hit.ng)
}

/// True when nothing blocks the light sample `ls` from `hit`: a shadow ray to the sampled point, or toward a light
/// at infinity.
#[inline]
pub(crate) fn light_visible(scene: &Scene, hit: &SurfaceHit, ls: &caustic_scene::LightSample) -> bool {
    let shadow = if ls.distance.is_finite() {
        spawn_ray_to(hit.p, hit.p_err, hit.ng, hit.p + ls.wi * ls.distance)
    } else {
        spawn_ray(hit.p, hit.p_err, hit.ng, ls.wi)
    };
    !scene.occluded(&shadow)
}

/// Direct light at a non-specular hit by sampling one light chosen by power.
#[inline]
fn sample_direct<S: Sampler>(scene: &Scene, hit: &SurfaceHit, sh: &Shading, wo_world: Vec3, sampler: &mut S) -> Rgb {
    let (li, pmf, _) = scene.light_distribution.sample(sampler.next_1d());
    let u_pick = sampler.next_1d();
    let u = sampler.next_2d();
    let light = &scene.lights.lights[li];
    let Some(ls) = scene.lights.sample_li(light, hit.p, u_pick, u) else { return Rgb::BLACK };
    if ls.li.is_black() || ls.pdf <= 0.0 || pmf <= 0.0 {
        return Rgb::BLACK;
    }
    // The light must be on the side of the geometric surface that the BSDF
    // lobe of wo reaches; otherwise shading normals would leak light.
    let wi_local = sh.frame.to_local(ls.wi);
    let f = sh.bsdf.eval(sh.wo, wi_local) * wi_local.z.abs();
    if f.is_black() || (ls.wi.dot(hit.ng) * wo_world.dot(hit.ng) <= 0.0) {
        return Rgb::BLACK;
    }
    if !light_visible(scene, hit, &ls) {
        return Rgb::BLACK;
    }
    let light_pdf = pmf * ls.pdf;
    let w = if ls.delta { 1.0 } else { power_heuristic(light_pdf, sh.bsdf.pdf(sh.wo, wi_local)) };
    f * ls.li * (w / light_pdf)
}

/// Radiance along one camera ray.
pub fn radiance<S: Sampler>(scene: &Scene, mut ray: Ray, settings: &PtSettings, sampler: &mut S) -> Rgb {
    let mut l = Rgb::BLACK;
    let mut beta = Rgb::WHITE;
    let mut specular = true;
    let mut prev_pdf = 0.0f32;
    let mut prev_p = ray.o;
    for depth in 0..settings.max_depth {
        let Some(hit) = scene.intersect(&ray) else {
            // The environment, weighted against next-event estimation's choice of the same direction.
            if let Some(env) = scene.environment_light() {
                let w = if specular {
                    1.0
                } else {
                    power_heuristic(prev_pdf, env.pmf * scene.lights.pdf_environment(ray.d))
                };
                l += beta * scene.lights.environment_radiance(ray.d) * w;
            }
            break;
        };
        if let Some(tr) = scene.absorption(&hit, ray.o) {
            beta *= tr;
        }
        let mat = scene.material_at(&hit);
        let le = mat.emitted(hit.front);
        if !le.is_black() {
            let w = match hit.light {
                Some(light) if !specular => power_heuristic(prev_pdf, light_pdf(scene, light, prev_p, &hit)),
                _ => 1.0,
            };
            l += beta * le * w;
        }
        let sh = Shading::of(&mat, &hit, ray.d);
        if !sh.bsdf.is_delta() {
            l += beta * sample_direct(scene, &hit, &sh, -ray.d, sampler);
        }
        let Some(s) = scatter(&hit, &sh, ray.d, TransportMode::Radiance, sampler) else { break };
        beta *= s.weight;
        specular = s.delta;
        prev_pdf = s.pdf;
        prev_p = hit.p;
        ray = s.ray;
        if !russian_roulette(&mut beta, depth + 1, settings.rr_depth, sampler) {
            break;
        }
    }
    l
}

/// The film position and camera ray of a jittered sample in pixel `(x, y)`.
#[inline]
pub fn camera_ray<S: Sampler>(scene: &Scene, x: u32, y: u32, sampler: &mut S) -> Ray {
    let film = Vec2::new(x as f32, y as f32) + sampler.next_2d();
    scene.camera.generate_ray(film, sampler.next_2d())
}
