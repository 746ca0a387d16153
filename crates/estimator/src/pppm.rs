//! The radius schedule and per-pass estimate of probabilistic progressive photon mapping (Knaus and Zwicker 2011).
//!
//! In probabilistic PPM every pass is an independent photon-mapping estimate with a global radius that shrinks as
//! r_{i+1}^2 = r_i^2 (i + alpha) / (i + 1), starting from r_1 = r_0; the image is the average of the pass estimates.
//! Unrolling the recurrence gives r_i^2 = r_0^2 Gamma(i + alpha) / (Gamma(1 + alpha) Gamma(i + 1)), which behaves like
//! r_0^2 i^(alpha - 1) / Gamma(1 + alpha) for large i.

/// Below this pass index the radius is the direct product of the recurrence's factors; from it on the Stirling series
/// is accurate to about one ulp.
const STIRLING_FROM: u64 = 16;

/// Squared radius of pass `i` (numbered from 1): r_i^2 = r_0^2 prod_{k=1}^{i-1} (k + alpha) / (k + 1).
///
/// Small `i` use the product directly; larger `i` use r_i^2 = r_16^2 exp(D(i) - D(16)) with
/// D(x) = ln Gamma(x + alpha) - ln Gamma(x + 1) from the Stirling series, which costs O(1) and keeps about 1e-14
/// relative accuracy for any `i` up to u64::MAX.
/// `i == 0` is treated as the first pass.
/// `alpha` is expected in (0, 1]; with alpha = 1 the radius stays r_0.
pub fn pppm_radius2(r0_2: f64, i: u64, alpha: f64) -> f64 {
    debug_assert!(alpha > 0.0 && alpha <= 1.0, "alpha must lie in (0, 1], got {alpha}");
    let i = i.max(1);
    let direct_until = i.min(STIRLING_FROM);
    let mut r2 = r0_2;
    for k in 1..direct_until {
        r2 *= (k as f64 + alpha) / (k as f64 + 1.0);
    }
    if i <= STIRLING_FROM {
        return r2;
    }
    r2 * (ln_gamma_ratio(i as f64, alpha) - ln_gamma_ratio(STIRLING_FROM as f64, alpha)).exp()
}

/// Computes D(x) = ln Gamma(x + alpha) - ln Gamma(x + 1) for x >= 16 from the Stirling series
/// ln Gamma(z) = (z - 1/2) ln z - z + ln(2 pi) / 2 + S(z).
///
/// Subtracting the two series term by term would cancel catastrophically for large x, so the leading terms are
/// regrouped as (x + alpha - 1/2) ln(1 + (alpha - 1) / (x + 1)) + (alpha - 1)(ln(x + 1) - 1), where `ln_1p` keeps the
/// small logarithm exact.
fn ln_gamma_ratio(x: f64, alpha: f64) -> f64 {
    let lead = (x + alpha - 0.5) * ((alpha - 1.0) / (x + 1.0)).ln_1p() + (alpha - 1.0) * ((x + 1.0).ln() - 1.0);
    lead + stirling_tail(x + alpha) - stirling_tail(x + 1.0)
}

/// Computes the Stirling correction S(z) = 1/(12 z) - 1/(360 z^3) + 1/(1260 z^5) - 1/(1680 z^7) + 1/(1188 z^9),
/// whose truncation error is below 1e-16 for z >= 16.
fn stirling_tail(z: f64) -> f64 {
    let inv = 1.0 / z;
    let inv2 = inv * inv;
    inv * (1.0 / 12.0 - inv2 * (1.0 / 360.0 - inv2 * (1.0 / 1260.0 - inv2 * (1.0 / 1680.0 - inv2 / 1188.0))))
}

/// Iterator over the squared radii r_1^2, r_2^2, ... of probabilistic PPM, each obtained from the previous one by
/// r_{i+1}^2 = r_i^2 (i + alpha) / (i + 1) in O(1).
///
/// Rounding accumulates at most one ulp per pass, so after 10^7 passes the relative error stays near 1e-9; use
/// [`pppm_radius2`] for direct access to a single pass.
#[derive(Clone, Debug)]
pub struct PppmSchedule {
    /// Squared radius of the pass returned next.
    r2: f64,
    /// Index of the pass returned next, starting at 1.
    pass: u64,
    /// Radius reduction parameter.
    alpha: f64,
}

impl PppmSchedule {
    /// Starts the schedule at pass 1 with squared radius `r0_2`.
    pub fn new(r0_2: f64, alpha: f64) -> Self {
        debug_assert!(alpha > 0.0 && alpha <= 1.0, "alpha must lie in (0, 1], got {alpha}");
        Self { r2: r0_2, pass: 1, alpha }
    }

    /// Index of the pass whose radius the next call to `next` returns.
    pub fn pass(&self) -> u64 {
        self.pass
    }
}

impl Iterator for PppmSchedule {
    type Item = f64;

    /// Returns r_i^2 for the current pass i and advances by r_{i+1}^2 = r_i^2 (i + alpha) / (i + 1).
    fn next(&mut self) -> Option<f64> {
        let current = self.r2;
        let i = self.pass as f64;
        self.r2 *= (i + self.alpha) / (i + 1.0);
        self.pass += 1;
        Some(current)
    }
}

/// Radiance estimate of one probabilistic PPM pass, L = Phi / (pi r^2 N_pass), where `sum_phi` is the weighted flux of
/// the photons found within the pass radius and `photons_in_pass` the number of photons emitted in that pass.
///
/// Returns zero when no photon was emitted or the radius is zero, instead of dividing by zero.
pub fn pppm_pass_radiance(sum_phi: [f64; 3], r2: f64, photons_in_pass: u64) -> [f64; 3] {
    if photons_in_pass == 0 || r2 <= 0.0 {
        return [0.0; 3];
    }
    let scale = 1.0 / (std::f64::consts::PI * r2 * photons_in_pass as f64);
    sum_phi.map(|p| p * scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn relative_error(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn closed_form_matches_direct_product() {
        for &alpha in &[0.1, 0.5, 2.0 / 3.0, 0.9, 1.0] {
            let mut product = 2.5;
            for i in 1..=20_000u64 {
                let closed = pppm_radius2(2.5, i, alpha);
                assert!(relative_error(closed, product) < 1e-11, "alpha {alpha}, pass {i}: {closed} vs {product}");
                product *= (i as f64 + alpha) / (i as f64 + 1.0);
            }
        }
    }

    #[test]
    fn schedule_matches_closed_form_and_decreases() {
        let alpha = 0.7;
        let mut schedule = PppmSchedule::new(1.0, alpha);
        let mut previous = f64::INFINITY;
        for i in 1..=1_000_000u64 {
            assert_eq!(schedule.pass(), i);
            let r2 = schedule.next().unwrap();
            assert!(r2 < previous, "pass {i} did not decrease");
            previous = r2;
            if i.is_power_of_two() || i % 99_991 == 0 {
                assert!(relative_error(r2, pppm_radius2(1.0, i, alpha)) < 1e-9, "pass {i}");
            }
        }
        assert_eq!(pppm_radius2(1.0, 0, alpha), 1.0);
        assert_eq!(pppm_radius2(1.0, 1, alpha), 1.0);
        assert_eq!(pppm_radius2(1.0, 2, alpha), (1.0 + alpha) / 2.0);
    }

    #[test]
    fn asymptotic_power_law() {
        // Gamma(1.5) = sqrt(pi) / 2, so r_i^2 i^(1 - alpha) tends to 2 / sqrt(pi) for alpha = 1/2.
        let limit = 2.0 / std::f64::consts::PI.sqrt();
        for &i in &[1e6f64, 1e9, 1e12, 1e15] {
            let scaled = pppm_radius2(1.0, i as u64, 0.5) * i.sqrt();
            assert!(relative_error(scaled, limit) < 1.0 / i + 1e-12, "pass {i}: {scaled}");
        }
        // Doubling the pass index scales r^2 by 2^(alpha - 1) in the limit.
        let alpha = 0.8;
        let ratio = pppm_radius2(1.0, 2_000_000_000, alpha) / pppm_radius2(1.0, 1_000_000_000, alpha);
        assert!(relative_error(ratio, 2f64.powf(alpha - 1.0)) < 1e-9);
        assert!(pppm_radius2(1.0, u64::MAX, alpha).is_normal());
    }

    #[test]
    fn pass_radiance() {
        let l = pppm_pass_radiance([std::f64::consts::PI; 3], 0.5, 2);
        assert!(l.iter().all(|&v| relative_error(v, 1.0) < 1e-15));
        assert_eq!(pppm_pass_radiance([1.0; 3], 0.0, 2), [0.0; 3]);
        assert_eq!(pppm_pass_radiance([1.0; 3], 1.0, 0), [0.0; 3]);
    }
}
