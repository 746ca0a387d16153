//! The shared BSDF test harness: chi-square tests of sampling against
//! `pdf`, consistency of the sample weight with `eval`/`pdf`, albedo and
//! reciprocity. Every variant's tests call these with a fixed seed.

use crate::{Bsdf, TransportMode};
use caustic_math::{Rgb, Vec3, PI};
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
/// over each cell. Cells with fewer than 5 expected samples are pooled.
/// The threshold is the statistic's mean plus five standard deviations,
/// `k + 5 sqrt(2k)`, which a correct sampler exceeds with probability
/// below 1e-5 at this fixed seed.
pub fn chi_square(bsdf: &Bsdf, wo: Vec3, mode: TransportMode, seed: u64) {
    const NT: usize = 16;
    const NP: usize = 32;
    let n = 400_000usize;
    let mut hist = vec![0.0f64; NT * NP];
    let mut rng = PathRng::new(seed, 0, 0);
    let cell = |d: Vec3| {
        let t = (((d.z + 1.0) * 0.5 * NT as f32) as usize).min(NT - 1);
        let phi = d.y.atan2(d.x).rem_euclid(2.0 * PI);
        let p = ((phi / (2.0 * PI) * NP as f32) as usize).min(NP - 1);
        t * NP + p
    };
    let mut produced = 0usize;
    for _ in 0..n {
        let u_lobe = rng.next_1d();
        let u = rng.next_2d();
        if let Some(s) = bsdf.sample(wo, u_lobe, u, mode) {
            assert!(s.pdf > 0.0 && s.weight.is_valid(), "bad sample {s:?}");
            let p = bsdf.pdf(wo, s.wi);
            assert!((p - s.pdf).abs() <= 1e-3 * s.pdf.max(1.0), "pdf {p} vs sampled {}", s.pdf);
            hist[cell(s.wi)] += 1.0;
            produced += 1;
        }
    }
    let sub = 8;
    let mut expected = vec![0.0f64; NT * NP];
    for t in 0..NT {
        for p in 0..NP {
            let mut e = 0.0f64;
            for i in 0..sub {
                for j in 0..sub {
                    let z = -1.0 + 2.0 * (t as f32 + (i as f32 + 0.5) / sub as f32) / NT as f32;
                    let phi = 2.0 * PI * (p as f32 + (j as f32 + 0.5) / sub as f32) / NP as f32;
                    let r = (1.0 - z * z).max(0.0).sqrt();
                    let d = Vec3::new(r * phi.cos(), r * phi.sin(), z);
                    let area = (2.0 / NT as f32) * (2.0 * PI / NP as f32) / (sub * sub) as f32;
                    e += (bsdf.pdf(wo, d) * area) as f64;
                }
            }
            expected[t * NP + p] = e * n as f64;
        }
    }
    let total_expected: f64 = expected.iter().sum();
    // The sampler may fail (return None) exactly where the pdf has no mass.
    assert!(
        (total_expected - produced as f64).abs() < 0.01 * n as f64 + 5.0 * (n as f64).sqrt(),
        "pdf mass {total_expected} vs {produced} samples produced"
    );
    let (mut chi2, mut dof, mut pooled_e, mut pooled_o) = (0.0, 0usize, 0.0, 0.0);
    for (o, e) in hist.iter().zip(&expected) {
        if *e < 5.0 {
            pooled_e += e;
            pooled_o += o;
        } else {
            chi2 += (o - e).powi(2) / e;
            dof += 1;
        }
    }
    if pooled_e >= 5.0 {
        chi2 += (pooled_o - pooled_e).powi(2) / pooled_e;
        dof += 1;
    } else {
        assert!(pooled_o <= 5.0 + 5.0 * pooled_e.sqrt().max(1.0), "{pooled_o} samples where the pdf is ~0");
    }
    let k = dof.saturating_sub(1).max(1) as f64;
    assert!(chi2 < k + 5.0 * (2.0 * k).sqrt(), "chi-square {chi2} over {dof} cells for wo {wo:?}");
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

/// Directional albedo `E[weight]` estimated with `n` samples.
pub fn albedo(bsdf: &Bsdf, wo: Vec3, mode: TransportMode, seed: u64) -> Rgb {
    let n = 50_000;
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
