//! Per-point statistics of progressive photon mapping and their update rule.

use rayon::prelude::*;

/// Points per parallel work item in [`ProgressiveStats::update_all`].
///
/// The update of one point is a handful of flops, so points are handed to rayon in blocks large enough to amortise
/// the scheduling cost; the result does not depend on this value because every point is updated independently.
const UPDATE_CHUNK: usize = 4096;

/// Progressive statistics of K measurement points, stored as a struct of arrays.
///
/// Point `i` carries the accumulated photon count `n[i]` (the N of Hachisuka et al. 2008, fractional because only a
/// fraction alpha of each pass's photons is kept), the squared gather radius `r2[i]` and the accumulated,
/// radius-corrected flux `tau[i]` per RGB channel.
/// All three are f64 because they accumulate over millions of passes.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ProgressiveStats {
    /// Accumulated photon count N of every point.
    pub n: Vec<f64>,
    /// Current squared gather radius R^2 of every point.
    pub r2: Vec<f64>,
    /// Accumulated flux tau of every point.
    pub tau: Vec<[f64; 3]>,
}

impl ProgressiveStats {
    /// Creates `count` points that all start with the squared radius `initial_r2`, N = 0 and tau = 0.
    ///
    /// # Panics
    ///
    /// Panics when `initial_r2` is negative or not finite.
    pub fn new(initial_r2: f64, count: usize) -> Self {
        Self::from_radii(vec![initial_r2; count])
    }

    /// Creates one point per entry of `r2`, each starting with that squared radius, N = 0 and tau = 0.
    ///
    /// A squared radius of zero is allowed and marks a point that never gathers anything.
    ///
    /// # Panics
    ///
    /// Panics when a squared radius is negative or not finite.
    pub fn from_radii(r2: Vec<f64>) -> Self {
        assert!(r2.iter().all(|&r| r.is_finite() && r >= 0.0), "squared radii must be finite and non-negative");
        let count = r2.len();
        Self { n: vec![0.0; count], r2, tau: vec![[0.0; 3]; count] }
    }

    /// Number of measurement points.
    pub fn len(&self) -> usize {
        self.r2.len()
    }

    /// True when there are no measurement points.
    pub fn is_empty(&self) -> bool {
        self.r2.is_empty()
    }

    /// Applies one pass to point `i`: `m` new photons carrying the summed flux `phi`, with radius reduction `alpha`.
    ///
    /// See [`update_point`] for the equations and the guarantees.
    #[inline]
    pub fn update(&mut self, i: usize, m: u64, phi: [f64; 3], alpha: f64) {
        update_point(&mut self.n[i], &mut self.r2[i], &mut self.tau[i], m as f64, phi, alpha);
    }

    /// Applies one pass to every point in parallel: point `i` received `m[i]` photons with summed flux `phi[i]`.
    ///
    /// Every point is updated independently with the same arithmetic as [`ProgressiveStats::update`], so the result is
    /// bit-identical whatever the number of rayon threads.
    ///
    /// # Panics
    ///
    /// Panics when `m` or `phi` does not have one entry per point.
    pub fn update_all(&mut self, m: &[u32], phi: &[[f64; 3]], alpha: f64) {
        assert_eq!(m.len(), self.len(), "one photon count per point is required");
        assert_eq!(phi.len(), self.len(), "one flux sum per point is required");
        self.n
            .par_chunks_mut(UPDATE_CHUNK)
            .zip(self.r2.par_chunks_mut(UPDATE_CHUNK))
            .zip(self.tau.par_chunks_mut(UPDATE_CHUNK))
            .zip(m.par_chunks(UPDATE_CHUNK).zip(phi.par_chunks(UPDATE_CHUNK)))
            .for_each(|(((n, r2), tau), (m, phi))| {
                for k in 0..n.len() {
                    update_point(&mut n[k], &mut r2[k], &mut tau[k], f64::from(m[k]), phi[k], alpha);
                }
            });
    }

    /// Radiance estimate L = tau / (pi R^2 N_emitted) of point `i` after `n_emitted` photons were emitted in total.
    ///
    /// Returns zero when no photon was emitted yet or the point has a zero radius, instead of dividing by zero.
    #[inline]
    pub fn radiance(&self, i: usize, n_emitted: u64) -> [f64; 3] {
        let r2 = self.r2[i];
        if n_emitted == 0 || r2 <= 0.0 {
            return [0.0; 3];
        }
        let scale = 1.0 / (std::f64::consts::PI * r2 * n_emitted as f64);
        self.tau[i].map(|t| t * scale)
    }
}

/// Implements the progressive radiance update of Hachisuka et al. 2008:
/// N' = N + alpha M, R'^2 = R^2 (N + alpha M) / (N + M) and tau' = (tau + Phi) R'^2 / R^2.
///
/// When `m == 0` nothing changes, which also avoids the 0/0 of a point that has neither old nor new photons.
/// When N == 0 and M > 0 the ratio is exactly alpha, so the first photons shrink the radius by alpha.
///
/// The ratio R'^2 / R^2 is applied directly rather than recomputed as a quotient of radii, so tau stays correct even
/// for a point whose radius is zero.
/// No floor is imposed on the radius: with alpha in (0, 1] every ratio is at least alpha and tends to one as N grows,
/// and R^2 falls only like N^(-(1 - alpha) / alpha); for the usual alpha of 0.5 to 0.9 it stays a normal, positive
/// f64 for any number of photons a render can trace.
/// A floor would silently bias the estimate, so debug builds assert instead that the results stay finite and that a
/// positive radius never underflows to zero or to a denormal.
#[inline]
pub fn update_point(n: &mut f64, r2: &mut f64, tau: &mut [f64; 3], m: f64, phi: [f64; 3], alpha: f64) {
    debug_assert!(alpha > 0.0 && alpha <= 1.0, "alpha must lie in (0, 1], got {alpha}");
    debug_assert!(m >= 0.0 && m.is_finite(), "photon count must be finite and non-negative, got {m}");
    if m <= 0.0 {
        return;
    }
    debug_assert!(phi.iter().all(|v| v.is_finite()), "pass flux must be finite, got {phi:?}");
    let kept = *n + alpha * m;
    let ratio = kept / (*n + m);
    let old_r2 = *r2;
    *n = kept;
    *r2 = old_r2 * ratio;
    for c in 0..3 {
        tau[c] = (tau[c] + phi[c]) * ratio;
    }
    debug_assert!(r2.is_finite() && (old_r2 == 0.0 || r2.is_normal()), "radius degenerated: {old_r2} -> {r2}");
    debug_assert!(tau.iter().all(|v| v.is_finite()), "accumulated flux became non-finite: {tau:?}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_photons_change_nothing() {
        let mut s = ProgressiveStats::new(0.25, 3);
        for _ in 0..10 {
            s.update(1, 0, [0.0; 3], 0.7);
        }
        assert_eq!(s, ProgressiveStats::new(0.25, 3));
        assert_eq!(s.radiance(1, 1000), [0.0; 3]);
    }

    #[test]
    fn first_photons_shrink_by_alpha() {
        let mut s = ProgressiveStats::new(1.0, 1);
        s.update(0, 10, [1.0, 2.0, 3.0], 0.5);
        assert_eq!(s.n[0], 5.0);
        assert_eq!(s.r2[0], 0.5);
        assert_eq!(s.tau[0], [0.5, 1.0, 1.5]);
        s.update(0, 5, [1.0, 1.0, 1.0], 0.5);
        // N + alpha M = 7.5 and N + M = 10.
        assert_eq!(s.n[0], 7.5);
        assert_eq!(s.r2[0], 0.5 * 0.75);
        assert_eq!(s.tau[0], [1.5 * 0.75, 2.0 * 0.75, 2.5 * 0.75]);
    }

    #[test]
    fn radiance_handles_degenerate_inputs() {
        let mut s = ProgressiveStats::from_radii(vec![0.0, 1.0]);
        s.tau[0] = [1.0; 3];
        s.tau[1] = [std::f64::consts::PI; 3];
        assert_eq!(s.radiance(0, 10), [0.0; 3]);
        assert_eq!(s.radiance(1, 0), [0.0; 3]);
        assert_eq!(s.radiance(1, 1), [1.0; 3]);
    }

    #[test]
    fn update_all_matches_update() {
        let count = 10_000;
        let r2: Vec<f64> = (0..count).map(|i| 1.0 + i as f64 * 1e-3).collect();
        let m: Vec<u32> = (0..count).map(|i| (i % 7) as u32).collect();
        let phi: Vec<[f64; 3]> = (0..count).map(|i| [i as f64, 0.5, (i % 3) as f64]).collect();
        let mut a = ProgressiveStats::from_radii(r2.clone());
        let mut b = ProgressiveStats::from_radii(r2);
        for _ in 0..3 {
            a.update_all(&m, &phi, 0.7);
            for i in 0..count {
                b.update(i, u64::from(m[i]), phi[i], 0.7);
            }
        }
        assert_eq!(a, b);
    }
}
