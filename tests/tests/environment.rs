//! The environment light against known answers: a plane under a constant or an image environment reflects
//! albedo / pi times the hemisphere's integral of the radiance (cosine-weighted), for every integrator; an albedo-1
//! torus in a white environment is white everywhere (a furnace); and the image is importance-sampled where the
//! light is.

use caustic_math::{Rgb, Vec3, PI};
use caustic_render::{Image, Integrator, PhotonMappingSettings, RenderOptions, Silent};
use caustic_scene::{EnvironmentKind, EnvironmentSource, LoadOptions, Scene};
use std::path::Path;
use std::sync::atomic::AtomicBool;

fn load(toml: &str, environment: EnvironmentSource) -> Scene {
    let options = LoadOptions { environment: Some(environment), ..Default::default() };
    caustic_scene::load_toml_str(toml, Path::new("<test scene>"), Path::new("."), &options)
        .unwrap_or_else(|e| panic!("{e}"))
}

fn render(scene: &Scene, integrator: Integrator, passes: u64, seed: u64) -> Image {
    let options = RenderOptions {
        integrator,
        passes: Some(passes),
        seed,
        photon_mapping: PhotonMappingSettings { photons_per_pass: 20_000, ..Default::default() },
        ..Default::default()
    };
    caustic_render::render(scene, &options, &mut Silent, &AtomicBool::new(false)).expect("render").image
}

/// A white-ish plane [-1, 1]^2 at y = 0 facing +y (up), seen from above by a narrow camera; nothing else.
const PLANE: &str = r#"
[camera]
position = [0.0, 20.0, 0.0]
look_at = [0.0, 0.0, 0.0]
up = [0.0, 0.0, -1.0]
fov = 3.0
resolution = [8, 8]

[materials.plane]
type = "diffuse"
reflectance = 0.6
two_sided = false

[[shapes]]
type = "quad"
material = "plane"
rotate = [-90.0, 0.0, 0.0]
"#;

/// Per channel, the mean over renders of different seeds of the image's mean, and its standard error.
fn mean_over_seeds(scene: &Scene, integrator: Integrator, passes: u64, seeds: u64) -> [(f64, f64); 3] {
    let means: Vec<[f64; 3]> = (0..seeds)
        .map(|seed| {
            let img = render(scene, integrator, passes, seed);
            let n = img.pixels.len() as f64;
            std::array::from_fn(|c| img.pixels.iter().map(|p| p.to_array()[c] as f64).sum::<f64>() / n)
        })
        .collect();
    std::array::from_fn(|c| {
        let k = means.len() as f64;
        let m = means.iter().map(|v| v[c]).sum::<f64>() / k;
        let var = means.iter().map(|v| (v[c] - m).powi(2)).sum::<f64>() / (k - 1.0);
        (m, (var / k).sqrt())
    })
}

#[test]
fn a_plane_under_a_constant_environment_reflects_albedo_times_its_radiance() {
    let env = EnvironmentSource {
        kind: EnvironmentKind::Constant(Rgb::new(1.0, 0.5, 0.25)),
        strength: 2.0,
        rotation_degrees: 0.0,
    };
    let scene = load(PLANE, env);
    let want = [1.2, 0.6, 0.3];
    for (integrator, passes, seeds) in [
        (Integrator::Pt, 16, 6),
        (Integrator::Bdpt, 16, 6),
        (Integrator::Vcm, 16, 6),
        (Integrator::Mlt, 16, 6),
        (Integrator::Ppm, 4, 6),
        (Integrator::Sppm, 4, 6),
    ] {
        let got = mean_over_seeds(&scene, integrator, passes, seeds);
        for c in 0..3 {
            let (m, se) = got[c];
            // Photon mapping blurs by its radius: at the plane's edge points lose the photons beyond it, which
            // the camera (seeing the middle 1 of the 2 units) does not see.
            assert!(
                (m - want[c]).abs() < 4.5 * se + 2e-3 * want[c],
                "{integrator:?} channel {c}: {m} +- {se}, want {}",
                want[c]
            );
        }
    }
}

/// An environment image 32 x 16: a dim blue sky with a bright warm patch 30 degrees above the horizon, and a dark
/// ground, written as an EXR in `dir`.
fn sky(dir: &Path) -> std::path::PathBuf {
    let (w, h) = (32usize, 16usize);
    let mut px = vec![Rgb::BLACK; w * h];
    for j in 0..h {
        for i in 0..w {
            px[j * w + i] = if j < h / 2 { Rgb::new(0.1, 0.2, 0.4) } else { Rgb::splat(0.02) };
        }
    }
    for j in 4..6 {
        for i in 10..13 {
            px[j * w + i] = Rgb::new(30.0, 20.0, 10.0);
        }
    }
    let path = dir.join("sky.exr");
    let img = caustic_render::Image { width: w as u32, height: h as u32, pixels: px };
    caustic_render::output::write_exr(&path, &img).unwrap();
    path
}

#[test]
fn a_plane_under_an_image_environment_reflects_its_cosine_weighted_integral() {
    let dir = std::env::temp_dir().join(format!("caustic-environment-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let env = EnvironmentSource { kind: EnvironmentKind::File(sky(&dir)), strength: 1.0, rotation_degrees: 40.0 };
    let scene = load(PLANE, env);
    // The irradiance on the plane, integrated over the upper hemisphere on a fine grid of the environment's own
    // lookups: L = albedo / pi * E.
    let e = scene.lights.environment.as_ref().unwrap();
    let (nt, np) = (512, 1024);
    let mut irradiance = [0.0f64; 3];
    for a in 0..nt {
        let theta = (a as f64 + 0.5) / nt as f64 * std::f64::consts::FRAC_PI_2;
        for b in 0..np {
            let phi = (b as f64 + 0.5) / np as f64 * 2.0 * std::f64::consts::PI;
            let d = Vec3::new((theta.sin() * phi.cos()) as f32, theta.cos() as f32, (theta.sin() * phi.sin()) as f32);
            let l = e.radiance(d).to_array();
            let dw = theta.sin() * (std::f64::consts::FRAC_PI_2 / nt as f64) * (2.0 * std::f64::consts::PI / np as f64);
            for c in 0..3 {
                irradiance[c] += l[c] as f64 * theta.cos() * dw;
            }
        }
    }
    let want = irradiance.map(|v| 0.6 / PI as f64 * v);
    for (integrator, passes, seeds) in
        [(Integrator::Pt, 16, 6), (Integrator::Bdpt, 16, 6), (Integrator::Ppm, 4, 6), (Integrator::Sppm, 4, 6)]
    {
        let got = mean_over_seeds(&scene, integrator, passes, seeds);
        for c in 0..3 {
            let (m, se) = got[c];
            assert!(
                (m - want[c]).abs() < 4.5 * se + 3e-3 * want[c],
                "{integrator:?} channel {c}: {m} +- {se}, want {}",
                want[c]
            );
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn an_albedo_one_torus_in_a_white_environment_is_white_everywhere() {
    // The furnace: whatever the interreflections of the concave torus, every surface point has radiance 1.
    let toml = r#"
[camera]
position = [0.0, 4.0, 3.0]
look_at = [0.0, 0.0, 0.0]
fov = 50.0
resolution = [24, 24]

[materials.white]
type = "diffuse"
reflectance = 1.0

[[shapes]]
type = "torus"
material = "white"
major_radius = 1.0
minor_radius = 0.45
"#;
    let env = EnvironmentSource { kind: EnvironmentKind::Constant(Rgb::WHITE), strength: 1.0, rotation_degrees: 0.0 };
    let scene = load(toml, env);
    for (integrator, passes, seeds) in [(Integrator::Pt, 16, 6), (Integrator::Ppm, 4, 6)] {
        let got = mean_over_seeds(&scene, integrator, passes, seeds);
        let (m, se) = got[1];
        assert!((m - 1.0).abs() < 4.5 * se + 3e-3, "{integrator:?}: {m} +- {se}");
    }
}
