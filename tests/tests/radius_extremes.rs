//! Whole renders with initial radii far too large and far too small, and
//! with points that receive no photon for thousands of passes: every pixel
//! stays finite, points without photons keep their radius and give 0, and
//! the statistics follow the update rule exactly.

use caustic_render::{Integrator, PhotonMappingSettings};
use caustic_tests::{all_valid, render_with, scene, SceneToml};

/// A diffuse square `[-s, s]^2` at z = 0 seen from above, lit by a point
/// light at height `s` (intensity scaled by `s^2`, so the irradiance does
/// not depend on `s`), all translated by `shift` along x. Nothing else is in
/// the scene, so a photon deposits at most once: on the square, after which
/// it leaves upwards.
fn lit_square(s: f64, shift: f64, pixels: u32) -> String {
    SceneToml::camera([shift, 0.0, 2.5 * s], [shift, 0.0, 0.0], pixels, Some(40.0))
        .diffuse_floor("white", 0.5, s, [shift, 0.0, 0.0])
        .point_light([shift, 0.0, s], 10.0 * s * s)
        .toml()
        .to_string()
}

#[test]
fn a_radius_larger_than_the_scene_accepts_every_photon_everywhere() {
    // Budget: 10 passes of 2 x 10^4 photons, 16 x 16 points, each of which
    // accepts every deposit.
    let s = scene(&lit_square(1.0, 0.0, 16));
    let r0 = 4.0 * s.radius() as f64;
    let pm = PhotonMappingSettings { spp: 1, photons_per_pass: 20_000, radius: Some(r0), ..Default::default() };
    let out = render_with(&s, Integrator::Ppm, 10, pm, 2);
    assert!(all_valid(&out.image));
    // Every point sees every photon: N = alpha * deposits exactly, the same
    // statistics everywhere, hence a uniform image.
    let deposited = out.stats.extra["photons_deposited"].as_f64().unwrap();
    let n = out.stats.extra["mean_photon_count"].as_f64().unwrap();
    assert!(deposited > 2e4, "{deposited} deposits");
    assert!((n - 0.7 * deposited).abs() <= 1e-9 * n, "N = {n}, deposits {deposited}");
    let r = out.stats.extra["mean_radius"].as_f64().unwrap();
    assert!(r > 0.0 && r < r0, "radius {r} did not shrink from {r0}");
    let first = out.image.pixels[0].average();
    assert!(first > 0.0);
    for p in &out.image.pixels {
        assert!((p.average() - first).abs() <= 1e-5 * first, "{} vs {first}", p.average());
    }
}

#[test]
fn a_radius_of_1e_minus_7_of_the_scene_keeps_its_radius_and_gives_black_not_nan() {
    // Budget: per scene, 200 passes of 2000 photons at 8 x 8 points. A photon
    // lands within 1e-7 scene radii of one of the 64 points with probability
    // about 64 pi (1.4e-7)^2 / 4 = 1e-12, so no point ever receives one.
    for (scale, shift) in [(1.0, 0.0), (1e-3, 0.0), (1e3, 0.0), (1.0, 1e4)] {
        let s = scene(&lit_square(scale, shift, 8));
        let r0 = 1e-7 * s.radius() as f64;
        let pm = PhotonMappingSettings { spp: 1, photons_per_pass: 2_000, radius: Some(r0), ..Default::default() };
        let out = render_with(&s, Integrator::Ppm, 200, pm, 2);
        assert!(all_valid(&out.image), "scale {scale}, shift {shift}");
        assert!(out.stats.extra["photons_deposited"].as_f64().unwrap() > 5e4);
        assert_eq!(out.stats.extra["mean_photon_count"].as_f64().unwrap(), 0.0, "scale {scale}, shift {shift}");
        let r = out.stats.extra["mean_radius"].as_f64().unwrap();
        assert!((r - r0).abs() <= 1e-12 * r0, "scale {scale}, shift {shift}: radius {r} vs {r0}");
        assert!(out.image.pixels.iter().all(|p| p.average() == 0.0), "scale {scale}, shift {shift}");
    }
}

#[test]
fn points_outside_a_spot_light_stay_black_for_thousands_of_passes() {
    // A spot light lights a disc of radius 0.36 in the middle of the square;
    // photons deposit there once and leave upwards, so points outside it
    // never receive one. Budget: 2000 passes of 1000 photons, 16 x 16 points.
    let s = SceneToml::camera([0.0, 0.0, 2.5], [0.0; 3], 16, Some(40.0))
        .diffuse_floor("white", 0.5, 1.0, [0.0; 3])
        .light("type = \"spot\"\nposition = [0.0, 0.0, 1.0]\nlook_at = [0.0, 0.0, 0.0]\nintensity = 10.0\nouter_angle = 20.0\n")
        .build();
    let pm = PhotonMappingSettings { spp: 1, photons_per_pass: 1_000, ..Default::default() };
    let out = render_with(&s, Integrator::Ppm, 2000, pm, 2);
    assert!(all_valid(&out.image));
    // The image spans 2 x 2.5 tan(20 deg) = 1.82 across 16 pixels; the
    // lit disc has radius tan(20 deg) = 0.364, which with the initial
    // radius (at most 0.02 scene radii) stays inside 0.4 of the centre.
    let (mut lit, mut dark) = (0, 0);
    for y in 0..16 {
        for x in 0..16 {
            let px = (x as f64 + 0.5 - 8.0) * 1.82 / 16.0;
            let py = (y as f64 + 0.5 - 8.0) * 1.82 / 16.0;
            let d = (px * px + py * py).sqrt();
            let v = out.image.get(x, y).average();
            if d > 0.5 {
                assert_eq!(v, 0.0, "pixel ({x}, {y}) outside the cone");
                dark += 1;
            } else if d < 0.25 {
                assert!(v > 0.0, "pixel ({x}, {y}) inside the cone is black");
                lit += 1;
            }
        }
    }
    assert!(lit > 10 && dark > 50, "{lit} lit, {dark} dark");
}
