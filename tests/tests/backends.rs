//! Every acceleration backend of this build (obvhs' BVH2, and Embree in
//! builds with the `embree` feature) renders the same image of every
//! reference scene, `scenes/*/scene.toml`, as the native CWBVH at the same
//! seed.

use caustic_geometry::AccelBackend;
use caustic_render::{Image, Integrator, PhotonMappingSettings};
use caustic_scene::LoadOptions;
use caustic_tests::{all_valid, render_with};
use std::path::{Path, PathBuf};

fn reference_scenes() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes");
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path().join("scene.toml")).filter(|p| p.exists()).collect();
    files.sort();
    files
}

fn render(path: &Path, accel: AccelBackend) -> Image {
    let mut scene = caustic_scene::load(path, &LoadOptions { accel, ..Default::default() }).unwrap();
    scene.camera.width = 32;
    scene.camera.height = 32;
    let settings = PhotonMappingSettings { spp: 2, photons_per_pass: 20_000, ..Default::default() };
    let image = render_with(&scene, Integrator::Ppm, 4, settings, 2).image;
    assert!(all_valid(&image), "{} with {accel:?}", path.display());
    image
}

#[test]
fn every_backend_renders_the_same_images() {
    let scenes = reference_scenes();
    assert!(scenes.len() >= 4, "found only {scenes:?}");
    for path in &scenes {
        let a = render(path, AccelBackend::Obvhs);
        for &backend in &AccelBackend::AVAILABLE[1..] {
            compare(path, backend, &a, &render(path, backend));
        }
    }
}

/// The same seed makes the same random decisions with every backend, and
/// their hits differ only by rounding, so the images differ only where a
/// rounding sends a path another way (a grazing ray, an edge between two
/// triangles). The mean over the image must agree to 0.1%, and nine pixels
/// in ten to 0.1% (measured: both within 1e-5). Coplanar faces would break
/// this, since which of them a ray hits would be left to the traversal
/// order, so no reference scene has surfaces that coincide.
fn compare(path: &Path, backend: AccelBackend, a: &Image, b: &Image) {
    let what = format!("{} with {backend:?}", path.display());
    let (ma, mb) = (a.mean().average() as f64, b.mean().average() as f64);
    assert!(ma > 0.0, "{what}: black image");
    eprintln!("{what}: mean {mb} vs {ma}");
    assert!((mb / ma - 1.0).abs() < 1e-3, "{what}: mean {mb} vs {ma}");
    let mut rel: Vec<f64> = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| ((p.average() - q.average()).abs() / p.average().max(0.01 * ma as f32)) as f64)
        .collect();
    rel.sort_by(f64::total_cmp);
    let p90 = rel[rel.len() * 9 / 10];
    eprintln!("{what}: 90th percentile of the relative difference {p90}");
    assert!(p90 < 1e-3, "{what}: 90th percentile of the relative difference {p90}");
}
