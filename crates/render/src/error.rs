//! The error estimate of an image: per pixel, the estimated bias and variance of every channel, and from them the
//! estimated relMSE of the image in the regression suite's definition (`docs/regression.md`), without a reference.
//! The estimator is documented in `docs/photon-mapping.md`, "Error estimates".

use crate::Image;
use caustic_estimator::{expected_trimmed_mean, student_t_quantile, T_EXPANSION_DOF};
use caustic_math::Rgb;

/// Passes a render runs before its error estimate counts: the bias fit needs three, and a fourth gives its noise
/// estimate a second degree of freedom. `--target-error` does not stop a render before.
pub const MIN_ESTIMATE_PASSES: u64 = 4;

/// The per-pixel error estimate of an image.
#[derive(Clone, Debug, PartialEq)]
pub struct ErrorImage {
    pub width: u32,
    pub height: u32,
    /// Estimated bias (estimate minus truth) per pixel and channel.
    pub bias: Vec<[f32; 3]>,
    /// Estimated variance per pixel and channel: the noise of the photon or sample passes, plus, for the fixed
    /// measurement points of ppm, pppm and pm, the spread of the pixel's camera samples.
    pub variance: Vec<[f32; 3]>,
    /// Variance of the bias estimate itself.
    pub bias_variance: Vec<[f32; 3]>,
    /// The part of `variance` that is the spread of the fixed camera samples of ppm, pppm and pm (zero for sppm
    /// and pt, whose passes sample the pixel anew): a reference rendered with as many camera samples has about as
    /// much error of its own.
    pub sampling_variance: Vec<[f32; 3]>,
    /// Degrees of freedom of the estimated pass noise (the part of `variance` that is not `sampling_variance`) and
    /// of `bias_variance`; infinite when unknown.
    pub noise_dof: f64,
    /// Degrees of freedom of `sampling_variance`: the camera samples per pixel less one.
    pub sampling_dof: f64,
}

/// Quantiles of Student's t distribution at one probability, tabulated below [`T_EXPANSION_DOF`] degrees of freedom
/// in steps of 1/16 (a degree of freedom between steps takes the step below it, whose quantile is the larger), so
/// that a bound per pixel costs a lookup.
struct TQuantiles {
    p: f64,
    table: Vec<f64>,
}

impl TQuantiles {
    const STEPS: f64 = 16.0;

    fn new(p: f64) -> Self {
        let n = ((T_EXPANSION_DOF - 1.0) * Self::STEPS) as usize;
        let table = (0..n).map(|j| student_t_quantile(p, 1.0 + j as f64 / Self::STEPS)).collect();
        Self { p, table }
    }

    /// The quantile at `dof` degrees of freedom; below one degree of freedom, the quantile at one.
    fn at(&self, dof: f64) -> f64 {
        if dof >= T_EXPANSION_DOF {
            return student_t_quantile(self.p, dof);
        }
        let j = ((dof.max(1.0) - 1.0) * Self::STEPS).floor() as usize;
        self.table[j.min(self.table.len() - 1)]
    }
}

/// Fraction of pixels, those with the largest errors, that the suite's measured relMSE leaves out, and that
/// [`ErrorImage::relmse`] therefore expects it to leave out.
pub const TRIM_FRACTION: f64 = 0.001;

impl ErrorImage {
    /// An estimate of zero error everywhere.
    pub fn zero(width: u32, height: u32) -> Self {
        let n = (width * height) as usize;
        Self {
            width,
            height,
            bias: vec![[0.0; 3]; n],
            variance: vec![[0.0; 3]; n],
            bias_variance: vec![[0.0; 3]; n],
            sampling_variance: vec![[0.0; 3]; n],
            noise_dof: f64::INFINITY,
            sampling_dof: f64::INFINITY,
        }
    }

    /// The estimated relMSE of `image`: per pixel, the mean over channels of (bias^2 - Var(bias) + variance) /
    /// (L^2 + 0.01), L the pixel's value (the reference is unknown), and over the pixels the mean that the suite's
    /// measure would read, which leaves out the 0.1% of pixels whose error came out largest
    /// ([`expected_trimmed_mean`]). `bias^2 - Var(bias)` is an unbiased estimate of the squared bias; it can be
    /// negative in a pixel, which is kept so that the mean stays unbiased, and the result is clamped at zero.
    pub fn relmse(&self, image: &Image) -> f64 {
        self.relmse_parts(image).0
    }

    /// [`ErrorImage::relmse`], and the part of it that the spread of the fixed camera samples contributes (their
    /// share of the untrimmed sum).
    pub fn relmse_parts(&self, image: &Image) -> (f64, f64) {
        use rayon::prelude::*;
        let (e, sampling): (Vec<f64>, Vec<f64>) = (0..self.bias.len())
            .into_par_iter()
            .map(|i| {
                let l = image.pixels[i];
                let estimate = pixel_relmse(self.bias[i], self.bias_variance[i], self.variance[i], l);
                let l = l.to_array();
                let sampling: f64 =
                    (0..3).map(|c| self.sampling_variance[i][c] as f64 / (3.0 * ((l[c] as f64).powi(2) + 0.01))).sum();
                (estimate, sampling)
            })
            .unzip();
        if e.is_empty() {
            return (0.0, 0.0);
        }
        let estimate = relmse_of_pixels(&e);
        let (sum_e, sum_s) = (e.iter().map(|x| x.max(0.0)).sum::<f64>(), sampling.iter().sum::<f64>());
        (estimate, if sum_e > 0.0 { estimate * (sum_s / sum_e).min(1.0) } else { 0.0 })
    }

    /// Per pixel the standard deviation of the estimate.
    pub fn stddev(&self) -> Vec<Rgb> {
        self.variance
            .iter()
            .map(|v| Rgb::new(v[0].max(0.0).sqrt(), v[1].max(0.0).sqrt(), v[2].max(0.0).sqrt()))
            .collect()
    }

    /// Per pixel |bias| + standard deviation, the "error" layer of `--error-output`.
    pub fn error(&self) -> Vec<Rgb> {
        let sd = self.stddev();
        self.bias.iter().zip(sd).map(|(b, s)| Rgb::new(b[0].abs() + s.r, b[1].abs() + s.g, b[2].abs() + s.b)).collect()
    }

    /// Per pixel a bound that the error stays below with probability `confidence`, per channel:
    /// |bias| + t sqrt(variance + Var(bias)), t the two-sided quantile of Student's t distribution at `confidence`
    /// for the Welch-Satterthwaite degrees of freedom of the variance, a sum of the pass noise (and the bias
    /// estimate's noise) estimated from `noise_dof` degrees of freedom and the camera samples' spread estimated from
    /// `sampling_dof`. With few of either the interval widens as it must: four camera samples give 3 degrees of
    /// freedom, whose 90% quantile is 2.35 against the normal 1.64.
    pub fn bound(&self, confidence: f64) -> Vec<Rgb> {
        use rayon::prelude::*;
        let p = 0.5 + 0.5 * confidence;
        let quantile = TQuantiles::new(p);
        (0..self.bias.len())
            .into_par_iter()
            .map(|i| {
                let c = |k: usize| {
                    let vs = f64::from(self.sampling_variance[i][k].max(0.0));
                    let vn = f64::from((self.variance[i][k] - self.sampling_variance[i][k]).max(0.0))
                        + f64::from(self.bias_variance[i][k].max(0.0));
                    let total = vs + vn;
                    let share = |v: f64, dof: f64| if v > 0.0 && dof.is_finite() { v * v / dof } else { 0.0 };
                    let denominator = share(vn, self.noise_dof) + share(vs, self.sampling_dof);
                    let dof = if denominator > 0.0 { total * total / denominator } else { f64::INFINITY };
                    self.bias[i][k].abs() + (quantile.at(dof) * total.sqrt()) as f32
                };
                Rgb::new(c(0), c(1), c(2))
            })
            .collect()
    }

    /// The bias as an image.
    pub fn bias_image(&self) -> Vec<Rgb> {
        self.bias.iter().map(|b| Rgb::new(b[0], b[1], b[2])).collect()
    }
}

/// One pixel's share of [`ErrorImage::relmse`]: the mean over channels of (bias^2 - Var(bias) + variance) /
/// (L^2 + 0.01), L the pixel's value `l`.
#[inline]
pub(crate) fn pixel_relmse(bias: [f32; 3], bias_variance: [f32; 3], variance: [f32; 3], l: Rgb) -> f64 {
    let l = l.to_array();
    let mut estimate = 0.0;
    for c in 0..3 {
        let (b, bv, v) = (bias[c] as f64, bias_variance[c] as f64, variance[c] as f64);
        let d = 3.0 * ((l[c] as f64).powi(2) + 0.01);
        estimate += (b * b - bv + v) / d;
    }
    estimate
}

/// [`ErrorImage::relmse`] from every pixel's share, [`pixel_relmse`].
pub(crate) fn relmse_of_pixels(e: &[f64]) -> f64 {
    if e.is_empty() {
        0.0
    } else {
        expected_trimmed_mean(e, TRIM_FRACTION).max(0.0)
    }
}

/// A forecast of the seconds until the estimated error falls to `target`, from the estimates so far as (seconds,
/// estimated relMSE): a line fitted to log error against log seconds over the later half of the estimates (at least
/// three). `None` when the error does not fall or there are too few estimates.
pub fn forecast_seconds(history: &[(f64, f64)], target: f64) -> Option<f64> {
    let points: Vec<(f64, f64)> =
        history.iter().filter(|(t, e)| *t > 0.0 && *e > 0.0).map(|(t, e)| (t.ln(), e.ln())).collect();
    if points.len() < 3 || target.is_nan() || target <= 0.0 {
        return None;
    }
    let tail = &points[points.len() - (points.len() / 2).max(3)..];
    let n = tail.len() as f64;
    let (mx, my) = (tail.iter().map(|p| p.0).sum::<f64>() / n, tail.iter().map(|p| p.1).sum::<f64>() / n);
    let sxx: f64 = tail.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = tail.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx.is_nan() || sxx <= 0.0 {
        return None;
    }
    let slope = sxy / sxx;
    if slope.is_nan() || slope >= 0.0 {
        return None;
    }
    let (t_now, e_now) = (history.last()?.0, history.last()?.1);
    if e_now <= target {
        return Some(0.0);
    }
    let t = (mx + (target.ln() - my) / slope).exp();
    (t.is_finite()).then(|| (t - t_now).max(0.0))
}
