//! Throughput of the passes on the default scene: photon tracing with
//! deposits, the eye pass, and one path-traced sample per pixel.

use caustic_benches::default_scene;
use caustic_render::{render, Integrator, RenderOptions, Silent};
use caustic_tracer::{trace_measurement_points, EyeSettings, PhotonHit, PhotonSettings, PhotonTracer};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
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
    g.finish();
}

fn eye(c: &mut Criterion) {
    let scene = default_scene(128, 128);
    let mut g = c.benchmark_group("eye_pass");
    g.throughput(Throughput::Elements(128 * 128 * 4));
    g.sample_size(10);
    g.bench_function("128x128_spp4", |b| {
        b.iter(|| trace_measurement_points(&scene, &EyeSettings { spp: 4, max_depth: 64, seed: 1 }))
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

criterion_group!(benches, photons, eye, pt);
criterion_main!(benches);
