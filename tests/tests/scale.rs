//! The same scene scaled by 10^-3 and 10^3, with lights scaled to give the
//! same irradiance, renders the same image: ray offsets, radii and the grid
//! adapt to the scene's scale, with every acceleration backend.

use caustic_geometry::AccelBackend;
use caustic_render::{Integrator, PhotonMappingSettings};
use caustic_scene::LoadOptions;
use caustic_tests::{all_valid, render_with};
use std::path::Path;

/// A floor, a wall, a glass sphere and a mirror cube lit by a point light,
/// all lengths multiplied by `s`. A point light's irradiance I / d^2 stays
/// the same when I is multiplied by s^2.
fn scaled(s: f64) -> String {
    let v = |x: f64| format!("{:e}", x * s);
    format!(
        r#"
[camera]
position = [0.0, {h}, {d}]
look_at = [0.0, {l}, 0.0]
fov = 40.0
resolution = [32, 32]
[materials.white]
type = "diffuse"
reflectance = 0.7
[materials.glass]
type = "dielectric"
ior = 1.5
[materials.mirror]
type = "mirror"
reflectance = 0.9
[[shapes]]
type = "quad"
material = "white"
scale = {two}
rotate = [-90.0, 0.0, 0.0]
[[shapes]]
type = "quad"
material = "white"
scale = {two}
translate = [0.0, {two}, {m1}]
[[shapes]]
type = "sphere"
material = "glass"
scale = {r}
translate = [{x}, {r}, 0.0]
[[shapes]]
type = "cuboid"
material = "mirror"
scale = {c}
translate = [{mx}, {c}, {mz}]
[[lights]]
type = "point"
position = [0.0, {lh}, 0.0]
intensity = {i:e}
"#,
        h = v(1.0),
        d = v(3.0),
        l = v(0.5),
        two = v(2.0),
        m1 = v(-1.0),
        r = v(0.35),
        x = v(0.3),
        c = v(0.2),
        mx = v(-0.5),
        mz = v(-0.3),
        lh = v(1.6),
        i = 4.0 * s * s,
    )
}

#[test]
fn scaled_scenes_render_the_same_image() {
    for &accel in AccelBackend::AVAILABLE {
        scaled_scenes_render_the_same_image_with(accel);
    }
}

fn scaled_scenes_render_the_same_image_with(accel: AccelBackend) {
    let settings = PhotonMappingSettings { spp: 1, photons_per_pass: 50_000, ..Default::default() };
    let images: Vec<_> = [1.0, 1e-3, 1e3]
        .iter()
        .map(|&s| {
            let options = LoadOptions { accel, ..Default::default() };
            let scene = caustic_scene::load_toml_str(&scaled(s), Path::new("<scaled>"), Path::new("."), &options)
                .unwrap_or_else(|e| panic!("{e}"));
            let out = render_with(&scene, Integrator::Ppm, 10, settings, 2);
            assert!(all_valid(&out.image), "{accel:?} at scale {s}");
            out.image
        })
        .collect();
    // The same seed makes the same random decisions at every scale, so the
    // images differ only where rounding sends a path another way. The mean
    // over the image must agree to 0.1%, and nine pixels in ten to 0.1%
    // (measured: both within 4e-7).
    let mean = |i: &caustic_render::Image| i.mean().average() as f64;
    let m0 = mean(&images[0]);
    assert!(m0 > 0.0);
    for (k, img) in images.iter().enumerate().skip(1) {
        let m = mean(img);
        eprintln!("{accel:?} image {k}: mean {m} vs {m0}");
        assert!((m / m0 - 1.0).abs() < 1e-3, "{accel:?} image {k}: mean {m} vs {m0}");
        let mut rel: Vec<f64> = img
            .pixels
            .iter()
            .zip(&images[0].pixels)
            .map(|(a, b)| ((a.average() - b.average()).abs() / b.average().max(0.01 * m0 as f32)) as f64)
            .collect();
        rel.sort_by(f64::total_cmp);
        let p90 = rel[rel.len() * 9 / 10];
        eprintln!("{accel:?} image {k}: 90th percentile of the relative difference {p90}");
        assert!(p90 < 1e-3, "{accel:?} image {k}: 90th percentile of the relative difference {p90}");
    }
}
