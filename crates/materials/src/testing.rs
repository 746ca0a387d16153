//! The shared BSDF test harness: chi-square tests of sampling against
//! `pdf`, consistency of the sample weight with `eval`/`pdf`, albedo, the
//! white furnace of the microfacet models, and reciprocity. Every
//! variant's tests call these with a fixed seed.

use crate::{Bsdf, TransportMode};
use caustic_math::{Rgb, Vec3};
use caustic_sampling::testing::{assert_chi_square, SphereGrid};
use caustic_sampling::{PathRng, Sampler};

/// Outgoing directions the harness tries: near normal, oblique, grazing,
/// and from below.
pub fn test_directions() -> Vec<Vec3> {
    [(0.1f32, 0.3f32), (0.7, 1.0), (1.3, 2.0), (1.55, 4.0), (2.5, 0.5)]
        .iter()
        .map(|&(theta, phi)| Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()))
        .collect()
}

/// Chi-square test of the sampled directions' histogram over a
/// (cos theta, phi) grid on the whole sphere against the integral of `pdf`
/// over each cell, integrated adaptively so that narrow glossy lobes are
/// found (see [`caustic_sampling::testing::assert_chi_square`] for
/// the pooling and the threshold). Also checks that every sample's pdf
/// matches [`Bsdf::pdf`] and that samples fail only where the pdf has no mass.
pub fn chi_square(bsdf: &Bsdf, wo: Vec3, mode: TransportMode, seed: u64) {
    let grid = SphereGrid { n_theta: 16, n_phi: 32 };
    let n = 400_000usize;
    let mut hist = vec![0.0f64; grid.n_theta * grid.n_phi];
    let mut rng = PathRng::new(seed, 0, 0);
    let mut produced = 0usize;
    for _ in 0..n {
        let u_lobe = rng.next_1d();
        let u = rng.next_2d();
        if let Some(s) = bsdf.sample(wo, u_lobe, u, mode) {
            assert!(s.pdf > 0.0 && s.weight.is_valid(), "bad sample {s:?}");
            let p = bsdf.pdf(wo, s.wi);
            assert!((p - s.pdf).abs() <= 1e-3 * s.pdf.max(1.0), "pdf {p} vs sampled {}", s.pdf);
            hist[grid.cell(s.wi)] += 1.0;
            produced += 1;
        }
    }
    let expected = grid.expected_adaptive(|d| bsdf.pdf(wo, d), n);
    let total_expected: f64 = expected.iter().sum();
    assert!(
        (total_expected - produced as f64).abs() < 0.01 * n as f64 + 5.0 * (n as f64).sqrt(),
        "wo {wo:?}: pdf mass {total_expected} vs {produced} samples produced"
    );
    assert_chi_square(&hist, &expected, &format!("wo {wo:?}"));
}

/// For non-delta samples, `weight == eval * |cos| / pdf`.
pub fn check_weight_consistency(bsdf: &Bsdf, wo: Vec3, seed: u64) {
    let mut rng = PathRng::new(seed, 1, 0);
    for _ in 0..10_000 {
        let (ul, u) = (rng.next_1d(), rng.next_2d());
        if let Some(s) = bsdf.sample(wo, ul, u, TransportMode::Radiance) {
            if s.delta {
                continue;
            }
            let f = bsdf.eval(wo, s.wi);
            let expect = f * (s.wi.z.abs() / s.pdf);
            let err = (expect - s.weight).map(f32::abs).max_component();
            assert!(err <= 1e-4 * (1.0 + expect.max_component()), "weight {:?} vs {expect:?}", s.weight);
        }
    }
}

/// The number of samples behind every [`albedo`] estimate.
pub const ALBEDO_SAMPLES: usize = 50_000;

/// Directional albedo `E[weight]` estimated with [`ALBEDO_SAMPLES`] samples.
pub fn albedo(bsdf: &Bsdf, wo: Vec3, mode: TransportMode, seed: u64) -> Rgb {
    let n = ALBEDO_SAMPLES;
    let mut rng = PathRng::new(seed, 2, 0);
    let mut sum = [0.0f64; 3];
    for _ in 0..n {
        let (ul, u) = (rng.next_1d(), rng.next_2d());
        if let Some(s) = bsdf.sample(wo, ul, u, mode) {
            sum[0] += s.weight.r as f64;
            sum[1] += s.weight.g as f64;
            sum[2] += s.weight.b as f64;
        }
    }
    Rgb::new((sum[0] / n as f64) as f32, (sum[1] / n as f64) as f32, (sum[2] / n as f64) as f32)
}

/// The white furnace of a single-scattering microfacet model, `bsdf(roughness)`
/// made lossless apart from its microfacets (white, or with a Fresnel term
/// that sums to one).
///
/// In `mode` every sample must weigh at most one (`G2 / G1`, times a
/// reflectance of at most one), so that the albedo estimate has a standard
/// deviation of at most `0.5 / sqrt(n)` and never exceeds one: energy
/// scattered twice between microfacets is lost, never gained. The loss must
/// grow with roughness away from grazing angles and stay below 1% at
/// roughness 0.1. In the radiance mode, whose samples weigh at most
/// `max_radiance_weight`, the sampled albedo must match the integral of
/// `f |cos wi|` by [`integrate_sphere`], which does not use the sampling, from
/// each of `quadrature_wo`; where that weight is at most one the integral
/// must also show a loss. `seeds` are those of the three albedo estimates.
pub fn check_furnace_loss(
    bsdf: impl Fn(f32) -> Bsdf,
    mode: TransportMode,
    seeds: [u64; 3],
    quadrature_wo: [Vec3; 2],
    max_radiance_weight: f64,
) {
    // Five standard deviations of a mean of weights in [0, 1].
    let sqrt_n = (ALBEDO_SAMPLES as f64).sqrt();
    let tol = (5.0 * 0.5 / sqrt_n) as f32;
    for wo in test_directions() {
        let mut previous = 1.0f32 + tol;
        for roughness in [0.1, 0.4, 0.7, 1.0] {
            let a = albedo(&bsdf(roughness), wo, mode, seeds[0]).average();
            assert!(a <= 1.0 + 1e-4, "gain: roughness {roughness}, wo {wo:?}, albedo {a}");
            // At grazing angles the loss is not monotonic in roughness:
            // a smooth lobe loses the reflections that go below the
            // horizon, a rough one masks them.
            if wo.z.abs() > 0.2 {
                assert!(a <= previous + tol, "albedo rose with roughness: {a} after {previous}");
            }
            previous = a;
        }
        // The single-scattering loss is known to be small for a smooth
        // surface away from grazing: below 1% at alpha 0.01.
        if wo.z.abs() > 0.2 {
            let a = albedo(&bsdf(0.1), wo, mode, seeds[1]).average();
            assert!(a > 0.99 - tol, "wo {wo:?}: albedo {a} at roughness 0.1");
        }
    }
    // At alpha = 1 half the microfacets seen from the normal (those tilted
    // beyond 45 degrees) scatter to the wrong side, so the loss is large,
    // and the quadrature must find the same albedo as the samples.
    let quadrature_tol = 5.0 * (max_radiance_weight / 2.0) / sqrt_n;
    for roughness in [0.5, 1.0] {
        for wo in quadrature_wo {
            let b = bsdf(roughness);
            let a = albedo(&b, wo, TransportMode::Radiance, seeds[2]).average() as f64;
            let exact = integrate_sphere(|wi| (b.eval(wo, wi).average() * wi.z.abs()) as f64);
            assert!((a - exact).abs() < quadrature_tol, "roughness {roughness}: albedo {a} vs {exact}");
            if max_radiance_weight <= 1.0 {
                assert!(exact < 1.0);
            }
        }
    }
}

/// `f(wo, wi) == f(wi, wo)` for random pairs of directions.
pub fn check_reciprocity(bsdf: &Bsdf, seed: u64) {
    let mut rng = PathRng::new(seed, 3, 0);
    for _ in 0..10_000 {
        let a = caustic_sampling::warp::uniform_sphere(rng.next_2d());
        let b = caustic_sampling::warp::uniform_sphere(rng.next_2d());
        let (fab, fba) = (bsdf.eval(a, b), bsdf.eval(b, a));
        assert!((fab - fba).map(f32::abs).max_component() <= 1e-6 * (1.0 + fab.max_component()));
    }
}

/// The integral of `f` over the unit sphere by the midpoint rule in
/// `t = sqrt(1 - |cos theta|)` and phi on each hemisphere, which places the
/// nodes densely near the poles where narrow lobes peak (2000 x 400 nodes
/// per hemisphere).
pub fn integrate_sphere(f: impl Fn(Vec3) -> f64) -> f64 {
    let (nt, np) = (2000, 400);
    let mut sum = 0.0;
    for hemi in [1.0f64, -1.0] {
        for i in 0..nt {
            let t = (i as f64 + 0.5) / nt as f64;
            let z = 1.0 - t * t;
            let dz = 2.0 * t / nt as f64;
            for j in 0..np {
                let phi = 2.0 * std::f64::consts::PI * (j as f64 + 0.5) / np as f64;
                let s = (1.0 - z * z).max(0.0).sqrt();
                let w = Vec3::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, (hemi * z) as f32);
                sum += f(w) * dz * 2.0 * std::f64::consts::PI / np as f64;
            }
        }
    }
    sum
}
