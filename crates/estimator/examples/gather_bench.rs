//! Synthetic gather benchmark shaped like one pass of a real render.
//!
//! About one million measurement points lie on the plane z = 0.5 like a 512 x 512 camera view with four jittered
//! points per pixel, each with a radius of about two pixel spacings, and 330 k photons land uniformly on the same
//! plane with agreeing normals, so every photon is accepted by about fifty points.
//! The benchmark times the crate's gather and a whole progressive pass, without and with the error estimate's
//! moments (`accumulate_pass_moments`), checks that one and two rayon threads give
//! the same bits, and prints nanoseconds per photon with each.
//!
//! Run it with `cargo run --release --example gather_bench -p caustic-estimator`; an optional argument sets the
//! number of repetitions, of which the fastest is reported.

use std::time::{Duration, Instant};

use caustic_estimator::{Gatherer, Photon, ProgressiveStats};
use caustic_math::{Rgb, Vec3};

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
    factors: Vec<Rgb>,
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
            Photon { p, n: Vec3::Z, flux: [rng.next_f32(), rng.next_f32(), rng.next_f32()] }
        })
        .collect();
    let factors = vec![Rgb::splat(0.8 * std::f32::consts::FRAC_1_PI); centres.len()];
    Scene { centres, normals, factors, stats: ProgressiveStats::from_radii(r2), photons }
}

fn bits(phi: &[[f64; 3]]) -> Vec<[u64; 3]> {
    phi.iter().map(|v| v.map(f64::to_bits)).collect()
}

fn per_photon(d: Duration) -> f64 {
    d.as_secs_f64() * 1e9 / PHOTONS as f64
}

fn main() {
    let repetitions: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(5);
    let scene = scene();
    let count = scene.centres.len();
    println!("{count} points, {PHOTONS} photons, fastest of {repetitions} repetitions, ns per photon");
    let mut expected: Option<(Vec<u32>, Vec<[u64; 3]>)> = None;
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut gatherer = Gatherer::new();
            let (mut m, mut phi) = (vec![0u32; count], vec![[0.0f64; 3]; count]);
            let (mut gather, mut pass, mut pass_moments) = (Duration::MAX, Duration::MAX, Duration::MAX);
            let (c, n, f) = (&scene.centres, &scene.normals, &scene.factors);
            let photons = [&scene.photons];
            for _ in 0..repetitions {
                let start = Instant::now();
                gatherer.gather(c, n, &scene.stats.r2, f, &photons, &mut m, &mut phi);
                gather = gather.min(start.elapsed());
                // A full progressive pass as a render runs it; the statistics are copied first so that every
                // repetition starts from the same radii.
                let mut stats = scene.stats.clone();
                let start = Instant::now();
                gatherer.accumulate_pass(c, n, f, &mut stats, &photons, 0.7);
                pass = pass.min(start.elapsed());
                // The same pass with the error estimate's moments, kept per point.
                let mut stats = scene.stats.clone();
                let start = Instant::now();
                gatherer.accumulate_pass_moments(c, n, f, &mut stats, &photons, 0.7);
                pass_moments = pass_moments.min(start.elapsed());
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
            println!(
                "{threads} thread(s): gather {:.0}, accumulate_pass (gather and update) {:.0}, with moments {:.0} \
                 ({:.1} accepted per photon)",
                per_photon(gather),
                per_photon(pass),
                per_photon(pass_moments),
                accepted as f64 / PHOTONS as f64,
            );
            println!("{threads} thread(s) checksum of M and Phi: {checksum:016x}");
        });
    }
}
