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

/// A test scene in the native format, built from the camera, floor and
/// light that most end-to-end tests share, with any other tables appended
/// as TOML. Numbers are written with `{:?}`, which round-trips every `f64`
/// and always reads back as a float.
#[derive(Clone, Debug)]
pub struct SceneToml {
    text: String,
}

impl SceneToml {
    /// A pinhole camera at `position` looking at `look_at`, with a square
    /// image of `pixels` on a side and the loader's field of view unless
    /// `fov` (degrees) is given.
    pub fn camera(position: [f64; 3], look_at: [f64; 3], pixels: u32, fov: Option<f64>) -> Self {
        let [px, py, pz] = position;
        let [lx, ly, lz] = look_at;
        let mut text = format!("[camera]\nposition = [{px:?}, {py:?}, {pz:?}]\nlook_at = [{lx:?}, {ly:?}, {lz:?}]\n");
        if let Some(fov) = fov {
            text += &format!("fov = {fov:?}\n");
        }
        text += &format!("resolution = [{pixels}, {pixels}]\n");
        Self { text }
    }

    /// A diffuse quad of half-side `scale` in the plane z = 0 moved by
    /// `translate`, of grey `reflectance`, with its own material `name`.
    pub fn diffuse_floor(self, name: &str, reflectance: f64, scale: f64, translate: [f64; 3]) -> Self {
        let mut text = format!(
            "[materials.{name}]\ntype = \"diffuse\"\nreflectance = {reflectance:?}\n[[shapes]]\ntype = \"quad\"\nmaterial = \"{name}\"\nscale = {scale:?}\n"
        );
        if translate != [0.0; 3] {
            let [x, y, z] = translate;
            text += &format!("translate = [{x:?}, {y:?}, {z:?}]\n");
        }
        self.with(&text)
    }

    /// A point light of the given intensity.
    pub fn point_light(self, position: [f64; 3], intensity: f64) -> Self {
        let [x, y, z] = position;
        self.light(&format!("type = \"point\"\nposition = [{x:?}, {y:?}, {z:?}]\nintensity = {intensity:?}\n"))
    }

    /// A light of any kind, given by the body of its `[[lights]]` table.
    pub fn light(self, body: &str) -> Self {
        self.with(&format!("[[lights]]\n{body}"))
    }

    /// More tables (materials, shapes), appended as they are.
    pub fn with(mut self, toml: &str) -> Self {
        self.text += toml;
        if !self.text.ends_with('\n') {
            self.text.push('\n');
        }
        self
    }

    /// The scene file's text.
    pub fn toml(&self) -> &str {
        &self.text
    }

    /// The scene, loaded.
    pub fn build(&self) -> Scene {
        scene(&self.text)
    }
}

/// Per block of `b` x `b` pixels, the mean over `renders` independent renders (seeds `seed`, `seed + 1`, ...) of
/// the block's mean radiance, and the standard error of that mean from the spread of the renders: sound for
/// integrators whose pixels are correlated within a render (bdpt's light tracing splats a light path onto many
/// pixels), since the renders are independent.
pub fn block_means_over_renders(
    scene: &Scene,
    integrator: Integrator,
    renders: u64,
    passes: u64,
    seed: u64,
    b: u32,
) -> Vec<(f64, f64)> {
    let (bw, bh) = (scene.camera.width / b, scene.camera.height / b);
    let mut per_render: Vec<Vec<f64>> = Vec::new();
    for k in 0..renders {
        let options = RenderOptions { integrator, passes: Some(passes), seed: seed + k, ..Default::default() };
        let img = render(scene, &options, &mut Silent, &AtomicBool::new(false)).expect("render").image;
        let mut blocks = Vec::new();
        for by in 0..bh {
            for bx in 0..bw {
                blocks.push(
                    region_stats(&img, bx * b, by * b, (bx + 1) * b, (by + 1) * b, |_, _, p| p.average() as f64).0,
                );
            }
        }
        per_render.push(blocks);
    }
    let k = renders as f64;
    (0..(bw * bh) as usize)
        .map(|i| {
            let mean = per_render.iter().map(|r| r[i]).sum::<f64>() / k;
            let var = per_render.iter().map(|r| (r[i] - mean).powi(2)).sum::<f64>() / (k - 1.0).max(1.0);
            (mean, (var / k).sqrt())
        })
        .collect()
}
