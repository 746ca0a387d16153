use caustic_math::{Ray, Vec3};

/// An analytic sphere, used for spherical lights: exact intersection and
/// exact solid-angle sampling need the true surface, not a tessellation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    pub center: Vec3,
    pub radius: f32,
}

impl Sphere {
    /// Nearest hit with `0 < t < t_max`. The quadratic is solved in f64 from
    /// the ray origin relative to the centre, which keeps the roots accurate
    /// for small spheres far from the origin.
    #[inline]
    pub fn intersect(&self, ray: &Ray) -> Option<f32> {
        let oc = (ray.o - self.center).as_dvec3();
        let d = ray.d.as_dvec3();
        let a = d.length_squared();
        let b = oc.dot(d);
        let r = self.radius as f64;
        // The discriminant b^2 - a (|oc|^2 - r^2) written as a r^2 - |oc x d|^2
        // (pbrt-v4's form), which does not cancel catastrophically.
        let disc = a * r * r - oc.cross(d).length_squared();
        if disc < 0.0 {
            return None;
        }
        let sq = disc.sqrt();
        let q = if b > 0.0 { -(b + sq) } else { -(b - sq) };
        let (mut t0, mut t1) = (q / a, (oc.length_squared() - r * r) / q);
        if t0 > t1 {
            std::mem::swap(&mut t0, &mut t1);
        }
        let t_max = ray.t_max as f64;
        // Hits closer than a relative bound of the distance are the surface
        // the ray left; rejecting them is the sphere's self-intersection guard.
        let eps = 1e-5 * r;
        for t in [t0, t1] {
            if t > eps && t < t_max && t.is_finite() {
                return Some(t as f32);
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hits_from_outside_and_inside() {
        let s = Sphere { center: Vec3::new(0.0, 0.0, 5.0), radius: 1.0 };
        let t = s.intersect(&Ray::new(Vec3::ZERO, Vec3::Z)).unwrap();
        assert!((t - 4.0).abs() < 1e-5);
        let t = s.intersect(&Ray::new(Vec3::new(0.0, 0.0, 5.0), Vec3::Z)).unwrap();
        assert!((t - 1.0).abs() < 1e-5);
        assert!(s.intersect(&Ray::new(Vec3::ZERO, -Vec3::Z)).is_none());
        assert!(s.intersect(&Ray::new(Vec3::new(2.0, 0.0, 0.0), Vec3::Z)).is_none());
    }
}
