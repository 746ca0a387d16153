use crate::{Camera, Coincident, LightId, LightSet, SceneFeatures};
use caustic_geometry::{Accel, Hit, Sphere};
use caustic_materials::{Material, MaterialId};
use caustic_math::{gamma, Ray, Rgb, Vec2, Vec3};

/// Sentinel for "this primitive is not part of a light".
pub const NO_LIGHT: u32 = u32::MAX;

/// Per-triangle data, indexed by the primitive id the [`Accel`] returns.
#[derive(Clone, Debug, Default)]
pub struct Triangles {
    pub positions: Vec<[Vec3; 3]>,
    /// Per-corner shading normals; all zero when the mesh had none.
    pub normals: Vec<[Vec3; 3]>,
    pub uvs: Vec<[Vec2; 3]>,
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
}

impl Scene {
    /// The material of a hit.
    #[inline]
    pub fn material(&self, id: MaterialId) -> &Material {
        &self.materials[id.0 as usize]
    }

    /// The closest surface along `ray`.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<SurfaceHit> {
        let hit = self.accel.intersect(ray)?;
        Some(self.surface_hit(ray, &hit))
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
        self.accel.occluded(ray)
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
    #[inline]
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
        let ns = match interp.try_normalize() {
            Some(n) if n.dot(ng) > 0.0 => n,
            Some(n) => -n,
            None => ng,
        };
        let [t0, t1, t2] = self.triangles.uvs[i];
        let light = self.triangles.light[i];
        SurfaceHit {
            p,
            p_err,
            t,
            ng,
            ns,
            uv: t0 * b0 + t1 * b1 + t2 * b2,
            front: ray.d.dot(ng) < 0.0,
            material: self.triangles.material[i],
            light: (light != NO_LIGHT).then_some(LightId(light)),
            prim,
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
