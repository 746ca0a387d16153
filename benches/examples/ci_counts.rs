//! Runs one named workload of `cargo xtask bench --ci`, so that callgrind counts the instructions of each one
//! in a process of its own: `ci_counts --list` prints the workloads, one a line with its unit, and
//! `ci_counts WORKLOAD SIZE` runs one at size 1 or 2 and prints `units: N`, the units of work done.
//! The instructions of one unit are the difference of the counts at the two sizes divided by the difference
//! of the units, which leaves out loading the scene and every other fixed cost.
//!
//! The workloads, each on one thread (in a rayon pool of one, loading included):
//!
//! | workload | size 1 | unit |
//! |---|---|---|
//! | `bvh/build/BACKEND/GEOMETRY` | one build of the BVH (two at size 2) | triangle built |
//! | `bvh/closest-hit/BACKEND/GEOMETRY` | 40,000 closest-hit queries on incoherent rays | ray |
//! | `bvh/occluded/BACKEND/GEOMETRY` | 40,000 occlusion queries on the same rays cut short | ray |
//! | `photon-pass/SCENE` | 10,000 photons traced and deposited | photon |
//! | `ppm-pass/SCENE` | a ppm render of one pass of 10,000 photons at 32 x 32 (three passes at size 2) | pass |
//!
//! The ppm workload's difference is its second and third passes, so the eye pass, which runs once before the
//! first, is left out. Two passes rather than one keep the noise of rayon's idle worker, whose spinning
//! before and after the render depends on how the threads interleave, below a tenth of a percent.
//!
//! `CAUSTIC_BENCH_CI_EXTRA_WORK=PERCENT` exists only to test the gate of `cargo xtask bench --ci`: it repeats
//! that share of the ray queries and of the photons without counting them as units, so that the instructions
//! per unit grow by about that share.
//!
//! This file must build against older trees too, since `cargo xtask bench --ci --compare REV` copies it into
//! a tree that lacks it: it uses only long-standing interfaces of the renderer's crates and of
//! `caustic-benches`, and keeps its own ray generator.

use caustic_benches::{reference_scene, with_threads};
use caustic_estimator::Photon;
use caustic_geometry::{procedural, Accel, AccelBackend, Sphere};
use caustic_math::{Mat4, Ray, Vec3};
use caustic_render::{render, Integrator, PhotonMappingSettings, RenderOptions, Silent};
use caustic_tracer::{PhotonHit, PhotonSettings, PhotonTracer};
use std::sync::atomic::AtomicBool;

/// Reference scenes whose geometry the BVH workloads trace: bathroom and cornell-area have thousands of
/// triangles each.
const BVH_SCENES: [&str; 2] = ["bathroom", "cornell-area"];
/// Quads around the generated torus; 256 gives 65,536 triangles, a deeper tree than any reference scene's
/// while a build under callgrind stays within seconds (the million triangles of `large_mesh` would take
/// minutes).
const TORUS_SEGMENTS: u32 = 256;
/// Scenes of the photon and ppm passes.
const PASS_SCENES: [&str; 2] = ["cornell-area", "torus-glass-cube"];
/// Queries at size 1. Loading a scene costs a few tens of thousands of instructions more or less from run
/// to run (its keys are hashed with random seeds), and 40,000 rays keep that below 0.03% of their count.
const RAYS: usize = 40_000;
/// Photons at size 1 of the photon pass.
const PHOTONS: u64 = 10_000;
/// Photons of each ppm pass, and the side of its square image.
const PPM_PHOTONS: u64 = 10_000;
const PPM_SIDE: u32 = 32;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("--list") {
        for (name, unit) in workloads() {
            println!("{name} {unit}");
        }
        return;
    }
    let (Some(name), Some(size), None) = (args.first(), args.get(1), args.get(2)) else {
        eprintln!("usage: ci_counts --list | ci_counts WORKLOAD SIZE");
        std::process::exit(2);
    };
    let size: u64 = match size.parse() {
        Ok(s @ (1 | 2)) => s,
        _ => {
            eprintln!("ci_counts: the size must be 1 or 2, not `{size}`");
            std::process::exit(2);
        }
    };
    let extra = extra_work();
    // The whole workload, loading and BVH builds included, runs in a pool of one thread: the BVH build is
    // parallel in rayon's global pool otherwise, and callgrind's count of its idle workers' spinning differs
    // from run to run.
    let Some(units) = with_threads(1, || run(name, size, extra)) else {
        eprintln!("ci_counts: unknown workload `{name}` (see `ci_counts --list`)");
        std::process::exit(2);
    };
    println!("units: {units}");
}

/// Every workload with its unit, in the order `--list` prints them.
fn workloads() -> Vec<(String, &'static str)> {
    let mut geometries: Vec<String> = BVH_SCENES.iter().map(|s| s.to_string()).collect();
    geometries.push(torus_name());
    let mut list = Vec::new();
    for backend in AccelBackend::AVAILABLE {
        for g in &geometries {
            list.push((format!("bvh/build/{}/{g}", backend.name()), "triangle"));
            list.push((format!("bvh/closest-hit/{}/{g}", backend.name()), "ray"));
            list.push((format!("bvh/occluded/{}/{g}", backend.name()), "ray"));
        }
    }
    for s in PASS_SCENES {
        list.push((format!("photon-pass/{s}"), "photon"));
    }
    for s in PASS_SCENES {
        list.push((format!("ppm-pass/{s}"), "pass"));
    }
    list
}

/// The share of extra work that `CAUSTIC_BENCH_CI_EXTRA_WORK` asks for, as a fraction.
fn extra_work() -> f64 {
    match std::env::var("CAUSTIC_BENCH_CI_EXTRA_WORK") {
        Ok(v) => match v.parse::<f64>() {
            Ok(p) if p >= 0.0 => p / 100.0,
            _ => {
                eprintln!("ci_counts: CAUSTIC_BENCH_CI_EXTRA_WORK must be a percentage, not `{v}`");
                std::process::exit(2);
            }
        },
        Err(_) => 0.0,
    }
}

/// Runs workload `name` at `size` and returns its units of work, or `None` for an unknown name.
fn run(name: &str, size: u64, extra: f64) -> Option<u64> {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        ["bvh", kind, backend, geometry] => {
            let backend = *AccelBackend::AVAILABLE.iter().find(|b| b.name() == *backend)?;
            let (triangles, spheres) = geometry_of(geometry)?;
            match *kind {
                "build" => {
                    for _ in 0..size {
                        std::hint::black_box(Accel::build(&triangles, &spheres, backend));
                    }
                    Some(size * triangles.len() as u64)
                }
                "closest-hit" | "occluded" => {
                    let accel = Accel::build(&triangles, &spheres, backend);
                    let shadow = *kind == "occluded";
                    // Both sizes generate the same rays, so that generating them is part of the fixed cost.
                    let rays = incoherent_rays(&triangles, 2 * RAYS, shadow);
                    let n = size as usize * RAYS;
                    let repeat = (n as f64 * extra).round() as usize;
                    let mut found = 0usize;
                    for r in rays[..n].iter().chain(&rays[..repeat.min(n)]) {
                        found +=
                            if shadow { accel.occluded(r) as usize } else { accel.intersect(r).is_some() as usize };
                    }
                    std::hint::black_box(found);
                    Some(n as u64)
                }
                _ => None,
            }
        }
        ["photon-pass", scene] => {
            if !PASS_SCENES.contains(scene) {
                return None;
            }
            let scene = reference_scene(scene, AccelBackend::Obvhs);
            let photons = size * PHOTONS;
            let to_photon = |h: &PhotonHit| Photon { p: h.p, n: h.n, flux: h.flux.to_array() };
            with_threads(1, || {
                let mut tracer = PhotonTracer::default();
                let mut out = Vec::new();
                let settings = PhotonSettings { photons_per_pass: photons, max_depth: 64, rr_depth: 0, seed: 1 };
                tracer.trace(&scene, &settings, 0, &mut out, to_photon);
                let repeat = (photons as f64 * extra).round() as u64;
                if repeat > 0 {
                    let settings = PhotonSettings { photons_per_pass: repeat, ..settings };
                    tracer.trace(&scene, &settings, 1, &mut out, to_photon);
                }
                std::hint::black_box(out.len());
            });
            Some(photons)
        }
        ["ppm-pass", scene] => {
            if !PASS_SCENES.contains(scene) {
                return None;
            }
            let mut scene = reference_scene(scene, AccelBackend::Obvhs);
            scene.camera.width = PPM_SIDE;
            scene.camera.height = PPM_SIDE;
            let passes = 2 * size - 1;
            let options = RenderOptions {
                integrator: Integrator::Ppm,
                passes: Some(passes),
                seed: 1,
                threads: 1,
                photon_mapping: PhotonMappingSettings { spp: 4, photons_per_pass: PPM_PHOTONS, ..Default::default() },
                ..Default::default()
            };
            let out = render(&scene, &options, &mut Silent, &AtomicBool::new(false)).expect("a render");
            std::hint::black_box(out.stats.pass_seconds.len());
            Some(passes)
        }
        _ => None,
    }
}

fn torus_name() -> String {
    let (nu, nv) = torus_quads();
    format!("torus-{}k", 2 * nu * nv / 1000)
}

/// Quads around and across the torus of `procedural::torus(1.0, 0.5, TORUS_SEGMENTS)`.
fn torus_quads() -> (u32, u32) {
    (TORUS_SEGMENTS, TORUS_SEGMENTS.div_ceil(2))
}

/// The triangles and spheres of a BVH workload's geometry.
fn geometry_of(name: &str) -> Option<(Vec<[Vec3; 3]>, Vec<Sphere>)> {
    if name == torus_name() {
        // The same shape and tilt as `large_mesh`, with fewer quads.
        let mut m = procedural::torus(1.0, 0.5, TORUS_SEGMENTS);
        m.transform(&Mat4::from_rotation_x(0.4));
        return Some(((0..m.triangle_count()).map(|i| m.triangle(i)).collect(), Vec::new()));
    }
    if !BVH_SCENES.contains(&name) {
        return None;
    }
    let s = reference_scene(name, AccelBackend::Obvhs);
    Some((s.triangles.positions.clone(), s.spheres.iter().map(|x| x.sphere).collect()))
}

/// SplitMix64, a fixed generator, so that every run and every tree traces the same rays.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// A uniform number in `[0, 1)`.
    fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// `n` rays that leave random points of random triangles in uniformly random directions, as photons and
/// diffuse bounces do; with `shadow`, each is cut to a random length up to the diagonal of the bounding box,
/// as shadow rays are. They need no BVH, so generating them costs the same for every backend.
fn incoherent_rays(triangles: &[[Vec3; 3]], n: usize, shadow: bool) -> Vec<Ray> {
    let (lo, hi) = triangles
        .iter()
        .flatten()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
    let diagonal = (hi - lo).length();
    let mut rng = Rng(0x5eed);
    let mut rays = Vec::with_capacity(n);
    while rays.len() < n {
        let [a, b, c] = triangles[(rng.next_u64() % triangles.len() as u64) as usize];
        let normal = (b - a).cross(c - a).normalize_or_zero();
        if normal == Vec3::ZERO {
            continue;
        }
        let (u, v) = (rng.next_f32(), rng.next_f32());
        let su = u.sqrt();
        let p = a * (1.0 - su) + b * (su * (1.0 - v)) + c * (su * v);
        let z = 1.0 - 2.0 * rng.next_f32();
        let phi = std::f32::consts::TAU * rng.next_f32();
        let r = (1.0 - z * z).max(0.0).sqrt();
        let d = Vec3::new(r * phi.cos(), r * phi.sin(), z);
        // Starting a hair off the surface, on the side the ray leaves by, keeps it from hitting its own
        // triangle without the shading data an exact offset needs.
        let side = if d.dot(normal) < 0.0 { -normal } else { normal };
        let o = p + side * (1e-4 * diagonal);
        let length = rng.next_f32();
        rays.push(if shadow { Ray::with_max(o, d, length * diagonal) } else { Ray::new(o, d) });
    }
    rays
}
