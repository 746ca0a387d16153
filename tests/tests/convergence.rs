//! The error of ppm against an analytic answer falls with the photon count
//! at the rate the theory predicts, and renders are the same at any thread
//! count.

use caustic_render::{Integrator, PhotonMappingSettings, RenderOptions, Silent};
use caustic_tests::scene;
use std::sync::atomic::AtomicBool;

/// A directional light on a 4 m square seen from above: the exact
/// radiance is a / pi * E cos(theta) = 0.5 / pi * 2 * 0.8 at every pixel,
/// so the error is the estimator's alone (no pixel-footprint term, and no
/// radius bias away from the square's edges, which are out of view).
const SCENE: &str = r#"
[camera]
position = [0.0, 0.0, 4.0]
look_at = [0.0, 0.0, 0.0]
fov = 20.0
resolution = [24, 24]
[materials.floor]
type = "diffuse"
reflectance = 0.5
[[shapes]]
type = "quad"
material = "floor"
scale = 2.0
[[lights]]
type = "directional"
direction = [0.6, 0.0, -0.8]
irradiance = 2.0
"#;

fn exact(_: &caustic_scene::Scene, _: u32, _: u32) -> f64 {
    0.5 / std::f64::consts::PI * 2.0 * 0.8
}

fn options(integrator: Integrator, passes: u64, seed: u64, threads: usize) -> RenderOptions {
    RenderOptions {
        integrator,
        passes: Some(passes),
        seed,
        threads,
        photon_mapping: PhotonMappingSettings { spp: 1, photons_per_pass: 10_000, ..Default::default() },
        ..Default::default()
    }
}

#[test]
fn ppm_error_falls_at_the_predicted_rate() {
    // With alpha = 0.7 the variance of PPM falls as N^-alpha and the squared
    // bias as N^-2(1-alpha) (Knaus and Zwicker 2011). The density here is
    // uniform, so there is no bias and the mean squared relative error
    // should fall with slope -alpha = -0.7 in log-log.
    let s = scene(SCENE);
    let exact: Vec<f64> = (0..24 * 24).map(|i| exact(&s, i % 24, i / 24)).collect();
    let passes = [4u64, 8, 16, 32, 64, 128];
    let mut slopes = Vec::new();
    for seed in 1..=4u64 {
        let mut pts = Vec::new();
        for &p in &passes {
            let out =
                caustic_render::render(&s, &options(Integrator::Ppm, p, seed, 2), &mut Silent, &AtomicBool::new(false))
                    .unwrap();
            let mse: f64 =
                out.image.pixels.iter().zip(&exact).map(|(a, e)| (a.average() as f64 / e - 1.0).powi(2)).sum::<f64>()
                    / exact.len() as f64;
            pts.push(((out.stats.photons_emitted as f64).ln(), mse.ln()));
        }
        let n = pts.len() as f64;
        let (mx, my) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
        let slope = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
            / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
        slopes.push(slope);
    }
    let k = slopes.len() as f64;
    let mean = slopes.iter().sum::<f64>() / k;
    let se = (slopes.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / (k - 1.0) / k).sqrt();
    eprintln!(
        "measured log-log slope of relMSE against photons: {mean:.3} +- {se:.3} (slopes {slopes:?}); theory -0.7"
    );
    // Four standard errors of the seeds' spread, plus 0.05 for the first
    // passes, where the radius has not yet settled into its asymptotic law.
    assert!((mean + 0.7).abs() < 4.0 * se + 0.05, "slope {mean} +- {se}");
}

#[test]
fn images_are_bit_identical_at_one_and_two_threads() {
    let s = scene(SCENE);
    let cornell = caustic_scene::load_default(&Default::default()).unwrap();
    let mut small = cornell;
    small.camera.width = 24;
    small.camera.height = 24;
    for (sc, integrator) in
        [(&s, Integrator::Ppm), (&small, Integrator::Ppm), (&small, Integrator::Pppm), (&small, Integrator::Pt)]
    {
        let run = |threads| {
            caustic_render::render(sc, &options(integrator, 3, 5, threads), &mut Silent, &AtomicBool::new(false))
                .unwrap()
                .image
        };
        let (one, two) = (run(1), run(2));
        assert!(
            one.pixels
                .iter()
                .zip(&two.pixels)
                .all(|(a, b)| a.to_array().map(f32::to_bits) == b.to_array().map(f32::to_bits)),
            "{integrator:?} differs"
        );
    }
}

/// ppm at 4 camera samples per pixel, merged or not, with the error estimate: the images at one and two threads
/// must agree bit for bit; returns the number of measurement points.
fn ppm_points_with_identical_images_at_one_and_two_threads(merge_samples: bool) -> u64 {
    let mut small = caustic_scene::load_default(&Default::default()).unwrap();
    small.camera.width = 24;
    small.camera.height = 24;
    let run = |threads| {
        let mut o = options(Integrator::Ppm, 3, 5, threads);
        o.photon_mapping.merge_samples = merge_samples;
        o.photon_mapping.spp = 4;
        o.error_estimate = true;
        caustic_render::render(&small, &o, &mut Silent, &AtomicBool::new(false)).unwrap()
    };
    let (one, two) = (run(1), run(2));
    let bits = |img: &caustic_render::Image| -> Vec<[u32; 3]> {
        img.pixels.iter().map(|p| p.to_array().map(f32::to_bits)).collect()
    };
    assert_eq!(bits(&one.image), bits(&two.image), "ppm (merged: {merge_samples}) differs");
    one.stats.extra["measurement_points"].as_u64().unwrap()
}

#[test]
fn images_with_merged_camera_samples_are_bit_identical_at_one_and_two_threads() {
    let points = ppm_points_with_identical_images_at_one_and_two_threads(true);
    assert!(points < 24 * 24 * 4, "nothing was merged: {points} points");
}

#[test]
fn images_with_unmerged_camera_samples_are_bit_identical_at_one_and_two_threads() {
    // Merging is the default; every camera sample its own point stays deterministic too.
    let points = ppm_points_with_identical_images_at_one_and_two_threads(false);
    assert!(points >= 24 * 24 * 4, "unmerged, every sample that hits a surface is a point: {points} points");
}

#[test]
fn pppm_passes_rendered_apart_merge_into_the_same_image() {
    // Probabilistic PPM's passes are independent estimates: rendering
    // passes 0..4 and 4..8 separately and averaging the two images gives
    // the image of passes 0..8, up to the rounding of the average.
    let s = scene(SCENE);
    let run = |first, passes| {
        let o = RenderOptions { first_pass: first, ..options(Integrator::Pppm, passes, 9, 2) };
        caustic_render::render(&s, &o, &mut Silent, &AtomicBool::new(false)).unwrap().image
    };
    let (a, b, whole) = (run(0, 4), run(4, 4), run(0, 8));
    for ((pa, pb), pw) in a.pixels.iter().zip(&b.pixels).zip(&whole.pixels) {
        let merged = (*pa + *pb) * 0.5;
        assert!(
            (merged - *pw).map(f32::abs).max_component() <= 1e-5 * pw.max_component().max(1e-3),
            "{merged:?} vs {pw:?}"
        );
    }
    // And the halves really are different estimates.
    assert!(a.pixels.iter().zip(&b.pixels).any(|(x, y)| x != y));
}
