use crate::{intersect_triangle, Sphere};
use caustic_math::{Ray, Vec3, Vec3A};
use obvhs::cwbvh::CwBvh;
use obvhs::triangle::Triangle;
use obvhs::BvhBuildParams;
use std::time::Duration;

/// Which ray-tracing kernel answers queries. Chosen once per render.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum AccelBackend {
    /// obvhs' compressed wide BVH (CWBVH), the native backend.
    #[default]
    Obvhs,
}

impl std::str::FromStr for AccelBackend {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "obvhs" => Ok(AccelBackend::Obvhs),
            "embree" => Err("the Embree backend is not available in this build of Caustic".into()),
            other => Err(format!("unknown acceleration backend `{other}` (expected `obvhs` or `embree`)")),
        }
    }
}

/// The closest hit: primitive id (triangles first, then spheres, in the order
/// given to [`Accel::build`]), distance, and barycentrics `(b1, b2)` for a
/// triangle (zero for a sphere).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub prim: u32,
    pub t: f32,
    pub b1: f32,
    pub b2: f32,
}

/// Closest-hit and occlusion queries over triangles and analytic spheres.
///
/// Triangles live in an obvhs CWBVH and are stored in the BVH's leaf order so
/// that a leaf's triangles are adjacent in memory; `leaf_to_prim` maps back to
/// the caller's ids. Spheres are few (they are spherical lights) and are
/// tested by brute force after the BVH.
pub struct Accel {
    bvh: Option<CwBvh>,
    leaf_tris: Vec<[Vec3A; 3]>,
    leaf_to_prim: Vec<u32>,
    spheres: Vec<Sphere>,
    triangle_count: u32,
}

impl std::fmt::Debug for Accel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Accel").field("triangles", &self.triangle_count).field("spheres", &self.spheres.len()).finish()
    }
}

impl Accel {
    /// Builds the structure over `triangles` (ids `0..n`) and `spheres`
    /// (ids `n..n + m`).
    pub fn build(triangles: &[[Vec3; 3]], spheres: &[Sphere], _backend: AccelBackend) -> Self {
        let tris: Vec<Triangle> =
            triangles.iter().map(|t| Triangle { v0: t[0].into(), v1: t[1].into(), v2: t[2].into() }).collect();
        let (bvh, leaf_tris, leaf_to_prim) = if tris.is_empty() {
            (None, Vec::new(), Vec::new())
        } else {
            let mut build_time = Duration::ZERO;
            let bvh =
                obvhs::cwbvh::builder::build_cwbvh_from_tris(&tris, BvhBuildParams::medium_build(), &mut build_time);
            let leaf_to_prim = bvh.primitive_indices.clone();
            let leaf_tris = leaf_to_prim.iter().map(|&i| {
                let t = &tris[i as usize];
                [t.v0, t.v1, t.v2]
            });
            (Some(bvh), leaf_tris.collect(), leaf_to_prim)
        };
        Self { bvh, leaf_tris, leaf_to_prim, spheres: spheres.to_vec(), triangle_count: triangles.len() as u32 }
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> u32 {
        self.triangle_count
    }

    /// The closest hit along `ray` with `0 < t < ray.t_max`.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        let mut t_max = ray.t_max;
        if let Some(bvh) = &self.bvh {
            let o = Vec3A::from(ray.o);
            let d = Vec3A::from(ray.d);
            let bray = obvhs::ray::Ray::new(o, d, 0.0, ray.t_max);
            let mut rh = obvhs::ray::RayHit::none();
            let mut bary = (0.0f32, 0.0f32);
            let tris = &self.leaf_tris;
            bvh.ray_traverse(bray, &mut rh, |r, id| {
                let [p0, p1, p2] = tris[id];
                match intersect_triangle(ray.o, ray.d, r.tmax, p0.into(), p1.into(), p2.into()) {
                    Some(h) => {
                        bary = (h.b1, h.b2);
                        h.t
                    }
                    None => f32::INFINITY,
                }
            });
            if rh.t < ray.t_max {
                t_max = rh.t;
                let prim = self.leaf_to_prim[rh.primitive_id as usize];
                best = Some(Hit { prim, t: rh.t, b1: bary.0, b2: bary.1 });
            }
        }
        let r = Ray::with_max(ray.o, ray.d, t_max);
        for (i, s) in self.spheres.iter().enumerate() {
            if let Some(t) = s.intersect(&Ray { t_max, ..r }) {
                t_max = t;
                best = Some(Hit { prim: self.triangle_count + i as u32, t, b1: 0.0, b2: 0.0 });
            }
        }
        best
    }

    /// True when anything lies along `ray` with `0 < t < ray.t_max`.
    #[inline]
    pub fn occluded(&self, ray: &Ray) -> bool {
        if self.spheres.iter().any(|s| s.intersect(ray).is_some()) {
            return true;
        }
        let Some(bvh) = &self.bvh else { return false };
        let bray = obvhs::ray::Ray::new(Vec3A::from(ray.o), Vec3A::from(ray.d), 0.0, ray.t_max);
        let tris = &self.leaf_tris;
        !bvh.ray_traverse_miss(bray, |r, id| {
            let [p0, p1, p2] = tris[id];
            intersect_triangle(ray.o, ray.d, r.tmax, p0.into(), p1.into(), p2.into()).map_or(f32::INFINITY, |h| h.t)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::procedural;
    use caustic_math::Mat4;

    #[test]
    fn bvh_agrees_with_brute_force() {
        let mut mesh = procedural::torus(1.0, 0.3, 24);
        let mut s = procedural::sphere(12);
        s.transform(&Mat4::from_translation(Vec3::new(0.0, 0.0, 1.5)));
        mesh.append(&s);
        let tris: Vec<[Vec3; 3]> = (0..mesh.triangle_count()).map(|i| mesh.triangle(i)).collect();
        let spheres = [Sphere { center: Vec3::new(0.5, 0.5, -1.0), radius: 0.4 }];
        let accel = Accel::build(&tris, &spheres, AccelBackend::Obvhs);
        let mut state = 12345u64;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        };
        let mut hits = 0;
        for _ in 0..2000 {
            let o = Vec3::new(next(), next(), next()) * 3.0;
            let d = Vec3::new(next(), next(), next()).normalize();
            let ray = Ray::new(o, d);
            let mut brute: Option<(u32, f32)> = None;
            for (i, t) in tris.iter().enumerate() {
                if let Some(h) = crate::triangle::intersect_triangle_ray(&ray, *t) {
                    if brute.is_none_or(|b| h.t < b.1) {
                        brute = Some((i as u32, h.t));
                    }
                }
            }
            if let Some(t) = spheres[0].intersect(&ray) {
                if brute.is_none_or(|b| t < b.1) {
                    brute = Some((tris.len() as u32, t));
                }
            }
            let got = accel.intersect(&ray);
            assert_eq!(got.map(|h| h.prim), brute.map(|b| b.0));
            assert_eq!(accel.occluded(&ray), brute.is_some());
            hits += brute.is_some() as u32;
        }
        assert!(hits > 200);
    }

    #[test]
    fn empty_scene_never_hits() {
        let accel = Accel::build(&[], &[], AccelBackend::Obvhs);
        assert!(accel.intersect(&Ray::new(Vec3::ZERO, Vec3::Z)).is_none());
        assert!(!accel.occluded(&Ray::new(Vec3::ZERO, Vec3::Z)));
    }
}
