//! Error-bounded ray origins, after pbrt-v4 ("Managing Rounding Error").
//!
//! A hit point computed in floating point lies within a small box `p_err`
//! around the true surface point. Offsetting the origin of a spawned ray along
//! the geometric normal by the projection of that box, then rounding away from
//! the surface, guarantees that the new ray cannot re-hit the surface it left.
//! Because the bound is relative to the magnitude of the coordinates, it works
//! at any scene scale, unlike a fixed epsilon.

use glam::Vec3;

/// Bound on the relative error of `n` floating-point operations: `n u / (1 - n u)`.
#[inline]
pub fn gamma(n: i32) -> f32 {
    let e = f32::EPSILON * 0.5 * n as f32;
    e / (1.0 - e)
}

/// The smallest f32 greater than `v` (identity on +inf and NaN).
#[inline]
pub fn next_float_up(v: f32) -> f32 {
    if v.is_infinite() && v > 0.0 || v.is_nan() {
        return v;
    }
    let v = if v == -0.0 { 0.0 } else { v };
    let bits = v.to_bits();
    let bits = if v >= 0.0 { bits + 1 } else { bits - 1 };
    f32::from_bits(bits)
}

/// The largest f32 less than `v` (identity on -inf and NaN).
#[inline]
pub fn next_float_down(v: f32) -> f32 {
    if v.is_infinite() && v < 0.0 || v.is_nan() {
        return v;
    }
    let v = if v == 0.0 { -0.0 } else { v };
    let bits = v.to_bits();
    let bits = if v > 0.0 { bits - 1 } else { bits + 1 };
    f32::from_bits(bits)
}

/// Offsets the point `p` with error bound `p_err` off the surface with
/// geometric normal `n`, to the side that the direction `w` points into.
#[inline]
pub fn offset_ray_origin(p: Vec3, p_err: Vec3, n: Vec3, w: Vec3) -> Vec3 {
    let d = n.abs().dot(p_err);
    let mut offset = d * n;
    if w.dot(n) < 0.0 {
        offset = -offset;
    }
    let mut po = p + offset;
    for i in 0..3 {
        if offset[i] > 0.0 {
            po[i] = next_float_up(po[i]);
        } else if offset[i] < 0.0 {
            po[i] = next_float_down(po[i]);
        }
    }
    po
}

/// A ray leaving the surface point `p` in direction `w`.
#[inline]
pub fn spawn_ray(p: Vec3, p_err: Vec3, n: Vec3, w: Vec3) -> crate::Ray {
    crate::Ray::new(offset_ray_origin(p, p_err, n, w), w)
}

/// A shadow ray from the surface point `p` towards the point `target`,
/// stopping just short of it (`1 - shadow_epsilon` of the way, as pbrt does).
#[inline]
pub fn spawn_ray_to(p: Vec3, p_err: Vec3, n: Vec3, target: Vec3) -> crate::Ray {
    let o = offset_ray_origin(p, p_err, n, target - p);
    let d = target - o;
    let dist = d.length();
    crate::Ray::with_max(o, d / dist, dist * (1.0 - 1e-4))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn next_float_steps_by_one_ulp() {
        assert!(next_float_up(1.0) > 1.0);
        assert!(next_float_down(1.0) < 1.0);
        assert_eq!(next_float_down(next_float_up(1.0)), 1.0);
        assert!(next_float_up(0.0) > 0.0);
        assert!(next_float_down(0.0) < 0.0);
        assert!(next_float_up(-1.0) > -1.0);
    }

    #[test]
    fn offset_is_on_the_side_of_w_at_every_scale() {
        for scale in [1e-4f32, 1.0, 1e4] {
            let p = Vec3::new(0.3, 0.7, 0.0) * scale;
            let err = Vec3::splat(p.abs().max_element()) * gamma(7);
            let n = Vec3::Z;
            let up = offset_ray_origin(p, err, n, Vec3::new(0.1, 0.0, 1.0));
            let down = offset_ray_origin(p, err, n, Vec3::new(0.1, 0.0, -1.0));
            assert!(up.z > 0.0 && down.z < 0.0, "scale {scale}");
        }
    }
}
