//! Traces photon passes of a reference scene on one thread, for a profiler:
//! `cargo build --release -p caustic-benches --example photon_profile` and then
//! `valgrind --tool=callgrind target/release/examples/photon_profile cornell-area 20000`
//! (instruction counts that do not depend on machine load) or `perf record`.
//!
//! Arguments: scene name (default cornell-area), photons (default 200000), passes (default 1), threads
//! (default 1).

use caustic_benches::{reference_scene, with_threads};
use caustic_geometry::AccelBackend;
use caustic_math::Vec3;
use caustic_tracer::{PhotonHit, PhotonSettings, PhotonTracer};
use std::time::Instant;

/// What a deposit keeps, the same in this tree and in the older one that `cargo xtask bench` builds this program
/// in to compare (see docs/performance.md, "What the effects cost"), whose estimator's photon had other fields.
#[expect(dead_code, reason = "the tracer writes the deposits and the program times that; nothing reads them")]
struct Deposit {
    p: Vec3,
    n: Vec3,
    flux: [f32; 3],
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map_or("cornell-area", String::as_str);
    let photons: u64 = args.get(1).map_or(200_000, |s| s.parse().expect("a photon count"));
    let passes: u64 = args.get(2).map_or(1, |s| s.parse().expect("a pass count"));
    let threads: usize = args.get(3).map_or(1, |s| s.parse().expect("a thread count"));
    let scene = reference_scene(name, AccelBackend::Obvhs);
    let settings = PhotonSettings { photons_per_pass: photons, max_depth: 64, rr_depth: 0, seed: 1 };
    let mut tracer = PhotonTracer::default();
    let mut out = Vec::new();
    let to_photon = |h: &PhotonHit| Deposit { p: h.p, n: h.n, flux: h.flux.to_array() };
    let (deposits, seconds) = with_threads(threads, || {
        let t = Instant::now();
        let mut deposits = 0;
        for pass in 0..passes {
            deposits += tracer.trace(&scene, &settings, pass, &mut out, to_photon).deposited;
        }
        (deposits, t.elapsed().as_secs_f64())
    });
    let emitted = photons * passes;
    println!(
        "{name}: {emitted} photons, {deposits} deposits, {seconds:.3} s, {:.3} M photons/s on {}",
        emitted as f64 / seconds / 1e6,
        if threads == 1 { "one thread".to_string() } else { format!("{threads} threads") }
    );
}
