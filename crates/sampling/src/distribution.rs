/// A discrete distribution over `0..n` proportional to non-negative weights,
/// sampled by inverting its cumulative sum (kept in f64 so that a million
/// tiny weights still sum exactly enough).
#[derive(Clone, Debug, Default)]
pub struct Distribution1D {
    cdf: Vec<f64>,
    total: f64,
}

impl Distribution1D {
    /// Builds the distribution; negative or non-finite weights count as zero.
    /// Returns `None` when no weight is positive.
    pub fn new(weights: impl IntoIterator<Item = f64>) -> Option<Self> {
        let mut cdf = Vec::new();
        let mut total = 0.0f64;
        for w in weights {
            let w = if w.is_finite() && w > 0.0 { w } else { 0.0 };
            total += w;
            cdf.push(total);
        }
        if total <= 0.0 {
            return None;
        }
        Some(Self { cdf, total })
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.cdf.len()
    }

    /// True when the distribution has no entries.
    pub fn is_empty(&self) -> bool {
        self.cdf.is_empty()
    }

    /// Sum of the weights.
    pub fn total(&self) -> f64 {
        self.total
    }

    /// Probability of entry `i`.
    #[inline]
    pub fn pmf(&self, i: usize) -> f32 {
        let lo = if i == 0 { 0.0 } else { self.cdf[i - 1] };
        ((self.cdf[i] - lo) / self.total) as f32
    }

    /// Picks an entry with `u` in `[0, 1)`; returns the index, its
    /// probability, and `u` remapped to `[0, 1)` within the chosen entry so
    /// that it can be reused.
    #[inline]
    pub fn sample(&self, u: f32) -> (usize, f32, f32) {
        let target = u as f64 * self.total;
        // First index whose cumulative weight exceeds the target; entries of
        // zero weight are never chosen because their cdf equals the previous one.
        let mut i = self.cdf.partition_point(|&c| c <= target);
        if i >= self.cdf.len() {
            i = self.cdf.len() - 1;
            while i > 0 && self.cdf[i] == self.cdf[i - 1] {
                i -= 1;
            }
        }
        let lo = if i == 0 { 0.0 } else { self.cdf[i - 1] };
        let w = self.cdf[i] - lo;
        let remapped = if w > 0.0 { ((target - lo) / w).clamp(0.0, 0.999_999_94) as f32 } else { 0.0 };
        (i, (w / self.total) as f32, remapped)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{PathRng, Sampler};

    #[test]
    fn frequencies_match_weights() {
        let w = [1.0, 0.0, 3.0, 6.0];
        let d = Distribution1D::new(w).unwrap();
        let mut counts = [0usize; 4];
        let mut r = PathRng::new(3, 0, 0);
        let n = 100_000;
        for _ in 0..n {
            let (i, p, u) = d.sample(r.next_1d());
            assert!((0.0..1.0).contains(&u));
            assert!((p - d.pmf(i)).abs() < 1e-7);
            counts[i] += 1;
        }
        assert_eq!(counts[1], 0);
        for i in [0, 2, 3] {
            let p = w[i] / 10.0;
            let sigma = (n as f64 * p * (1.0 - p)).sqrt();
            assert!((counts[i] as f64 - n as f64 * p).abs() < 5.0 * sigma);
        }
    }

    #[test]
    fn no_positive_weight_is_rejected() {
        assert!(Distribution1D::new([0.0, f64::NAN, -1.0]).is_none());
        assert!(Distribution1D::new([]).is_none());
    }

    #[test]
    fn the_last_value_never_picks_a_zero_entry() {
        let d = Distribution1D::new([1.0, 1.0, 0.0]).unwrap();
        assert_eq!(d.sample(0.999_999_94).0, 1);
    }
}
