//! What a photon or a camera path carries: RGB, or the value at one
//! wavelength.
//!
//! The transport code is generic over [`Carrier`] and monomorphised, so the
//! choice is made once per render: a scene without dispersive glass runs
//! the [`Rgb`] instance, whose methods are each the identity or one
//! multiplication (the operations of plain RGB code), and no ray ever asks
//! which carrier it has.
//!
//! A [`Spectral`] path carries RGB until it first meets glass, and there
//! draws its wavelength `lambda` from the visible-importance density `p`.
//! Its RGB throughput `beta` becomes `upsample(beta, lambda) / p(lambda)
//! rgb_response(lambda)`, the one-sample estimate of the RGB of its
//! spectrum, and every later weight is upsampled at `lambda` (a scalar, the
//! same for the three channels). Glass from then on refracts with its index
//! at `lambda`. Paths that never meet glass (most photons in most scenes)
//! stay exactly RGB and add no colour noise. Drawing the wavelength at the
//! light instead would give the same expectation except that the weights
//! before the first glass would be upsampled one by one rather than as
//! their product; the two agree for grey weights and differ little for
//! others.

use caustic_materials::{Bsdf, Material};
use caustic_math::Rgb;
use caustic_sampling::spectrum::{rgb_response, rgb_to_spectrum, sample_visible_wavelength, visible_wavelength_pdf};
use caustic_sampling::Sampler;

/// The quantity a path carries through the scene.
pub trait Carrier: Copy + Send + Sync + std::fmt::Debug + 'static {
    /// True when every channel of what the carrier holds is non-negative;
    /// the RGB estimate of one wavelength need not be.
    const NON_NEGATIVE: bool;

    /// A path starting with the RGB `beta`: a photon's emitted flux, or a
    /// camera path's unit throughput.
    fn start(beta: Rgb) -> Self;

    /// The BSDF of `material` at a hit for this path; a spectral path that
    /// meets its first glass here draws its wavelength from `sampler`.
    fn bsdf<S: Sampler>(&mut self, material: &Material, front: bool, sampler: &mut S) -> Bsdf;

    /// An RGB weight (a BSDF weight, a reflectance or an emission) as this
    /// path sees it: unchanged for RGB, upsampled at the wavelength once
    /// the path has one.
    fn weight(&self, w: Rgb) -> Rgb;

    /// The throughput or flux in RGB.
    fn rgb(&self) -> Rgb;

    /// The RGB throughput, for Russian roulette and for scaling by a weight
    /// that [`Carrier::weight`] returned.
    fn rgb_mut(&mut self) -> &mut Rgb;

    /// True when the value is finite and, where it must be, non-negative.
    fn is_valid(&self) -> bool;
}

impl Carrier for Rgb {
    const NON_NEGATIVE: bool = true;

    #[inline]
    fn start(beta: Rgb) -> Self {
        beta
    }

    #[inline]
    fn bsdf<S: Sampler>(&mut self, material: &Material, front: bool, _sampler: &mut S) -> Bsdf {
        material.bsdf(front)
    }

    #[inline]
    fn weight(&self, w: Rgb) -> Rgb {
        w
    }

    #[inline]
    fn rgb(&self) -> Rgb {
        *self
    }

    #[inline]
    fn rgb_mut(&mut self) -> &mut Rgb {
        self
    }

    #[inline]
    fn is_valid(&self) -> bool {
        Rgb::is_valid(*self)
    }
}

/// A path that carries RGB until its first glass and one wavelength after.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spectral {
    /// Wavelength in nm; 0 until the path meets glass.
    pub lambda: f32,
    /// The throughput in RGB: the product of RGB weights before `lambda`
    /// was drawn, and the estimate `value / p(lambda) rgb_response(lambda)`
    /// after, which may have a negative channel (monochromatic light lies
    /// outside the sRGB gamut).
    pub beta: Rgb,
}

impl Spectral {
    /// Draws the wavelength and turns the RGB throughput into its estimate
    /// at that wavelength.
    #[inline]
    pub fn choose_wavelength(&mut self, u: f32) {
        let lambda = sample_visible_wavelength(u);
        let pdf = visible_wavelength_pdf(lambda);
        let value = if pdf > 0.0 { rgb_to_spectrum(self.beta, lambda) / pdf } else { 0.0 };
        self.lambda = lambda;
        self.beta = rgb_response(lambda) * value;
    }
}

impl Carrier for Spectral {
    const NON_NEGATIVE: bool = false;

    #[inline]
    fn start(beta: Rgb) -> Self {
        Spectral { lambda: 0.0, beta }
    }

    #[inline]
    fn bsdf<S: Sampler>(&mut self, material: &Material, front: bool, sampler: &mut S) -> Bsdf {
        if material.is_dielectric() {
            if self.lambda == 0.0 {
                self.choose_wavelength(sampler.next_1d());
            }
            material.bsdf_at(front, self.lambda)
        } else {
            material.bsdf(front)
        }
    }

    #[inline]
    fn weight(&self, w: Rgb) -> Rgb {
        if self.lambda == 0.0 {
            w
        } else {
            Rgb::splat(rgb_to_spectrum(w, self.lambda))
        }
    }

    #[inline]
    fn rgb(&self) -> Rgb {
        self.beta
    }

    #[inline]
    fn rgb_mut(&mut self) -> &mut Rgb {
        &mut self.beta
    }

    #[inline]
    fn is_valid(&self) -> bool {
        if self.lambda == 0.0 {
            self.beta.is_valid()
        } else {
            self.beta.is_finite()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use caustic_sampling::PathRng;

    #[test]
    fn a_white_path_through_glass_stays_white_on_average() {
        // The mean of n one-wavelength estimates of white, with the sample
        // standard error of each channel: it must be within 4 of them of 1,
        // and the spread itself below 2% (the response is bounded, so the
        // variance is finite and about 1 per sample).
        let n = 200_000;
        let mut rng = PathRng::new(3, 0, 0);
        let (mut sum, mut sum2) = ([0.0f64; 3], [0.0f64; 3]);
        for _ in 0..n {
            let mut c = Spectral::start(Rgb::WHITE);
            c.choose_wavelength(rng.next_1d());
            for (k, v) in c.rgb().to_array().into_iter().enumerate() {
                sum[k] += v as f64;
                sum2[k] += (v as f64).powi(2);
            }
        }
        for k in 0..3 {
            let mean = sum[k] / n as f64;
            let se = ((sum2[k] / n as f64 - mean * mean) / n as f64).sqrt();
            assert!(se < 0.02, "channel {k}: standard error {se}");
            assert!((mean - 1.0).abs() < 4.0 * se + 0.01, "channel {k}: mean {mean} +- {se}");
        }
    }

    #[test]
    fn rgb_carrier_is_the_identity() {
        let mut c = Rgb::start(Rgb::new(0.5, 0.25, 1.0));
        assert_eq!(c.weight(Rgb::new(0.1, 0.2, 0.3)), Rgb::new(0.1, 0.2, 0.3));
        *c.rgb_mut() *= Rgb::splat(2.0);
        assert_eq!(c.rgb(), Rgb::new(1.0, 0.5, 2.0));
    }
}
