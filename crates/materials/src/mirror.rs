//! A perfect specular reflector.
//!
//! | parameter | meaning |
//! |---|---|
//! | `reflectance` | fraction reflected per channel, in `[0, 1]` |
//!
//! ```toml
//! [materials.mirror]
//! type = "mirror"
//! reflectance = [0.95, 0.95, 0.95]
//! ```

use crate::BsdfSample;
use caustic_math::{Rgb, Vec3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mirror {
    pub reflectance: Rgb,
}

impl Mirror {
    /// The mirror direction, weighted by the reflectance (the delta
    /// distribution's `1 / |cos|` cancels the cosine).
    #[inline]
    pub fn sample(&self, wo: Vec3) -> Option<BsdfSample> {
        if wo.z == 0.0 {
            return None;
        }
        Some(BsdfSample { wi: Vec3::new(-wo.x, -wo.y, wo.z), weight: self.reflectance, pdf: 1.0, delta: true })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing;
    use crate::{Bsdf, TransportMode};

    #[test]
    fn reflects_about_the_normal_with_its_reflectance() {
        let b = Bsdf::Mirror(Mirror { reflectance: Rgb::splat(0.9) });
        for wo in testing::test_directions() {
            let s = b.sample(wo, 0.5, caustic_math::Vec2::splat(0.5), TransportMode::Radiance).unwrap();
            assert!(s.delta);
            assert!((s.wi.z - wo.z).abs() < 1e-6 && (s.wi.x + wo.x).abs() < 1e-6);
            assert_eq!(s.weight, Rgb::splat(0.9));
            assert_eq!(b.eval(wo, s.wi), Rgb::BLACK);
            assert_eq!(b.pdf(wo, s.wi), 0.0);
        }
    }

    #[test]
    fn energy_is_the_reflectance() {
        let b = Bsdf::Mirror(Mirror { reflectance: Rgb::WHITE });
        for wo in testing::test_directions() {
            let a = testing::albedo(&b, wo, TransportMode::Radiance, 3);
            assert!((a.average() - 1.0).abs() < 1e-6);
        }
    }
}
