//! Wavelengths for spectral transport: sampling them, turning RGB albedos
//! and emissions into values at one wavelength, and turning a value at one
//! wavelength back into linear sRGB.
//!
//! - Wavelengths are drawn over 360-830 nm from the visible-importance
//!   density of Radziszewski, Boryczko and Alda (2009, "An improved
//!   technique for full spectral rendering"), `p(lambda) ~ 1 / cosh^2(0.0072
//!   (lambda - 538))`, in the closed form that pbrt-v4 uses.
//! - The CIE 1931 2-degree colour-matching functions are the multi-lobe
//!   piecewise Gaussian fit of Wyman, Sloan and Shirley (2013, "Simple
//!   analytic approximations to the CIE XYZ color matching functions",
//!   JCGT 2(2)), within a few per cent of the tabulated functions.
//! - XYZ becomes linear sRGB (Rec. 709 primaries, D65 white) by the standard
//!   matrix of IEC 61966-2-1.
//! - RGB becomes a spectrum by Smits (1999, "An RGB-to-spectrum conversion
//!   for reflectances", Journal of Graphics Tools 4(4)): a sum of white,
//!   one of cyan, magenta or yellow, and one of red, green or blue, each a
//!   10-sample spectrum over 380-720 nm, interpolated linearly and held
//!   constant beyond the ends.
//!
//! The response `rgb_response(lambda)` that turns a value at one wavelength
//! into RGB is the sRGB of the matching functions divided per channel by
//! its integral against Smits' white spectrum. The division makes RGB white,
//! upsampled and integrated back, exactly white: it is a von Kries white
//! balance from the equal-energy white of Smits' spectra to the D65 white of
//! sRGB. The response is not clipped: monochromatic light lies outside the
//! sRGB gamut, so one wavelength's RGB has a negative channel, and clipping
//! it would bias every colour (red would come back at 0.66 instead of 0.90).
//! Only sums over many wavelengths are meant to be non-negative.

use caustic_math::Rgb;
use std::sync::LazyLock;

/// Shortest wavelength sampled, in nm.
pub const LAMBDA_MIN: f32 = 360.0;
/// Longest wavelength sampled, in nm.
pub const LAMBDA_MAX: f32 = 830.0;

/// A wavelength in `[LAMBDA_MIN, LAMBDA_MAX]` drawn from `u` in `[0, 1)` by
/// inverting the cumulative distribution of
/// [`visible_wavelength_pdf`].
#[inline]
pub fn sample_visible_wavelength(u: f32) -> f32 {
    let l = 538.0 - 138.888_89 * (0.856_910_6 - 1.827_502 * u).atanh();
    l.clamp(LAMBDA_MIN, LAMBDA_MAX)
}

/// The density (per nm) of [`sample_visible_wavelength`]: zero outside
/// `[LAMBDA_MIN, LAMBDA_MAX]`.
#[inline]
pub fn visible_wavelength_pdf(lambda: f32) -> f32 {
    if !(LAMBDA_MIN..=LAMBDA_MAX).contains(&lambda) {
        return 0.0;
    }
    let c = (0.0072 * (lambda - 538.0)).cosh();
    0.003_939_804_2 / (c * c)
}

/// One lobe of the fit: a Gaussian with different widths below and above
/// its centre.
#[inline]
fn lobe(lambda: f32, mu: f32, sigma_lo: f32, sigma_hi: f32) -> f32 {
    let t = (lambda - mu) / if lambda < mu { sigma_lo } else { sigma_hi };
    (-0.5 * t * t).exp()
}

/// The CIE 1931 2-degree colour-matching functions `(x, y, z)` at `lambda`
/// nm, by the multi-lobe fit of Wyman, Sloan and Shirley (2013).
pub fn cie_xyz(lambda: f32) -> [f32; 3] {
    let x = 1.056 * lobe(lambda, 599.8, 37.9, 31.0) + 0.362 * lobe(lambda, 442.0, 16.0, 26.7)
        - 0.065 * lobe(lambda, 501.1, 20.4, 26.2);
    let y = 0.821 * lobe(lambda, 568.8, 46.9, 40.5) + 0.286 * lobe(lambda, 530.9, 16.3, 31.1);
    let z = 1.217 * lobe(lambda, 437.0, 11.8, 36.0) + 0.681 * lobe(lambda, 459.0, 26.0, 13.8);
    [x, y, z]
}

/// CIE XYZ to linear sRGB (Rec. 709 primaries, D65 white).
pub fn xyz_to_linear_srgb(xyz: [f32; 3]) -> Rgb {
    let [x, y, z] = xyz;
    Rgb::new(
        3.240_454_2 * x - 1.537_138_5 * y - 0.498_531_4 * z,
        -0.969_266 * x + 1.876_010_8 * y + 0.041_556 * z,
        0.055_643_4 * x - 0.204_025_9 * y + 1.057_225_2 * z,
    )
}

/// Smits' basis spectra at his 10 wavelengths, 380 to 720 nm evenly spaced.
const SMITS_WHITE: [f32; 10] = [1.0000, 1.0000, 0.9999, 0.9993, 0.9992, 0.9998, 1.0000, 1.0000, 1.0000, 1.0000];
const SMITS_CYAN: [f32; 10] = [0.9710, 0.9426, 1.0007, 1.0007, 1.0007, 1.0007, 0.1564, 0.0000, 0.0000, 0.0000];
const SMITS_MAGENTA: [f32; 10] = [1.0000, 1.0000, 0.9685, 0.2229, 0.0000, 0.0458, 0.8369, 1.0000, 1.0000, 0.9959];
const SMITS_YELLOW: [f32; 10] = [0.0001, 0.0000, 0.1088, 0.6651, 1.0000, 1.0000, 0.9996, 0.9586, 0.9685, 0.9840];
const SMITS_RED: [f32; 10] = [0.1012, 0.0515, 0.0000, 0.0000, 0.0000, 0.0000, 0.8325, 1.0149, 1.0149, 1.0149];
const SMITS_GREEN: [f32; 10] = [0.0000, 0.0000, 0.0273, 0.7937, 1.0000, 0.9418, 0.1719, 0.0000, 0.0000, 0.0025];
const SMITS_BLUE: [f32; 10] = [1.0000, 1.0000, 0.8916, 0.3323, 0.0000, 0.0000, 0.0003, 0.0369, 0.0483, 0.0496];
const SMITS_FIRST: f32 = 380.0;
const SMITS_STEP: f32 = 340.0 / 9.0;

/// The index of the sample at or below `lambda` in Smits' tables and the
/// interpolation weight of the one above.
#[inline]
fn smits_position(lambda: f32) -> (usize, f32) {
    let x = ((lambda - SMITS_FIRST) / SMITS_STEP).clamp(0.0, 9.0);
    let i = (x as usize).min(8);
    (i, x - i as f32)
}

#[inline]
fn at(table: &[f32; 10], (i, t): (usize, f32)) -> f32 {
    table[i] + t * (table[i + 1] - table[i])
}

/// The value at `lambda` nm of Smits' spectrum for the linear RGB `c`:
/// the smallest channel times white, the difference between the middle and
/// the smallest channel times the secondary colour of the two largest, and
/// the rest times the primary of the largest. It is homogeneous of degree
/// one (`upsample(k c) = k upsample(c)` for `k >= 0`), so it applies to
/// emissions and fluxes as well as to albedos.
#[inline]
pub fn rgb_to_spectrum(c: Rgb, lambda: f32) -> f32 {
    let pos = smits_position(lambda);
    let (r, g, b) = (c.r, c.g, c.b);
    if r <= g && r <= b {
        let base = r * at(&SMITS_WHITE, pos);
        if g <= b {
            base + (g - r) * at(&SMITS_CYAN, pos) + (b - g) * at(&SMITS_BLUE, pos)
        } else {
            base + (b - r) * at(&SMITS_CYAN, pos) + (g - b) * at(&SMITS_GREEN, pos)
        }
    } else if g <= r && g <= b {
        let base = g * at(&SMITS_WHITE, pos);
        if r <= b {
            base + (r - g) * at(&SMITS_MAGENTA, pos) + (b - r) * at(&SMITS_BLUE, pos)
        } else {
            base + (b - g) * at(&SMITS_MAGENTA, pos) + (r - b) * at(&SMITS_RED, pos)
        }
    } else {
        let base = b * at(&SMITS_WHITE, pos);
        if r <= g {
            base + (r - b) * at(&SMITS_YELLOW, pos) + (g - r) * at(&SMITS_GREEN, pos)
        } else {
            base + (g - b) * at(&SMITS_YELLOW, pos) + (r - g) * at(&SMITS_RED, pos)
        }
    }
}

/// Samples of the response, one per nm from `LAMBDA_MIN`.
const RESPONSE_SAMPLES: usize = (LAMBDA_MAX - LAMBDA_MIN) as usize + 1;

/// The normalised response at every nm, made once: the fit has `exp` in it,
/// and a table keeps the deposit of a spectral photon to a few loads.
static RESPONSE: LazyLock<Vec<Rgb>> = LazyLock::new(|| {
    let raw: Vec<Rgb> = (0..RESPONSE_SAMPLES).map(|i| xyz_to_linear_srgb(cie_xyz(LAMBDA_MIN + i as f32))).collect();
    // The integral against white by the trapezoid rule, which is exact for
    // the piecewise linear function that `rgb_response` interpolates.
    let mut sum = [0.0f64; 3];
    for i in 0..RESPONSE_SAMPLES {
        let w = if i == 0 || i == RESPONSE_SAMPLES - 1 { 0.5 } else { 1.0 };
        let s = w * rgb_to_spectrum(Rgb::WHITE, LAMBDA_MIN + i as f32) as f64;
        sum[0] += s * raw[i].r as f64;
        sum[1] += s * raw[i].g as f64;
        sum[2] += s * raw[i].b as f64;
    }
    let scale = Rgb::new((1.0 / sum[0]) as f32, (1.0 / sum[1]) as f32, (1.0 / sum[2]) as f32);
    raw.into_iter().map(|c| c * scale).collect()
});

/// The linear sRGB, per unit value, of light at `lambda` nm: the estimate
/// of an RGB quantity from a value `v` at a wavelength drawn with density
/// `p` is `v / p * rgb_response(lambda)`. Zero outside
/// `[LAMBDA_MIN, LAMBDA_MAX]`.
#[inline]
pub fn rgb_response(lambda: f32) -> Rgb {
    let x = lambda - LAMBDA_MIN;
    if !(0.0..=LAMBDA_MAX - LAMBDA_MIN).contains(&x) {
        return Rgb::BLACK;
    }
    let table = &*RESPONSE;
    let i = (x as usize).min(RESPONSE_SAMPLES - 2);
    let t = x - i as f32;
    table[i] * (1.0 - t) + table[i + 1] * t
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `int f(lambda) dlambda` over 360-830 nm by the midpoint rule at 0.1 nm.
    fn integrate(f: impl Fn(f32) -> f64) -> f64 {
        let n = 4700;
        let h = (LAMBDA_MAX - LAMBDA_MIN) as f64 / n as f64;
        (0..n).map(|i| f(LAMBDA_MIN + ((i as f64 + 0.5) * h) as f32) * h).sum()
    }

    /// The RGB that spectral transport converges to for an RGB albedo or
    /// emission `c`: its spectrum integrated against the response.
    fn round_trip(c: Rgb) -> [f64; 3] {
        let ch = |k: usize| integrate(|l| rgb_to_spectrum(c, l) as f64 * rgb_response(l).to_array()[k] as f64);
        [ch(0), ch(1), ch(2)]
    }

    #[test]
    fn wavelength_pdf_integrates_to_one_and_matches_the_sampling() {
        let total = integrate(|l| visible_wavelength_pdf(l) as f64);
        assert!((total - 1.0).abs() < 1e-3, "integral {total}");
        // The sampling inverts the cumulative distribution: the fraction of
        // u below k/10 must be the pdf's mass below the sampled wavelength.
        for k in 1..10 {
            let u = k as f32 / 10.0;
            let l = sample_visible_wavelength(u);
            let mass = integrate(|x| if x < l { visible_wavelength_pdf(x) as f64 } else { 0.0 });
            assert!((mass - u as f64).abs() < 2e-3, "u {u}: lambda {l}, mass {mass}");
        }
        assert!(sample_visible_wavelength(0.0) >= LAMBDA_MIN && sample_visible_wavelength(0.999_999) <= LAMBDA_MAX);
    }

    #[test]
    fn matching_functions_fit_the_cie_table() {
        // Values of the CIE 1931 table; the fit is within about 0.02 of them
        // (Wyman et al. 2013, figure 2).
        for (l, x, y, z) in [
            (450.0, 0.3362, 0.0380, 1.7721),
            (550.0, 0.4334, 0.9950, 0.0087),
            (600.0, 1.0622, 0.6310, 0.0008),
            (650.0, 0.2835, 0.1070, 0.0000),
        ] {
            let [fx, fy, fz] = cie_xyz(l);
            assert!((fx - x).abs() < 0.03 && (fy - y).abs() < 0.03 && (fz - z).abs() < 0.05, "{l} nm: {fx} {fy} {fz}");
        }
        // The three integrals of the table are 106.86, 106.86 and 106.86 nm.
        for k in 0..3 {
            let i = integrate(|l| cie_xyz(l)[k] as f64);
            assert!((i - 106.86).abs() < 0.02 * 106.86, "channel {k}: {i}");
        }
    }

    #[test]
    fn white_round_trips_to_white() {
        let w = round_trip(Rgb::WHITE);
        for v in w {
            assert!((v - 1.0).abs() < 0.01, "{w:?}");
        }
        let g = round_trip(Rgb::splat(0.25));
        for v in g {
            assert!((v - 0.25).abs() < 0.0025, "{g:?}");
        }
    }

    #[test]
    fn primaries_round_trip_within_the_accuracy_of_smits_method() {
        // Smits fitted his spectra to his own primaries and an equal-energy
        // white, not to sRGB and D65, so the round trip through sRGB is
        // approximate: about 10% (red 0.90, blue 0.92, green leaking 0.08
        // into red and blue). Each channel must lie within 0.1 of the
        // identity.
        for k in 0..3 {
            let mut a = [0.0f32; 3];
            a[k] = 1.0;
            let c = round_trip(Rgb::from_array(a));
            for j in 0..3 {
                assert!((c[j] - a[j] as f64).abs() < 0.1, "primary {k}: {c:?}");
            }
        }
    }

    #[test]
    fn spectra_are_non_negative_and_homogeneous() {
        let cs = [Rgb::new(0.2, 0.5, 0.9), Rgb::new(0.9, 0.1, 0.3), Rgb::new(0.4, 0.4, 0.1)];
        for c in cs {
            for l in [360.0, 400.0, 500.0, 600.0, 700.0, 830.0] {
                let s = rgb_to_spectrum(c, l);
                assert!(s >= 0.0);
                assert!((rgb_to_spectrum(c * 3.0, l) - 3.0 * s).abs() < 1e-5);
            }
        }
    }
}
