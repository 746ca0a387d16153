//! Every acceleration backend of this build (obvhs' BVH2, and Embree in
//! builds with the `embree` feature) renders the same image of every
//! reference scene, `scenes/*/scene.toml`, as the native CWBVH at the same
//! seed.
//!
//! The same seed makes the same random decisions with every backend, and
//! their hits differ only by rounding, so the images differ only where a
//! rounding sends a path another way (a grazing ray, an edge between two
//! triangles). A chain of specular bounces amplifies such a difference at
//! every bounce: in `lens-light`, whose photons bounce many times inside a
//! curved mirror tube, the 90th percentile of the per-pixel relative
//! difference against Embree was measured at 1.5e-6 with paths of at most 4
//! bounces, 1.4e-5 with 8, 8.8e-5 with 12 and 5.5e-2 with 64. So the test has
//! two parts:
//!
//! - with paths of at most 4 bounces the images agree to floating-point
//!   tolerance: nine pixels in ten within 1e-4 (measured at most 1.5e-6 on
//!   every scene);
//! - with full-length paths the images differ by far less than two renders
//!   with different seeds do: the mean over pixels of the squared difference
//!   divided by the variance of the difference of two independent renders
//!   (estimated per pixel from five seeds) is below 0.1, where independent
//!   renders give about 1 (measured: 0.016 for `lens-light` against Embree,
//!   at most 0.0011 elsewhere).
//!
//! Coplanar faces would break the first part, since which of them a ray hits
//! would be left to the traversal order, so no reference scene has surfaces
//! that coincide.

use caustic_geometry::AccelBackend;
use caustic_render::{render, Image, Integrator, PhotonMappingSettings, RenderOptions, Silent};
use caustic_scene::LoadOptions;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

fn reference_scenes() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path().join("scene.toml")).filter(|p| p.exists()).collect();
    files.sort();
    files
}

fn render_image(path: &Path, accel: AccelBackend, max_depth: u32, seed: u64) -> Image {
    let mut scene = caustic_scene::load(path, &LoadOptions { accel, ..Default::default() }).unwrap();
    scene.camera.width = 32;
    scene.camera.height = 32;
    let photon_mapping = PhotonMappingSettings { spp: 2, photons_per_pass: 20_000, max_depth, ..Default::default() };
    let options = RenderOptions {
        integrator: Integrator::Ppm,
        passes: Some(4),
        seed,
        threads: 2,
        photon_mapping,
        ..Default::default()
    };
    let image = render(&scene, &options, &mut Silent, &AtomicBool::new(false)).expect("render").image;
    // Spectral transport (the prism) estimates linear sRGB one wavelength at a
    // time, and a single wavelength lies outside the sRGB gamut, so pixels may
    // be negative there; they must still be finite.
    assert!(image.pixels.iter().all(|p| p.is_finite()), "{} with {accel:?}", path.display());
    image
}

const SHORT_PATHS: u32 = 4;
const FULL_PATHS: u32 = 64;

#[test]
fn every_backend_renders_the_same_images() {
    let scenes = reference_scenes();
    assert!(scenes.len() >= 4, "found only {scenes:?}");
    for path in &scenes {
        let short = render_image(path, AccelBackend::Obvhs, SHORT_PATHS, 7);
        let full = render_image(path, AccelBackend::Obvhs, FULL_PATHS, 7);
        let seeds: Vec<Image> = (8..12).map(|s| render_image(path, AccelBackend::Obvhs, FULL_PATHS, s)).collect();
        let variance = pixel_variance(&full, &seeds);
        for &backend in &AccelBackend::AVAILABLE[1..] {
            let what = format!("{} with {backend:?}", path.display());
            let p90 = p90_relative_difference(&short, &render_image(path, backend, SHORT_PATHS, 7));
            eprintln!("{what}: 90th percentile of the relative difference at {SHORT_PATHS} bounces {p90:e}");
            assert!(p90 < 1e-4, "{what}: 90th percentile of the relative difference at {SHORT_PATHS} bounces {p90}");
            let d = normalised_difference(&full, &render_image(path, backend, FULL_PATHS, 7), &variance);
            let control = normalised_difference(&full, &seeds[0], &variance);
            eprintln!("{what}: normalised squared difference {d:.4} (another seed: {control:.3})");
            assert!(d < 0.1, "{what}: normalised squared difference {d} (another seed: {control})");
        }
    }
}

fn p90_relative_difference(a: &Image, b: &Image) -> f64 {
    let ma = a.mean().average();
    assert!(ma > 0.0, "black image");
    let mut rel: Vec<f64> = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| ((p.average() - q.average()).abs() / p.average().max(0.01 * ma)) as f64)
        .collect();
    rel.sort_by(f64::total_cmp);
    rel[rel.len() * 9 / 10]
}

/// Per pixel, the sample variance of the channel average over `first` and `rest`.
fn pixel_variance(first: &Image, rest: &[Image]) -> Vec<f64> {
    (0..first.pixels.len())
        .map(|i| {
            let v: Vec<f64> = std::iter::once(first).chain(rest).map(|img| img.pixels[i].average() as f64).collect();
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (v.len() - 1) as f64
        })
        .collect()
}

/// The mean over pixels of (a-b)^2 / (2 variance), which is about 1 when `a`
/// and `b` are independent renders. Pixels whose variance is below a
/// millionth of the squared image mean (black in every seed) count as zero
/// when a and b agree there too.
fn normalised_difference(a: &Image, b: &Image, variance: &[f64]) -> f64 {
    let floor = 1e-6 * (a.mean().average() as f64).powi(2);
    let sum: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .zip(variance)
        .map(|((p, q), v)| (p.average() as f64 - q.average() as f64).powi(2) / (2.0 * v.max(floor)))
        .sum();
    sum / a.pixels.len() as f64
}
