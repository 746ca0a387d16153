//! Error estimates without a reference: the noise (and a bias trend) of a progressive estimate, from its own passes.
//!
//! Every progressive integrator's pixel is a weighted mean of per-pass estimates.
//! For ppm this is exact: with tau' = (tau + Phi) R'^2 / R^2, tau_n / R_n^2 = sum_k Phi_k / R_k^2, so
//! L = tau_n / (pi R_n^2 N_e) = sum_k (M_k / N_e) l_k with l_k = Phi_k / (pi R_k^2 M_k), the density estimate of pass
//! k alone at that pass's radius R_k from its M_k photons.
//! pppm averages its pass images, sppm its passes' estimates at new camera samples, pt its samples.
//!
//! [`PassSeries`] keeps, per pixel, the sums that fit the model
//!
//! ```text
//! x_k = L + c r_k + e_k,    Var(e_k) = sigma^2 / u_k
//! ```
//!
//! to the pass estimates x_k, by least squares weighted by u_k: r_k is the squared radius of pass k (0 for a series
//! without a trend), so c r_k is the leading term of the bias of a density estimate with a uniform kernel over a
//! disc of radius R, R^2 / 8 times the Laplacian of the radiance; u_k is proportional to the inverse variance of pass
//! k, the photons the disc collects (R_k^2 M_k) for ppm and pppm, one for a method whose passes are alike.
//! From the fit, the estimate L_hat = sum w_k x_k / sum w_k has
//!
//! ```text
//! bias      = c_hat r_bar,                          r_bar = sum w_k r_k / sum w_k
//! variance  = sigma_hat^2 sum (w_k^2 / u_k) / (sum w_k)^2
//! ```
//!
//! and the bias estimate itself has the variance Var(c_hat) r_bar^2, which [`PixelError::bias_variance`] reports so
//! that a squared bias can be estimated without its noise (c_hat^2 - Var(c_hat) is unbiased for c^2).
//! The renderer uses the fit of the trend only to keep it out of the noise estimate: one pixel's passes span too
//! narrow a range of radii to tell c from noise (Var(c_hat) r_bar^2 came out tens of times the variance of L), so
//! it estimates the bias of every pass from that pass's own photons instead and averages those estimates in a
//! second series without a trend, whose mean is the bias and whose variance is the bias estimate's noise.
//! The sums are f64; twelve per channel triple and five scalars per pixel.

use rayon::prelude::*;
use statrs::function::erf::erfc;

/// Pixels per parallel work item of [`PassSeries::add_pass`].
const ADD_CHUNK: usize = 4096;

/// One pass's estimate at one pixel, for [`PassSeries::add_pass`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PassSample {
    /// The pass's estimate of the pixel, per channel.
    pub x: [f64; 3],
    /// The squared radius of the pass at the pixel (ignored by an unbiased series).
    pub r2: f64,
    /// The pass's weight in the variance model, proportional to its inverse variance; a sample with u <= 0 is left
    /// out.
    pub u: f64,
}

/// The estimated error of one pixel, per channel.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PixelError {
    /// The progressive estimate of the series, sum w_k x_k / sum w_k (the passes the pixel received count).
    pub mean: [f64; 3],
    /// Estimated bias of the pixel's progressive estimate (signed: estimate minus truth).
    pub bias: [f64; 3],
    /// Estimated variance of the progressive estimate.
    pub variance: [f64; 3],
    /// Variance of the bias estimate.
    pub bias_variance: [f64; 3],
}

impl PixelError {
    /// An unbiased estimate of the expected squared error of channel `c`, bias^2 + variance, with the bias
    /// estimate's own noise taken out of its square; negative values are possible and average out over pixels.
    pub fn squared_error(&self, c: usize) -> f64 {
        self.bias[c] * self.bias[c] - self.bias_variance[c] + self.variance[c]
    }
}

/// Per-pixel sums of a series of pass estimates; see the module documentation.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct PassSeries {
    biased: bool,
    passes: u64,
    fitted: u64,
    /// Sum over passes of the estimate's weights w_k.
    sum_w: f64,
    /// Per pixel: sum u, sum u r, sum u r^2, sum w r, sum w^2 / u, and the passes it received.
    scalars: Vec<[f64; 5]>,
    count: Vec<u32>,
    /// Per pixel and channel: sum u x, sum u r x, sum u x^2, sum w x.
    moments: Vec<[[f64; 3]; 4]>,
}

impl PassSeries {
    /// A series over `pixels` pixels. `biased` fits the bias term c r; an unbiased series (path tracing) fits the
    /// mean alone and reports no bias.
    pub fn new(pixels: usize, biased: bool) -> Self {
        Self {
            biased,
            passes: 0,
            fitted: 0,
            sum_w: 0.0,
            scalars: vec![[0.0; 5]; pixels],
            count: vec![0; pixels],
            moments: vec![[[0.0; 3]; 4]; pixels],
        }
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.count.len()
    }

    /// True when the series has no pixel.
    pub fn is_empty(&self) -> bool {
        self.count.is_empty()
    }

    /// Passes added so far.
    pub fn passes(&self) -> u64 {
        self.passes
    }

    /// Passes added by [`PassSeries::add_pass`], which the fit sees.
    pub fn fitted_passes(&self) -> u64 {
        self.fitted
    }

    /// Degrees of freedom of the noise estimate of [`PassSeries::pixel`]: the fitted passes less the parameters
    /// fitted (the mean, and for a biased series the trend), zero before there is any.
    pub fn noise_dof(&self) -> f64 {
        (self.fitted as f64 - if self.biased { 2.0 } else { 1.0 }).max(0.0)
    }

    /// Bytes of the per-pixel sums.
    pub fn bytes(&self) -> usize {
        self.len() * (std::mem::size_of::<[f64; 5]>() + 4 + std::mem::size_of::<[[f64; 3]; 4]>())
    }

    /// Adds one pass whose estimate carries the weight `w` in the progressive estimate (the pass's photons for ppm,
    /// one for a plain average), with `sample(i)` the pass's estimate at pixel i.
    /// Pixels are independent, so the result does not depend on the thread count.
    pub fn add_pass(&mut self, w: f64, sample: impl Fn(usize) -> PassSample + Sync) {
        self.add_samples(w, true, sample);
    }

    /// Counts a pass of weight `w` in the estimate without fitting it, for a pass that does not follow the model
    /// closely enough to be fitted beside the others (ppm's smaller passes at the start of a time budget): its
    /// sample still counts in the mean, and its variance, sigma^2 / u by the model, in the variance of the
    /// estimate, but not in the estimate of sigma^2 or of the trend.
    pub fn add_unfitted(&mut self, w: f64, sample: impl Fn(usize) -> PassSample + Sync) {
        self.add_samples(w, false, sample);
    }

    /// Adds one pass, fitted or not, in parallel chunks of pixels.
    fn add_samples(&mut self, w: f64, fitted: bool, sample: impl Fn(usize) -> PassSample + Sync) {
        self.pass_chunks(w, fitted, ADD_CHUNK).into_par_iter().enumerate().for_each(|(chunk, mut c)| {
            for k in 0..c.len() {
                c.add(k, sample(chunk * ADD_CHUNK + k));
            }
        });
    }

    /// Starts a pass of weight `w` (fitted, as [`PassSeries::add_pass`], or not, as [`PassSeries::add_unfitted`])
    /// and hands out the pixels' sums in chunks of `chunk` pixels, to each of which [`SeriesChunk::add`] adds the
    /// pass's sample of every pixel. A caller that needs each pixel's error after the pass reads it from the chunk
    /// ([`SeriesChunk::pixel`]) right after adding to it, while its sums are in cache.
    pub fn pass_chunks(&mut self, w: f64, fitted: bool, chunk: usize) -> Vec<SeriesChunk<'_>> {
        self.sum_w += w;
        self.passes += 1;
        if fitted {
            self.fitted += 1;
        }
        let (biased, sum_w) = (self.biased, self.sum_w);
        let chunk = chunk.max(1);
        self.scalars
            .chunks_mut(chunk)
            .zip(self.moments.chunks_mut(chunk))
            .zip(self.count.chunks_mut(chunk))
            .map(|((scalars, moments), count)| SeriesChunk { biased, fitted, w, sum_w, scalars, moments, count })
            .collect()
    }

    /// The estimated error of pixel `i`, or `None` while its passes cannot tell the noise from the signal (fewer
    /// than two passes, or three for a biased series).
    ///
    /// A biased series whose radii did not change (a fixed radius) cannot separate the bias from the mean; its bias
    /// is then reported as zero and only the noise is estimated.
    pub fn pixel(&self, i: usize) -> Option<PixelError> {
        pixel_error(self.biased, self.sum_w, &self.scalars[i], self.count[i], &self.moments[i])
    }
}

/// A chunk of the per-pixel sums of a [`PassSeries`] during one pass ([`PassSeries::pass_chunks`]).
pub struct SeriesChunk<'a> {
    biased: bool,
    fitted: bool,
    /// The pass's weight, and the series' sum of weights with it.
    w: f64,
    sum_w: f64,
    scalars: &'a mut [[f64; 5]],
    moments: &'a mut [[[f64; 3]; 4]],
    count: &'a mut [u32],
}

impl SeriesChunk<'_> {
    /// Pixels in the chunk.
    pub fn len(&self) -> usize {
        self.count.len()
    }

    /// True when the chunk has no pixel.
    pub fn is_empty(&self) -> bool {
        self.count.is_empty()
    }

    /// Adds the pass's sample `s` of the chunk's pixel `k`; a sample with u <= 0, or not finite, is left out.
    pub fn add(&mut self, k: usize, s: PassSample) {
        let (w, r) = (self.w, if self.biased { s.r2 } else { 0.0 });
        if !(s.u > 0.0 && s.u.is_finite() && r.is_finite() && s.x.iter().all(|v| v.is_finite())) {
            return;
        }
        let (a, m) = (&mut self.scalars[k], &mut self.moments[k]);
        if self.fitted {
            a[0] += s.u;
            a[1] += s.u * r;
            a[2] += s.u * r * r;
            a[3] += w * r;
            a[4] += w * w / s.u;
            self.count[k] += 1;
            for c in 0..3 {
                m[0][c] += s.u * s.x[c];
                m[1][c] += s.u * r * s.x[c];
                m[2][c] += s.u * s.x[c] * s.x[c];
                m[3][c] += w * s.x[c];
            }
        } else {
            a[3] += w * r;
            a[4] += w * w / s.u;
            for c in 0..3 {
                m[3][c] += w * s.x[c];
            }
        }
    }

    /// [`PassSeries::pixel`] of the chunk's pixel `k`, with the passes added so far.
    pub fn pixel(&self, k: usize) -> Option<PixelError> {
        pixel_error(self.biased, self.sum_w, &self.scalars[k], self.count[k], &self.moments[k])
    }
}

/// [`PassSeries::pixel`] from one pixel's sums.
fn pixel_error(biased: bool, sum_w: f64, scalars: &[f64; 5], count: u32, m: &[[f64; 3]; 4]) -> Option<PixelError> {
    let [su, sur, surr, swr, sww_u] = *scalars;
    let n = count as f64;
    if su.is_nan() || su <= 0.0 || sum_w <= 0.0 {
        return None;
    }
    // The radii's weighted spread; a relative spread below 1e-9 is a fixed radius up to rounding.
    let d = su * surr - sur * sur;
    let fit_slope = biased && n >= 3.0 && d > 1e-9 * su * surr;
    if n < 2.0 || (biased && n < 3.0) {
        return None;
    }
    let r_bar = swr / sum_w;
    let var_factor = sww_u / (sum_w * sum_w);
    let mut e = PixelError::default();
    for c in 0..3 {
        e.mean[c] = m[3][c] / sum_w;
        let (sx, srx, sxx) = (m[0][c], m[1][c], m[2][c]);
        if fit_slope {
            let slope = (su * srx - sur * sx) / d;
            let intercept = (surr * sx - sur * srx) / d;
            let rss = (sxx - intercept * sx - slope * srx).max(0.0);
            let sigma2 = rss / (n - 2.0);
            e.bias[c] = slope * r_bar;
            e.bias_variance[c] = sigma2 * su / d * r_bar * r_bar;
            e.variance[c] = sigma2 * var_factor;
        } else {
            let rss = (sxx - sx * sx / su).max(0.0);
            e.variance[c] = rss / (n - 1.0) * var_factor;
        }
    }
    Some(e)
}

/// Pixels per chunk of the parallel passes of [`expected_trimmed_mean`].
const TRIM_CHUNK: usize = 4096;

/// The expected mean of per-pixel squared errors after the `trim` fraction of pixels with the largest errors is left
/// out, given each pixel's expected squared error `e[i]`: what a relMSE measured against an exact reference with
/// that trim would read.
///
/// Trimming the pixels with the largest *expected* errors instead would not be the same: the measure leaves out the
/// pixels whose *realised* error came out largest, and most of what it leaves out is the tail of pixels whose
/// expected error is only moderate. Each pixel's realised error is modelled as `e_i Z^2`, Z standard normal: one
/// degree of freedom, because the three channels of a pixel share their photons and samples and err together.
/// The threshold t with sum_i P(e_i Z^2 > t) = trim N is found by bisection, and the result is
/// (sum_i e_i - sum_i E[e_i Z^2; e_i Z^2 > t]) / (N - trim N), using E[Z^2; Z^2 > s] = P(chi^2_3 > s).
/// Pixels are grouped in bins of 1/16 of an octave of e, so that the cost is that of one pass over the pixels.
/// Negative `e_i` (an unbiased estimate can be) count in the sum and never in the tail.
pub fn expected_trimmed_mean(e: &[f64], trim: f64) -> f64 {
    let n = e.len();
    if n == 0 {
        return 0.0;
    }
    // Every pass over the pixels runs in chunks of a fixed size whose partial results are combined in chunk order,
    // so that the result does not depend on the number of threads.
    let chunk = TRIM_CHUNK;
    let positive = |x: f64| x > 0.0 && x.is_finite();
    let parts: Vec<(f64, f64, f64)> = e
        .par_chunks(chunk)
        .map(|c| {
            let total: f64 = c.iter().sum();
            let (lo, hi) = c
                .iter()
                .copied()
                .filter(|&x| positive(x))
                .fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
            (total, lo, hi)
        })
        .collect();
    let total: f64 = parts.iter().map(|p| p.0).sum();
    let (lo, hi) = parts.iter().fold((f64::INFINITY, 0.0f64), |(a, b), p| (a.min(p.1), b.max(p.2)));
    let trimmed = (n as f64 * trim).floor();
    if trimmed < 1.0 || hi <= 0.0 {
        return total / n as f64;
    }
    const BINS_PER_OCTAVE: f64 = 16.0;
    // A pixel 1e12 times below the largest has no chance of a tail above the threshold; the smaller ones share the
    // lowest bin, so that the bins, and each bisection step's work, stay under 700.
    let lo = lo.max(hi * 1e-12);
    // A positive double's bits, read as an integer and divided by 2^52, are its base-2 logarithm plus 1023 to
    // within 0.09, exactly at the powers of two and linear between them: bins of that measure are 1/16 of an
    // octave wide to within 10%, and cost a subtraction instead of a logarithm.
    let octave_of = |x: f64| (x.to_bits() - lo.to_bits()) as f64 * (1.0 / (1u64 << 52) as f64);
    let bins = (octave_of(hi) * BINS_PER_OCTAVE).floor() as usize + 1;
    let binned: Vec<(Vec<f64>, Vec<f64>)> = e
        .par_chunks(chunk)
        .map(|c| {
            let (mut count, mut sum) = (vec![0.0f64; bins], vec![0.0f64; bins]);
            for &x in c.iter().filter(|&&x| positive(x)) {
                let b = ((octave_of(x.max(lo)) * BINS_PER_OCTAVE).floor() as usize).min(bins - 1);
                count[b] += 1.0;
                sum[b] += x;
            }
            (count, sum)
        })
        .collect();
    let mut count = vec![0.0f64; bins];
    let mut sum = vec![0.0f64; bins];
    for (c, s) in &binned {
        for b in 0..bins {
            count[b] += c[b];
            sum[b] += s[b];
        }
    }
    let groups: Vec<(f64, f64)> =
        count.iter().zip(&sum).filter(|(c, _)| **c > 0.0).map(|(&c, &s)| (c, s / c)).collect();
    // P(e Z^2 > t) and E[e Z^2; e Z^2 > t] for one pixel of expected error e.
    let tail = |t: f64, x: f64| erfc((t / x * 0.5).sqrt());
    let tail_mass = |t: f64, x: f64| {
        let s = t / x;
        x * (erfc((0.5 * s).sqrt()) + (2.0 * s / std::f64::consts::PI).sqrt() * (-0.5 * s).exp())
    };
    // Groups are in increasing order of e; those below t / 400 have tails below erfc(sqrt(200)) ~ 1e-88 of their
    // count and mass, and are skipped.
    let from = |t: f64| groups.partition_point(|&(_, x)| x < t / 400.0);
    let above = |t: f64| groups[from(t)..].iter().map(|&(c, x)| c * tail(t, x)).sum::<f64>();
    // The count above t falls from (nearly) every positive pixel at t -> 0 to none at t -> infinity.
    let (mut a, mut b) = (lo * 1e-12, hi * 1e3);
    if above(a) <= trimmed {
        // Fewer positive pixels than are trimmed: the tail is all of their error.
        return (total - groups.iter().map(|&(c, x)| c * x).sum::<f64>()).max(0.0) / (n as f64 - trimmed).max(1.0);
    }
    for _ in 0..100 {
        let m = (a * b).sqrt();
        if above(m) > trimmed {
            a = m;
        } else {
            b = m;
        }
        if b <= a * (1.0 + 1e-9) {
            break;
        }
    }
    let t = (a * b).sqrt();
    let mass: f64 = groups[from(t)..].iter().map(|&(c, x)| c * tail_mass(t, x)).sum();
    (total - mass) / (n as f64 - trimmed)
}

/// From this many degrees of freedom on, [`student_t_quantile`] is computed from its expansion in 1/dof.
pub const T_EXPANSION_DOF: f64 = 64.0;

/// The quantile of Student's t distribution with `dof` degrees of freedom at probability `p` in (0, 1): the factor
/// of a confidence interval whose variance is estimated from `dof` degrees of freedom. Fractional `dof` (the
/// Welch-Satterthwaite degrees of freedom of a sum of estimated variances) are allowed; an infinite `dof` gives the
/// normal quantile, and a `dof` that is not positive NaN.
pub fn student_t_quantile(p: f64, dof: f64) -> f64 {
    use statrs::distribution::{ContinuousCDF, StudentsT};
    if dof.is_nan() || dof <= 0.0 {
        return f64::NAN;
    }
    if dof >= T_EXPANSION_DOF {
        // The Cornish-Fisher expansion in 1/dof (Abramowitz and Stegun 26.7.5); its first omitted term is below
        // 1e-7 of the quantile from 64 degrees of freedom on, for p within 1e-6 of 0 or 1. statrs' inversion does
        // not end for some very large dof.
        let z = normal_quantile(p);
        let (z2, n) = (z * z, dof);
        return z
            + z * (z2 + 1.0) / (4.0 * n)
            + z * ((5.0 * z2 + 16.0) * z2 + 3.0) / (96.0 * n * n)
            + z * (((3.0 * z2 + 19.0) * z2 + 17.0) * z2 - 15.0) / (384.0 * n * n * n);
    }
    StudentsT::new(0.0, 1.0, dof).map_or(f64::NAN, |t| t.inverse_cdf(p))
}

/// The quantile of the standard normal distribution at probability `p` in (0, 1), by the rational approximation of
/// Acklam (relative error below 1.2e-9); infinite at 0 and 1.
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383577518672690e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] =
        [-5.447609879822406e1, 1.615858368580409e2, -1.556989798598866e2, 6.680131188771972e1, -1.328068155288572e1];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [7.784695709041462e-3, 3.224671290700398e-1, 2.445134137142996, 3.754408661907416];
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    let tail = |q: f64| {
        let t = (-2.0 * q.ln()).sqrt();
        (((((C[0] * t + C[1]) * t + C[2]) * t + C[3]) * t + C[4]) * t + C[5])
            / ((((D[0] * t + D[1]) * t + D[2]) * t + D[3]) * t + 1.0)
    };
    const LOW: f64 = 0.02425;
    if p < LOW {
        tail(p)
    } else if p > 1.0 - LOW {
        -tail(1.0 - p)
    } else {
        let q = p - 0.5;
        let t = q * q;
        (((((A[0] * t + A[1]) * t + A[2]) * t + A[3]) * t + A[4]) * t + A[5]) * q
            / (((((B[0] * t + B[1]) * t + B[2]) * t + B[3]) * t + B[4]) * t + 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_match_tabulated_values() {
        assert!((normal_quantile(0.5)).abs() < 1e-12);
        assert!((normal_quantile(0.95) - 1.6448536269514722).abs() < 1e-8);
        assert!((normal_quantile(0.975) - 1.959963984540054).abs() < 1e-8);
        assert!((normal_quantile(0.001) + 3.090232306167813).abs() < 1e-8);
        assert!((normal_quantile(1e-10) + 6.361340902404056).abs() < 1e-7);
    }

    /// A standard normal deviate from a splitmix64 stream, by Box-Muller.
    fn normal(state: &mut u64) -> f64 {
        let mut next = || {
            *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = *state;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let (u, v) = (1.0 - next(), next());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }

    #[test]
    fn expected_trimmed_mean_matches_trimmed_realised_errors() {
        // Expected errors spread over six decades (log-normal), some negative as unbiased estimates are; each
        // repetition realises every pixel's error as e Z^2 and trims the largest 0.1%, as the suite does.
        let n = 50_000;
        let mut state = 7u64;
        let e: Vec<f64> = (0..n)
            .map(|i| {
                let x = (2.0 * normal(&mut state)).exp() * 1e-3;
                if i % 10 == 0 {
                    -0.1 * x
                } else {
                    x
                }
            })
            .collect();
        let keep = n - n / 1000;
        let reps = 40;
        let trims: Vec<f64> = (0..reps)
            .map(|_| {
                let mut x: Vec<f64> = e.iter().map(|&v| v.max(0.0) * normal(&mut state).powi(2)).collect();
                x.select_nth_unstable_by(keep, f64::total_cmp);
                x.truncate(keep);
                x.iter().sum::<f64>() / keep as f64
            })
            .collect();
        let mean = trims.iter().sum::<f64>() / reps as f64;
        let sd = (trims.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / (reps - 1) as f64).sqrt();
        // The realised errors of the negative pixels are zero here, their estimates negative: the expectation
        // counts them as they are, so compare the trimmed means with the negative estimates taken out of both.
        let negative: f64 = e.iter().filter(|v| **v < 0.0).sum::<f64>() / keep as f64;
        let expected = expected_trimmed_mean(&e, 0.001) - negative;
        assert!((expected - mean).abs() <= 4.0 * sd / (reps as f64).sqrt(), "{expected} against {mean} +- {sd}");
        // Trimming the pixels of largest expected error reads higher (the realised trim also takes the tails of
        // the many moderate pixels), and the untrimmed mean higher still.
        let mut by_expected = e.clone();
        by_expected.select_nth_unstable_by(keep, f64::total_cmp);
        let by_expected = by_expected[..keep].iter().sum::<f64>() / keep as f64 - negative;
        let untrimmed = e.iter().map(|v| v.max(0.0)).sum::<f64>() / n as f64;
        assert!(by_expected > 1.05 * mean && untrimmed > 1.2 * mean, "{by_expected} {mean} {untrimmed}");
    }

    #[test]
    fn expected_trimmed_mean_of_few_or_no_pixels() {
        assert_eq!(expected_trimmed_mean(&[], 0.001), 0.0);
        // Under 1000 pixels nothing is trimmed.
        assert!((expected_trimmed_mean(&[1.0, 2.0, -0.5], 0.001) - 2.5 / 3.0).abs() < 1e-15);
        // All zero: zero.
        assert_eq!(expected_trimmed_mean(&vec![0.0; 5000], 0.001), 0.0);
        // Equal errors: the tail above the 99.9% point of Z^2 (10.83) holds P(chi^2_3 > 10.83) = 1.27% of the
        // mass, so the trimmed mean is (1 - 0.0127) / 0.999 of it.
        let m = expected_trimmed_mean(&vec![2.0; 100_000], 0.001);
        assert!((m / 2.0 - (1.0 - 0.012_674) / 0.999).abs() < 2e-4, "{m}");
    }

    #[test]
    fn t_quantiles_match_tabulated_values() {
        // t_{0.95} and t_{0.995} for 1, 2, 3, 5, 10 and 30 degrees of freedom (the standard tables), and the exact
        // quantiles of one and two degrees of freedom, tan(pi (p - 1/2)) and (2p - 1) / sqrt(2 p (1 - p)).
        for (dof, q95, q995) in [
            (1.0, 6.313752, 63.65674),
            (2.0, 2.919986, 9.924843),
            (3.0, 2.353363, 5.840909),
            (5.0, 2.015048, 4.032143),
            (10.0, 1.812461, 3.169273),
            (30.0, 1.697261, 2.749996),
        ] {
            assert!((student_t_quantile(0.95, dof) - q95).abs() < 1e-5 * q95, "dof {dof}");
            assert!((student_t_quantile(0.995, dof) - q995).abs() < 1e-5 * q995, "dof {dof}");
            assert!((student_t_quantile(0.05, dof) + q95).abs() < 1e-5 * q95, "dof {dof}");
        }
        let p: f64 = 0.8;
        assert!((student_t_quantile(p, 1.0) - (std::f64::consts::PI * (p - 0.5)).tan()).abs() < 1e-9);
        assert!((student_t_quantile(p, 2.0) - (2.0 * p - 1.0) / (2.0 * p * (1.0 - p)).sqrt()).abs() < 1e-9);
        // Between integers the quantile lies between its neighbours', and it tends to the normal one.
        let q = student_t_quantile(0.95, 3.5);
        assert!(q < student_t_quantile(0.95, 3.0) && q > student_t_quantile(0.95, 4.0));
        assert!((student_t_quantile(0.95, 1e7) - normal_quantile(0.95)).abs() < 1e-6);
        // The expansion and the inversion agree where one takes over from the other.
        for p in [0.6, 0.95, 0.995, 0.9995] {
            let (a, b) = (student_t_quantile(p, T_EXPANSION_DOF), student_t_quantile(p, T_EXPANSION_DOF - 1e-9));
            assert!((a - b).abs() < 2e-6 * a, "p {p}: {a} against {b}");
        }
        assert_eq!(student_t_quantile(0.95, f64::INFINITY), normal_quantile(0.95));
        assert!(student_t_quantile(0.95, 0.0).is_nan() && student_t_quantile(0.95, f64::NAN).is_nan());
    }

    #[test]
    fn too_few_passes_give_no_estimate() {
        let mut s = PassSeries::new(1, true);
        s.add_pass(1.0, |_| PassSample { x: [1.0; 3], r2: 1.0, u: 1.0 });
        s.add_pass(1.0, |_| PassSample { x: [2.0; 3], r2: 0.5, u: 1.0 });
        assert!(s.pixel(0).is_none());
        s.add_pass(1.0, |_| PassSample { x: [2.0; 3], r2: 0.25, u: 1.0 });
        assert!(s.pixel(0).is_some());
    }

    #[test]
    fn an_exact_line_has_its_bias_and_no_noise() {
        // x = 2 + 3 r exactly: the bias of the weighted mean is 3 r_bar, the noise zero.
        let mut s = PassSeries::new(1, true);
        let radii = [1.0, 0.7, 0.55, 0.46, 0.4];
        for (k, r) in radii.iter().enumerate() {
            s.add_pass(1.0 + k as f64, |_| PassSample { x: [2.0 + 3.0 * r; 3], r2: *r, u: r * (1.0 + k as f64) });
        }
        let w: f64 = (1..=5).map(f64::from).sum();
        let r_bar: f64 = radii.iter().enumerate().map(|(k, r)| (1.0 + k as f64) * r).sum::<f64>() / w;
        let e = s.pixel(0).unwrap();
        for c in 0..3 {
            assert!((e.mean[c] - (2.0 + 3.0 * r_bar)).abs() < 1e-12, "{e:?}");
            assert!((e.bias[c] - 3.0 * r_bar).abs() < 1e-12, "{e:?}");
            assert!(e.variance[c].abs() < 1e-20 && e.bias_variance[c].abs() < 1e-20, "{e:?}");
        }
    }

    /// A generator of standard normal numbers, fixed-seeded.
    struct Normal(u64);

    impl Normal {
        fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn next(&mut self) -> f64 {
            let (a, b) = (self.uniform(), self.uniform());
            (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
        }
    }

    /// Many independent pixels with the model's noise: the estimated variance, bias and squared error agree with the
    /// true ones on average, within the sampling error of that average.
    #[test]
    fn estimates_agree_with_the_model_on_average() {
        let (pixels, passes) = (20_000usize, 12usize);
        let (truth, c, sigma2) = (1.0, -0.8, 0.05);
        // A ppm-like schedule: r shrinks like k^(-1/3), the passes grow then stay.
        let r: Vec<f64> = (0..passes).map(|k| 0.5 * (1.0 + k as f64).powf(-1.0 / 3.0)).collect();
        let m: Vec<f64> = (0..passes).map(|k| [0.125, 0.25, 0.5].get(k).copied().unwrap_or(1.0)).collect();
        let u: Vec<f64> = (0..passes).map(|k| r[k] * m[k]).collect();
        let mut rng = Normal(0x9e37_79b9_7f4a_7c15);
        let noise: Vec<Vec<f64>> =
            (0..passes).map(|k| (0..pixels).map(|_| rng.next() * (sigma2 / u[k]).sqrt()).collect()).collect();
        let mut s = PassSeries::new(pixels, true);
        for k in 0..passes {
            s.add_pass(m[k], |i| PassSample { x: [truth + c * r[k] + noise[k][i]; 3], r2: r[k], u: u[k] });
        }
        let sw: f64 = m.iter().sum();
        let r_bar = m.iter().zip(&r).map(|(w, r)| w * r).sum::<f64>() / sw;
        let true_var = sigma2 * m.iter().zip(&u).map(|(w, u)| w * w / u).sum::<f64>() / (sw * sw);
        let true_bias = c * r_bar;
        let (su, sur, surr) =
            u.iter().zip(&r).fold((0.0, 0.0, 0.0), |a, (u, r)| (a.0 + u, a.1 + u * r, a.2 + u * r * r));
        let true_bias_var = sigma2 * su / (su * surr - sur * sur) * r_bar * r_bar;
        let (mut bias, mut var, mut sq_est, mut sq_est2, mut sq_true, mut sq_true2) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for i in 0..pixels {
            let e = s.pixel(i).unwrap();
            bias += e.bias[0];
            var += e.variance[0];
            sq_est += e.squared_error(0);
            sq_est2 += e.squared_error(0).powi(2);
            let estimate = (0..passes).map(|k| m[k] * (truth + c * r[k] + noise[k][i])).sum::<f64>() / sw;
            let d = (estimate - truth).powi(2);
            sq_true += d;
            sq_true2 += d * d;
        }
        let p = pixels as f64;
        let dof = (passes - 2) as f64;
        // The variance estimate is sigma^2 chi^2_dof / dof: relative standard deviation sqrt(2 / dof) per pixel.
        let var_tol = 5.0 * (2.0 / dof / p).sqrt();
        assert!((var / p / true_var - 1.0).abs() < var_tol, "variance {} vs {true_var}", var / p);
        // The bias estimate's standard deviation is sqrt(Var(c_hat)) r_bar.
        let bias_sd = (true_bias_var / p).sqrt();
        assert!((bias / p - true_bias).abs() < 5.0 * bias_sd, "bias {} vs {true_bias}", bias / p);
        // The mean squared error: the true one's sampling error from its own second moment.
        let (mean_true, sd_true) = (sq_true / p, ((sq_true2 / p - (sq_true / p).powi(2)) / p).sqrt());
        let expected = true_bias * true_bias + true_var;
        assert!((mean_true - expected).abs() < 5.0 * sd_true, "model check {mean_true} vs {expected}");
        // The estimated squared error, within the sampling errors of both means.
        let sd_est = ((sq_est2 / p - (sq_est / p).powi(2)) / p).sqrt();
        let tol = 5.0 * (sd_est * sd_est + sd_true * sd_true).sqrt();
        assert!((sq_est / p - mean_true).abs() < tol, "{} vs {mean_true} (model {expected})", sq_est / p);
    }

    #[test]
    fn an_unbiased_series_reports_the_variance_of_the_mean() {
        let (pixels, passes) = (20_000usize, 8usize);
        let mut rng = Normal(12345);
        let noise: Vec<Vec<f64>> = (0..passes).map(|_| (0..pixels).map(|_| 0.3 * rng.next()).collect()).collect();
        let mut s = PassSeries::new(pixels, false);
        for k in 0..passes {
            s.add_pass(1.0, |i| PassSample { x: [5.0 + noise[k][i], 1.0, 0.0], r2: 1.0 / (k + 1) as f64, u: 1.0 });
        }
        let mut var = 0.0;
        for i in 0..pixels {
            let e = s.pixel(i).unwrap();
            assert_eq!(e.bias, [0.0; 3]);
            assert_eq!(e.variance[1], 0.0);
            var += e.variance[0];
        }
        let expected = 0.09 / passes as f64;
        let tol = 5.0 * (2.0 / (passes - 1) as f64 / pixels as f64).sqrt();
        assert!((var / pixels as f64 / expected - 1.0).abs() < tol);
    }

    #[test]
    fn a_fixed_radius_reports_noise_only() {
        let mut s = PassSeries::new(1, true);
        for k in 0..5 {
            s.add_pass(1.0, |_| PassSample { x: [k as f64; 3], r2: 0.3, u: 1.0 });
        }
        let e = s.pixel(0).unwrap();
        assert_eq!(e.bias, [0.0; 3]);
        // The sample variance of 0..5 is 2.5, that of the mean of 5 passes 0.5.
        assert!((e.variance[0] - 0.5).abs() < 1e-12);
    }
}
