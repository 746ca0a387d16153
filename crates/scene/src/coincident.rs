//! Surfaces that coincide with a dielectric face, facing the other way: two
//! glass volumes touching, or glass resting on a floor.
//!
//! Where two faces lie in one plane, which of them a ray reports first is
//! decided by rounding, and the ray spawned after the first starts beyond
//! both, so the second is never seen. At a face shared by two glass volumes
//! the ray would then refract as if it left glass for air (and reflect
//! totally at steep angles, a mirror inside the glass); at glass on a floor
//! it would pass under the floor. So the scene finds, when it is built, the
//! faces that lie in the plane of each dielectric triangle with the opposite
//! orientation, and when a hit on that triangle lies on one of them:
//!
//! - if the other face is dielectric too, the hit is an interface between
//!   the two media: a dielectric of index `n_this / n_other` relative to
//!   this triangle's front (the other volume is in front of it), with no
//!   tint, absorbing behind it as this volume does and in front as the other
//!   does; with equal indices it is invisible;
//! - otherwise the hit is on the other surface (the floor), as if that face
//!   had been reported first.

use caustic_materials::{Material, MaterialId, MaterialKind};
use caustic_math::glam::DVec3;
use caustic_math::{Rgb, Vec3};

/// For each dielectric triangle, the triangles in its plane facing the other
/// way, with the material a hit on them takes.
#[derive(Clone, Debug, Default)]
pub struct Coincident {
    /// `first[i]..first[i + 1]` indexes `twins` for triangle `i`; empty when
    /// no triangle of the scene has a coincident face.
    first: Vec<u32>,
    /// The coincident triangle and, when both are dielectric, the interface
    /// material; `None` when the hit moves to the other surface.
    twins: Vec<(u32, Option<MaterialId>)>,
}

/// Plane distance tolerance in units of the largest coordinate magnitude:
/// far above f32 rounding (6e-8), far below any deliberate gap.
const PLANE_TOLERANCE: f64 = 1e-6;
/// Barycentric tolerance of the test whether a hit lies on a coincident face.
const INSIDE_TOLERANCE: f32 = 1e-6;

impl Coincident {
    /// Finds the coincident faces of the dielectric triangles in `positions`
    /// and appends the interface materials they need to `materials` (and
    /// their names to `names`).
    pub fn find(
        positions: &[[Vec3; 3]],
        triangle_material: &[MaterialId],
        materials: &mut Vec<Material>,
        names: &mut Vec<String>,
    ) -> Self {
        let ior = |m: MaterialId, materials: &[Material]| match materials[m.0 as usize].kind {
            MaterialKind::Dielectric { ior, .. } => Some(ior),
            _ => None,
        };
        if !triangle_material.iter().any(|&m| ior(m, materials).is_some()) {
            return Self::default();
        }
        // Planes n . x = d in f64; opposite coincident faces have n' = -n and
        // d' = -d, so sorting by |d| puts candidates next to each other.
        let planes: Vec<(DVec3, f64, f64)> = positions
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|p| p.as_dvec3());
                let n = (b - a).cross(c - a).normalize_or_zero();
                let scale = a.abs().max(b.abs()).max(c.abs()).max_element().max((b - a).length());
                (n, n.dot(a), scale)
            })
            .collect();
        let mut order: Vec<u32> = (0..positions.len() as u32).collect();
        order.sort_by(|&i, &j| planes[i as usize].1.abs().total_cmp(&planes[j as usize].1.abs()));
        let keys: Vec<f64> = order.iter().map(|&i| planes[i as usize].1.abs()).collect();
        let mut rank = vec![0u32; positions.len()];
        for (r, &i) in order.iter().enumerate() {
            rank[i as usize] = r as u32;
        }
        // The sorted triangles whose |d| lies within `window` of `d`.
        let near = |d: f64, window: f64| {
            let lo = keys.partition_point(|&k| k < d.abs() - window);
            let hi = keys.partition_point(|&k| k <= d.abs() + window);
            &order[lo..hi]
        };
        let mut interface_ids: Vec<((MaterialId, MaterialId), MaterialId)> = Vec::new();
        let mut lists: Vec<Vec<(u32, Option<MaterialId>)>> = vec![Vec::new(); positions.len()];
        let mut any = false;
        // Whether triangle j lies on dielectric triangle i, facing the other
        // way; if so, j joins i's list.
        let mut consider = |i: usize, j: usize, materials: &mut Vec<Material>, names: &mut Vec<String>| {
            let (n, d, scale) = planes[i];
            let (nj, dj, sj) = planes[j];
            let eps = PLANE_TOLERANCE * scale.max(sj);
            if j == i || n.dot(nj) > -(1.0 - 1e-6) || (d + dj).abs() > eps {
                return;
            }
            let (bmin, bmax) = bounds(&positions[i]);
            let other = &positions[j];
            let (omin, omax) = bounds(other);
            let e = eps as f32;
            if (omin.cmpgt(bmax + Vec3::splat(e)) | bmin.cmpgt(omax + Vec3::splat(e))).any() {
                return;
            }
            if other.iter().any(|p| (n.dot(p.as_dvec3()) - d).abs() > eps) {
                return;
            }
            let (mi, mj) = (triangle_material[i], triangle_material[j]);
            let ni = ior(mi, materials).unwrap_or(1.0);
            let interface = ior(mj, materials).map(|nj| match interface_ids.iter().find(|(k, _)| *k == (mi, mj)) {
                Some((_, id)) => *id,
                None => {
                    let id = MaterialId(materials.len() as u32);
                    // The interface keeps the ratio of the d-line indices and does
                    // not disperse: the ratio of two Cauchy laws is not one.
                    // Behind the face is this triangle's volume, in front the other's: each absorbs as it does.
                    let absorption = caustic_materials::Absorption {
                        back: materials[mi.0 as usize].absorption.back,
                        front: materials[mj.0 as usize].absorption.back,
                    };
                    materials.push(Material {
                        absorption,
                        ..Material::new(MaterialKind::Dielectric { ior: ni / nj, tint: Rgb::WHITE, cauchy_b: 0.0 })
                    });
                    names.push(format!("interface of {} and {}", names[mi.0 as usize], names[mj.0 as usize]));
                    interface_ids.push(((mi, mj), id));
                    id
                }
            });
            lists[i].push((j as u32, interface));
            any = true;
        };
        // A pair's tolerance is set by the larger of its two scales, so each
        // pair is looked for from the triangle of the larger scale, within a
        // window of that triangle's own scale. One window of the largest scale
        // in the scene for all would make one huge or distant object scan
        // every triangle for every dielectric one.
        for i in 0..positions.len() {
            let (n, d, scale) = planes[i];
            if n == DVec3::ZERO {
                continue;
            }
            let window = 4.0 * PLANE_TOLERANCE * scale;
            let i_is_dielectric = ior(triangle_material[i], materials).is_some();
            for &j in near(d, window) {
                let j = j as usize;
                let sj = planes[j].2;
                // i is the larger of the pair: i's own list when it is glass,
                // and j's when j is the glass of the smaller scale.
                if i_is_dielectric && sj <= scale {
                    consider(i, j, materials, names);
                }
                if sj < scale && ior(triangle_material[j], materials).is_some() {
                    consider(j, i, materials, names);
                }
            }
        }
        // The order the single sorted scan gave, whichever triangle found a pair.
        for l in &mut lists {
            l.sort_by_key(|&(j, _)| rank[j as usize]);
        }
        if !any {
            return Self::default();
        }
        let mut first = Vec::with_capacity(positions.len() + 1);
        let mut twins = Vec::new();
        for l in lists {
            first.push(twins.len() as u32);
            twins.extend(l);
        }
        first.push(twins.len() as u32);
        Self { first, twins }
    }

    /// True when no triangle has a coincident face.
    pub fn is_empty(&self) -> bool {
        self.twins.is_empty()
    }

    /// The coincident face of triangle `i` that the point `p` lies on, if
    /// any: the face, its barycentrics `(b1, b2)` at `p`, and the interface
    /// material when both are dielectric.
    #[inline]
    pub fn at(&self, i: u32, p: Vec3, positions: &[[Vec3; 3]]) -> Option<(u32, f32, f32, Option<MaterialId>)> {
        if self.twins.is_empty() {
            return None;
        }
        let range = self.first[i as usize] as usize..self.first[i as usize + 1] as usize;
        self.twins[range].iter().find_map(|&(j, m)| {
            let (b1, b2) = barycentrics(&positions[j as usize], p)?;
            Some((j, b1, b2, m))
        })
    }
}

fn bounds(t: &[Vec3; 3]) -> (Vec3, Vec3) {
    (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]))
}

/// Barycentrics `(b1, b2)` of `p` projected on the plane of `t`, when the
/// projection lies inside `t` (within [`INSIDE_TOLERANCE`]).
#[inline]
fn barycentrics(t: &[Vec3; 3], p: Vec3) -> Option<(f32, f32)> {
    let (e1, e2, v) = (t[1] - t[0], t[2] - t[0], p - t[0]);
    let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let (v1, v2) = (v.dot(e1), v.dot(e2));
    let det = d11 * d22 - d12 * d12;
    // Also false for NaN: a degenerate face holds no point.
    if det.is_nan() || det <= 0.0 {
        return None;
    }
    let b1 = (d22 * v1 - d12 * v2) / det;
    let b2 = (d11 * v2 - d12 * v1) / det;
    let inside = b1 >= -INSIDE_TOLERANCE && b2 >= -INSIDE_TOLERANCE && b1 + b2 <= 1.0 + INSIDE_TOLERANCE;
    inside.then(|| (b1.clamp(0.0, 1.0), b2.clamp(0.0, 1.0 - b1.clamp(0.0, 1.0))))
}
