//! The gather must accept exactly the photons of a brute-force search, sum their flux to within the rounding of its
//! summation order, give the same bits whatever the thread count, and respect the normal test.

use crate::common;

use caustic_estimator::{accepts, Gatherer, Photon, ProgressiveStats, PHOTON_CHUNK};
use caustic_math::{Rgb, Vec3};
use common::SplitMix64;

/// A set of measurement points with their normals and statistics.
struct Points {
    centres: Vec<Vec3>,
    normals: Vec<Vec3>,
    factors: Vec<Rgb>,
    stats: ProgressiveStats,
}

/// Points on the plane z = 0 with radii between 0.005 and 0.05, a fifth of them seen from below.
fn random_points(rng: &mut SplitMix64, count: usize) -> Points {
    let centres = (0..count).map(|_| Vec3::new(rng.next_f32(), rng.next_f32(), 0.0)).collect();
    let normals = (0..count).map(|i| if i % 5 == 0 { -Vec3::Z } else { Vec3::Z }).collect();
    let r2 = (0..count).map(|_| rng.range(0.005, 0.05).powi(2)).collect();
    Points { centres, normals, factors: factors(count), stats: ProgressiveStats::from_radii(r2) }
}

/// A different factor per point and channel, so that a factor applied to the wrong point shows.
fn factors(count: usize) -> Vec<Rgb> {
    (0..count)
        .map(|i| Rgb::new(1.0 + 0.37 * (i % 3) as f32, 0.5, 0.1 * (i % 7) as f32) * std::f32::consts::FRAC_1_PI)
        .collect()
}

/// Photons on the plane z = 0 arriving from either side, with a few on a tilted wall, and random flux.
fn random_photons(rng: &mut SplitMix64, count: usize) -> Vec<Photon> {
    (0..count)
        .map(|j| {
            let n = match j % 7 {
                0 => -Vec3::Z,
                1 => Vec3::new(0.0, 0.8, 0.6),
                _ => Vec3::Z,
            };
            let p = Vec3::new(rng.next_f32(), rng.next_f32(), 0.0);
            Photon { p, n, flux: [rng.next_f32(), rng.next_f32(), 10.0 * rng.next_f32()] }
        })
        .collect()
}

/// Gathers with a fresh gatherer inside a rayon pool of `threads` threads, the photons split in slices of `slice`.
fn gather_with_threads(threads: usize, points: &Points, photons: &[Photon]) -> (Vec<u32>, Vec<[f64; 3]>) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let mut gatherer = Gatherer::new();
        let mut m = vec![0; points.centres.len()];
        let mut phi = vec![[0.0; 3]; points.centres.len()];
        let (c, n, f) = (&points.centres, &points.normals, &points.factors);
        let slices: Vec<&[Photon]> = photons.chunks(PHOTON_CHUNK).collect();
        gatherer.gather(c, n, &points.stats.r2, f, &slices, &mut m, &mut phi);
        (m, phi)
    })
}

/// The definition of the gather: every point sums the flux of the photons it accepts, in photon order, in f64, and
/// multiplies the sum by its factor.
fn brute_force(points: &Points, photons: &[Photon]) -> (Vec<u32>, Vec<[f64; 3]>) {
    (0..points.centres.len())
        .map(|i| {
            let (c, n, r2) = (points.centres[i], points.normals[i], points.stats.r2[i]);
            let mut m = 0;
            let mut phi = [0.0f64; 3];
            for photon in photons.iter().filter(|photon| accepts(c, n, r2, photon)) {
                m += 1;
                for k in 0..3 {
                    phi[k] += f64::from(photon.flux[k]);
                }
            }
            let f = points.factors[i].to_array();
            (m, [0, 1, 2].map(|k| phi[k] * f64::from(f[k])))
        })
        .unzip()
}

/// Asserts that the gather accepted the same photons as the brute force and that its sums agree to within the
/// rounding of a different summation order.
///
/// The gather sums a run in eight interleaved f32 partial sums, so each partial sum of at most `m` non-negative
/// terms is within m 2^-24 of its exact value relative to the sum (the classic bound gamma_m of recursive
/// summation); the f64 sums and the factor add a few 2^-53 more.
/// The tolerance is therefore (m 2^-24 + 2^-40) times the exact sum, which the brute force, in f64, gives to far
/// better than that.
fn assert_matches(m: &[u32], phi: &[[f64; 3]], m_ref: &[u32], phi_ref: &[[f64; 3]]) {
    assert_eq!(m, m_ref, "the accepted photons differ");
    for i in 0..m.len() {
        let tolerance = f64::from(m[i]) * 2f64.powi(-24) + 2f64.powi(-40);
        for k in 0..3 {
            let (a, b) = (phi[i][k], phi_ref[i][k]);
            assert!((a - b).abs() <= tolerance * b.abs(), "point {i} channel {k}: {a} against {b}");
        }
    }
}

fn bits(phi: &[[f64; 3]]) -> Vec<[u64; 3]> {
    phi.iter().map(|v| v.map(f64::to_bits)).collect()
}

#[test]
fn gather_is_bit_identical_across_thread_counts_and_agrees_with_brute_force() {
    let mut rng = SplitMix64::new(0x6761_7468);
    let points = random_points(&mut rng, 1500);
    let photons = random_photons(&mut rng, 3 * PHOTON_CHUNK + 123);
    let (m1, phi1) = gather_with_threads(1, &points, &photons);
    let (m2, phi2) = gather_with_threads(2, &points, &photons);
    assert_eq!(m1, m2);
    assert_eq!(bits(&phi1), bits(&phi2));
    // Three threads split the sort's buckets unevenly.
    let (m3, phi3) = gather_with_threads(3, &points, &photons);
    assert_eq!(m1, m3);
    assert_eq!(bits(&phi1), bits(&phi3));
    let (m_ref, phi_ref) = brute_force(&points, &photons);
    assert_matches(&m1, &phi1, &m_ref, &phi_ref);
    assert!(m1.iter().sum::<u32>() > 10 * points.centres.len() as u32, "too few photons were gathered");
}

/// Photons on the floor z = 0 of a corner arriving from above, all with one normal, and on the wall x = 0.5 beside
/// it from the side x < 0.5, with a few on the floor arriving from below.
fn corner_photons(rng: &mut SplitMix64, count: usize) -> Vec<Photon> {
    (0..count)
        .map(|j| {
            let flux = [rng.next_f32(), rng.next_f32(), 10.0 * rng.next_f32()];
            let (a, b) = (0.5 * rng.next_f32(), rng.next_f32());
            match j % 11 {
                0..=2 => Photon { p: Vec3::new(0.5, b, a), n: -Vec3::X, flux },
                3 if j % 3 == 0 => Photon { p: Vec3::new(a, b, 0.0), n: -Vec3::Z, flux },
                _ => Photon { p: Vec3::new(a, b, 0.0), n: Vec3::Z, flux },
            }
        })
        .collect()
}

#[test]
fn runs_of_one_normal_are_tested_once_and_agree_with_brute_force() {
    // Most sorted runs hold floor photons of one normal, which the scan tests once for the run; runs across the
    // corner mix the two normals and test each photon. Points on the floor seen from above and from below, and on
    // the wall, near enough to the corner that many of their boxes reach both surfaces.
    let mut rng = SplitMix64::new(0x636f_726e);
    let photons = corner_photons(&mut rng, 3 * PHOTON_CHUNK + 321);
    let count = 1200;
    let mut centres = Vec::with_capacity(count);
    let mut normals = Vec::with_capacity(count);
    for i in 0..count {
        let (a, b) = (0.5 - 0.1 * rng.next_f32(), rng.next_f32());
        match i % 4 {
            0 => (centres.push(Vec3::new(0.5, b, 0.5 - a)), normals.push(-Vec3::X)),
            1 => (centres.push(Vec3::new(a, b, 0.0)), normals.push(-Vec3::Z)),
            _ => (centres.push(Vec3::new(a, b, 0.0)), normals.push(Vec3::Z)),
        };
    }
    let r2 = (0..count).map(|_| rng.range(0.005, 0.08).powi(2)).collect();
    let points = Points { centres, normals, factors: factors(count), stats: ProgressiveStats::from_radii(r2) };
    let (m1, phi1) = gather_with_threads(1, &points, &photons);
    let (m3, phi3) = gather_with_threads(3, &points, &photons);
    assert_eq!(m1, m3);
    assert_eq!(bits(&phi1), bits(&phi3));
    let (m_ref, phi_ref) = brute_force(&points, &photons);
    assert_matches(&m1, &phi1, &m_ref, &phi_ref);
    // Every kind of point found photons: the floor's from above and from below, and the wall's.
    for kind in 0..3 {
        let found = (0..count).filter(|i| i % 4 == kind && m1[*i] > 0).count();
        assert!(found > count / 8, "points of kind {kind}: only {found} found photons");
    }
}

#[test]
fn buffers_are_reused_across_passes_of_different_sizes() {
    let mut rng = SplitMix64::new(11);
    let points = random_points(&mut rng, 400);
    let mut gatherer = Gatherer::new();
    let mut m = vec![0; 400];
    let mut phi = vec![[0.0; 3]; 400];
    for &count in &[3 * PHOTON_CHUNK, 5, 0, PHOTON_CHUNK + 1, 2 * PHOTON_CHUNK] {
        let photons = random_photons(&mut rng, count);
        let (c, n, f) = (&points.centres, &points.normals, &points.factors);
        gatherer.gather(c, n, &points.stats.r2, f, &[&photons], &mut m, &mut phi);
        let (m_ref, phi_ref) = brute_force(&points, &photons);
        assert_matches(&m, &phi, &m_ref, &phi_ref);
        // A fresh gatherer gives the same bits as the one whose buffers served earlier passes.
        assert_eq!(bits(&phi), bits(&gather_with_threads(1, &points, &photons).1), "{count} photons");
    }
}

#[test]
fn photons_from_the_other_side_or_a_perpendicular_wall_do_not_count() {
    let centres = [Vec3::new(0.5, 0.5, 0.0), Vec3::new(2.0, 0.5, 0.0)];
    // The second point sees the wall from below, so only the photons arriving from below count for it.
    let normals = [Vec3::Z, -Vec3::Z];
    let stats = ProgressiveStats::new(0.1 * 0.1, 2);
    let mut photons = Vec::new();
    for k in 0..10 {
        let offset = Vec3::new(0.005 * k as f32, -0.003 * k as f32, 0.0);
        for c in centres {
            // A photon on the far side of the thin wall, one on a perpendicular wall through the point, one in front.
            photons.push(Photon { p: c + offset, n: -Vec3::Z, flux: [1.0; 3] });
            photons.push(Photon { p: c + offset, n: Vec3::X, flux: [1.0; 3] });
            photons.push(Photon { p: c + offset, n: Vec3::Z, flux: [1.0; 3] });
        }
    }
    let mut m = [0; 2];
    let mut phi = [[0.0; 3]; 2];
    let ones = [Rgb::WHITE; 2];
    Gatherer::new().gather(&centres, &normals, &stats.r2, &ones, &[&photons], &mut m, &mut phi);
    assert_eq!(m, [10, 10]);
    assert_eq!(phi, [[10.0; 3]; 2]);

    // A point that only ever sees photons from behind keeps N = 0, its radius and a zero estimate.
    let behind: Vec<Photon> = photons.iter().filter(|p| p.n == -Vec3::Z).copied().collect();
    let mut lone = ProgressiveStats::new(0.01, 1);
    let mut gatherer = Gatherer::new();
    for _ in 0..50 {
        gatherer.accumulate_pass(&centres[..1], &normals[..1], &ones[..1], &mut lone, &[&behind], 0.7);
    }
    assert_eq!(lone.n[0], 0.0);
    assert_eq!(lone.r2[0], 0.01);
    assert_eq!(lone.tau[0], [0.0; 3]);
    assert_eq!(lone.radiance(0, 50 * behind.len() as u64), [0.0; 3]);
}

#[test]
fn accumulate_pass_equals_separate_steps_and_gather_counts_counts_alike() {
    let mut rng = SplitMix64::new(99);
    let mut points = random_points(&mut rng, 300);
    let mut manual = points.stats.clone();
    let mut with_moments = points.stats.clone();
    let mut gatherer = Gatherer::new();
    let mut moments_gatherer = Gatherer::new();
    let mut manual_gatherer = Gatherer::new();
    let mut m = vec![0; 300];
    let mut phi = vec![[0.0; 3]; 300];
    let mut moment = vec![[0.0; 3]; 300];
    for _ in 0..8 {
        let photons = random_photons(&mut rng, 2000);
        let (c, n, f) = (&points.centres, &points.normals, &points.factors);
        let r2_before = manual.r2.clone();
        gatherer.accumulate_pass(c, n, f, &mut points.stats, &[&photons], 0.6);
        moments_gatherer.accumulate_pass_moments(c, n, f, &mut with_moments, &[&photons], 0.6);
        manual_gatherer.gather_moments(c, n, &manual.r2, f, &[&photons], &mut m, &mut phi, &mut moment);
        manual.update_all(&m, &phi, 0.6);
        assert_eq!(points.stats, manual);
        assert_eq!(with_moments, manual, "accumulate_pass_moments updates as accumulate_pass does");
        let (last_r2, last_phi, last_moment) = moments_gatherer.last_pass();
        assert_eq!((last_r2, last_phi, last_moment), (&r2_before[..], &phi[..], &moment[..]));
        let mut counts = vec![u32::MAX; 300];
        Gatherer::new().gather_counts(c, n, &r2_before, &[&photons], &mut counts);
        assert_eq!(counts, m, "gather_counts counts as gather does");
    }
    let reached = points.stats.n.iter().filter(|&&n| n > 0.0).count();
    assert!(reached > 200, "only {reached} points gathered photons");
}

#[test]
fn photons_at_the_exact_radius_follow_the_f64_rule() {
    // Every point's squared radius equals the f64 squared distance of one photon, nudged by at most a few ulps, so
    // the decisions fall inside any f32 shortcut's margin and must come out exactly as `accepts` says.
    let mut rng = SplitMix64::new(0x6564_6765);
    let mut photons = random_photons(&mut rng, 2000);
    for photon in &mut photons {
        photon.n = Vec3::Z;
    }
    let mut centres = Vec::new();
    let mut r2 = Vec::new();
    // The tiny points near the origin lie below any f32 shortcut's radius range.
    let tiny = [Vec3::new(1e-17, 0.0, 0.0), Vec3::new(0.0, 3e-18, 0.0), Vec3::new(0.0, 0.0, 0.0)];
    photons.extend(tiny.iter().map(|&p| Photon { p, n: Vec3::Z, flux: [1.0; 3] }));
    for k in 0..600 {
        let (target, c) = if k % 10 == 0 {
            (tiny[k / 10 % 3], Vec3::new(2e-17, 1e-18, 0.0))
        } else {
            let target = photons[(k * 7) % 2000].p;
            let offset = 0.03 * rng.in_box(-1.0, 1.0);
            (target, Vec3::new(target.x + offset.x, target.y + offset.y, 0.0))
        };
        let d = [target.x - c.x, target.y - c.y, target.z - c.z];
        let d2: f64 = d.iter().map(|&d| f64::from(d) * f64::from(d)).sum();
        let nudge = (k % 5) as i64 - 2;
        centres.push(c);
        r2.push(f64::from_bits((d2.to_bits() as i64 + nudge) as u64).max(f64::MIN_POSITIVE));
    }
    let normals = vec![Vec3::Z; centres.len()];
    let count = centres.len();
    let points = Points { centres, normals, factors: factors(count), stats: ProgressiveStats::from_radii(r2) };
    let (m, phi) = gather_with_threads(2, &points, &photons);
    let (m_ref, phi_ref) = brute_force(&points, &photons);
    assert_matches(&m, &phi, &m_ref, &phi_ref);
    assert!(m.iter().filter(|&&m| m > 0).count() > 200, "too few points accepted their boundary photon");
}

#[test]
fn points_without_a_radius_gather_nothing() {
    let mut rng = SplitMix64::new(5);
    let photons = random_photons(&mut rng, 500);
    let centres = vec![Vec3::new(0.5, 0.5, 0.0); 3];
    let normals = vec![Vec3::Z; 3];
    let ones = [Rgb::WHITE; 3];
    // No point has a positive radius, then only the middle one has, then the others have non-finite ones.
    for r2 in [vec![0.0; 3], vec![0.0, 0.01, 0.0], vec![f64::NAN, 0.01, f64::INFINITY]] {
        let mut stats = ProgressiveStats { n: vec![0.0; 3], r2: r2.clone(), tau: vec![[0.0; 3]; 3] };
        Gatherer::new().accumulate_pass(&centres, &normals, &ones, &mut stats, &[&photons], 0.7);
        assert_eq!((stats.n[0], stats.n[2]), (0.0, 0.0));
        assert_eq!(stats.n[1] > 0.0, r2[1] > 0.0);
    }
}

#[test]
fn no_points_and_no_photons() {
    let mut stats = ProgressiveStats::new(1.0, 0);
    let photons = [Photon { p: Vec3::ZERO, n: Vec3::Z, flux: [1.0; 3] }];
    Gatherer::new().accumulate_pass(&[], &[], &[], &mut stats, &[&photons], 0.7);
    let mut stats = ProgressiveStats::new(1.0, 1);
    let none: [&[Photon]; 0] = [];
    Gatherer::new().accumulate_pass(&[Vec3::ZERO], &[Vec3::Z], &[Rgb::WHITE], &mut stats, &none, 0.7);
    assert_eq!(stats, ProgressiveStats::new(1.0, 1));
}

#[test]
fn radii_from_micrometres_to_hectometres_agree_with_brute_force() {
    // Points of one scene whose radii span eleven orders of magnitude use cells of every level of the grid at once;
    // the photons cluster around the points at matching scales, so every level finds photons to accept.
    let mut rng = SplitMix64::new(0x6d69_6372);
    let mut centres = Vec::new();
    let mut r2 = Vec::new();
    let mut photons = Vec::new();
    for k in 0..400 {
        let radius = 10f64.powf(-6.0 + 8.0 * f64::from(k % 41) / 40.0);
        let c = Vec3::new(rng.range(-50.0, 50.0) as f32, rng.range(-50.0, 50.0) as f32, 0.0);
        centres.push(c);
        r2.push(radius * radius);
        for _ in 0..6 {
            let d = Vec3::new(rng.range(-1.5, 1.5) as f32, rng.range(-1.5, 1.5) as f32, 0.0) * radius as f32;
            photons.push(Photon { p: c + d, n: Vec3::Z, flux: [1.0, 2.0, 0.5] });
        }
    }
    let count = centres.len();
    let points = Points {
        centres,
        normals: vec![Vec3::Z; count],
        factors: factors(count),
        stats: ProgressiveStats::from_radii(r2),
    };
    let (m, phi) = gather_with_threads(2, &points, &photons);
    let (m_ref, phi_ref) = brute_force(&points, &photons);
    assert_matches(&m, &phi, &m_ref, &phi_ref);
    assert!(m.iter().filter(|&&m| m > 0).count() > 300, "too few points found their photons");
}

#[test]
fn an_extreme_spread_of_radii_agrees_with_brute_force() {
    // Radii from 1e-120 to 1e120: the grid's cells are clamped to its 2^21 per axis, tiny points scan cells far
    // larger than their spheres and huge ones the whole domain, and both stay exact.
    let mut rng = SplitMix64::new(0x6578_7472);
    let photons = random_photons(&mut rng, 3000);
    let mut points = random_points(&mut rng, 300);
    for (i, r2) in points.stats.r2.iter_mut().enumerate() {
        *r2 = 10f64.powi(-240 + (i as i32 % 9) * 60);
    }
    // One tiny point sits exactly on a photon, so the smallest radius accepts it.
    points.centres[0] = photons[5].p;
    points.normals[0] = photons[5].n;
    let (m, phi) = gather_with_threads(2, &points, &photons);
    let (m_ref, phi_ref) = brute_force(&points, &photons);
    assert_matches(&m, &phi, &m_ref, &phi_ref);
    assert!(m[0] >= 1, "a point on a photon must accept it");
    assert!(m.iter().any(|&m| m as usize > photons.len() / 2), "the huge points must accept most photons");
}

#[test]
fn moments_are_the_flux_weighted_squared_distances_and_leave_the_sums_alone() {
    let mut rng = SplitMix64::new(0x6d6f_6d65);
    let points = random_points(&mut rng, 800);
    let mut photons = random_photons(&mut rng, 2 * PHOTON_CHUNK + 77);
    let count = points.centres.len();
    let moments = |photons: &[Photon]| {
        let (mut m, mut phi, mut moment) = (vec![0; count], vec![[0.0; 3]; count], vec![[0.0; 3]; count]);
        let mut gatherer = Gatherer::new();
        let (c, n, f) = (&points.centres, &points.normals, &points.factors);
        let slices: Vec<&[Photon]> = photons.chunks(PHOTON_CHUNK).collect();
        gatherer.gather_moments(c, n, &points.stats.r2, f, &slices, &mut m, &mut phi, &mut moment);
        (m, phi, moment)
    };
    // With random flux: the counts and sums are the gather's, and each moment lies between the flux times the
    // smallest and the largest squared distance of the photons accepted.
    let (m_ref, phi_ref) = gather_with_threads(2, &points, &photons);
    let (m, phi, moment) = moments(&photons);
    assert_eq!(m, m_ref);
    assert_eq!(bits(&phi), bits(&phi_ref));
    let distances = |photons: &[Photon], i: usize| -> Vec<f64> {
        let (c, n, r2) = (points.centres[i], points.normals[i], points.stats.r2[i]);
        photons
            .iter()
            .filter(|p| accepts(c, n, r2, p))
            .map(|p| (p.p.as_dvec3() - c.as_dvec3()).length_squared())
            .collect()
    };
    // The squared distances are summed in f32 lanes: m 2^-24 relative, plus the f32 distance's few ulps.
    let slack = |m: u32| 1.0 + f64::from(m) * 2f64.powi(-24) + 2f64.powi(-20);
    for i in 0..count {
        let d2 = distances(&photons, i);
        let (lo, hi) = d2.iter().fold((f64::MAX, 0.0f64), |(lo, hi), &d| (lo.min(d), hi.max(d)));
        for k in 0..3 {
            let q = moment[i][k];
            assert!(q >= phi[i][k] * lo / slack(m[i]) - 1e-300 && q <= phi[i][k] * hi * slack(m[i]), "point {i}: {q}");
        }
        // Every accepted photon lies inside the disc.
        assert!(hi < points.stats.r2[i]);
    }
    // With equal flux the moment is exact: the flux times the sum of the squared distances.
    for p in &mut photons {
        p.flux = [0.25, 0.5, 2.0];
    }
    let (m, phi, moment) = moments(&photons);
    for i in 0..count {
        let sum_d2: f64 = distances(&photons, i).iter().sum();
        for k in 0..3 {
            let expected = phi[i][k] * sum_d2 / f64::from(m[i].max(1));
            let q = moment[i][k];
            assert!(
                (q - expected).abs() <= (slack(m[i]) - 1.0) * expected + 1e-300,
                "point {i}: {q} against {expected}"
            );
        }
    }
}
