//! Shared helpers of the end-to-end tests: scenes from inline TOML, renders
//! with fixed seeds, and statistics over image regions.

use caustic_math::Rgb;
use caustic_render::{render, Image, Integrator, PhotonMappingSettings, RenderOptions, Silent, Transport};
use caustic_scene::{LoadOptions, Scene};
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// Loads a scene written in the native format.
pub fn scene(toml: &str) -> Scene {
    caustic_scene::load_toml_str(toml, Path::new("<test scene>"), Path::new("."), &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Renders with a fixed seed on the given number of passes.
pub fn render_with(
    scene: &Scene,
    integrator: Integrator,
    passes: u64,
    pm: PhotonMappingSettings,
    threads: usize,
) -> caustic_render::RenderOutput {
    let options =
        RenderOptions { integrator, passes: Some(passes), seed: 7, threads, photon_mapping: pm, ..Default::default() };
    render(scene, &options, &mut Silent, &AtomicBool::new(false)).expect("render")
}

/// [`render_with`] with the given transport.
pub fn render_with_transport(
    scene: &Scene,
    integrator: Integrator,
    passes: u64,
    pm: PhotonMappingSettings,
    threads: usize,
    transport: Transport,
) -> caustic_render::RenderOutput {
    let options = RenderOptions {
        integrator,
        transport,
        passes: Some(passes),
        seed: 7,
        threads,
        photon_mapping: pm,
        ..Default::default()
    };
    render(scene, &options, &mut Silent, &AtomicBool::new(false)).expect("render")
}

/// `E[X^2]` for the channel average `X` of the one-wavelength estimate of
/// white, `X = avg(rgb_response(l)) upsample(white, l) / p(l)`, whose mean
/// is 1: the factor by which spectral transport multiplies the variance of
/// a white photon (or camera path) that crosses glass.
pub fn spectral_second_moment() -> f64 {
    use caustic_sampling::spectrum::*;
    let n = 4700;
    let h = (LAMBDA_MAX - LAMBDA_MIN) as f64 / n as f64;
    (0..n)
        .map(|i| {
            let l = LAMBDA_MIN + ((i as f64 + 0.5) * h) as f32;
            let x = rgb_response(l).average() as f64 * rgb_to_spectrum(Rgb::WHITE, l) as f64;
            x * x / visible_wavelength_pdf(l) as f64 * h
        })
        .sum()
}

/// Mean and standard error of the mean of a channel-averaged function of
/// the pixels in `[x0, x1) x [y0, y1)`.
pub fn region_stats(img: &Image, x0: u32, y0: u32, x1: u32, y1: u32, f: impl Fn(u32, u32, Rgb) -> f64) -> (f64, f64) {
    let mut v = Vec::new();
    for y in y0..y1 {
        for x in x0..x1 {
            v.push(f(x, y, img.get(x, y)));
        }
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, (var / n).sqrt())
}

/// True when every pixel is finite and non-negative.
pub fn all_valid(img: &Image) -> bool {
    img.pixels.iter().all(|p| p.is_valid())
}
