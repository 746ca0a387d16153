use crate::texture::AlphaMode;
use crate::{Camera, Coincident, LightId, LightSet, SceneFeatures, Textures};
use caustic_geometry::{Accel, Hit, HitFilter, Sphere};
use caustic_materials::{Material, MaterialId};
use caustic_math::{gamma, Ray, Rgb, Vec2, Vec3, Vec4};
use std::sync::Arc;

/// Sentinel for "this primitive is not part of a light".
pub const NO_LIGHT: u32 = u32::MAX;

/// Per-triangle data, indexed by the primitive id the [`Accel`] returns.
#[derive(Clone, Debug, Default)]
pub struct Triangles {
    pub positions: Vec<[Vec3; 3]>,
    /// Per-corner shading normals; all zero when the mesh had none.
    pub normals: Vec<[Vec3; 3]>,
    pub uvs: Vec<[Vec2; 3]>,
    /// Per-corner texture coordinates of set 1; empty when no mesh has them.
    pub uvs1: Vec<[Vec2; 3]>,
    /// Per-corner tangents (glTF's, see `Mesh`); empty when no material has a normal map.
    pub tangents: Vec<[Vec4; 3]>,
    pub material: Vec<MaterialId>,
    pub light: Vec<u32>,
}

/// An analytic sphere in the scene (a spherical light).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereShape {
    pub sphere: Sphere,
    pub material: MaterialId,
    pub light: u32,
}

/// A ray's hit on a surface, with everything shading needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceHit {
    pub p: Vec3,
    /// Conservative bound on the rounding error in `p`, per axis.
    pub p_err: Vec3,
    pub t: f32,
    /// Unit geometric normal; points out of the front face.
    pub ng: Vec3,
    /// Unit shading normal, on the same side as `ng`.
    pub ns: Vec3,
    pub uv: Vec2,
    /// True when the ray arrived at the front face.
    pub front: bool,
    pub material: MaterialId,
    pub light: Option<LightId>,
    pub prim: u32,
}

/// A scene ready to render: geometry, materials, lights and camera.
#[derive(Debug)]
pub struct Scene {
    pub accel: Accel,
    pub triangles: Triangles,
    pub spheres: Vec<SphereShape>,
    pub materials: Vec<Material>,
    pub material_names: Vec<String>,
    pub lights: LightSet,
    /// Lights chosen in proportion to their power.
    pub light_distribution: caustic_sampling::Distribution1D,
    pub camera: Camera,
    pub bounds: (Vec3, Vec3),
    /// Faces coinciding with dielectric triangles (see `coincident.rs`).
    pub coincident: Coincident,
    /// Messages about input that was repaired or skipped while loading.
    pub warnings: Vec<String>,
    /// Where the scene came from (a path or "built-in default scene").
    pub source: String,
    /// True when a material's medium absorbs ([`Scene::absorption`]); set when the scene is built.
    pub absorbing: bool,
    /// The format extensions the file used (glTF's `extensionsUsed`), each with whether it was read; those not
    /// read have a warning saying what was done instead.
    pub extensions: Vec<(String, bool)>,
    /// The images and the textures of each material, shared with the lights.
    pub textures: Arc<Textures>,
    /// What the textures call for, so that a scene without them pays one branch per query:
    /// a texture changing a BSDF or an emission, a normal map, an alpha test.
    pub textured: bool,
    pub normal_mapped: bool,
    pub alpha_tested: bool,
}

/// The environment's place among the lights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvironmentLight {
    pub id: LightId,
    /// The probability that light selection picks it.
    pub pmf: f32,
}

/// The any-hit filter of alpha-tested surfaces: a hit on a masked triangle
/// counts where its alpha reaches the cutoff, one on a blended triangle with
/// probability alpha (from a hash of the ray and the triangle).
struct AlphaFilter<'a> {
    scene: &'a Scene,
    ray: &'a Ray,
}

impl HitFilter for AlphaFilter<'_> {
    #[inline]
    fn keep(&self, prim: u32, b1: f32, b2: f32) -> bool {
        let s = self.scene;
        let m = s.triangles.material[prim as usize];
        let Some(t) = s.textures.of(m.0) else { return true };
        let uv = |sets: &[[Vec2; 3]]| {
            sets.get(prim as usize).map_or(Vec2::ZERO, |[t0, t1, t2]| *t0 * (1.0 - b1 - b2) + *t1 * b1 + *t2 * b2)
        };
        let uvs = [uv(&s.triangles.uvs), uv(&s.triangles.uvs1)];
        match t.alpha {
            AlphaMode::Opaque => true,
            AlphaMode::Mask { cutoff } => s.textures.alpha(t, uvs) >= cutoff,
            AlphaMode::Blend => coverage_hash(self.ray, prim) < s.textures.alpha(t, uvs),
        }
    }
}

/// A uniform number in [0, 1) from a ray and a triangle: the same for every
/// query of that ray, so that a closest-hit and a shadow query agree.
#[inline]
fn coverage_hash(ray: &Ray, prim: u32) -> f32 {
    let mut h = 0x9e37_79b9_7f4a_7c15u64 ^ prim as u64;
    for v in [ray.o.x, ray.o.y, ray.o.z, ray.d.x, ray.d.y, ray.d.z] {
        h = (h ^ v.to_bits() as u64).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        h ^= h >> 31;
    }
    (h >> 40) as f32 / (1u64 << 24) as f32
}

impl Scene {
    /// The material of a hit.
    #[inline]
    pub fn material(&self, id: MaterialId) -> &Material {
        &self.materials[id.0 as usize]
    }

    /// The environment light, with the probability that light selection picks it; `None` in a scene without one.
    #[inline]
    pub fn environment_light(&self) -> Option<EnvironmentLight> {
        self.lights.environment.as_ref()?;
        let id = self.lights.lights.iter().rposition(|l| matches!(l, crate::Light::Environment))?;
        Some(EnvironmentLight { id: LightId(id as u32), pmf: self.light_distribution.pmf(id) })
    }

    /// The texture coordinates of set 1 at a hit (zero without them). A `SurfaceHit` does not carry them, which
    /// kept every hit of scenes without them 8 bytes and an interpolation lighter: they are found again from the
    /// hit point's barycentrics, for the textures that read set 1.
    pub fn uv1(&self, hit: &SurfaceHit) -> Vec2 {
        let n = self.triangles.positions.len() as u32;
        if self.triangles.uvs1.is_empty() || hit.prim >= n {
            return Vec2::ZERO;
        }
        let i = hit.prim as usize;
        let [p0, p1, p2] = self.triangles.positions[i];
        // Barycentrics by areas: b1 and b2 are the sub-triangles' areas over the whole, along the normal.
        let n = (p1 - p0).cross(p2 - p0);
        let inv = 1.0 / n.length_squared().max(f32::MIN_POSITIVE);
        let b1 = (hit.p - p0).cross(p2 - p0).dot(n) * inv;
        let b2 = (p1 - p0).cross(hit.p - p0).dot(n) * inv;
        let [u0, u1, u2] = self.triangles.uvs1[i];
        u0 * (1.0 - b1 - b2) + u1 * b1 + u2 * b2
    }

    /// The material at a hit, with its textures applied.
    #[inline]
    pub fn material_at(&self, hit: &SurfaceHit) -> Material {
        let m = &self.materials[hit.material.0 as usize];
        if !self.textured {
            return *m;
        }
        match self.textures.of(hit.material.0) {
            Some(t) => self.textures.apply(m, t, [hit.uv, self.uv1(hit)]),
            None => *m,
        }
    }

    /// The closest surface along `ray`.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<SurfaceHit> {
        let hit = if self.alpha_tested { self.intersect_alpha(ray)? } else { self.accel.intersect(ray)? };
        Some(self.surface_hit(ray, &hit))
    }

    /// The closest hit through the alpha filter, kept out of line so that the queries of scenes without alpha
    /// compile as they did before it existed (photon-pass instructions, `cargo xtask bench --ci`).
    #[inline(never)]
    fn intersect_alpha(&self, ray: &Ray) -> Option<Hit> {
        self.accel.intersect_filtered(ray, &AlphaFilter { scene: self, ray })
    }

    #[inline(never)]
    fn occluded_alpha(&self, ray: &Ray) -> bool {
        self.accel.occluded_filtered(ray, &AlphaFilter { scene: self, ray })
    }

    /// The Beer-Lambert transmittance of the segment from `origin` that ended at `hit`, when it crossed an
    /// absorbing medium: the medium behind the surface for a hit on its back face (inside glass), the one in front
    /// for a hit on its front (on an interface between two volumes). `None` when nothing absorbed, and at once in a
    /// scene without absorption, which pays one branch for it.
    #[inline]
    pub fn absorption(&self, hit: &SurfaceHit, origin: Vec3) -> Option<Rgb> {
        if !self.absorbing {
            return None;
        }
        let sigma = self.material(hit.material).absorption_before(hit.front);
        if sigma.is_black() {
            return None;
        }
        let d = (hit.p - origin).length();
        Some(Rgb::new((-sigma.r * d).exp(), (-sigma.g * d).exp(), (-sigma.b * d).exp()))
    }

    /// True when something blocks `ray` before `ray.t_max`.
    #[inline]
    pub fn occluded(&self, ray: &Ray) -> bool {
        if self.alpha_tested {
            self.occluded_alpha(ray)
        } else {
            self.accel.occluded(ray)
        }
    }

    /// Builds the shading record of a hit from the primitive's data.
    #[inline]
    fn surface_hit(&self, ray: &Ray, hit: &Hit) -> SurfaceHit {
        let n_tris = self.triangles.positions.len() as u32;
        if hit.prim >= n_tris {
            let s = &self.spheres[(hit.prim - n_tris) as usize];
            let p_raw = ray.at(hit.t);
            let ng = (p_raw - s.sphere.center).normalize();
            // Reproject onto the surface and bound the error relative to the
            // magnitude of the coordinates, as for triangles.
            let p = s.sphere.center + ng * s.sphere.radius;
            let p_err = (p.abs() + s.sphere.center.abs()) * gamma(5) + Vec3::splat(s.sphere.radius * gamma(5));
            let light = (s.light != NO_LIGHT).then_some(LightId(s.light));
            return SurfaceHit {
                p,
                p_err,
                t: hit.t,
                ng,
                ns: ng,
                uv: Vec2::ZERO,
                front: ray.d.dot(ng) < 0.0,
                material: s.material,
                light,
                prim: hit.prim,
            };
        }
        let mut sh = self.triangle_hit(ray, hit.prim, hit.b1, hit.b2, hit.t);
        if let Some((j, b1, b2, interface)) = self.coincident.at(hit.prim, sh.p, &self.triangles.positions) {
            match interface {
                Some(m) => sh.material = m,
                None => sh = self.triangle_hit(ray, j, b1, b2, hit.t),
            }
        }
        sh
    }

    /// The shading record of a hit on triangle `prim` at barycentrics `(b1, b2)`.
    // Kept inline by force: with the texture coordinates of set 1 and the normal-map branch, the compiler stopped
    // inlining it into the tracers, and the photon pass of cornell-area took 3.4% more instructions per photon
    // (`cargo xtask bench --ci --compare`).
    #[inline(always)]
    fn triangle_hit(&self, ray: &Ray, prim: u32, b1: f32, b2: f32, t: f32) -> SurfaceHit {
        let i = prim as usize;
        let [p0, p1, p2] = self.triangles.positions[i];
        let b0 = 1.0 - b1 - b2;
        // The point from barycentrics, with pbrt-v4's error bound for it plus
        // a floor relative to the coordinates' magnitude.
        let p = p0 * b0 + p1 * b1 + p2 * b2;
        let abs_sum = (p0 * b0).abs() + (p1 * b1).abs() + (p2 * b2).abs();
        let p_err = abs_sum * gamma(7) + Vec3::splat(p.abs().max_element() * gamma(3));
        let ng = (p1 - p0).cross(p2 - p0).normalize();
        let [n0, n1, n2] = self.triangles.normals[i];
        let interp = n0 * b0 + n1 * b1 + n2 * b2;
        let mut ns = match interp.try_normalize() {
            Some(n) if n.dot(ng) > 0.0 => n,
            Some(n) => -n,
            None => ng,
        };
        let [t0, t1, t2] = self.triangles.uvs[i];
        let uv = t0 * b0 + t1 * b1 + t2 * b2;
        let material = self.triangles.material[i];
        if self.normal_mapped {
            ns = self.mapped_normal(i, material, [b0, b1, b2], uv, ns, ng);
        }
        let light = self.triangles.light[i];
        SurfaceHit {
            p,
            p_err,
            t,
            ng,
            ns,
            uv,
            front: ray.d.dot(ng) < 0.0,
            material,
            light: (light != NO_LIGHT).then_some(LightId(light)),
            prim,
        }
    }

    /// The shading normal of triangle `i` under its material's normal map (`ns` without one), out of line so that
    /// scenes without normal maps pay one branch.
    #[inline(never)]
    fn mapped_normal(&self, i: usize, material: MaterialId, b: [f32; 3], uv: Vec2, ns: Vec3, ng: Vec3) -> Vec3 {
        let (Some(t), Some([t0, t1, t2])) = (self.textures.of(material.0), self.triangles.tangents.get(i)) else {
            return ns;
        };
        let uv1 = match self.triangles.uvs1.get(i) {
            Some([u0, u1, u2]) => *u0 * b[0] + *u1 * b[1] + *u2 * b[2],
            None => Vec2::ZERO,
        };
        let uv = [uv, uv1];
        let tangent = *t0 * b[0] + *t1 * b[1] + *t2 * b[2];
        // A mapped normal below the geometric surface would turn reflection
        // into transmission; the interpolated one stays.
        match self.textures.mapped_normal(t, uv, ns, tangent) {
            Some(n) if n.dot(ng) > 0.0 => n,
            _ => ns,
        }
    }

    /// The effects this scene calls for.
    pub fn features(&self) -> SceneFeatures {
        SceneFeatures::of(self)
    }

    /// Radius of the bounding sphere of the scene.
    pub fn radius(&self) -> f32 {
        0.5 * (self.bounds.1 - self.bounds.0).length()
    }
}
