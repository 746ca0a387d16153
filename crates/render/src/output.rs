//! Image files: linear float EXR and tone-mapped sRGB PNG.

use crate::Image;
use caustic_math::Rgb;
use std::path::Path;

/// Writes a linear RGB EXR with 32-bit float channels.
pub fn write_exr(path: &Path, image: &Image) -> Result<(), String> {
    let w = image.width as usize;
    exr::prelude::write_rgb_file(path, w, image.height as usize, |x, y| {
        let p = image.pixels[y * w + x];
        (p.r, p.g, p.b)
    })
    .map_err(|e| format!("{}: cannot write EXR: {e}", path.display()))
}

/// Writes a linear RGB EXR with 16-bit half-float channels, compressed
/// (for references kept in the repository).
pub fn write_exr_half(path: &Path, image: &Image) -> Result<(), String> {
    use exr::prelude::*;
    let w = image.width as usize;
    let pixels = SpecificChannels::rgb(|pos: Vec2<usize>| {
        let p = image.pixels[pos.y() * w + pos.x()];
        (f16::from_f32(p.r), f16::from_f32(p.g), f16::from_f32(p.b))
    });
    let layer = Layer::new(
        (w, image.height as usize),
        LayerAttributes::named("rgb"),
        Encoding { compression: Compression::PIZ, ..Encoding::FAST_LOSSLESS },
        pixels,
    );
    exr::image::Image::from_layer(layer)
        .write()
        .to_file(path)
        .map_err(|e| format!("{}: cannot write EXR: {e}", path.display()))
}

/// Reads the RGB channels of an EXR file (any channel type).
pub fn read_exr(path: &Path) -> Result<Image, String> {
    use exr::prelude::*;
    let img = read_first_rgba_layer_from_file(
        path,
        |res, _| {
            let (w, h) = (res.width(), res.height());
            (w, h, vec![Rgb::BLACK; w * h])
        },
        |(w, _, px): &mut (usize, usize, Vec<Rgb>), pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            px[pos.y() * *w + pos.x()] = Rgb::new(r, g, b);
        },
    )
    .map_err(|e| format!("{}: cannot read EXR: {e}", path.display()))?;
    let (w, h, pixels) = img.layer_data.channel_data.pixels;
    Ok(crate::Image { width: w as u32, height: h as u32, pixels })
}

/// The sRGB transfer function of a linear value in `[0, 1]`, shared by the
/// PNG writer and every tool that shows an image, so that all encode alike.
#[inline]
pub fn srgb_encode(v: f32) -> f32 {
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// Writes an 8-bit sRGB PNG: linear values times `exposure` (a factor of
/// 2^stops), clamped to `[0, 1]`, then sRGB-encoded. Non-finite pixels
/// are written black.
pub fn write_png(path: &Path, image: &Image, exposure: f32) -> Result<(), String> {
    let mut buf = Vec::with_capacity(image.pixels.len() * 3);
    for p in &image.pixels {
        for c in [p.r, p.g, p.b] {
            let v = if c.is_finite() { (c * exposure).clamp(0.0, 1.0) } else { 0.0 };
            buf.push((srgb_encode(v) * 255.0 + 0.5) as u8);
        }
    }
    image::save_buffer(path, &buf, image.width, image.height, image::ExtendedColorType::Rgb8)
        .map_err(|e| format!("{}: cannot write PNG: {e}", path.display()))
}

/// Writes the image in the format its extension names (`.exr` or `.png`).
pub fn write_image(path: &Path, image: &Image, exposure: f32) -> Result<(), String> {
    match path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref() {
        Some("exr") => write_exr(path, image),
        Some("png") => write_png(path, image, exposure),
        _ => Err(format!("{}: unknown image format (use .exr or .png)", path.display())),
    }
}
