//! A sharp shadow edge, narrower than any radius: the bias of ppm's disc estimate across it, and how that bias
//! falls as the radii shrink, against the theory of the uniform disc kernel.
//!
//! The sun shines straight down on a diffuse floor; a black quad above it, above the camera too, shadows the half
//! x < 0, so the floor's radiance is L = a E / pi for x > 0 and 0 for x < 0, with nothing reflected back.
//! A pass gathered at radius R estimates, at signed distance d from the edge, L g(d / R): g the fraction of the
//! disc on the lit side. ppm's image is the plain mean of its passes' estimates (equal photons per pass), each at
//! the radius of its pass, so its expected profile is p_n(d) = (1/n) sum_k L g(d / R_k(d)), with R_k(d) from the
//! update R'^2 = R^2 (N + alpha M) / (N + M), N' = N + alpha M, whose expected counts M_k are proportional to
//! R_k^2 g(d / R_k) (the photon density cancels). The bias is first order in R: the profile's excess on the
//! shadow side and its deficit on the lit side are each (2 / (3 pi)) L R for a fixed radius.

use caustic_render::{Integrator, PhotonMappingSettings};
use caustic_tests::{render_with, scene};

const ALBEDO: f64 = 0.5;
const IRRADIANCE: f64 = 2.0;
const R0: f64 = 0.015;
const ALPHA: f64 = 2.0 / 3.0;
const WIDTH: u32 = 128;
const HEIGHT: u32 = 512;

fn edge_scene() -> String {
    format!(
        r#"
[camera]
position = [0.0, 0.0, 0.5]
look_at = [0.0, 0.0, 0.0]
fov = 90.0
resolution = [{WIDTH}, {HEIGHT}]

[materials.floor]
type = "diffuse"
reflectance = {ALBEDO}

[materials.black]
type = "diffuse"
reflectance = 0.0

[[shapes]]
type = "quad"
material = "floor"
scale = [0.7, 0.7, 1.0]

[[shapes]]
type = "quad"
material = "black"
scale = [0.4, 0.7, 1.0]
translate = [-0.4, 0.0, 0.6]

[[lights]]
type = "directional"
direction = [0.0, 0.0, -1.0]
irradiance = {IRRADIANCE}
"#
    )
}

/// The fraction of a unit disc on the lit side of an edge at signed distance u (lit for u > 0).
fn lit_fraction(u: f64) -> f64 {
    let segment = |t: f64| {
        let t = t.clamp(0.0, 1.0);
        (t.acos() - t * (1.0 - t * t).sqrt()) / std::f64::consts::PI
    };
    if u >= 0.0 {
        1.0 - segment(u)
    } else {
        segment(-u)
    }
}

/// The expected ppm profile p_n(d) / L after `passes` passes, by the update's recursion on expected counts.
fn expected_profile(d: f64, passes: usize) -> f64 {
    let (mut r2, mut n, mut sum) = (R0 * R0, 0.0f64, 0.0);
    for _ in 0..passes {
        let g = lit_fraction(d / r2.sqrt());
        sum += g;
        let m = r2 * g;
        if n + m > 0.0 {
            r2 *= (n + ALPHA * m) / (n + m);
            n += ALPHA * m;
        }
    }
    sum / passes as f64
}

/// The integral of f over [a, b] by the midpoint rule on 4000 intervals (f is smooth but for a kink at each R_k).
fn integrate(f: impl Fn(f64) -> f64, a: f64, b: f64) -> f64 {
    let k = 4000;
    let h = (b - a) / k as f64;
    (0..k).map(|i| f(a + (i as f64 + 0.5) * h)).sum::<f64>() * h
}

/// Renders `passes` ppm passes of `photons` and compares the lit side's deficit and the shadow side's excess over
/// the band of pixels within R0 of the edge with the theory, per independent row: rows 16 pixels apart (more than
/// 2 R0) share no photon, so their spread gives the standard error of the mean. Returns the measured and expected
/// deficit of the lit side in units of L R0.
fn check_edge(passes: u64, photons: u64) -> (f64, f64) {
    let s = scene(&edge_scene());
    let settings = PhotonMappingSettings {
        spp: 1,
        photons_per_pass: photons,
        radius: Some(R0),
        alpha: ALPHA,
        ..Default::default()
    };
    let out = render_with(&s, Integrator::Ppm, passes, settings, 2);
    // World x of the pixel columns' left edges, from the camera: the floor is parallel to the film.
    let x_at = |fx: f32| {
        let r = s.camera.generate_ray(caustic_math::Vec2::new(fx, HEIGHT as f32 / 2.0), caustic_math::Vec2::ZERO);
        let t = -r.o.z / r.d.z;
        r.at(t).x as f64
    };
    let (x0, dx) = (x_at(0.0), x_at(1.0) - x_at(0.0));
    assert!(dx > 0.0, "columns run towards +x");
    let edge_column = -x0 / dx;
    assert!((edge_column - edge_column.round()).abs() < 1e-3, "the edge lies between two columns");
    let edge_column = edge_column.round() as u32;
    let band = (R0 / dx).ceil() as u32 + 1;
    let l = ALBEDO * IRRADIANCE / std::f64::consts::PI;
    let (lit_lo, lit_hi) = (0.0, band as f64 * dx);
    let expected_lit = integrate(|d| expected_profile(d, passes as usize) - 1.0, lit_lo, lit_hi) / R0;
    let expected_shadow = integrate(|d| expected_profile(d, passes as usize), -lit_hi, 0.0) / R0;
    let (mut lit, mut shadow) = (Vec::new(), Vec::new());
    for y in (8..HEIGHT).step_by(16) {
        let value = |x: u32| out.image.get(x, y).average() as f64 / l;
        lit.push((edge_column..edge_column + band).map(|x| value(x) - 1.0).sum::<f64>() * dx / R0);
        shadow.push((edge_column - band..edge_column).map(value).sum::<f64>() * dx / R0);
    }
    let stats = |v: &[f64]| {
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        (mean, sd / n.sqrt())
    };
    let ((lit_mean, lit_se), (shadow_mean, shadow_se)) = (stats(&lit), stats(&shadow));
    eprintln!(
        "{passes} passes: lit side {lit_mean:.5} +- {lit_se:.5} (expected {expected_lit:.5}), shadow side \
         {shadow_mean:.5} +- {shadow_se:.5} (expected {expected_shadow:.5})"
    );
    assert!((lit_mean - expected_lit).abs() < 4.0 * lit_se, "lit side {lit_mean} against {expected_lit}");
    assert!(
        (shadow_mean - expected_shadow).abs() < 4.0 * shadow_se,
        "shadow side {shadow_mean} against {expected_shadow}"
    );
    (lit_mean, expected_lit)
}

#[test]
fn the_bias_at_a_sharp_edge_is_that_of_the_disc_kernel_and_falls_with_the_radius() {
    // One pass at R0: the deficit of the lit side is (2 / (3 pi)) L R0, less the part of the disc beyond the band.
    let (one, one_expected) = check_edge(1, 4_000_000);
    assert!((one_expected + 2.0 / (3.0 * std::f64::consts::PI)).abs() < 1e-3);
    // After 32 passes the radii have shrunk, and the deficit with them to 0.57 of it, as the update's recursion
    // predicts (checked within four standard errors above, on both sides of the edge).
    let (many, many_expected) = check_edge(32, 500_000);
    assert!((many_expected / one_expected - 0.571).abs() < 0.005, "{many_expected} / {one_expected}");
    assert!(many.abs() < 0.7 * one.abs(), "the measured deficit fell: {many} against {one}");
}
