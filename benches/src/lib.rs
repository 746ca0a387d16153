//! Shared set-up and measurements of the benchmarks: the criterion benches in
//! `benches/` and the one-process report that `cargo xtask bench` writes to
//! `docs/performance.md` both call these functions.
//!
//! Ray throughput is measured on one thread, so it is a figure per core and
//! does not depend on how busy the other cores are; the backends are timed in
//! turn within each repetition and the best repetition of each is kept, so a
//! burst of load elsewhere on the machine affects them alike.

use caustic_estimator::{Gatherer, Photon, ProgressiveStats};
use caustic_geometry::{procedural, Accel, AccelBackend, Sphere};
use caustic_math::{Mat4, Ray, Vec2, Vec3};
use caustic_render::{render, Integrator, PhotonMappingSettings, RenderOptions, Silent};
use caustic_scene::{Camera, LoadOptions, Scene};
use caustic_tracer::{
    trace_measurement_points, EyeSettings, MeasurementPoints, PhotonHit, PhotonSettings, PhotonTracer,
};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// The built-in default scene at the given resolution.
pub fn default_scene(width: u32, height: u32) -> Scene {
    let mut s = caustic_scene::load_default(&LoadOptions::default()).expect("the built-in scene loads");
    s.camera.width = width;
    s.camera.height = height;
    s
}

/// The reference scenes, `scenes/*/scene.toml`, sorted by name.
pub fn reference_scene_paths() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("the scenes directory")
        .map(|e| e.expect("a directory entry").path().join("scene.toml"))
        .filter(|p| p.exists())
        .collect();
    files.sort();
    files
}

/// A reference scene by directory name, loaded with the given backend.
pub fn reference_scene(name: &str, accel: AccelBackend) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes").join(name).join("scene.toml");
    caustic_scene::load(&path, &LoadOptions { accel, ..Default::default() }).unwrap_or_else(|e| panic!("{e}"))
}

/// What a ray benchmark traces against: triangles, spheres and a camera.
pub struct Geometry {
    pub name: String,
    pub triangles: Vec<[Vec3; 3]>,
    pub spheres: Vec<Sphere>,
    pub camera: Camera,
    /// Diameter of the bounding sphere, the length of the occlusion rays.
    pub diameter: f32,
}

/// The geometry of every reference scene.
pub fn reference_geometries() -> Vec<Geometry> {
    reference_scene_paths()
        .iter()
        .map(|p| {
            let s = caustic_scene::load(p, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
            let name = p.parent().and_then(|d| d.file_name()).map_or("?".into(), |n| n.to_string_lossy().into_owned());
            Geometry {
                name,
                triangles: s.triangles.positions.clone(),
                spheres: s.spheres.iter().map(|x| x.sphere).collect(),
                diameter: 2.0 * s.radius(),
                camera: s.camera,
            }
        })
        .collect()
}

/// A torus of 1024 x 512 quads, 1,048,576 triangles, seen from above at an
/// angle, so that camera rays hit it, miss it and graze it.
pub fn large_mesh() -> Geometry {
    let mut m = procedural::torus(1.0, 0.5, 1024);
    m.transform(&Mat4::from_rotation_x(0.4));
    let triangles: Vec<[Vec3; 3]> = (0..m.triangle_count()).map(|i| m.triangle(i)).collect();
    let camera = Camera::look_at(Vec3::new(0.0, 2.2, 3.2), Vec3::ZERO, Vec3::Y, 40f32.to_radians(), 256, 256)
        .expect("a valid camera");
    Geometry {
        name: format!("torus-{}k", triangles.len() / 1000),
        triangles,
        spheres: Vec::new(),
        camera,
        diameter: 3.0,
    }
}

/// A fixed 64-bit LCG, so every run traces the same rays.
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }

    fn direction(&mut self) -> Vec3 {
        let z = 1.0 - 2.0 * self.next();
        let phi = 2.0 * std::f32::consts::PI * self.next();
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    }
}

/// The rays of one benchmark: coherent camera rays through a grid of pixel
/// centres, and incoherent rays that leave the camera rays' hits in uniform
/// random directions, as photons and diffuse bounces do. The occlusion
/// queries take the same rays cut to a random length up to the scene's
/// diameter, like shadow rays.
pub struct RaySets {
    pub coherent: Vec<Ray>,
    pub incoherent: Vec<Ray>,
    pub coherent_shadow: Vec<Ray>,
    pub incoherent_shadow: Vec<Ray>,
}

impl RaySets {
    /// `side x side` camera rays and as many incoherent rays as they hit.
    pub fn new(g: &Geometry, side: u32) -> Self {
        let mut camera = g.camera;
        camera.width = side;
        camera.height = side;
        let coherent: Vec<Ray> = (0..side * side)
            .map(|i| {
                let film = Vec2::new((i % side) as f32 + 0.5, (i / side) as f32 + 0.5);
                camera.generate_ray(film, Vec2::splat(0.5))
            })
            .collect();
        let accel = Accel::build(&g.triangles, &g.spheres, AccelBackend::Obvhs);
        let mut rng = Lcg(7);
        // Starting a hair before the hit keeps the origin on the camera's side
        // without the shading data an exact offset needs.
        let incoherent: Vec<Ray> = coherent
            .iter()
            .filter_map(|r| accel.intersect(r).map(|h| r.o + r.d * (h.t * (1.0 - 1e-4))))
            .map(|o| Ray::new(o, rng.direction()))
            .collect();
        let mut cut = |rays: &[Ray]| -> Vec<Ray> {
            rays.iter().map(|r| Ray::with_max(r.o, r.d, rng.next() * g.diameter)).collect()
        };
        let coherent_shadow = cut(&coherent);
        let incoherent_shadow = cut(&incoherent);
        Self { coherent, incoherent, coherent_shadow, incoherent_shadow }
    }
}

/// Closest hits along every ray; the count of hits keeps the work from being
/// optimised away.
pub fn trace_closest(accel: &Accel, rays: &[Ray]) -> usize {
    rays.iter().filter(|r| accel.intersect(r).is_some()).count()
}

/// Occlusion queries along every ray.
pub fn trace_occluded(accel: &Accel, rays: &[Ray]) -> usize {
    rays.iter().filter(|r| accel.occluded(r)).count()
}

/// Figures of one backend on one geometry.
#[derive(Clone, Debug, serde::Serialize)]
pub struct AccelFigures {
    pub geometry: String,
    pub triangles: usize,
    pub backend: String,
    /// Wall-clock build time, with whatever threads the backend uses.
    pub build_ms: f64,
    /// Millions of rays per second on one thread.
    pub closest_coherent_mrays: f64,
    pub closest_incoherent_mrays: f64,
    pub occluded_coherent_mrays: f64,
    pub occluded_incoherent_mrays: f64,
}

/// Builds every backend of this build on `g` and traces the four ray sets
/// on one thread, `reps` times each in turn; keeps the best of each.
pub fn measure_accel(g: &Geometry, side: u32, reps: usize) -> Vec<AccelFigures> {
    let rays = RaySets::new(g, side);
    let backends = AccelBackend::AVAILABLE;
    let mut best = vec![[f64::INFINITY; 5]; backends.len()];
    let mut accels: Vec<Option<Accel>> = backends.iter().map(|_| None).collect();
    for _ in 0..reps.max(1) {
        for (k, &b) in backends.iter().enumerate() {
            accels[k] = None;
            let t = Instant::now();
            let accel = Accel::build(&g.triangles, &g.spheres, b);
            best[k][0] = best[k][0].min(t.elapsed().as_secs_f64());
            let sets: [(&[Ray], bool); 4] = [
                (&rays.coherent, false),
                (&rays.incoherent, false),
                (&rays.coherent_shadow, true),
                (&rays.incoherent_shadow, true),
            ];
            for (i, (set, shadow)) in sets.iter().enumerate() {
                let t = Instant::now();
                let n = if *shadow { trace_occluded(&accel, set) } else { trace_closest(&accel, set) };
                std::hint::black_box(n);
                best[k][i + 1] = best[k][i + 1].min(t.elapsed().as_secs_f64() / set.len().max(1) as f64);
            }
            accels[k] = Some(accel);
        }
    }
    let mrays = |s: f64| if s > 0.0 { 1e-6 / s } else { 0.0 };
    backends
        .iter()
        .zip(&best)
        .map(|(b, t)| AccelFigures {
            geometry: g.name.clone(),
            triangles: g.triangles.len(),
            backend: b.name().into(),
            build_ms: t[0] * 1e3,
            closest_coherent_mrays: mrays(t[1]),
            closest_incoherent_mrays: mrays(t[2]),
            occluded_coherent_mrays: mrays(t[3]),
            occluded_incoherent_mrays: mrays(t[4]),
        })
        .collect()
}

/// Runs `f` on a rayon pool of `threads` threads.
pub fn with_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool").install(f)
}

/// Figures of the photon-mapping passes on one scene and thread count.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PassFigures {
    pub scene: String,
    pub threads: usize,
    /// Emitted photons per second, tracing and depositing.
    pub photons_per_second: f64,
    /// Photons emitted per pass, and deposits stored from them.
    pub photons_per_pass: u64,
    pub deposits_per_pass: usize,
    /// Measurement points.
    pub points: usize,
    /// One pass's gather: sorting the photons and every point's search and sum.
    pub gather_ms: f64,
    /// A whole ppm pass (photons, gather, statistics), the median of a
    /// short render's passes.
    pub ppm_pass_ms: f64,
}

/// The state of a photon-mapping pass on one scene, set up once: the eye
/// pass's measurement points with their initial radii, and the buffers of
/// the photon tracer and the gather.
pub struct PassBench {
    pub scene: Scene,
    pub photon_settings: PhotonSettings,
    tracer: PhotonTracer<Photon>,
    pub photons: Vec<Photon>,
    points: MeasurementPoints,
    stats: ProgressiveStats,
    gatherer: Gatherer,
    m: Vec<u32>,
    phi: Vec<[f64; 3]>,
}

impl PassBench {
    /// Reference scene `name` at `side x side` pixels with 4 measurement
    /// points per pixel, and `photons` photons per pass; traces one pass so
    /// that the gather has photons.
    pub fn new(name: &str, photons: u64, side: u32) -> Self {
        let mut scene = reference_scene(name, AccelBackend::Obvhs);
        scene.camera.width = side;
        scene.camera.height = side;
        let eye = EyeSettings { spp: 4, max_depth: 64, seed: 1, keep_sample_direct: false, merge_samples: false };
        let (points, _) = trace_measurement_points(&scene, &eye);
        // The automatic initial radii, squared, as a render's first pass has them.
        let r2 = caustic_render::initial_radii(&scene, &points, None);
        let n = points.position.len();
        let mut b = Self {
            photon_settings: PhotonSettings { photons_per_pass: photons, max_depth: 64, rr_depth: 0, seed: 1 },
            scene,
            tracer: PhotonTracer::default(),
            photons: Vec::new(),
            stats: ProgressiveStats::from_radii(r2),
            points,
            gatherer: Gatherer::new(),
            m: vec![0; n],
            phi: vec![[0.0; 3]; n],
        };
        b.trace_photons(0);
        b
    }

    /// Number of measurement points.
    pub fn points(&self) -> usize {
        self.points.position.len()
    }

    /// Traces and deposits pass `pass`'s photons; returns the deposits.
    pub fn trace_photons(&mut self, pass: u64) -> usize {
        let to_photon = |h: &PhotonHit| Photon { p: h.p, n: h.n, flux: h.flux.to_array() };
        self.tracer.trace(&self.scene, &self.photon_settings, pass, &mut self.photons, to_photon);
        self.photons.len()
    }

    /// Gathers the photons of the last pass into the points.
    pub fn gather(&mut self) {
        let p = &self.points;
        self.gatherer.gather(
            &p.position,
            &p.normal,
            &self.stats.r2,
            &p.f,
            std::slice::from_ref(&self.photons),
            &mut self.m,
            &mut self.phi,
        );
    }

    /// Renders `passes` ppm passes with `threads` threads and returns the
    /// seconds of each pass.
    pub fn ppm_passes(&self, passes: u64, threads: usize) -> Vec<f64> {
        let options = RenderOptions {
            integrator: Integrator::Ppm,
            passes: Some(passes),
            seed: 1,
            threads,
            photon_mapping: PhotonMappingSettings {
                spp: 4,
                photons_per_pass: self.photon_settings.photons_per_pass,
                ..Default::default()
            },
            ..Default::default()
        };
        render(&self.scene, &options, &mut Silent, &AtomicBool::new(false)).expect("a render").stats.pass_seconds
    }
}

/// Photon tracing, the gather, and whole ppm passes on
/// reference scene `name` with `threads` threads; the best of `reps` runs of
/// each, and the median pass of a render of `2 reps + 1` passes.
pub fn measure_passes(name: &str, threads: usize, photons: u64, side: u32, reps: usize) -> PassFigures {
    with_threads(threads, || {
        let mut b = PassBench::new(name, photons, side);
        let best = |f: &mut dyn FnMut()| {
            (0..reps.max(1))
                .map(|_| {
                    let t = Instant::now();
                    f();
                    t.elapsed().as_secs_f64()
                })
                .fold(f64::INFINITY, f64::min)
        };
        let mut pass = 0;
        let trace_s = best(&mut || {
            pass += 1;
            b.trace_photons(pass);
        });
        let gather_s = best(&mut || b.gather());
        let mut pass_s = b.ppm_passes(1 + 2 * reps.max(1) as u64, threads);
        pass_s.sort_by(f64::total_cmp);
        PassFigures {
            scene: name.into(),
            threads,
            photons_per_second: photons as f64 / trace_s,
            photons_per_pass: photons,
            deposits_per_pass: b.photons.len(),
            points: b.points(),
            gather_ms: gather_s * 1e3,
            ppm_pass_ms: pass_s.get(pass_s.len() / 2).copied().unwrap_or(0.0) * 1e3,
        }
    })
}

/// Everything `cargo xtask bench` reports.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Report {
    pub quick: bool,
    /// Camera rays per geometry: `side x side`.
    pub camera_rays_side: u32,
    pub accel: Vec<AccelFigures>,
    pub passes: Vec<PassFigures>,
}

/// Runs every measurement, shortened when `quick`.
pub fn report(quick: bool, mut progress: impl FnMut(&str)) -> Report {
    let (side, reps, photons, pass_side) = if quick { (128, 7, 100_000, 64) } else { (256, 15, 1_000_000, 128) };
    let mut accel = Vec::new();
    for g in reference_geometries() {
        progress(&format!("rays: {} ({} triangles)", g.name, g.triangles.len()));
        accel.extend(measure_accel(&g, side, reps));
    }
    let big = large_mesh();
    progress(&format!("rays: {} ({} triangles)", big.name, big.triangles.len()));
    accel.extend(measure_accel(&big, side, if quick { 2 } else { 5 }));
    let mut passes = Vec::new();
    for threads in [1, 2] {
        progress(&format!("passes: cornell-area on {threads} thread(s)"));
        passes.push(measure_passes("cornell-area", threads, photons, pass_side, if quick { 3 } else { 5 }));
    }
    Report { quick, camera_rays_side: side, accel, passes }
}
