//! Image files: linear float EXR and tone-mapped sRGB PNG.

use crate::Image;
use caustic_math::Rgb;
use std::path::Path;

/// Writes a linear RGB EXR with 32-bit float channels, RLE-compressed in
/// tiles of 64 x 64.
pub fn write_exr(path: &Path, image: &Image) -> Result<(), String> {
    use exr::prelude::*;
    let w = image.width as usize;
    let pixels = SpecificChannels::rgb(|pos: Vec2<usize>| {
        let p = image.pixels[pos.y() * w + pos.x()];
        (p.r, p.g, p.b)
    });
    let layer =
        Layer::new((w, image.height as usize), LayerAttributes::default(), in_order(Encoding::FAST_LOSSLESS), pixels);
    let mut bytes = std::io::Cursor::new(Vec::new());
    exr::image::Image::from_layer(layer).write().to_buffered(&mut bytes).map_err(|e| exr_error(path, e))?;
    write_file_atomically(path, bytes.get_ref())
}

/// Writes the error estimate of an image as one EXR part with twelve 32-bit
/// float channels in four layers, in the image's units, each as `.R`, `.G`
/// and `.B`: `bias` (the estimated bias, signed: estimate minus truth),
/// `stddev` (the estimated standard deviation), `error` (|bias| plus stddev)
/// and `bound` (|bias| plus z times the square root of stddev^2 and the bias
/// estimate's own variance, which the error stays below with probability
/// `confidence`). The header carries `confidence` and `estimatedRelMSE`.
pub fn write_error_exr(
    path: &Path,
    error: &crate::ErrorImage,
    confidence: f64,
    estimated_relmse: f64,
) -> Result<(), String> {
    use exr::prelude::*;
    let layers: [(&str, Vec<Rgb>); 4] = [
        ("bias", error.bias_image()),
        ("stddev", error.stddev()),
        ("error", error.error()),
        ("bound", error.bound(confidence)),
    ];
    let mut channels = Vec::new();
    for (name, pixels) in &layers {
        for (c, suffix) in ["R", "G", "B"].iter().enumerate() {
            let samples: Vec<f32> = pixels.iter().map(|p| p.to_array()[c]).collect();
            channels.push(AnyChannel::new(format!("{name}.{suffix}").as_str(), FlatSamples::F32(samples)));
        }
    }
    // The exr crate keeps custom attributes in hash maps, which write in an order that changes from process to
    // process: one attribute in the image's map and one in the layer's keeps the file the same every run.
    let mut attributes = LayerAttributes::default();
    attributes.other.insert(Text::from("estimatedRelMSE"), AttributeValue::F32(estimated_relmse as f32));
    let layer = Layer::new(
        (error.width as usize, error.height as usize),
        attributes,
        in_order(Encoding::FAST_LOSSLESS),
        AnyChannels::sort(SmallVec::from_vec(channels)),
    );
    let mut bytes = std::io::Cursor::new(Vec::new());
    let mut image = exr::image::Image::from_layer(layer);
    image.attributes.other.insert(Text::from("confidence"), AttributeValue::F32(confidence as f32));
    image.write().to_buffered(&mut bytes).map_err(|e| exr_error(path, e))?;
    write_file_atomically(path, bytes.get_ref())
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
    let encoding = in_order(Encoding { compression: Compression::PIZ, ..Encoding::FAST_LOSSLESS });
    let layer = Layer::new((w, image.height as usize), LayerAttributes::named("rgb"), encoding, pixels);
    let mut bytes = std::io::Cursor::new(Vec::new());
    exr::image::Image::from_layer(layer).write().to_buffered(&mut bytes).map_err(|e| exr_error(path, e))?;
    write_file_atomically(path, bytes.get_ref())
}

/// `encoding` with its chunks written in increasing order, whatever order
/// the parallel compressor finishes them in. With the crate's default
/// (`Unspecified`) order the chunk offset table followed thread timing, so
/// the same pixels gave different files at one and two threads.
fn in_order(encoding: exr::prelude::Encoding) -> exr::prelude::Encoding {
    exr::prelude::Encoding { line_order: exr::prelude::LineOrder::Increasing, ..encoding }
}

fn exr_error(path: &Path, e: exr::error::Error) -> String {
    format!("{}: cannot encode EXR: {e}", path.display())
}

/// Writes `bytes` to `path` so that the file is either absent, as it was, or
/// complete, never half-written: the bytes go to a temporary file in the same
/// directory, which is flushed to disk and then renamed over `path`.
pub fn write_file_atomically(path: &Path, bytes: &[u8]) -> Result<(), String> {
    use std::io::Write;
    let fail = |what: &str, e: std::io::Error| format!("{}: cannot {what}: {e}", path.display());
    if path.is_dir() {
        return Err(format!("{}: is a directory, not a file name", path.display()));
    }
    let tmp = temporary_name(path);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp).map_err(|e| fail("create the file", e))?;
        f.write_all(bytes).map_err(|e| fail("write the file", e))?;
        f.sync_all().map_err(|e| fail("flush the file to disk", e))?;
        std::fs::rename(&tmp, path).map_err(|e| fail("move the finished file into place", e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// The temporary file `write_file_atomically` writes first: hidden, beside
/// `path`, and unique to this process.
fn temporary_name(path: &Path) -> std::path::PathBuf {
    let name = path.file_name().map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Checks, before a render starts, that `path` can be written: it is not a
/// directory and a file can be created in its directory. The probe is the
/// temporary file the writer would use, removed at once.
pub fn check_writable(path: &Path) -> Result<(), String> {
    if path.is_dir() {
        return Err(format!("{}: is a directory, not a file name", path.display()));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(format!("{}: the directory {} does not exist", path.display(), dir.display()));
    }
    let tmp = temporary_name(path);
    match std::fs::OpenOptions::new().write(true).create_new(true).open(&tmp) {
        Ok(_) => {
            let _ = std::fs::remove_file(&tmp);
            Ok(())
        }
        Err(e) => Err(format!("{}: cannot be written: {e}", path.display())),
    }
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
    let mut png = std::io::Cursor::new(Vec::new());
    image::write_buffer_with_format(
        &mut png,
        &buf,
        image.width,
        image.height,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .map_err(|e| format!("{}: cannot encode PNG: {e}", path.display()))?;
    write_file_atomically(path, png.get_ref())
}

/// Writes the image to every path, each in the format its extension names, the files encoded and flushed at the
/// same time; the error is that of the first path in order that failed.
pub fn write_images(paths: &[std::path::PathBuf], image: &Image, exposure: f32) -> Result<(), String> {
    use rayon::prelude::*;
    let results: Vec<Result<(), String>> = paths.par_iter().map(|p| write_image(p, image, exposure)).collect();
    results.into_iter().collect()
}

/// Writes the image in the format its extension names (`.exr` or `.png`).
pub fn write_image(path: &Path, image: &Image, exposure: f32) -> Result<(), String> {
    match path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).as_deref() {
        Some("exr") => write_exr(path, image),
        Some("png") => write_png(path, image, exposure),
        _ => Err(format!("{}: unknown image format (use .exr or .png)", path.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_output_is_written_and_the_first_failure_in_order_is_reported() {
        let dir = std::env::temp_dir().join(format!("caustic-output-tests-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let image = Image { width: 3, height: 2, pixels: vec![Rgb::new(0.5, 0.25, 1.0); 6] };
        let good = [dir.join("a.exr"), dir.join("a.png")];
        write_images(&good, &image, 1.0).unwrap();
        for p in &good {
            assert!(std::fs::metadata(p).unwrap().len() > 0, "{}", p.display());
        }
        // The unknown format fails at once, the missing folder only when its file is created; the error is still
        // the one of the earlier path.
        let bad = [dir.join("b.exr"), dir.join("missing").join("b.png"), dir.join("b.tiff")];
        let e = write_images(&bad, &image, 1.0).unwrap_err();
        assert!(e.contains("missing") && e.contains("b.png"), "{e}");
        assert!(dir.join("b.exr").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
