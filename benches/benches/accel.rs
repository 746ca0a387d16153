//! BVH build time and ray throughput of every backend of this build (obvhs
//! CWBVH and BVH2, and Embree with the `embree` feature): closest hit and
//! occlusion, coherent camera rays and incoherent bounce rays, on the
//! geometry of every reference scene and on a torus of a million triangles.
//!
//! Keep runs short on a shared machine, e.g.
//! `cargo bench -p caustic-benches --bench accel -- --warm-up-time 1 --measurement-time 3`.

use caustic_benches::{large_mesh, reference_geometries, trace_closest, trace_occluded, Geometry, RaySets};
use caustic_geometry::{Accel, AccelBackend};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};

fn geometries() -> Vec<Geometry> {
    let mut g = reference_geometries();
    g.push(large_mesh());
    g
}

fn build(c: &mut Criterion) {
    let mut group = c.benchmark_group("bvh_build");
    group.sample_size(10);
    for g in geometries() {
        group.throughput(Throughput::Elements(g.triangles.len() as u64));
        for &b in AccelBackend::AVAILABLE {
            group.bench_function(BenchmarkId::new(b.name(), &g.name), |bench| {
                bench.iter(|| Accel::build(&g.triangles, &g.spheres, b))
            });
        }
    }
    group.finish();
}

fn rays(c: &mut Criterion) {
    for g in geometries() {
        let rays = RaySets::new(&g, 128);
        let accels: Vec<(AccelBackend, Accel)> =
            AccelBackend::AVAILABLE.iter().map(|&b| (b, Accel::build(&g.triangles, &g.spheres, b))).collect();
        let mut group = c.benchmark_group(format!("rays/{}", g.name));
        group.sample_size(10);
        let sets = [
            ("closest_coherent", &rays.coherent, false),
            ("closest_incoherent", &rays.incoherent, false),
            ("occluded_coherent", &rays.coherent_shadow, true),
            ("occluded_incoherent", &rays.incoherent_shadow, true),
        ];
        for (what, set, shadow) in sets {
            group.throughput(Throughput::Elements(set.len() as u64));
            for (b, accel) in &accels {
                group.bench_function(BenchmarkId::new(what, b.name()), |bench| {
                    bench.iter(|| if shadow { trace_occluded(accel, set) } else { trace_closest(accel, set) })
                });
            }
        }
        group.finish();
    }
}

criterion_group!(benches, build, rays);
criterion_main!(benches);
