//! Throughput of the passes: photon tracing with deposits on the default
//! scene and on cornell-area at one and two threads, the gather, a whole ppm pass at one and two threads, the eye pass,
//! and one path-traced sample per pixel.
//!
//! Keep runs short on a shared machine, e.g.
//! `cargo bench -p caustic-benches --bench passes -- --warm-up-time 1 --measurement-time 3`.

use caustic_benches::{default_scene, PassBench};
use caustic_render::{render, Integrator, RenderOptions, Silent};
use caustic_tracer::{trace_measurement_points, EyeSettings, PhotonHit, PhotonSettings, PhotonTracer};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::sync::atomic::AtomicBool;

fn photons(c: &mut Criterion) {
    let scene = default_scene(128, 128);
    let settings = PhotonSettings { photons_per_pass: 100_000, max_depth: 64, rr_depth: 0, seed: 1 };
    let mut tracer = PhotonTracer::<PhotonHit>::default();
    let mut out = Vec::new();
    let mut g = c.benchmark_group("photon_pass");
    g.throughput(Throughput::Elements(settings.photons_per_pass));
    g.sample_size(10);
    let mut pass = 0;
    g.bench_function("trace_and_deposit_100k", |b| {
        b.iter(|| {
            pass += 1;
            tracer.trace(&scene, &settings, pass, &mut out, |h| *h)
        })
    });
    // Emitted photons per second on cornell-area, per thread count: the
    // ratio of the two is the thread scaling of the photon pass.
    let mut bench = PassBench::new("cornell-area", 100_000, 64);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool");
        let mut pass = 0;
        g.bench_function(BenchmarkId::new("cornell_area_100k", format!("{threads}_threads")), |b| {
            b.iter(|| {
                pass += 1;
                pool.install(|| bench.trace_photons(pass))
            })
        });
    }
    g.finish();
}

fn grid_and_gather(c: &mut Criterion) {
    let mut bench = PassBench::new("cornell-area", 100_000, 128);
    let mut g = c.benchmark_group("estimator");
    g.sample_size(10);
    g.throughput(Throughput::Elements(bench.photons.len() as u64));
    g.bench_function("gather_cornell_area_100k", |b| b.iter(|| bench.gather()));
    g.finish();
}

fn ppm_pass(c: &mut Criterion) {
    let bench = PassBench::new("cornell-area", 100_000, 128);
    let mut g = c.benchmark_group("ppm_pass");
    g.sample_size(10);
    g.throughput(Throughput::Elements(100_000));
    // One render of one pass, so the eye pass is included; the thread
    // scaling is the ratio of the two figures.
    for threads in [1, 2] {
        g.bench_function(BenchmarkId::new("cornell_area_128x128_100k", format!("{threads}_threads")), |b| {
            b.iter(|| bench.ppm_passes(1, threads))
        });
    }
    g.finish();
}

fn eye(c: &mut Criterion) {
    let scene = default_scene(128, 128);
    let mut g = c.benchmark_group("eye_pass");
    g.throughput(Throughput::Elements(128 * 128 * 4));
    g.sample_size(10);
    g.bench_function("128x128_spp4", |b| {
        b.iter(|| {
            trace_measurement_points(
                &scene,
                &EyeSettings { spp: 4, max_depth: 64, seed: 1, keep_sample_direct: false, merge_samples: false },
            )
        })
    });
    g.finish();
}

fn pt(c: &mut Criterion) {
    let scene = default_scene(128, 128);
    let mut g = c.benchmark_group("path_tracer");
    g.throughput(Throughput::Elements(128 * 128));
    g.sample_size(10);
    let options = RenderOptions { integrator: Integrator::Pt, passes: Some(1), ..Default::default() };
    g.bench_function("128x128_1spp", |b| {
        b.iter(|| render(&scene, &options, &mut Silent, &AtomicBool::new(false)).unwrap())
    });
    g.finish();
}

criterion_group!(benches, photons, grid_and_gather, ppm_pass, eye, pt);
criterion_main!(benches);
