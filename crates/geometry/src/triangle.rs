use caustic_math::{Ray, Vec3, Vec3A};

/// Distance and barycentrics `(b1, b2)` of a ray-triangle hit; the hit point
/// is `(1 - b1 - b2) p0 + b1 p1 + b2 p2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    pub t: f32,
    pub b1: f32,
    pub b2: f32,
}

/// Möller-Trumbore ray-triangle intersection for hits with `0 < t < t_max`.
///
/// Degenerate triangles (zero area) yield a zero determinant and are never
/// hit, so they cannot produce NaN normals downstream.
#[inline(always)]
pub fn intersect_triangle(o: Vec3, d: Vec3, t_max: f32, p0: Vec3, p1: Vec3, p2: Vec3) -> Option<TriangleHit> {
    intersect_triangle_edges(o.into(), d.into(), t_max, p0.into(), (p1 - p0).into(), (p2 - p0).into())
}

/// The test of [`intersect_triangle`] for a triangle stored as its first
/// vertex and the edges `e1 = p1 - p0`, `e2 = p2 - p0`, in SIMD vectors.
///
/// The edges are those [`intersect_triangle`] computes, and every product
/// and sum is rounded in the same order (glam's `Vec3A` dot product adds x,
/// y and z left to right, as `Vec3`'s does), so both give the same bits.
/// Storing the edges saves their six subtractions on every test.
#[inline(always)]
pub fn intersect_triangle_edges(
    o: Vec3A,
    d: Vec3A,
    t_max: f32,
    p0: Vec3A,
    e1: Vec3A,
    e2: Vec3A,
) -> Option<TriangleHit> {
    let pv = d.cross(e2);
    let det = e1.dot(pv);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let inv_det = 1.0 / det;
    let tv = o - p0;
    let b1 = tv.dot(pv) * inv_det;
    if !(0.0..=1.0).contains(&b1) {
        return None;
    }
    let qv = tv.cross(e1);
    let b2 = d.dot(qv) * inv_det;
    if b2 < 0.0 || b1 + b2 > 1.0 {
        return None;
    }
    let t = e2.dot(qv) * inv_det;
    if t > 0.0 && t < t_max {
        Some(TriangleHit { t, b1, b2 })
    } else {
        None
    }
}

/// Convenience wrapper for a [`Ray`].
#[inline]
pub fn intersect_triangle_ray(ray: &Ray, p: [Vec3; 3]) -> Option<TriangleHit> {
    intersect_triangle(ray.o, ray.d, ray.t_max, p[0], p[1], p[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hits_inside_and_misses_outside() {
        let p = [Vec3::ZERO, Vec3::X, Vec3::Y];
        let h = intersect_triangle_ray(&Ray::new(Vec3::new(0.25, 0.25, 1.0), -Vec3::Z), p).unwrap();
        assert!((h.t - 1.0).abs() < 1e-6 && (h.b1 - 0.25).abs() < 1e-6 && (h.b2 - 0.25).abs() < 1e-6);
        assert!(intersect_triangle_ray(&Ray::new(Vec3::new(0.75, 0.75, 1.0), -Vec3::Z), p).is_none());
        assert!(intersect_triangle_ray(&Ray::new(Vec3::new(0.25, 0.25, 1.0), Vec3::Z), p).is_none());
        let degenerate = [Vec3::ZERO, Vec3::X, Vec3::X * 2.0];
        assert!(intersect_triangle_ray(&Ray::new(Vec3::new(0.5, 0.0, 1.0), -Vec3::Z), degenerate).is_none());
    }
}
