//! Progressive photon mapping must converge to the true density, shrink its radii monotonically and leave points
//! without photons untouched.

use crate::common;

use caustic_estimator::{Gatherer, Photon, ProgressiveStats};
use caustic_math::{Rgb, Vec3};
use common::SplitMix64;
use std::f64::consts::PI;

/// Flux carried by every photon; the photons of a pass share the power of a light with this total power.
const FLUX: [f32; 3] = [1.0, 0.5, 2.0];

/// Photons uniform on the unit square z = 0, all arriving from above.
fn uniform_photons(rng: &mut SplitMix64, photons: &mut Vec<Photon>, count: usize) {
    photons.clear();
    photons.extend((0..count).map(|_| Photon {
        p: Vec3::new(rng.next_f32(), rng.next_f32(), 0.0),
        n: Vec3::Z,
        flux: FLUX,
    }));
}

#[test]
fn uniform_density_converges_to_the_irradiance() {
    const PASSES: usize = 1500;
    const PHOTONS_PER_PASS: usize = 1000;
    const ALPHA: f64 = 2.0 / 3.0;
    const R0: f64 = 0.05;
    // Sixteen interior points at least R0 from the square's edges, so the density inside every disc is uniform.
    let mut centres: Vec<Vec3> =
        (0..16).map(|k| Vec3::new(0.3 + 0.4 * (k % 4) as f32 / 3.0, 0.3 + 0.4 * (k / 4) as f32 / 3.0, 0.0)).collect();
    let mut normals = vec![Vec3::Z; 16];
    // One point outside the square and one seeing the square from below never receive a photon.
    centres.extend([Vec3::new(3.0, 3.0, 0.0), Vec3::new(0.5, 0.5, 0.0)]);
    normals.extend([Vec3::Z, -Vec3::Z]);
    let mut stats = ProgressiveStats::new(R0 * R0, centres.len());
    let (mut gatherer, mut photons) = (Gatherer::new(), Vec::new());
    let mut rng = SplitMix64::new(0x7070_6d21);
    // Sum over passes of the relative variance (1 - q) / (N_pass q) of the binomial photon count of one pass, where
    // q = pi R^2 is the chance that a photon lands in the disc used by that pass.
    let mut relative_variance_sum = vec![0.0f64; centres.len()];
    // Photons carry flux FLUX and land on unit area, so the irradiance is FLUX and a Lambertian white surface
    // reflects the radiance FLUX / pi.
    let lambertian = vec![Rgb::splat(std::f32::consts::FRAC_1_PI); centres.len()];
    for _ in 0..PASSES {
        for (sum, &r2) in relative_variance_sum.iter_mut().zip(&stats.r2) {
            let q = PI * r2;
            *sum += (1.0 - q) / (PHOTONS_PER_PASS as f64 * q);
        }
        uniform_photons(&mut rng, &mut photons, PHOTONS_PER_PASS);
        gatherer.accumulate_pass(&centres, &normals, &lambertian, &mut stats, &[&photons], ALPHA);
    }
    let emitted = (PASSES * PHOTONS_PER_PASS) as u64;
    // The estimate tau / (pi R^2 N_emitted) equals the mean over passes of count_p FLUX / (pi N_pass q_p), an average of
    // unbiased pass estimates whose errors are uncorrelated, so its relative variance is sum_p var_p / P^2.
    // This is close to 1 / N_i, the familiar 1 / sqrt(N) relative noise of N accumulated photons.
    let mut mean_error = 0.0;
    let mut mean_variance = 0.0;
    for i in 0..16 {
        let sigma = relative_variance_sum[i].sqrt() / PASSES as f64;
        let inverse_sqrt_n = 1.0 / stats.n[i].sqrt();
        assert!(
            sigma < 2.0 * inverse_sqrt_n && inverse_sqrt_n < 2.0 * sigma,
            "sigma {sigma} vs 1/sqrt(N) {inverse_sqrt_n}"
        );
        let radiance = stats.radiance(i, emitted);
        for c in 0..3 {
            let expected = f64::from(FLUX[c]) / PI;
            let relative = radiance[c] / expected - 1.0;
            assert!(relative.abs() < 4.0 * sigma, "point {i} channel {c}: relative error {relative}, sigma {sigma}");
        }
        mean_error += (radiance[0] / (f64::from(FLUX[0]) / PI) - 1.0) / 16.0;
        mean_variance += sigma * sigma / 256.0;
        assert!(stats.r2[i] < 0.2 * R0 * R0, "the radius of point {i} barely shrank: {}", stats.r2[i].sqrt());
    }
    assert!(mean_error.abs() < 4.0 * mean_variance.sqrt(), "mean relative error {mean_error}");
    for i in 16..18 {
        assert_eq!((stats.n[i], stats.r2[i], stats.tau[i]), (0.0, R0 * R0, [0.0; 3]), "point {i}");
        assert_eq!(stats.radiance(i, emitted), [0.0; 3]);
    }
}

#[test]
fn radius_shrinks_and_count_grows_monotonically() {
    const ALPHA: f64 = 0.7;
    const R0_2: f64 = 1.0;
    // Expected photons per pass at the initial radius; the expectation scales with the disc area R^2.
    const LAMBDA0: f64 = 3.0;
    let mut rng = SplitMix64::new(0x6d6f_6e6f);
    let mut stats = ProgressiveStats::new(R0_2, 1);
    let mut passes_with_photons = 0;
    for pass in 0..100_000 {
        let m = rng.poisson(LAMBDA0 * stats.r2[0] / R0_2);
        let (n, r2) = (stats.n[0], stats.r2[0]);
        stats.update(0, m, [m as f64; 3], ALPHA);
        let (n_new, r2_new) = (stats.n[0], stats.r2[0]);
        assert!(r2_new.is_normal() && n_new.is_finite() && stats.tau[0].iter().all(|t| t.is_finite()), "pass {pass}");
        if m > 0 {
            passes_with_photons += 1;
            assert!(r2_new < r2 && n_new > n, "pass {pass}: R^2 {r2} -> {r2_new}, N {n} -> {n_new}");
        } else {
            assert!(r2_new == r2 && n_new == n, "pass {pass} without photons changed the point");
        }
    }
    assert!(passes_with_photons > 1000, "only {passes_with_photons} passes received photons");
    assert!(stats.r2[0] < 0.05 * R0_2);
}

#[test]
fn a_point_without_photons_stays_black() {
    let mut stats = ProgressiveStats::new(0.04, 3);
    for _ in 0..100_000 {
        stats.update_all(&[0, 0, 0], &[[0.0; 3]; 3], 0.5);
    }
    assert_eq!(stats, ProgressiveStats::new(0.04, 3));
    for i in 0..3 {
        assert_eq!(stats.radiance(i, 1_000_000), [0.0; 3]);
        assert!(stats.r2[i].is_finite());
    }
}
