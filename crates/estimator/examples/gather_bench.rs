//! Synthetic gather benchmark shaped like one pass of a real render.
//!
//! About one million measurement points lie on the plane z = 0.5 like a 512 x 512 camera view with four jittered
//! points per pixel, each with a radius of about two pixel spacings, and 330 k photons land uniformly on the same
//! plane with agreeing normals, so every photon is accepted by about fifty points.
//! The benchmark times the crate's gather against a reference copy of the original photon-centric pipeline built on
//! the public API (candidate search, counting sort by point, per-point sum), checks that both give the same bits, and
//! prints nanoseconds per photon with one and two rayon threads.
//!
//! Run it with `cargo run --release --example gather_bench -p caustic-estimator`; an optional argument sets the
//! number of repetitions, of which the fastest is reported.

use std::time::{Duration, Instant};

use caustic_estimator::{accepts, Gatherer, Photon, PointGrid, ProgressiveStats, PHOTON_CHUNK};
use caustic_math::Vec3;
use rayon::prelude::*;

/// Pixels per side of the synthetic camera view.
const SIDE: usize = 512;
/// Jittered measurement points per pixel.
const POINTS_PER_PIXEL: usize = 4;
/// Photon deposits per pass.
const PHOTONS: usize = 330_000;

/// SplitMix64, enough to jitter points and scatter photons reproducibly.
struct Rng(u64);

impl Rng {
    fn next_f32(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 40) as f32 * (1.0 / (1u32 << 24) as f32)
    }
}

struct Scene {
    centres: Vec<Vec3>,
    normals: Vec<Vec3>,
    stats: ProgressiveStats,
    photons: Vec<Photon>,
}

/// Points in pixel order, as an eye pass produces them, with radii of two pixel spacings give or take ten percent
/// (the spread a few progressive passes leave), and photons uniform over the view.
fn scene() -> Scene {
    let mut rng = Rng(0x6761_7468_6572);
    let spacing = 1.0 / SIDE as f32;
    let mut centres = Vec::with_capacity(SIDE * SIDE * POINTS_PER_PIXEL);
    let mut r2 = Vec::with_capacity(centres.capacity());
    for y in 0..SIDE {
        for x in 0..SIDE {
            for _ in 0..POINTS_PER_PIXEL {
                let px = (x as f32 + rng.next_f32()) * spacing;
                let py = (y as f32 + rng.next_f32()) * spacing;
                centres.push(Vec3::new(px, py, 0.5));
                let radius = 2.0 * f64::from(spacing) * (0.9 + 0.2 * f64::from(rng.next_f32()));
                r2.push(radius * radius);
            }
        }
    }
    let normals = vec![Vec3::Z; centres.len()];
    let photons = (0..PHOTONS)
        .map(|_| {
            let p = Vec3::new(rng.next_f32(), rng.next_f32(), 0.5);
            let wi = Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, 1.0).normalize();
            Photon { p, wi, n: Vec3::Z, flux: [rng.next_f32(), rng.next_f32(), rng.next_f32()] }
        })
        .collect();
    Scene { centres, normals, stats: ProgressiveStats::from_radii(r2), photons }
}

/// A Lambertian-like weight that reads the point's normal, as a render's BSDF evaluation would.
fn weight(normals: &[Vec3]) -> impl Fn(u32, &Photon) -> [f32; 3] + Sync + '_ {
    move |i, photon| {
        let cosine = normals[i as usize].dot(photon.wi).abs() * std::f32::consts::FRAC_1_PI;
        photon.flux.map(|f| f * cosine)
    }
}

/// Phase times of one gather.
#[derive(Clone, Copy, Default)]
struct Times {
    build: Duration,
    phases: [Duration; 3],
}

impl Times {
    fn min(self, other: Self) -> Self {
        let mut phases = self.phases;
        for (a, b) in phases.iter_mut().zip(other.phases) {
            *a = (*a).min(b);
        }
        Self { build: self.build.min(other.build), phases }
    }

    fn total(&self) -> Duration {
        self.build + self.phases.iter().sum::<Duration>()
    }
}

/// The original gather: photon chunks list accepted (point, photon) pairs from the grid's candidates, a sequential
/// counting sort groups them by point, and every point sums its photons in photon order.
fn reference_gather(scene: &Scene, grid: &PointGrid, m: &mut [u32], phi: &mut [[f64; 3]]) -> [Duration; 3] {
    let start = Instant::now();
    let r2 = &scene.stats.r2;
    let records: Vec<Vec<(u32, u32)>> = scene
        .photons
        .par_chunks(PHOTON_CHUNK)
        .enumerate()
        .map(|(chunk, photons)| {
            let mut records = Vec::new();
            for (k, photon) in photons.iter().enumerate() {
                let j = (chunk * PHOTON_CHUNK + k) as u32;
                grid.for_each_candidate(photon.p, |i| {
                    let i_us = i as usize;
                    if accepts(scene.centres[i_us], scene.normals[i_us], r2[i_us], photon) {
                        records.push((i, j));
                    }
                });
            }
            records
        })
        .collect();
    let found = Instant::now();
    let count = scene.centres.len();
    let mut offsets = vec![0u32; count + 1];
    for &(i, _) in records.iter().flatten() {
        offsets[i as usize + 1] += 1;
    }
    for i in 1..offsets.len() {
        offsets[i] += offsets[i - 1];
    }
    let mut cursor = offsets[..count].to_vec();
    let mut ids = vec![0u32; offsets[count] as usize];
    for &(i, j) in records.iter().flatten() {
        ids[cursor[i as usize] as usize] = j;
        cursor[i as usize] += 1;
    }
    let sorted = Instant::now();
    let w = weight(&scene.normals);
    m.par_iter_mut().zip(phi.par_iter_mut()).enumerate().with_min_len(1024).for_each(|(i, (m, phi))| {
        let ids = &ids[offsets[i] as usize..offsets[i + 1] as usize];
        let mut sum = [0.0f64; 3];
        for &j in ids {
            let value = w(i as u32, &scene.photons[j as usize]);
            for c in 0..3 {
                sum[c] += f64::from(value[c]);
            }
        }
        *m = ids.len() as u32;
        *phi = sum;
    });
    let summed = Instant::now();
    [found - start, sorted - found, summed - sorted]
}

fn bits(phi: &[[f64; 3]]) -> Vec<[u64; 3]> {
    phi.iter().map(|v| v.map(f64::to_bits)).collect()
}

fn per_photon(d: Duration) -> f64 {
    d.as_secs_f64() * 1e9 / PHOTONS as f64
}

fn main() {
    let repetitions: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(5);
    // A second argument of 0 skips the slow reference, which leaves only the crate's own timings.
    let reference_runs: usize = std::env::args().nth(2).and_then(|a| a.parse().ok()).unwrap_or(2);
    let scene = scene();
    let count = scene.centres.len();
    println!("{count} points, {PHOTONS} photons, fastest of {repetitions} repetitions, ns per photon");
    let mut expected: Option<(Vec<u32>, Vec<[u64; 3]>)> = None;
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut grid = PointGrid::new();
            let mut pass_grid = PointGrid::new();
            let mut gatherer = Gatherer::new();
            let (mut m, mut phi) = (vec![0u32; count], vec![[0.0f64; 3]; count]);
            let (mut ref_m, mut ref_phi) = (vec![0u32; count], vec![[0.0f64; 3]; count]);
            let mut reference = Times { build: Duration::MAX, phases: [Duration::MAX; 3] };
            let mut crate_times = reference;
            // The two pipelines alternate so that both see the same machine load; the reference is slow, so it
            // runs only for the first repetitions.
            for repetition in 0..repetitions {
                if repetition < reference_runs {
                    let start = Instant::now();
                    grid.build(&scene.centres, &scene.stats.r2);
                    let build = start.elapsed();
                    let phases = reference_gather(&scene, &grid, &mut ref_m, &mut ref_phi);
                    reference = reference.min(Times { build, phases });
                }

                let start = Instant::now();
                grid.build(&scene.centres, &scene.stats.r2);
                let build = start.elapsed();
                let start = Instant::now();
                let (c, n, s) = (&scene.centres, &scene.normals, &scene.stats);
                gatherer.gather(&grid, c, n, s, &scene.photons, weight(n), &mut m, &mut phi);
                let gather = start.elapsed();
                // A full progressive pass as a render runs it; the statistics are copied first so that every
                // repetition starts from the same radii.
                let mut stats = scene.stats.clone();
                let start = Instant::now();
                gatherer.accumulate_pass(&mut pass_grid, c, n, &mut stats, &scene.photons, weight(n), 0.7);
                let pass = start.elapsed();
                crate_times = crate_times.min(Times { build, phases: [gather, pass, Duration::ZERO] });
            }
            if reference_runs > 0 {
                assert_eq!(m, ref_m, "the gather and the reference disagree on M");
                assert_eq!(bits(&phi), bits(&ref_phi), "the gather and the reference disagree on Phi");
            }
            match &expected {
                None => expected = Some((m.clone(), bits(&phi))),
                Some((m0, phi0)) => {
                    assert_eq!(&m, m0, "M depends on the thread count");
                    assert_eq!(&bits(&phi), phi0, "Phi depends on the thread count");
                }
            }
            let accepted: u64 = m.iter().map(|&m| u64::from(m)).sum();
            // An FNV-1a hash of every M and Phi bit pattern lets runs of different builds be compared exactly.
            let checksum = m
                .iter()
                .map(|&m| u64::from(m))
                .chain(bits(&phi).into_iter().flatten())
                .fold(0xCBF2_9CE4_8422_2325u64, |h, v| (h ^ v).wrapping_mul(0x0000_0100_0000_01B3));
            let candidates: usize = scene
                .photons
                .par_iter()
                .map(|photon| {
                    let mut count = 0;
                    grid.for_each_candidate(photon.p, |_| count += 1);
                    count
                })
                .sum();
            if reference_runs > 0 {
                let [find, sort, sum] = reference.phases.map(per_photon);
                println!(
                    "{threads} thread(s) reference: build {:.0}, find_pairs {find:.0}, sort {sort:.0}, sum {sum:.0}, \
                     total {:.0}",
                    per_photon(reference.build),
                    per_photon(reference.total()),
                );
            }
            println!(
                "{threads} thread(s) crate:     build {:.0}, gather {:.0}, total {:.0} ({:.1} accepted of {:.1} \
                 candidates per photon)",
                per_photon(crate_times.build),
                per_photon(crate_times.phases[0]),
                per_photon(crate_times.build + crate_times.phases[0]),
                accepted as f64 / PHOTONS as f64,
                candidates as f64 / PHOTONS as f64,
            );
            println!(
                "{threads} thread(s) accumulate_pass (build, gather and update): {:.0}",
                per_photon(crate_times.phases[1])
            );
            println!("{threads} thread(s) checksum of M and Phi: {checksum:016x}");
        });
    }
}
