//! A rough dielectric interface (frosted glass): GGX microfacets, each a
//! smooth dielectric interface that reflects with the Fresnel reflectance
//! `F` and refracts the rest (Walter et al. 2007), with visible-normal
//! sampling (Heitz 2018).
//!
//! | parameter | meaning |
//! |---|---|
//! | `ior` | index of refraction inside, relative to outside (default 1.5) |
//! | `tint` | transmittance per channel applied at each refraction (default white) |
//! | `roughness` | perceptual roughness in `(0, 1]`; `alpha = roughness^2`, at least `MIN_ALPHA = 1e-3` |
//!
//! ```toml
//! [materials.frosted]
//! type = "dielectric"
//! ior = 1.5
//! roughness = 0.3   # 0 (the default) is the smooth dielectric
//! ```
//!
//! Reflection and refraction at the sampled microfacet are chosen with
//! probabilities `F` and `1 - F`, so a sample weighs `G2 / G1(wo)` (times
//! the tint for refraction), at most one. Refraction in the radiance
//! transport mode is further scaled by `1 / eta'^2`, as for the smooth
//! dielectric; photons (importance) are not. [`RoughDielectric::eval`]
//! returns the radiance-mode value, which is what camera paths evaluate.
//!
//! The model is single scattering: light that would meet the microsurface
//! twice is lost, so a white furnace shows a small loss, growing with
//! roughness and at grazing angles.

use crate::microfacet::Ggx;
use crate::{fresnel, same_hemisphere, BsdfSample, TransportMode};
use caustic_math::{Rgb, Vec2, Vec3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RoughDielectric {
    pub ior: f32,
    pub tint: Rgb,
    pub distribution: Ggx,
}

/// The microfacet normal that scatters `wo` into `wi`: the half vector for
/// a reflection, the generalised half vector `normalize(eta' wi + wo)` for
/// a refraction (Walter et al. 2007, eq. 16), turned to +z. Returns the
/// normal, `eta'` (1 for a reflection) and whether it is a reflection, or
/// `None` for grazing directions and for pairs that only a back-facing
/// microfacet could connect.
#[inline]
fn microfacet_normal(wo: Vec3, wi: Vec3, ior: f32) -> Option<(Vec3, f32, bool)> {
    let (co, ci) = (wo.z, wi.z);
    if co == 0.0 || ci == 0.0 {
        return None;
    }
    let reflect = co * ci > 0.0;
    let etap = if reflect {
        1.0
    } else if co > 0.0 {
        ior
    } else {
        1.0 / ior
    };
    let wm = wi * etap + wo;
    if wm.length_squared() == 0.0 {
        return None;
    }
    let mut wm = wm.normalize();
    if wm.z < 0.0 {
        wm = -wm;
    }
    if wm.dot(wi) * ci < 0.0 || wm.dot(wo) * co < 0.0 {
        return None;
    }
    Some((wm, etap, reflect))
}

impl RoughDielectric {
    /// `D G2 F / |4 cos wo cos wi|` for a reflection, and for a refraction
    /// `tint D G2 (1 - F) |wi.wm wo.wm| / (|cos wo cos wi| (wi.wm + wo.wm / eta')^2) / eta'^2`
    /// (the radiance transport mode).
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Rgb {
        let Some((wm, etap, reflect)) = microfacet_normal(wo, wi, self.ior) else { return Rgb::BLACK };
        let d = &self.distribution;
        let f = fresnel::dielectric(wo.dot(wm), self.ior);
        let dg = d.d(wm) * d.g(wo, wi);
        if reflect {
            return Rgb::splat(dg * f / (4.0 * wo.z * wi.z).abs());
        }
        let (ci_m, co_m) = (wi.dot(wm), wo.dot(wm));
        let denom = (ci_m + co_m / etap).powi(2) * wo.z * wi.z;
        self.tint * (dg * (1.0 - f) * (ci_m * co_m / denom).abs() / (etap * etap))
    }

    /// The density of [`RoughDielectric::sample`]: the visible-normal
    /// density times the Jacobian of reflection `1 / (4 |wo.wm|)` or of
    /// refraction `|wi.wm| / (wi.wm + wo.wm / eta')^2`, times the
    /// probability `F` or `1 - F` of the branch.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        let Some((wm, etap, reflect)) = microfacet_normal(wo, wi, self.ior) else { return 0.0 };
        let f = fresnel::dielectric(wo.dot(wm), self.ior);
        let dv = self.distribution.d_visible(wo, wm);
        if reflect {
            dv / (4.0 * wo.dot(wm).abs()) * f
        } else {
            let (ci_m, co_m) = (wi.dot(wm), wo.dot(wm));
            dv * ci_m.abs() / (ci_m + co_m / etap).powi(2) * (1.0 - f)
        }
    }

    /// Samples a visible microfacet normal, then reflects with probability
    /// `F` or refracts through it.
    #[inline]
    pub fn sample(&self, wo: Vec3, u_lobe: f32, u: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        if wo.z == 0.0 {
            return None;
        }
        let d = &self.distribution;
        let wm = d.sample_visible(wo, u);
        let co_m = wo.dot(wm);
        let f = fresnel::dielectric(co_m, self.ior);
        let dv = d.d_visible(wo, wm);
        if u_lobe < f {
            let wi = 2.0 * co_m * wm - wo;
            if !same_hemisphere(wo, wi) {
                return None;
            }
            let pdf = dv / (4.0 * co_m.abs()) * f;
            if !(pdf > 0.0 && pdf.is_finite()) {
                return None;
            }
            let weight = Rgb::splat(d.g(wo, wi) / d.g1(wo));
            return Some(BsdfSample { wi, weight, pdf, delta: false });
        }
        let (wi, etap) = fresnel::refract_about(wo, wm, self.ior)?;
        if same_hemisphere(wo, wi) || wi.z == 0.0 {
            return None;
        }
        let ci_m = wi.dot(wm);
        let pdf = dv * ci_m.abs() / (ci_m + co_m / etap).powi(2) * (1.0 - f);
        if !(pdf > 0.0 && pdf.is_finite()) {
            return None;
        }
        let scale = match mode {
            TransportMode::Radiance => 1.0 / (etap * etap),
            TransportMode::Importance => 1.0,
        };
        let weight = self.tint * (d.g(wo, wi) / d.g1(wo) * scale);
        Some(BsdfSample { wi, weight, pdf, delta: false })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::microfacet::roughness_to_alpha;
    use crate::testing;
    use crate::Bsdf;
    use caustic_sampling::{PathRng, Sampler};

    fn glass(roughness: f32) -> Bsdf {
        Bsdf::RoughDielectric(RoughDielectric {
            ior: 1.5,
            tint: Rgb::WHITE,
            distribution: Ggx::isotropic(roughness_to_alpha(roughness)),
        })
    }

    #[test]
    fn sampling_matches_pdf_chi_square() {
        // The density does not depend on the transport mode, but the
        // samples are drawn in both to show it.
        // Roughness 0.4 is alpha 0.16; narrower lobes are not integrated
        // well enough by the harness's grid (the refracted lobe is narrower
        // than the reflected one by about (eta - 1) / eta).
        for roughness in [0.4, 0.7, 1.0] {
            for wo in testing::test_directions() {
                testing::chi_square(&glass(roughness), wo, TransportMode::Radiance, 41);
            }
        }
        let water = Bsdf::RoughDielectric(RoughDielectric {
            ior: 1.33,
            tint: Rgb::new(0.9, 0.8, 0.7),
            distribution: Ggx { alpha_x: 0.1, alpha_y: 0.4 },
        });
        for wo in testing::test_directions() {
            testing::chi_square(&water, wo, TransportMode::Importance, 42);
        }
    }

    #[test]
    fn eval_pdf_and_weight_are_consistent() {
        for roughness in [0.2, 0.5, 1.0] {
            for wo in testing::test_directions() {
                check_weight_consistency(&glass(roughness), wo);
            }
        }
    }

    /// `weight == eval |cos| / pdf`, as `testing::check_weight_consistency`
    /// checks, but to a relative 1e-3: `eval` and `pdf` recompute the
    /// microfacet normal from `wo` and `wi`, which rounds differently from
    /// the sampled one, and near the critical angle the slope of the Fresnel
    /// reflectance is unbounded, so `1 - F` amplifies that rounding beyond
    /// the harness's 1e-4.
    fn check_weight_consistency(b: &Bsdf, wo: Vec3) {
        let mut rng = PathRng::new(43, 1, 0);
        for _ in 0..10_000 {
            let (ul, u) = (rng.next_1d(), rng.next_2d());
            if let Some(s) = b.sample(wo, ul, u, TransportMode::Radiance) {
                let expect = b.eval(wo, s.wi) * (s.wi.z.abs() / b.pdf(wo, s.wi));
                let err = (expect - s.weight).map(f32::abs).max_component();
                assert!(err <= 1e-3 * (1.0 + expect.max_component()), "wo {wo:?}: weight {:?} vs {expect:?}", s.weight);
            }
        }
    }

    #[test]
    fn white_furnace_loses_energy_and_never_gains() {
        // In the importance mode each sample weighs G2 / G1 <= 1; in the
        // radiance mode a refraction out of the glass weighs up to
        // eta^2 = 2.25, so the quadrature is checked from inside as well.
        testing::check_furnace_loss(
            glass,
            TransportMode::Importance,
            [44, 45, 48],
            [Vec3::Z, Vec3::new(0.6, 0.0, -0.8)],
            2.25,
        );
    }

    #[test]
    fn radiance_mode_scales_refraction_by_inverse_eta_squared() {
        let b = glass(0.4);
        for wo in [Vec3::Z, -Vec3::Z, Vec3::new(0.3, 0.2, 0.93).normalize()] {
            let mut rng = PathRng::new(46, 0, 0);
            for _ in 0..1000 {
                let (ul, u) = (rng.next_1d(), rng.next_2d());
                let r = b.sample(wo, ul, u, TransportMode::Radiance);
                let i = b.sample(wo, ul, u, TransportMode::Importance);
                let (Some(r), Some(i)) = (r, i) else { continue };
                assert_eq!(r.wi, i.wi);
                let expect = if r.wi.z * wo.z > 0.0 {
                    1.0
                } else if wo.z > 0.0 {
                    1.0 / 2.25
                } else {
                    2.25
                };
                assert!((r.weight.r / i.weight.r - expect).abs() < 1e-4 * expect, "wo {wo:?}");
            }
        }
    }

    #[test]
    fn zero_roughness_gives_no_nan() {
        let b = glass(0.0);
        let mut rng = PathRng::new(47, 0, 0);
        for wo in testing::test_directions() {
            for _ in 0..10_000 {
                if let Some(s) = b.sample(wo, rng.next_1d(), rng.next_2d(), TransportMode::Radiance) {
                    assert!(s.weight.is_valid() && s.pdf.is_finite() && s.wi.is_finite(), "{s:?}");
                    assert!(b.eval(wo, s.wi).is_valid() && b.pdf(wo, s.wi).is_finite());
                }
            }
        }
    }
}
