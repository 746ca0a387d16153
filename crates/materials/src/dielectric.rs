//! A smooth dielectric interface (glass, water) with exact unpolarised
//! Fresnel reflection and total internal reflection.
//!
//! | parameter | meaning |
//! |---|---|
//! | `ior` | index of refraction inside, relative to outside (default 1.5) |
//! | `tint` | transmittance per channel applied at each refraction (default white) |
//!
//! ```toml
//! [materials.glass]
//! type = "dielectric"
//! ior = 1.5
//! tint = [1.0, 1.0, 1.0]
//! ```
//!
//! The front (outside) is the side the geometric normal points to. Reflection
//! or refraction is chosen with probability equal to the Fresnel reflectance,
//! so each sample weighs one (times the tint for refraction). Camera paths
//! (radiance) are scaled by `1 / eta'^2` on refraction, where `eta'` is the
//! index ratio crossed; photons (importance) are not.

use crate::{fresnel, BsdfSample, TransportMode};
use caustic_math::{Rgb, Vec3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dielectric {
    pub ior: f32,
    pub tint: Rgb,
}

impl Dielectric {
    /// Chooses reflection with probability `F(cos wo)`, refraction otherwise.
    #[inline]
    pub fn sample(&self, wo: Vec3, u_lobe: f32, mode: TransportMode) -> Option<BsdfSample> {
        if wo.z == 0.0 {
            return None;
        }
        let f = fresnel::dielectric(wo.z, self.ior);
        if u_lobe < f {
            return Some(BsdfSample { wi: Vec3::new(-wo.x, -wo.y, wo.z), weight: Rgb::WHITE, pdf: f, delta: true });
        }
        let (wi, etap) = fresnel::refract(wo, self.ior)?;
        let scale = match mode {
            TransportMode::Radiance => 1.0 / (etap * etap),
            TransportMode::Importance => 1.0,
        };
        Some(BsdfSample { wi, weight: self.tint * scale, pdf: 1.0 - f, delta: true })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing;
    use crate::Bsdf;
    use caustic_math::Vec2;

    #[test]
    fn lobe_frequencies_follow_fresnel() {
        // The choice between reflection and refraction is a Bernoulli trial
        // with p = F; over n trials the count has standard deviation
        // sqrt(n F (1 - F)).
        let b = Bsdf::Dielectric(Dielectric { ior: 1.5, tint: Rgb::WHITE });
        let mut rng = caustic_sampling::PathRng::new(5, 0, 0);
        use caustic_sampling::Sampler;
        for wo in testing::test_directions() {
            let f = fresnel::dielectric(wo.z, 1.5) as f64;
            let n = 20_000;
            let mut reflected = 0;
            for _ in 0..n {
                let s = b.sample(wo, rng.next_1d(), Vec2::ZERO, TransportMode::Importance).unwrap();
                if s.wi.z * wo.z > 0.0 {
                    reflected += 1;
                    assert!((s.pdf as f64 - f).abs() < 1e-6);
                } else {
                    assert!((s.pdf as f64 - (1.0 - f)).abs() < 1e-6);
                }
            }
            let sigma = (n as f64 * f * (1.0 - f)).sqrt().max(1.0);
            assert!((reflected as f64 - n as f64 * f).abs() < 5.0 * sigma, "wo {wo:?}");
        }
    }

    #[test]
    fn energy_is_conserved_for_clear_glass_in_importance_mode() {
        let b = Bsdf::Dielectric(Dielectric { ior: 1.5, tint: Rgb::WHITE });
        for wo in testing::test_directions() {
            let a = testing::albedo(&b, wo, TransportMode::Importance, 7);
            assert!((a.average() - 1.0).abs() < 1e-6, "wo {wo:?} albedo {a:?}");
        }
    }

    #[test]
    fn radiance_mode_scales_by_inverse_eta_squared() {
        let b = Bsdf::Dielectric(Dielectric { ior: 1.5, tint: Rgb::WHITE });
        let wo = Vec3::Z;
        // u_lobe = 0.99 > F = 0.04 selects refraction into the glass.
        let s = b.sample(wo, 0.99, Vec2::ZERO, TransportMode::Radiance).unwrap();
        assert!(s.wi.z < 0.0);
        assert!((s.weight.r - 1.0 / 2.25).abs() < 1e-6);
        let s = b.sample(-wo, 0.99, Vec2::ZERO, TransportMode::Radiance).unwrap();
        assert!((s.weight.r - 2.25).abs() < 1e-5);
    }

    #[test]
    fn total_internal_reflection_reflects_everything() {
        let b = Bsdf::Dielectric(Dielectric { ior: 1.5, tint: Rgb::WHITE });
        let wo = Vec3::new(0.9, 0.0, -(1.0f32 - 0.81).sqrt());
        for u in [0.0, 0.5, 0.999] {
            let s = b.sample(wo, u, Vec2::ZERO, TransportMode::Radiance).unwrap();
            assert!(s.wi.z < 0.0 && (s.wi.x + 0.9).abs() < 1e-6);
            assert_eq!(s.weight, Rgb::WHITE);
        }
    }

    /// One refraction by `b` at a face of outward normal `n`, in world
    /// coordinates; `None` unless the sample is a transmission.
    fn refract_world(b: &Bsdf, n: Vec3, d: Vec3) -> Option<Vec3> {
        let frame = caustic_math::Frame::from_normal(n);
        let wo = frame.to_local(-d);
        // u_lobe just below 1 takes refraction whenever F < 1.
        let s = b.sample(wo, 0.999_999, Vec2::ZERO, TransportMode::Importance)?;
        (s.wi.z * wo.z < 0.0).then(|| frame.to_world(s.wi))
    }

    #[test]
    fn a_dispersive_prism_deviates_each_wavelength_as_snell_says() {
        // A 60-degree prism of dense flint (n_d 1.785, V_d 25.8) in the xy
        // plane, apex up: the ray enters the left face at i1 = 70 degrees and
        // leaves the right one. Snell's law gives sin r1 = sin i1 / n,
        // r2 = A - r1, sin e2 = n sin r2 and the deviation i1 + e2 - A.
        let (apex, i1) = (60f64.to_radians(), 70f64.to_radians());
        let b = crate::cauchy_b_from_abbe(1.785, 25.8);
        let glass = crate::Material::new(crate::MaterialKind::Dielectric { ior: 1.785, tint: Rgb::WHITE, cauchy_b: b });
        let half = apex / 2.0;
        let n1 = Vec3::new(-half.cos() as f32, half.sin() as f32, 0.0);
        let n2 = Vec3::new(half.cos() as f32, half.sin() as f32, 0.0);
        // The inward normal of the left face points at -A/2; the ray makes
        // i1 with it.
        let a0 = -half + i1;
        let d0 = Vec3::new(a0.cos() as f32, a0.sin() as f32, 0.0);
        let mut last = f64::INFINITY;
        for lambda in [450.0f32, 500.0, 550.0, 600.0, 650.0] {
            let n = crate::cauchy_ior(1.785, b, lambda) as f64;
            let bsdf = glass.bsdf_at(true, lambda);
            let d1 = refract_world(&bsdf, n1, d0).expect("enters");
            let d2 = refract_world(&bsdf, n2, d1).expect("leaves");
            let deviation = (d0.y as f64).atan2(d0.x as f64) - (d2.y as f64).atan2(d2.x as f64);
            let r1 = (i1.sin() / n).asin();
            let e2 = (n * (apex - r1).sin()).asin();
            let snell = i1 + e2 - apex;
            assert!((deviation - snell).abs() < 1e-4, "{lambda} nm: deviation {deviation}, Snell {snell}");
            assert!(d2.z.abs() < 1e-6);
            // Longer waves are deviated less.
            assert!(deviation < last, "{lambda} nm: {deviation} not below {last}");
            last = deviation;
        }
    }
}
