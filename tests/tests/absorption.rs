//! Coloured glass: Beer-Lambert absorption inside dielectrics, for camera paths and photons alike, against the
//! formula for a slab.

use caustic_render::{Image, Integrator, PhotonMappingSettings, RenderOptions, Silent};
use caustic_tests::{region_stats, scene};
use std::sync::atomic::AtomicBool;

/// Absorption per unit length, per channel, of the tinted glass.
const SIGMA: [f64; 3] = [0.2, 0.7, 1.5];
/// The slab's thickness and index.
const THICKNESS: f64 = 1.0;
const IOR: f64 = 1.5;

/// The fraction of light a slab transmits at normal incidence, with every internal reflection: T^2 e^(-s d) /
/// (1 - R^2 e^(-2 s d)), R = ((n - 1) / (n + 1))^2, T = 1 - R.
fn slab_transmittance(sigma: f64) -> f64 {
    let r = ((IOR - 1.0) / (IOR + 1.0)).powi(2);
    let a = (-sigma * THICKNESS).exp();
    (1.0 - r).powi(2) * a / (1.0 - r * r * a * a)
}

/// The glass material, absorbing by `absorption` (a TOML value) or clear.
fn glass(absorption: &str) -> String {
    format!("[materials.glass]\ntype = \"dielectric\"\nior = {IOR:?}\n{absorption}\n")
}

/// A camera looking straight down, through a slab [-3, 3]^2 x [0.5, 1.5] of `glass`, at what `below` adds (TOML
/// tables); a narrow field of view keeps every ray within 1.5 degrees of normal incidence.
fn slab_toml(glass: &str, below: &str) -> String {
    format!(
        r#"
[camera]
position = [0.0, 0.0, 4.0]
look_at = [0.0, 0.0, 0.0]
fov = 3.0
resolution = [16, 16]

{glass}
[[shapes]]
type = "cuboid"
material = "glass"
scale = [3.0, 3.0, 0.5]
translate = [0.0, 0.0, 1.0]
{below}"#
    )
}

fn slab_scene(glass: &str, below: &str) -> caustic_scene::Scene {
    scene(&slab_toml(glass, below))
}

/// A diffuse floor at z = 0 under a point light 2.5 above it.
const FLOOR_UNDER_LIGHT: &str = r#"
[materials.floor]
type = "diffuse"
reflectance = 0.5

[[shapes]]
type = "quad"
material = "floor"
scale = 4.0

[[lights]]
type = "point"
position = [0.0, 0.0, 2.5]
intensity = 10.0
"#;

/// [`slab_scene`] over an emitting quad of radiance 1 at z = 0 that reflects nothing.
fn lamp_under_slab(glass: &str) -> caustic_scene::Scene {
    slab_scene(
        glass,
        r#"
[materials.lamp]
type = "diffuse"
reflectance = 0.0
emission = [1.0, 1.0, 1.0]
two_sided = false

[[shapes]]
type = "quad"
material = "lamp"
scale = 4.0
"#,
    )
}

fn render(scene: &caustic_scene::Scene, integrator: Integrator, passes: u64, pm: PhotonMappingSettings) -> Image {
    let options = RenderOptions { integrator, passes: Some(passes), seed: 3, photon_mapping: pm, ..Default::default() };
    caustic_render::render(scene, &options, &mut Silent, &AtomicBool::new(false)).expect("render").image
}

/// Per channel, the mean over the image and its standard error from the spread of the pixels.
fn channel_means(img: &Image) -> [(f64, f64); 3] {
    let n = img.pixels.len() as f64;
    let mut out = [(0.0, 0.0); 3];
    for (c, o) in out.iter_mut().enumerate() {
        let v: Vec<f64> = img.pixels.iter().map(|p| p.to_array()[c] as f64).collect();
        let m = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
        *o = (m, (var / n).sqrt());
    }
    out
}

#[test]
fn the_camera_sees_a_lamp_through_tinted_glass_dimmed_by_beer_lambert() {
    // Each channel's radiance is the slab's transmittance at its coefficient. pt, bdpt and sppm choose reflection
    // or refraction at random (pixels independent within a render for pt and sppm's direct light): within 4.5
    // standard errors of the pixels' spread; ppm's eye pass follows both branches, so its image is the formula
    // up to the cut-off of its weakest branches (0.2%).
    let tinted = lamp_under_slab(&glass(&format!("absorption = [{:?}, {:?}, {:?}]", SIGMA[0], SIGMA[1], SIGMA[2])));
    let want = SIGMA.map(slab_transmittance);
    for (integrator, passes) in [(Integrator::Pt, 64), (Integrator::Sppm, 64), (Integrator::Bdpt, 64)] {
        let pm = PhotonMappingSettings { photons_per_pass: 1000, ..Default::default() };
        let got = channel_means(&render(&tinted, integrator, passes, pm));
        for c in 0..3 {
            let (m, se) = got[c];
            assert!((m - want[c]).abs() < 4.5 * se + 1e-4, "{integrator:?} channel {c}: {m} +- {se}, want {}", want[c]);
        }
    }
    let pm = PhotonMappingSettings { photons_per_pass: 1000, spp: 1, ..Default::default() };
    let got = channel_means(&render(&tinted, Integrator::Ppm, 1, pm));
    for c in 0..3 {
        let m = got[c].0;
        assert!((m / want[c] - 1.0).abs() < 2e-3, "ppm channel {c}: {m}, want {}", want[c]);
    }
}

#[test]
fn glass_given_by_attenuation_colour_and_distance_absorbs_as_its_coefficients_say() {
    // glTF's parametrisation: after `attenuation_distance` light keeps `attenuation_color`, so the coefficients
    // are -ln(colour) / distance: both ways of writing the same glass must give the same coefficients.
    let d = 0.8f64;
    let colour = SIGMA.map(|s| (-s * d).exp());
    let a = lamp_under_slab(&glass(&format!("absorption = [{:?}, {:?}, {:?}]", SIGMA[0], SIGMA[1], SIGMA[2])));
    let b = lamp_under_slab(&glass(&format!(
        "attenuation_color = [{:?}, {:?}, {:?}]\nattenuation_distance = {d:?}",
        colour[0], colour[1], colour[2]
    )));
    for (ma, mb) in a.materials.iter().zip(&b.materials) {
        let (x, y) = (ma.absorption.back.to_array(), mb.absorption.back.to_array());
        for c in 0..3 {
            assert!((x[c] - y[c]).abs() < 1e-5 * (1.0 + x[c].abs()), "{x:?} against {y:?}");
        }
    }
    assert!(a.absorbing && b.absorbing);
    let clear = lamp_under_slab(&glass(""));
    assert!(!clear.absorbing, "clear glass marks the scene absorbing");
}

#[test]
fn photons_through_tinted_glass_light_the_floor_dimmed_by_beer_lambert() {
    // A point light above the slab, a diffuse floor under it, seen from above through the slab: the floor right
    // below the light receives the slab's transmittance of what it would receive through clear glass, and the
    // camera sees that through the slab once more, so the image is the transmittance squared of the clear one's.
    // The two renders share their seed, and absorption only scales a photon's flux (Russian roulette looks at each
    // bounce's weight), so their photons follow the same paths and the ratio is nearly free of noise; its
    // tolerance allows for the paths inside the gather radius that cross the slab up to 2 degrees from the normal
    // (0.1%).
    let slab = |glass: &str| slab_scene(glass, FLOOR_UNDER_LIGHT);
    let tinted = slab(&glass(&format!("absorption = [{:?}, {:?}, {:?}]", SIGMA[0], SIGMA[1], SIGMA[2])));
    let clear = slab(&glass(""));
    let pm = PhotonMappingSettings { photons_per_pass: 200_000, spp: 1, ..Default::default() };
    let (a, b) = (render(&tinted, Integrator::Ppm, 8, pm), render(&clear, Integrator::Ppm, 8, pm));
    let patch = |img: &Image, c: usize| region_stats(img, 4, 4, 12, 12, |_, _, p| p.to_array()[c] as f64).0;
    for c in 0..3 {
        let ratio = patch(&a, c) / patch(&b, c);
        let want = (slab_transmittance(SIGMA[c]) / slab_transmittance(0.0)).powi(2);
        assert!((ratio / want - 1.0).abs() < 0.01, "channel {c}: tinted / clear {ratio}, want {want}");
    }
}

#[test]
fn malformed_absorption_is_refused_with_a_clear_error() {
    let bad = [
        ("absorption = [0.1, -0.2, 0.3]", "negative"),
        ("attenuation_color = [0.5, 0.5, 1.5]\nattenuation_distance = 1.0", "[0, 1]"),
        ("attenuation_color = [0.5, 0.5, 0.5]\nattenuation_distance = 0.0", "positive"),
        ("attenuation_color = [0.5, 0.5, 0.5]", "either"),
        ("absorption = [0.1, 0.1, 0.1]\nattenuation_distance = 1.0", "either"),
    ];
    for (extra, what) in bad {
        let t = slab_toml(&glass(extra), FLOOR_UNDER_LIGHT);
        let path = std::path::Path::new("scene.toml");
        let e = caustic_scene::load_toml_str(&t, path, std::path::Path::new("."), &Default::default())
            .err()
            .unwrap_or_else(|| panic!("`{extra}` was accepted"));
        assert!(e.to_string().contains(what), "`{extra}`: {e}");
    }
}
