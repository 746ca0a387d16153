//! A rough conductor (metal): GGX microfacets, each a perfect mirror with
//! the conductor Fresnel reflectance of a complex index `eta + i k` per
//! channel (Walter et al. 2007; Heitz 2018 for the sampling).
//!
//! | parameter | meaning |
//! |---|---|
//! | `roughness` | perceptual roughness in `[0, 1]`; `alpha = roughness^2`, at least `MIN_ALPHA = 1e-3` |
//! | `eta`, `k` | complex index of refraction per channel (real and imaginary parts), from measured tables |
//! | `reflectance` | instead of `eta` and `k`: the colour at normal incidence, in `[0, 1]` |
//! | `edge_tint` | with `reflectance`: the colour towards grazing angles (default: `reflectance`) |
//!
//! ```toml
//! [materials.gold]
//! type = "conductor"
//! roughness = 0.3
//! eta = [0.143, 0.374, 1.442]
//! k = [3.983, 2.385, 1.603]
//!
//! [materials.brushed]
//! type = "conductor"
//! roughness = 0.5
//! reflectance = [0.9, 0.9, 0.9]
//! ```
//!
//! A `reflectance` (what glTF calls the base colour of a metal) is turned
//! into `eta` and `k` by the inversion of Gulbrandsen (2014), so every
//! conductor uses the one exact Fresnel formula and reflects exactly
//! `reflectance` at normal incidence.
//!
//! Both faces reflect, as a mirror's do. The model is single scattering:
//! light that would bounce between microfacets more than once is lost, so a
//! white furnace shows an albedo below one that falls with roughness and
//! towards grazing angles, and never above one.

use crate::microfacet::Ggx;
use crate::{fresnel, same_hemisphere, BsdfSample};
use caustic_math::{Rgb, Vec2, Vec3};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Conductor {
    pub eta: Rgb,
    pub k: Rgb,
    pub distribution: Ggx,
}

/// Moves a pair of directions to the upper hemisphere by mirroring z when
/// `wo` is below, so the formulas need only treat one side.
#[inline]
fn upper(wo: Vec3, wi: Vec3) -> (Vec3, Vec3) {
    if wo.z < 0.0 {
        (Vec3::new(wo.x, wo.y, -wo.z), Vec3::new(wi.x, wi.y, -wi.z))
    } else {
        (wo, wi)
    }
}

impl Conductor {
    /// `f = D(wm) F(wo . wm) G2(wo, wi) / (4 |cos wo| |cos wi|)` with the
    /// half vector `wm`, for directions on the same side.
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Rgb {
        if !same_hemisphere(wo, wi) {
            return Rgb::BLACK;
        }
        let (wo, wi) = upper(wo, wi);
        let wm = wo + wi;
        if wm.length_squared() == 0.0 {
            return Rgb::BLACK;
        }
        let wm = wm.normalize();
        let d = &self.distribution;
        // wo . wm and wi . wm are equal but round differently; their mean
        // keeps f exactly reciprocal.
        let f = fresnel::conductor_rgb(0.5 * (wo.dot(wm) + wi.dot(wm)), self.eta, self.k);
        f * (d.d(wm) * d.g(wo, wi) / (4.0 * (wo.z * wi.z)))
    }

    /// `pdf = D_wo(wm) / (4 |wo . wm|)`: the visible-normal density times
    /// the Jacobian of reflection.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        if !same_hemisphere(wo, wi) {
            return 0.0;
        }
        let (wo, wi) = upper(wo, wi);
        let wm = wo + wi;
        if wm.length_squared() == 0.0 {
            return 0.0;
        }
        let wm = wm.normalize();
        let c = wo.dot(wm);
        if c <= 0.0 {
            return 0.0;
        }
        self.distribution.d_visible(wo, wm) / (4.0 * c)
    }

    /// Reflects `wo` about a visible normal; the weight
    /// `f |cos wi| / pdf` reduces to `F G2 / G1(wo)`, never above `F`.
    #[inline]
    pub fn sample(&self, wo: Vec3, u: Vec2) -> Option<BsdfSample> {
        if wo.z == 0.0 {
            return None;
        }
        let flip = wo.z < 0.0;
        let (wo_u, _) = upper(wo, Vec3::Z);
        let d = &self.distribution;
        let wm = d.sample_visible(wo_u, u);
        let c = wo_u.dot(wm);
        if c <= 0.0 {
            return None;
        }
        let wi_u = 2.0 * c * wm - wo_u;
        if wi_u.z <= 0.0 {
            return None;
        }
        let pdf = d.d_visible(wo_u, wm) / (4.0 * c);
        if !(pdf > 0.0 && pdf.is_finite()) {
            return None;
        }
        let weight = fresnel::conductor_rgb(c, self.eta, self.k) * (d.g(wo_u, wi_u) / d.g1(wo_u));
        let wi = if flip { Vec3::new(wi_u.x, wi_u.y, -wi_u.z) } else { wi_u };
        Some(BsdfSample { wi, weight, pdf, delta: false })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::microfacet::roughness_to_alpha;
    use crate::testing;
    use crate::{Bsdf, TransportMode};
    use caustic_sampling::{PathRng, Sampler};

    fn gold(roughness: f32) -> Bsdf {
        Bsdf::Conductor(Conductor {
            eta: Rgb::new(0.143, 0.374, 1.442),
            k: Rgb::new(3.983, 2.385, 1.603),
            distribution: Ggx::isotropic(roughness_to_alpha(roughness)),
        })
    }

    /// A conductor whose Fresnel reflectance is 1 to within 1e-4 at every
    /// angle (a huge imaginary index), for the white furnace.
    fn white(roughness: f32) -> Bsdf {
        Bsdf::Conductor(Conductor {
            eta: Rgb::splat(0.0),
            k: Rgb::splat(1e4),
            distribution: Ggx::isotropic(roughness_to_alpha(roughness)),
        })
    }

    #[test]
    fn sampling_matches_pdf_chi_square() {
        // Roughness 0.4 is alpha 0.16, the narrowest lobe the harness's
        // 16 x 32 grid with 8 x 8 midpoints per cell integrates well.
        for roughness in [0.4, 0.7, 1.0] {
            for wo in testing::test_directions() {
                testing::chi_square(&gold(roughness), wo, TransportMode::Radiance, 31);
            }
        }
        let aniso = Bsdf::Conductor(Conductor {
            eta: Rgb::splat(0.2),
            k: Rgb::splat(3.0),
            distribution: Ggx { alpha_x: 0.15, alpha_y: 0.6 },
        });
        for wo in testing::test_directions() {
            testing::chi_square(&aniso, wo, TransportMode::Radiance, 32);
        }
    }

    #[test]
    fn eval_pdf_and_weight_are_consistent() {
        // Near MIN_ALPHA, f32 rounding of the half vector alone changes D by
        // more than the harness's 1e-4 (see `zero_roughness_gives_no_nan`).
        for roughness in [0.2, 0.5, 1.0] {
            for wo in testing::test_directions() {
                testing::check_weight_consistency(&gold(roughness), wo, 33);
            }
        }
    }

    #[test]
    fn white_furnace_loses_energy_and_never_gains() {
        // Each sample weighs F G2 / G1 <= 1 in either mode.
        testing::check_furnace_loss(
            white,
            TransportMode::Radiance,
            [34, 35, 36],
            [Vec3::Z, Vec3::new(0.6, 0.0, 0.8)],
            1.0,
        );
    }

    #[test]
    fn reciprocity() {
        for roughness in [0.2, 0.7] {
            testing::check_reciprocity(&gold(roughness), 37);
        }
    }

    #[test]
    fn zero_roughness_gives_no_nan() {
        let b = gold(0.0);
        let mut rng = PathRng::new(38, 0, 0);
        for wo in testing::test_directions() {
            for _ in 0..10_000 {
                if let Some(s) = b.sample(wo, rng.next_1d(), rng.next_2d(), TransportMode::Radiance) {
                    assert!(s.weight.is_valid() && s.pdf.is_finite() && s.wi.is_finite(), "{s:?}");
                    assert!(b.eval(wo, s.wi).is_valid());
                }
            }
        }
    }
}
