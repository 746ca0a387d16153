//! Lambertian reflection.
//!
//! | parameter | meaning |
//! |---|---|
//! | `reflectance` | albedo per channel, in `[0, 1]` |
//!
//! ```toml
//! [materials.wall]
//! type = "diffuse"
//! reflectance = [0.8, 0.8, 0.8]
//! two_sided = true   # false: the back face is black
//! ```
//!
//! The lobe reflects into the hemisphere of `wo`, whichever side that is;
//! one-sidedness is decided by the [`crate::Material`], which hands out a
//! black BSDF for the back of a one-sided surface.

use crate::{same_hemisphere, BsdfSample};
use caustic_math::{Rgb, Vec2, Vec3, INV_PI};
use caustic_sampling::warp;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Diffuse {
    pub reflectance: Rgb,
}

impl Diffuse {
    /// `f = reflectance / pi` for directions on the same side.
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Rgb {
        if same_hemisphere(wo, wi) {
            self.reflectance * INV_PI
        } else {
            Rgb::BLACK
        }
    }

    /// Cosine-weighted density on the side of `wo`.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if same_hemisphere(wo, wi) {
            warp::cosine_hemisphere_pdf(wi.z.abs())
        } else {
            0.0
        }
    }

    /// Cosine-weighted sampling, for which `f cos / pdf` is the reflectance.
    #[inline]
    pub fn sample(&self, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
        if wo.z == 0.0 || self.reflectance.is_black() {
            return None;
        }
        let mut wi = warp::cosine_hemisphere(u);
        if wo.z < 0.0 {
            wi.z = -wi.z;
        }
        let pdf = warp::cosine_hemisphere_pdf(wi.z.abs());
        if pdf <= 0.0 {
            return None;
        }
        Some(BsdfSample { wi, weight: self.reflectance, pdf, delta: false })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing;
    use crate::{Bsdf, TransportMode};

    fn bsdf() -> Bsdf {
        Bsdf::Diffuse(Diffuse { reflectance: Rgb::new(0.8, 0.5, 0.2) })
    }

    #[test]
    fn sampling_matches_pdf_chi_square() {
        for wo in testing::test_directions() {
            testing::chi_square(&bsdf(), wo, TransportMode::Radiance, 11);
        }
    }

    #[test]
    fn eval_pdf_and_weight_are_consistent() {
        for wo in testing::test_directions() {
            testing::check_weight_consistency(&bsdf(), wo, 12);
        }
    }

    #[test]
    fn energy_is_conserved_and_reciprocal() {
        for wo in testing::test_directions() {
            let albedo = testing::albedo(&bsdf(), wo, TransportMode::Radiance, 13);
            // With cosine sampling every sample weighs exactly the reflectance.
            assert!((albedo.r - 0.8).abs() < 1e-4 && (albedo.b - 0.2).abs() < 1e-4);
        }
        testing::check_reciprocity(&bsdf(), 14);
    }
}
