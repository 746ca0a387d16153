//! Bidirectional path tracing (Veach 1997), with every connection strategy: a camera path that finds an emitter
//! (s = 0), next-event estimation (s = 1), connections of every camera vertex to every light vertex (s, t >= 2)
//! and light tracing onto the film (t = 1), combined by multiple importance sampling with the power heuristic.
//!
//! The MIS weights come from the recursive quantities of Georgiev et al. (2012, the technical report
//! "Implementing vertex connection and merging"): each subpath carries, at its last vertex, `d_vcm` and `d_vc`,
//! from which the sum over the other strategies of (p_other / p_this)^2 follows at a connection in constant time,
//! without walking the path again. Delta lights (point, spot, directional) and delta BSDFs (mirror, smooth glass)
//! are handled by the zeros those quantities take; Russian roulette is left out of the weights (they stay a
//! partition of unity, so the estimate stays unbiased).
//!
//! A pass traces, for every pixel, one light path and one camera path through the pixel, and connects the camera
//! path to that light path; light tracing splats onto any pixel, so the pass's image is gathered per image row
//! and the splats are added in row order, which makes it the same at any thread count. The film sums are exact
//! ([`crate::ExactSum`]), so bdpt slices merge like pt's.

use crate::film::ExactSum;
use caustic_estimator::{Photon, PointGrid};
use caustic_materials::{Bsdf, TransportMode};
use caustic_math::{gamma, spawn_ray, spawn_ray_to, Frame, Ray, Rgb, Vec2, Vec3};
use caustic_sampling::{warp, PathRng, Sampler};
use caustic_scene::{Camera, Light, LightId, Scene, SurfaceHit};
use caustic_tracer::{russian_roulette, scatter, Shading};
use rayon::prelude::*;
use std::f32::consts::PI;

/// One strategy of bdpt alone, for checking: `s` vertices of the light subpath (0 when the camera path finds an
/// emitter, 1 for next-event estimation) and `t` of the camera subpath (1 for light tracing onto the film), so that
/// the path has s + t - 1 segments. `weighted` keeps the strategy's MIS weight (the images of every strategy of a
/// path length then add up to bdpt's image of that length); without it the strategy stands alone, and its image
/// alone estimates every path of its length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BdptStrategy {
    pub s: u32,
    pub t: u32,
    pub weighted: bool,
}

/// Bounces after which Russian roulette may end a subpath, as for pt.
const RR_DEPTH: u32 = 3;

/// The power heuristic's exponent 2, applied to a ratio of densities.
#[inline]
fn mis(x: f32) -> f32 {
    x * x
}

/// The camera as the connections see it: a pinhole, or a thin lens whose rays through a raster point all pass
/// through that point's image on the plane in focus.
#[derive(Clone, Copy, Debug)]
pub(crate) struct CameraModel {
    camera: Camera,
    tan_half: f32,
    /// Distance of an image plane whose pixels have unit area.
    image_plane: f32,
}

impl CameraModel {
    pub(crate) fn new(camera: &Camera) -> Self {
        let tan_half = (0.5 * camera.fov_y).tan();
        Self { camera: *camera, tan_half, image_plane: camera.height as f32 / (2.0 * tan_half) }
    }

    /// Solid-angle density, per unit raster area, of a camera ray along the unit direction `dir`: the same for a
    /// pinhole and for every point of a thin lens.
    #[inline]
    fn pdf_w(&self, dir: Vec3) -> f32 {
        let cos = dir.dot(self.camera.forward);
        if cos <= 0.0 {
            return 0.0;
        }
        let d = self.image_plane / cos;
        d * d / cos
    }

    /// A point of the lens, uniform by area (the pinhole itself without an aperture).
    #[inline]
    fn sample_lens(&self, u: Vec2) -> Vec3 {
        let c = &self.camera;
        if c.aperture_radius <= 0.0 {
            return c.position;
        }
        let l = warp::concentric_disk(u) * c.aperture_radius;
        c.position + l.x * c.right + l.y * c.up
    }

    /// The raster position at which the lens point `o` sees `p`, inside the image.
    #[inline]
    fn raster(&self, o: Vec3, p: Vec3) -> Option<Vec2> {
        let c = &self.camera;
        let d = p - o;
        let z = d.dot(c.forward);
        if z <= 0.0 {
            return None;
        }
        let q = if c.aperture_radius > 0.0 { o + d * (c.focus_distance / z) } else { p };
        let dq = q - c.position;
        let zq = dq.dot(c.forward);
        if zq <= 0.0 {
            return None;
        }
        let sx = dq.dot(c.right) / zq;
        let sy = dq.dot(c.up) / zq;
        let fx = (sx / (self.tan_half * c.aspect()) + 1.0) * 0.5 * c.width as f32;
        let fy = (1.0 - sy / self.tan_half) * 0.5 * c.height as f32;
        let inside = fx >= 0.0 && fx < c.width as f32 && fy >= 0.0 && fy < c.height as f32;
        inside.then(|| Vec2::new(fx, fy))
    }
}

/// A vertex of a light subpath on a non-delta surface, kept for the connections of the camera path.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LightVertex {
    p: Vec3,
    p_err: Vec3,
    ng: Vec3,
    frame: Frame,
    /// Toward the previous vertex of the light path, in `frame`.
    wo: Vec3,
    bsdf: Bsdf,
    beta: Rgb,
    /// Segments from the light to this vertex.
    depth: u32,
    d_vcm: f32,
    d_vc: f32,
    /// The vertex-merging quantity of vcm (unused by bdpt, whose weights give merging no share).
    d_vm: f32,
}

/// What vertex merging (vcm) reads at a camera vertex: the light vertices of the whole pass, their grid, and the
/// density estimate's normalisation 1 / (pi r^2 light paths).
pub(crate) struct Merge<'a> {
    grid: &'a PointGrid,
    points: &'a [Photon],
    vertices: &'a [LightVertex],
    norm: f32,
}

/// A BSDF evaluated for a connection: f, the shading cosine toward the connection, and the densities of sampling
/// the connection from the path's own direction (`fwd`) and the reverse (`rev`).
struct Eval {
    f: Rgb,
    cos: f32,
    fwd: f32,
    rev: f32,
}

/// Evaluates `bsdf` at a vertex with shading `frame`, geometric normal `ng` and path direction `wo` (local; world
/// `wo_world`) toward the world direction `wi`. A direction that the shading frame sees on one side of the surface
/// and the geometric normal on the other is refused, as [`scatter`] refuses it. With `adjoint` (a light vertex),
/// f is the adjoint BSDF with Veach's shading-normal correction.
#[inline]
fn eval(bsdf: &Bsdf, frame: &Frame, ng: Vec3, wo: Vec3, wo_world: Vec3, wi: Vec3, adjoint: bool) -> Option<Eval> {
    let wi_local = frame.to_local(wi);
    let (cos_o_g, cos_i_g) = (wo_world.dot(ng), wi.dot(ng));
    if (wi_local.z * wo.z > 0.0) != (cos_o_g * cos_i_g > 0.0) || cos_i_g == 0.0 || wi_local.z == 0.0 {
        return None;
    }
    let mut f = if adjoint { bsdf.eval(wi_local, wo) } else { bsdf.eval(wo, wi_local) };
    if adjoint {
        let den = cos_o_g.abs() * wi_local.z.abs();
        if den <= 0.0 {
            return None;
        }
        f *= wo.z.abs() * cos_i_g.abs() / den;
    }
    if f.is_black() || !f.is_valid() {
        return None;
    }
    Some(Eval { f, cos: wi_local.z.abs(), fwd: bsdf.pdf(wo, wi_local), rev: bsdf.pdf(wi_local, wo) })
}

/// The densities of a light's emission that the MIS weights need, for a photon leaving `origin` (normal `normal`)
/// along `dir`: the emission density in position and solid angle, the cosine at the light, and whether the light is
/// delta (in position or direction) or at infinity.
struct EmissionPdfs {
    pdf_w: f32,
    cos: f32,
    delta: bool,
    infinite: bool,
}

fn emission_pdfs(scene: &Scene, light: &Light, normal: Vec3, dir: Vec3) -> EmissionPdfs {
    let r = scene.lights.scene_radius;
    match *light {
        Light::Point { .. } => {
            EmissionPdfs { pdf_w: warp::uniform_sphere_pdf(), cos: 1.0, delta: true, infinite: false }
        }
        Light::Spot { cos_outer, .. } => {
            EmissionPdfs { pdf_w: warp::uniform_cone_pdf(cos_outer), cos: 1.0, delta: true, infinite: false }
        }
        Light::Directional { .. } => EmissionPdfs { pdf_w: 1.0 / (PI * r * r), cos: 1.0, delta: true, infinite: true },
        // A direction from the environment's distribution and a point on the scene's bounding disc.
        Light::Environment => EmissionPdfs {
            pdf_w: scene.lights.pdf_environment(-dir) / (PI * r * r),
            cos: 1.0,
            delta: false,
            infinite: true,
        },
        Light::Area { .. } | Light::Sphere { .. } => {
            let cos = normal.dot(dir).max(0.0);
            EmissionPdfs { pdf_w: cos / (PI * emitter_area(light)), cos, delta: false, infinite: false }
        }
    }
}

/// The area of an emitting surface (an area light's triangles, a sphere's surface).
fn emitter_area(light: &Light) -> f32 {
    match *light {
        Light::Area { area, .. } => area,
        Light::Sphere { radius, .. } => 4.0 * PI * radius * radius,
        _ => 0.0,
    }
}

/// Area density at the light point `y` (normal `n`) of next-event estimation from `x`, for a light that can be hit:
/// uniform by area for an area light, the sphere's cone of directions from `x` for a sphere.
fn nee_area_pdf(scene: &Scene, light: &Light, x: Vec3, y: Vec3, n: Vec3) -> f32 {
    match *light {
        Light::Area { area, .. } => 1.0 / area,
        Light::Sphere { .. } => {
            let d = y - x;
            let d2 = d.length_squared();
            if d2 <= 0.0 {
                return 0.0;
            }
            scene.lights.pdf_li(light, x, y, n) * (d.dot(n).abs() / d2.sqrt()) / d2
        }
        _ => 1.0,
    }
}

/// What one pixel's paths of one pass contribute: to the pixel itself, and splats of light tracing elsewhere.
pub(crate) struct PathWork<'a> {
    pub(crate) scene: &'a Scene,
    pub(crate) cam: CameraModel,
    /// Light paths of the pass (one per pixel), the `n_vc` of the technical report.
    pub(crate) light_paths: f32,
    /// Most segments of a path.
    pub(crate) max_segments: u32,
    /// Most segments of a light subpath and of a camera subpath (at most `max_segments - 1` and `max_segments`):
    /// Metropolis traces only the vertices its one strategy connects.
    pub(crate) light_segments: u32,
    pub(crate) camera_segments: u32,
    /// Whether Russian roulette may end a subpath (Metropolis, whose subpaths have a fixed length, goes without).
    pub(crate) roulette: bool,
    /// One strategy alone, for checking; every strategy, weighted, without.
    pub(crate) only: Option<BdptStrategy>,
    /// The weight factors of merging against connections: mis(eta) and mis(1 / eta) with eta = pi r^2 light paths
    /// for vcm, both zero for bdpt, which makes every merging term vanish from the weights.
    pub(crate) mis_vm: f32,
    pub(crate) mis_vc: f32,
    pub(crate) merge: Option<Merge<'a>>,
}

impl<'a> PathWork<'a> {
    /// Every strategy of bdpt on `scene`, for paths of at most `max_segments` segments, with `light_paths` light
    /// paths a pass.
    pub(crate) fn bdpt(scene: &'a Scene, cam: CameraModel, light_paths: f32, max_segments: u32) -> Self {
        Self {
            scene,
            cam,
            light_paths,
            max_segments,
            light_segments: max_segments.saturating_sub(1),
            camera_segments: max_segments,
            roulette: true,
            only: None,
            mis_vm: 0.0,
            mis_vc: 0.0,
            merge: None,
        }
    }

    /// Whether strategy (s, t) counts, and then whether with its MIS weight.
    #[inline]
    fn counts(&self, s: u32, t: u32) -> Option<bool> {
        match self.only {
            None => Some(true),
            Some(o) => (o.s == s && o.t == t).then_some(o.weighted),
        }
    }

    /// Traces the light subpath of one pixel's pair, keeping its non-delta vertices and splatting the light-tracing
    /// strategy of each onto the film; counts in `nonfinite` what a NaN or infinity spoiled.
    pub(crate) fn light_path<S: Sampler>(
        &self,
        rng: &mut S,
        vertices: &mut Vec<LightVertex>,
        splats: &mut Vec<(u32, Rgb)>,
        nonfinite: &mut u64,
    ) {
        let scene = self.scene;
        vertices.clear();
        let (li, pmf, _) = scene.light_distribution.sample(rng.next_1d());
        let light = &scene.lights.lights[li];
        let (u_pick, u_pos, u_dir) = (rng.next_1d(), rng.next_2d(), rng.next_2d());
        let Some(e) = scene.lights.sample_le(light, u_pick, u_pos, u_dir) else { return };
        let mut beta = e.flux / pmf;
        if !(beta.is_valid() && e.origin.is_finite() && e.direction.is_finite()) || pmf <= 0.0 {
            *nonfinite += 1;
            return;
        }
        let em = emission_pdfs(scene, light, e.normal, e.direction);
        if em.pdf_w <= 0.0 {
            return;
        }
        let emission = em.pdf_w * pmf;
        let is_sphere = matches!(light, Light::Sphere { .. });
        // The area density of next-event estimation at the emission point, for a sphere deferred to the first
        // hit, from which it is seen.
        let direct_a = match light {
            Light::Sphere { .. } => pmf,
            // An infinite light's next-event density is per solid angle.
            Light::Environment => pmf * scene.lights.pdf_environment(-e.direction),
            _ => pmf * nee_area_pdf(scene, light, Vec3::ZERO, e.origin, e.normal),
        };
        let mut d_vcm = mis(direct_a / emission);
        let mut d_vc = if em.delta { 0.0 } else { mis(if em.infinite { 1.0 } else { em.cos } / emission) };
        let mut d_vm = d_vc * self.mis_vc;
        let mut ray = if e.normal == Vec3::ZERO {
            Ray::new(e.origin, e.direction)
        } else {
            spawn_ray(e.origin, Vec3::splat(e.origin.abs().max_element() * gamma(7)), e.normal, e.direction)
        };
        for depth in 1..=self.light_segments.min(self.max_segments.saturating_sub(1)) {
            let Some(hit) = scene.intersect(&ray) else { break };
            if let Some(tr) = scene.absorption(&hit, ray.o) {
                beta *= tr;
            }
            let sh = Shading::at(scene, &hit, ray.d);
            let cos_in = sh.wo.z.abs();
            if cos_in <= 0.0 {
                break;
            }
            if depth > 1 || !em.infinite {
                d_vcm *= mis((hit.p - ray.o).length_squared());
            }
            if depth == 1 && is_sphere {
                d_vcm *= mis(nee_area_pdf(scene, light, hit.p, e.origin, e.normal));
            }
            d_vcm /= mis(cos_in);
            d_vc /= mis(cos_in);
            d_vm /= mis(cos_in);
            if !sh.bsdf.is_delta() {
                let v = LightVertex {
                    p: hit.p,
                    p_err: hit.p_err,
                    ng: hit.ng,
                    frame: sh.frame,
                    wo: sh.wo,
                    bsdf: sh.bsdf,
                    beta,
                    depth,
                    d_vcm,
                    d_vc,
                    d_vm,
                };
                self.connect_to_camera(&v, rng, splats, nonfinite);
                vertices.push(v);
            }
            if depth >= self.light_segments {
                break;
            }
            let Some(next) = self.bounce(
                &hit,
                &sh,
                ray,
                TransportMode::Importance,
                depth,
                &mut beta,
                [&mut d_vcm, &mut d_vc, &mut d_vm],
                rng,
            ) else {
                break;
            };
            ray = next;
        }
    }

    /// Scatters a subpath at `hit` (`depth` segments so far): the next ray, with the throughput and the MIS
    /// quantities carried on, or `None` when the BSDF or Russian roulette ends it.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn bounce<S: Sampler>(
        &self,
        hit: &SurfaceHit,
        sh: &Shading,
        ray: Ray,
        mode: TransportMode,
        depth: u32,
        beta: &mut Rgb,
        d: [&mut f32; 3],
        rng: &mut S,
    ) -> Option<Ray> {
        let s = scatter(hit, sh, ray.d, mode, rng)?;
        self.continue_subpath(sh, &s, d);
        *beta *= s.weight;
        if !self.roulette {
            return (beta.max_component() > 0.0).then_some(s.ray);
        }
        russian_roulette(beta, depth, RR_DEPTH, rng).then_some(s.ray)
    }

    /// The recursive MIS quantities `[d_vcm, d_vc, d_vm]` after a subpath scatters: a delta bounce zeroes d_vcm and
    /// keeps the others' ratios, any other takes the forward density of the new direction and the reverse density
    /// of the old (Georgiev et al. 2012, the technical report's equations for BPT and VCM).
    #[inline]
    fn continue_subpath(&self, sh: &Shading, s: &caustic_tracer::Scatter, [d_vcm, d_vc, d_vm]: [&mut f32; 3]) {
        let wi = sh.frame.to_local(s.ray.d);
        let cos_out = wi.z.abs();
        if s.delta {
            *d_vcm = 0.0;
            *d_vc *= mis(cos_out);
            *d_vm *= mis(cos_out);
        } else {
            let rev = mis(sh.bsdf.pdf(wi, sh.wo));
            let k = mis(cos_out / s.pdf);
            *d_vc = k * (*d_vc * rev + *d_vcm + self.mis_vm);
            *d_vm = k * (*d_vm * rev + *d_vcm * self.mis_vc + 1.0);
            *d_vcm = mis(1.0 / s.pdf);
        }
    }

    /// Light tracing (t = 1): the light vertex `v` seen from a point of the lens, splatted at its raster position.
    fn connect_to_camera<S: Sampler>(
        &self,
        v: &LightVertex,
        rng: &mut S,
        splats: &mut Vec<(u32, Rgb)>,
        nonfinite: &mut u64,
    ) {
        let u = rng.next_2d();
        let Some(weighted) = self.counts(v.depth + 1, 1) else { return };
        if v.depth + 1 > self.max_segments {
            return;
        }
        let o = self.cam.sample_lens(u);
        let Some(raster) = self.cam.raster(o, v.p) else { return };
        let d = o - v.p;
        let dist2 = d.length_squared();
        if dist2 <= 0.0 {
            return;
        }
        let dir = d / dist2.sqrt();
        let wo_world = v.frame.to_world(v.wo);
        let Some(ev) = eval(&v.bsdf, &v.frame, v.ng, v.wo, wo_world, dir, true) else { return };
        let image_to_surface = self.cam.pdf_w(-dir) * ev.cos / dist2;
        if image_to_surface <= 0.0 {
            return;
        }
        let w_light = if weighted {
            mis(image_to_surface / self.light_paths) * (self.mis_vm + v.d_vcm + v.d_vc * mis(ev.rev))
        } else {
            0.0
        };
        let weight = image_to_surface / (self.light_paths * (1.0 + w_light));
        let c = v.beta * ev.f * weight;
        if !c.is_valid() {
            *nonfinite += 1;
            return;
        }
        if c.is_black() || self.scene.occluded(&spawn_ray_to(v.p, v.p_err, v.ng, o)) {
            return;
        }
        let (w, h) = (self.cam.camera.width, self.cam.camera.height);
        let (x, y) = ((raster.x as u32).min(w - 1), (raster.y as u32).min(h - 1));
        splats.push((y * w + x, c));
    }

    /// The camera subpath through the raster point `film` with its strategies s = 0, s = 1 and s >= 2 against
    /// `light`, the light subpath of the same pair.
    pub(crate) fn camera_path<S: Sampler>(&self, film: Vec2, rng: &mut S, light: &[LightVertex]) -> Rgb {
        let scene = self.scene;
        let mut ray = scene.camera.generate_ray(film, rng.next_2d());
        let pdf = self.cam.pdf_w(ray.d);
        if pdf <= 0.0 {
            return Rgb::BLACK;
        }
        let mut d_vcm = mis(self.light_paths / pdf);
        let (mut d_vc, mut d_vm) = (0.0f32, 0.0f32);
        let mut beta = Rgb::WHITE;
        let mut l = Rgb::BLACK;
        for depth in 1..=self.camera_segments.min(self.max_segments) {
            let Some(hit) = scene.intersect(&ray) else {
                // A path leaving the scene sees the environment (strategy s = 0 of an infinite light), weighted
                // before the missing segment's distance and cosine, which an infinite light has not.
                if let Some(weighted) = self.counts(0, depth + 1).filter(|_| scene.lights.environment.is_some()) {
                    let le = scene.lights.environment_radiance(ray.d);
                    let w = if weighted && depth > 1 { self.environment_weight(ray.d, d_vcm, d_vc) } else { 1.0 };
                    l += beta * le * w;
                }
                break;
            };
            if let Some(tr) = scene.absorption(&hit, ray.o) {
                beta *= tr;
            }
            let mat = scene.material_at(&hit);
            let sh = Shading::of(&mat, &hit, ray.d);
            let cos_in = sh.wo.z.abs();
            if cos_in <= 0.0 {
                break;
            }
            d_vcm *= mis((hit.p - ray.o).length_squared());
            d_vcm /= mis(cos_in);
            d_vc /= mis(cos_in);
            d_vm /= mis(cos_in);
            let le = mat.emitted(hit.front);
            if let Some(weighted) = self.counts(0, depth + 1).filter(|_| !le.is_black()) {
                let w = if weighted { self.emitter_weight(&hit, ray, depth, d_vcm, d_vc) } else { 1.0 };
                l += beta * le * w;
            }
            if depth >= self.max_segments {
                break;
            }
            if !sh.bsdf.is_delta() {
                // The light sample is drawn whether or not the strategy counts, so that checking one strategy
                // leaves the random numbers of the others where they are.
                let nee = self.connect_to_light(&hit, &sh, -ray.d, d_vcm, d_vc, rng, self.counts(1, depth + 1));
                l += beta * nee;
                for v in light {
                    if v.depth + 1 + depth > self.max_segments {
                        break;
                    }
                    if let Some(weighted) = self.counts(v.depth + 1, depth + 1) {
                        l += beta * self.connect_vertices(&hit, &sh, -ray.d, d_vcm, d_vc, v, weighted);
                    }
                }
                if let Some(m) = &self.merge {
                    l += beta * self.merge_at(m, &hit, &sh, -ray.d, depth, [d_vcm, d_vm]);
                }
            }
            if depth >= self.camera_segments {
                break;
            }
            let Some(next) = self.bounce(
                &hit,
                &sh,
                ray,
                TransportMode::Radiance,
                depth,
                &mut beta,
                [&mut d_vcm, &mut d_vc, &mut d_vm],
                rng,
            ) else {
                break;
            };
            ray = next;
        }
        l
    }

    /// The MIS weight of an emitter the camera path found (s = 0): 1 seen directly, else against next-event
    /// estimation and the light paths that would have started there.
    fn emitter_weight(&self, hit: &SurfaceHit, ray: Ray, depth: u32, d_vcm: f32, d_vc: f32) -> f32 {
        let Some(LightId(id)) = hit.light else { return 1.0 };
        if depth == 1 {
            return 1.0;
        }
        let scene = self.scene;
        let light = &scene.lights.lights[id as usize];
        let pmf = scene.light_distribution.pmf(id as usize);
        let cos = hit.ng.dot(-ray.d).abs();
        let direct_a = pmf * nee_area_pdf(scene, light, ray.o, hit.p, hit.ng);
        let emission = pmf * cos / (PI * emitter_area(light));
        1.0 / (1.0 + mis(direct_a) * d_vcm + mis(emission) * d_vc)
    }

    /// The weight of a camera path of at least two segments that left the scene along `d` and found the
    /// environment, against next-event estimation (solid-angle density) and light paths (direction and disc).
    fn environment_weight(&self, d: Vec3, d_vcm: f32, d_vc: f32) -> f32 {
        let scene = self.scene;
        let Some(env) = scene.environment_light() else { return 1.0 };
        let r = scene.lights.scene_radius;
        let direct = env.pmf * scene.lights.pdf_environment(d);
        let emission = direct / (PI * r * r);
        1.0 / (1.0 + mis(direct) * d_vcm + mis(emission) * d_vc)
    }

    /// Next-event estimation (s = 1) at a camera vertex, weighted against the camera path finding the light (by
    /// the BSDF's density) and against the light paths.
    fn connect_to_light<S: Sampler>(
        &self,
        hit: &SurfaceHit,
        sh: &Shading,
        wo: Vec3,
        d_vcm: f32,
        d_vc: f32,
        rng: &mut S,
        counts: Option<bool>,
    ) -> Rgb {
        let scene = self.scene;
        let (li, pmf, _) = scene.light_distribution.sample(rng.next_1d());
        let (u_pick, u) = (rng.next_1d(), rng.next_2d());
        let Some(weighted) = counts else { return Rgb::BLACK };
        let light = &scene.lights.lights[li];
        let Some(ls) = scene.lights.sample_li(light, hit.p, u_pick, u) else { return Rgb::BLACK };
        if ls.li.is_black() || ls.pdf <= 0.0 || pmf <= 0.0 {
            return Rgb::BLACK;
        }
        let Some(ev) = eval(&sh.bsdf, &sh.frame, hit.ng, sh.wo, wo, ls.wi, false) else { return Rgb::BLACK };
        // The ratio of the densities of the light path reaching this vertex (area here) and of next-event
        // estimation choosing the light point (area there): the distance and the light's cosine cancel.
        let r = scene.lights.scene_radius;
        let (w_light, ratio) = match *light {
            Light::Point { .. } => (0.0, warp::uniform_sphere_pdf() * ev.cos / (ls.distance * ls.distance)),
            Light::Spot { cos_outer, .. } => {
                (0.0, warp::uniform_cone_pdf(cos_outer) * ev.cos / (ls.distance * ls.distance))
            }
            Light::Directional { .. } => (0.0, ev.cos / (PI * r * r)),
            Light::Environment => (mis(ev.fwd / (pmf * ls.pdf)), ev.cos / (PI * r * r)),
            Light::Area { .. } | Light::Sphere { .. } => {
                (mis(ev.fwd / (pmf * ls.pdf)), ev.cos / (PI * emitter_area(light) * ls.pdf))
            }
        };
        let (w_light, w_camera) =
            if weighted { (w_light, mis(ratio) * (self.mis_vm + d_vcm + d_vc * mis(ev.rev))) } else { (0.0, 0.0) };
        if !crate::pt::light_visible(scene, hit, &ls) {
            return Rgb::BLACK;
        }
        ev.f * ls.li * (ev.cos / (pmf * ls.pdf * (w_light + 1.0 + w_camera)))
    }

    /// Vertex merging (vcm) at a camera vertex `depth` segments from the camera: the light vertices of the pass
    /// within the radius, each a photon of the density estimate f Phi / (pi r^2 light paths), weighted against the
    /// connections that would have made the same path.
    fn merge_at(
        &self,
        m: &Merge,
        hit: &SurfaceHit,
        sh: &Shading,
        wo: Vec3,
        depth: u32,
        [d_vcm, d_vm]: [f32; 2],
    ) -> Rgb {
        let n = if hit.ng.dot(wo) >= 0.0 { hit.ng } else { -hit.ng };
        let mut sum = Rgb::BLACK;
        m.grid.query(m.points, hit.p, n, |i| {
            let v = &m.vertices[i];
            if v.depth + depth > self.max_segments {
                return;
            }
            let wi = v.frame.to_world(v.wo);
            let Some(ev) = eval(&sh.bsdf, &sh.frame, hit.ng, sh.wo, wo, wi, false) else { return };
            let w_light = v.d_vcm * self.mis_vc + v.d_vm * mis(ev.fwd);
            let w_camera = d_vcm * self.mis_vc + d_vm * mis(ev.rev);
            sum += v.beta * ev.f * (1.0 / (w_light + 1.0 + w_camera));
        });
        sum * m.norm
    }

    /// A connection (s, t >= 2) of a camera vertex to the light vertex `v`.
    fn connect_vertices(
        &self,
        hit: &SurfaceHit,
        sh: &Shading,
        wo: Vec3,
        d_vcm: f32,
        d_vc: f32,
        v: &LightVertex,
        weighted: bool,
    ) -> Rgb {
        let d = v.p - hit.p;
        let dist2 = d.length_squared();
        if dist2 <= 0.0 {
            return Rgb::BLACK;
        }
        let dir = d / dist2.sqrt();
        let Some(c) = eval(&sh.bsdf, &sh.frame, hit.ng, sh.wo, wo, dir, false) else { return Rgb::BLACK };
        let v_wo = v.frame.to_world(v.wo);
        let Some(lv) = eval(&v.bsdf, &v.frame, v.ng, v.wo, v_wo, -dir, true) else { return Rgb::BLACK };
        let g = c.cos * lv.cos / dist2;
        let camera_to_light_a = c.fwd * lv.cos / dist2;
        let light_to_camera_a = lv.fwd * c.cos / dist2;
        let (w_light, w_camera) = if weighted {
            (
                mis(camera_to_light_a) * (v.d_vcm + v.d_vc * mis(lv.rev)),
                mis(light_to_camera_a) * (d_vcm + d_vc * mis(c.rev)),
            )
        } else {
            (0.0, 0.0)
        };
        let contrib = c.f * lv.f * v.beta * (g / (w_light + 1.0 + w_camera));
        if contrib.is_black() || self.scene.occluded(&spawn_ray_to(hit.p, hit.p_err, hit.ng, v.p)) {
            return Rgb::BLACK;
        }
        contrib
    }
}

/// The stream of pixel `i`'s light path in a pass (its camera path draws from stream `2 i + 1`).
#[inline]
fn light_stream(i: u64) -> u64 {
    2 * i
}

/// One image row of a pass: its camera paths' estimates, the splats of its light paths (pixel, value), and its
/// non-finite samples.
type Row = (Vec<[f64; 3]>, Vec<(u32, Rgb)>, u64);

/// One pass of bdpt over the whole image: per pixel, its camera path's estimate plus every light-tracing splat
/// that landed on it, in an order fixed by the image rows. Returns the pass image and the non-finite samples.
pub(crate) fn render_pass(
    scene: &Scene,
    seed: u64,
    pass: u64,
    max_depth: u32,
    only: Option<BdptStrategy>,
) -> (Vec<[f64; 3]>, u64) {
    let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
    let work = PathWork {
        only,
        ..PathWork::bdpt(scene, CameraModel::new(&scene.camera), (w * h) as f32, max_depth.saturating_add(1))
    };
    let rows: Vec<Row> = (0..h)
        .into_par_iter()
        .map_init(Vec::new, |vertices, y| {
            let mut row = vec![[0.0f64; 3]; w];
            let mut splats = Vec::new();
            let mut nonfinite = 0;
            for (x, px) in row.iter_mut().enumerate() {
                let i = (y * w + x) as u64;
                let mut rng = PathRng::new(seed, pass, light_stream(i));
                work.light_path(&mut rng, vertices, &mut splats, &mut nonfinite);
                let mut rng = PathRng::new(seed, pass, light_stream(i) + 1);
                let film = Vec2::new(x as f32, y as f32) + rng.next_2d();
                let l = work.camera_path(film, &mut rng, vertices);
                if l.is_valid() {
                    *px = [l.r as f64, l.g as f64, l.b as f64];
                } else {
                    nonfinite += 1;
                }
            }
            (row, splats, nonfinite)
        })
        .collect();
    let mut image = Vec::with_capacity(w * h);
    let mut nonfinite = 0;
    for (row, _, n) in &rows {
        image.extend_from_slice(row);
        nonfinite += n;
    }
    for (_, splats, _) in &rows {
        add_splats(&mut image, splats);
    }
    (image, nonfinite)
}

/// The light paths of one image row of a vcm pass: their vertices, where each pixel's path ends among them, their
/// splats, and their non-finite samples.
type LightRow = (Vec<LightVertex>, Vec<u32>, Vec<(u32, Rgb)>, u64);

/// One pass of vertex connection and merging (Georgiev et al. 2012): every light path of the pass first, their
/// vertices kept and put in a grid, then every camera path with bdpt's strategies against its own light path and
/// merging at each of its non-delta vertices with the vertices of every light path within the squared radius
/// `r2`. The pixels draw from the same streams as bdpt's; the image is the same at any thread count.
pub(crate) fn render_pass_vcm(scene: &Scene, seed: u64, pass: u64, max_depth: u32, r2: f32) -> (Vec<[f64; 3]>, u64) {
    let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
    let light_paths = (w * h) as f32;
    let eta = PI * r2 * light_paths;
    let mut work = PathWork {
        mis_vm: mis(eta),
        mis_vc: mis(1.0 / eta),
        ..PathWork::bdpt(scene, CameraModel::new(&scene.camera), light_paths, max_depth.saturating_add(1))
    };
    // The light paths, per row: their vertices, where each pixel's path ends among them, and their splats.
    let rows: Vec<LightRow> = (0..h)
        .into_par_iter()
        .map_init(Vec::new, |path, y| {
            let (mut vertices, mut ends, mut splats, mut nonfinite) =
                (Vec::new(), Vec::with_capacity(w), Vec::new(), 0);
            for x in 0..w {
                let i = (y * w + x) as u64;
                let mut rng = PathRng::new(seed, pass, light_stream(i));
                work.light_path(&mut rng, path, &mut splats, &mut nonfinite);
                vertices.extend_from_slice(path);
                ends.push(vertices.len() as u32);
            }
            (vertices, ends, splats, nonfinite)
        })
        .collect();
    let mut vertices = Vec::new();
    let mut ranges = Vec::with_capacity(w * h);
    for (v, ends, _, _) in &rows {
        let offset = vertices.len();
        let mut start = offset;
        for &e in ends {
            ranges.push(start..offset + e as usize);
            start = offset + e as usize;
        }
        vertices.extend_from_slice(v);
    }
    // The acceptance rule sees each vertex as a photon whose normal faces the side the light arrived from.
    let points: Vec<Photon> = vertices
        .iter()
        .map(|v| {
            let arrival = v.frame.to_world(v.wo);
            let n = if v.ng.dot(arrival) >= 0.0 { v.ng } else { -v.ng };
            Photon { p: v.p, n, flux: [0.0; 3] }
        })
        .collect();
    let grid = PointGrid::build(&points, r2.sqrt());
    work.merge = Some(Merge { grid: &grid, points: &points, vertices: &vertices, norm: 1.0 / eta });
    let work = &work;
    let (vertices, ranges) = (&vertices, &ranges);
    let cameras: Vec<(Vec<[f64; 3]>, u64)> = (0..h)
        .into_par_iter()
        .map(|y| {
            let mut row = vec![[0.0f64; 3]; w];
            let mut nonfinite = 0;
            for (x, px) in row.iter_mut().enumerate() {
                let i = y * w + x;
                let mut rng = PathRng::new(seed, pass, light_stream(i as u64) + 1);
                let film = Vec2::new(x as f32, y as f32) + rng.next_2d();
                let l = work.camera_path(film, &mut rng, &vertices[ranges[i].clone()]);
                if l.is_valid() {
                    *px = [l.r as f64, l.g as f64, l.b as f64];
                } else {
                    nonfinite += 1;
                }
            }
            (row, nonfinite)
        })
        .collect();
    let mut image = Vec::with_capacity(w * h);
    let mut nonfinite = 0;
    for (row, n) in &cameras {
        image.extend_from_slice(row);
        nonfinite += n;
    }
    for (_, _, splats, n) in &rows {
        nonfinite += n;
        add_splats(&mut image, splats);
    }
    (image, nonfinite)
}

/// Adds light tracing's splats (pixel, value) to a pass image, in their order.
fn add_splats(image: &mut [[f64; 3]], splats: &[(u32, Rgb)]) {
    for &(px, c) in splats {
        let p = &mut image[px as usize];
        p[0] += c.r as f64;
        p[1] += c.g as f64;
        p[2] += c.b as f64;
    }
}

/// Adds a pass image to exact film sums.
pub(crate) fn add_to_film(sum: &mut [[ExactSum; 3]], image: &[[f64; 3]]) {
    for (s, v) in sum.iter_mut().zip(image) {
        for c in 0..3 {
            s[c].add(v[c]);
        }
    }
}

/// Bidirectional path tracing as a progressive algorithm: one light path and one camera path per pixel per pass.
pub(crate) struct BdptRender<'a> {
    scene: &'a Scene,
    film: crate::Film,
    seed: u64,
    max_depth: u32,
    only: Option<BdptStrategy>,
    /// With vertex merging (vcm): the first pass's squared radius and the rate alpha at which it shrinks.
    merging: Option<(f64, f64)>,
    passes: u64,
    nonfinite: u64,
    /// Per pixel, the series of pass images, for the error estimate.
    errors: Option<caustic_estimator::PassSeries>,
}

impl<'a> BdptRender<'a> {
    pub(crate) fn new(scene: &'a Scene, options: &crate::RenderOptions) -> Self {
        let c = &scene.camera;
        Self {
            scene,
            film: crate::Film::new(c.width, c.height),
            seed: options.seed,
            max_depth: options.max_depth,
            only: options.bdpt_strategy,
            merging: None,
            passes: 0,
            nonfinite: 0,
            errors: options
                .error_estimate
                .then(|| caustic_estimator::PassSeries::new((c.width * c.height) as usize, false)),
        }
    }
}

impl<'a> BdptRender<'a> {
    /// vcm: bdpt with vertex merging, its radius shrinking from pass to pass as pppm's does.
    pub(crate) fn vcm(scene: &'a Scene, options: &crate::RenderOptions) -> Self {
        let pm = &options.photon_mapping;
        let r0_2 = vcm_initial_radius2(scene, pm);
        Self { merging: Some((r0_2, pm.alpha)), ..Self::new(scene, options) }
    }

    /// The squared merging radius of pass `pass` (from 0).
    fn radius2(&self, pass: u64) -> Option<f64> {
        let (r0_2, alpha) = self.merging?;
        Some(caustic_estimator::pppm_radius2(r0_2, pass + 1, alpha))
    }
}

/// The first pass's squared merging radius of vcm: the footprint rule's radius (two pixel footprints, within
/// [1e-5, 0.02] of the scene radius, times `--radius-scale`, or `--radius`) at the first surface a camera ray meets,
/// the median over a grid of one pixel in 16.
fn vcm_initial_radius2(scene: &Scene, pm: &crate::PhotonMappingSettings) -> f64 {
    let c = &scene.camera;
    let mut r2: Vec<f64> = Vec::new();
    for y in (0..c.height).step_by(4) {
        for x in (0..c.width).step_by(4) {
            let ray = c.generate_ray(Vec2::new(x as f32 + 0.5, y as f32 + 0.5), Vec2::splat(0.5));
            if let Some(hit) = scene.intersect(&ray) {
                let depth = (hit.p - ray.o).dot(c.forward).max(0.0);
                let scale = if pm.radius.is_some() { 1.0 } else { pm.radius_scale * pm.radius_scale };
                r2.push(crate::initial_radius2(scene.radius(), c.pixel_footprint(depth), pm.radius) * scale);
            }
        }
    }
    if r2.is_empty() {
        let r = pm.radius.unwrap_or(1e-3 * f64::from(scene.radius().max(1e-30)));
        return r * r;
    }
    let mid = r2.len() / 2;
    *r2.select_nth_unstable_by(mid, f64::total_cmp).1
}

impl crate::Progressive for BdptRender<'_> {
    /// Pass `pass` draws pixel `i`'s light path from the stream `(seed, pass, 2 i)` and its camera path from
    /// `(seed, pass, 2 i + 1)`, so the image is independent of the thread count, and passes of disjoint ranges
    /// are independent of one another.
    fn run_pass(&mut self, pass: u64) -> crate::PassWork {
        let (image, nonfinite) = match self.radius2(pass) {
            Some(r2) => render_pass_vcm(self.scene, self.seed, pass, self.max_depth, r2 as f32),
            None => render_pass(self.scene, self.seed, pass, self.max_depth, self.only),
        };
        add_to_film(&mut self.film.sum, &image);
        if let Some(series) = &mut self.errors {
            series.add_pass(1.0, |i| caustic_estimator::PassSample { x: image[i], r2: 0.0, u: 1.0 });
        }
        self.nonfinite += nonfinite;
        self.passes += 1;
        crate::PassWork { paths: 2 * image.len() as u64, photons: 0 }
    }

    fn image(&self) -> crate::Image {
        self.film.to_image(self.passes as f64)
    }

    fn finish_stats(&self, stats: &mut crate::RenderStats) {
        stats.nonfinite_samples = self.nonfinite;
        let pixels = (self.film.width * self.film.height) as u64;
        stats.extra.insert("light_subpaths".into(), (pixels * self.passes).into());
        stats.extra.insert("camera_subpaths".into(), (pixels * self.passes).into());
        if let (Some((r0_2, _)), Some(r2)) = (self.merging, self.radius2(self.passes.saturating_sub(1))) {
            stats.extra.insert("initial_radius".into(), r0_2.sqrt().into());
            stats.extra.insert("radius".into(), r2.sqrt().into());
        }
    }

    fn rate_unit(&self) -> &'static str {
        "paths/s"
    }

    fn error_estimate(&self) -> Option<crate::ErrorImage> {
        crate::sppm::series_error_image(self.errors.as_ref()?, self.film.width, self.film.height)
    }

    fn save_state(&self, out: &mut dyn std::io::Write) -> Result<(), postcard::Error> {
        crate::save_film_state(out, &self.film, self.passes, self.nonfinite, self.errors.as_ref())
    }

    fn restore_state(&mut self, state: &[u8]) -> Result<(), String> {
        crate::restore_film_state(state, &mut self.film, &mut self.passes, &mut self.nonfinite, self.errors.as_mut())
    }
}
