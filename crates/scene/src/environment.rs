//! The environment: light arriving from infinitely far away in every
//! direction, from an equirectangular image or a constant colour.
//!
//! Directions are those of the scene, +Y up (glTF's and the native format's
//! convention). The image follows Blender's mapping, so that an HDR world of
//! a Blender scene exported to glTF lights it as it did in Blender: the
//! image's top row is the zenith (+Y), its bottom row the nadir, and its
//! centre column looks along -X, with u growing towards -Z (seen from
//! inside, longitude runs counter-clockwise from above):
//! `u = 0.5 + atan2(-z, -x) / 2 pi`, `v = acos(y) / pi`.
//! A rotation turns the image about +Y, counter-clockwise seen from above.
//!
//! Radiance is piecewise constant over texels (no filtering), which makes
//! the importance sampling exact: texel (i, j) is drawn with probability
//! proportional to its luminance times `sin theta` at its centre (the solid
//! angle it covers), then a point uniformly inside it, so that the density
//! per solid angle is `p_ij W H / (2 pi^2 sin theta)`. A constant
//! environment is sampled uniformly over the sphere.

use caustic_math::{Rgb, Vec2, Vec3, PI};
use caustic_sampling::{warp, Distribution1D};
use std::path::{Path, PathBuf};

/// Where an environment comes from: an image file or a constant radiance, with a strength and a rotation about
/// +Y in degrees (counter-clockwise seen from above).
#[derive(Clone, Debug, PartialEq)]
pub struct EnvironmentSource {
    pub kind: EnvironmentKind,
    pub strength: f32,
    pub rotation_degrees: f32,
}

#[derive(Clone, Debug, PartialEq)]
pub enum EnvironmentKind {
    File(PathBuf),
    Constant(Rgb),
}

impl EnvironmentSource {
    /// Reads the image (EXR, Radiance HDR, or PNG and JPEG, which are sRGB-decoded) or makes the constant.
    pub fn load(&self) -> Result<Environment, String> {
        if !(self.strength.is_finite() && self.strength >= 0.0) {
            return Err(format!("strength {} must be a finite number >= 0", self.strength));
        }
        if !self.rotation_degrees.is_finite() {
            return Err(format!("rotation {} must be a finite number of degrees", self.rotation_degrees));
        }
        match &self.kind {
            EnvironmentKind::Constant(c) => {
                if !(c.is_finite() && c.min_component() >= 0.0) {
                    return Err(format!("radiance {:?} must be finite and non-negative", c.to_array()));
                }
                Ok(Environment::constant(*c * self.strength))
            }
            EnvironmentKind::File(path) => {
                let (w, h, texels) = read_radiance_image(path)?;
                let mut env = Environment::from_image(
                    &path.display().to_string(),
                    w,
                    h,
                    texels,
                    self.strength,
                    self.rotation_degrees.to_radians(),
                )?;
                env.strength = self.strength;
                Ok(env)
            }
        }
    }
}

/// Decoded texels an environment image may have (a 16k x 8k image; 1.6 GB of f32 RGB).
const MAX_ENVIRONMENT_TEXELS: u64 = 1 << 27;

/// The linear RGB texels of an environment image, by its extension: `.exr` (any channel type), `.hdr` (Radiance
/// RGBE), or `.png` and `.jpg` (sRGB-decoded, for low-dynamic-range skies).
fn read_radiance_image(path: &Path) -> Result<(u32, u32, Vec<Rgb>), String> {
    let name = path.display().to_string();
    if !path.is_file() {
        return Err(format!("{name}: no such file"));
    }
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    match ext.as_str() {
        "exr" => {
            use exr::prelude::*;
            let img = read_first_rgba_layer_from_file(
                path,
                |res, _| {
                    let (w, h) = (res.width(), res.height());
                    let n = if (w as u64) * (h as u64) <= MAX_ENVIRONMENT_TEXELS { w * h } else { 0 };
                    (w, h, vec![Rgb::BLACK; n])
                },
                |(w, _, px): &mut (usize, usize, Vec<Rgb>), pos, (r, g, b, _a): (f32, f32, f32, f32)| {
                    if let Some(p) = px.get_mut(pos.y() * *w + pos.x()) {
                        *p = Rgb::new(r, g, b);
                    }
                },
            )
            .map_err(|e| format!("{name}: cannot read the EXR image: {e}"))?;
            let (w, h, texels) = img.layer_data.channel_data.pixels;
            if texels.len() != w * h {
                return Err(format!(
                    "{name}: a {w}x{h} environment is larger than Caustic reads ({MAX_ENVIRONMENT_TEXELS} texels)"
                ));
            }
            Ok((w as u32, h as u32, texels))
        }
        "hdr" | "png" | "jpg" | "jpeg" => {
            let reader = image::ImageReader::open(path)
                .and_then(|r| r.with_guessed_format())
                .map_err(|e| format!("{name}: cannot read the image: {e}"))?;
            let (w, h) = image::ImageReader::open(path)
                .ok()
                .and_then(|r| r.with_guessed_format().ok())
                .and_then(|r| r.into_dimensions().ok())
                .ok_or_else(|| format!("{name}: cannot read the image's size"))?;
            if w as u64 * h as u64 > MAX_ENVIRONMENT_TEXELS {
                return Err(format!(
                    "{name}: a {w}x{h} environment is larger than Caustic reads ({MAX_ENVIRONMENT_TEXELS} texels)"
                ));
            }
            let mut reader = reader;
            let mut limits = image::Limits::default();
            limits.max_alloc = Some(MAX_ENVIRONMENT_TEXELS * 16);
            reader.limits(limits);
            let img = reader.decode().map_err(|e| format!("{name}: cannot decode the image: {e}"))?;
            let texels = if ext == "hdr" {
                img.to_rgb32f().pixels().map(|p| Rgb::new(p.0[0], p.0[1], p.0[2])).collect()
            } else {
                let decode = |v: u8| crate::texture::srgb_to_linear(v as f32 / 255.0);
                img.to_rgb8().pixels().map(|p| Rgb::new(decode(p.0[0]), decode(p.0[1]), decode(p.0[2]))).collect()
            };
            Ok((w, h, texels))
        }
        _ => Err(format!("{name}: unknown environment image format `.{ext}` (expected .exr, .hdr, .png or .jpg)")),
    }
}

/// An environment light's radiance over directions and its sampling tables.
#[derive(Clone, Debug)]
pub struct Environment {
    /// Where it came from (a file, or "constant"), for messages.
    pub name: String,
    pub width: u32,
    pub height: u32,
    /// Radiance per texel (already times the strength), row by row from the top; one texel when constant.
    pub radiance: Vec<Rgb>,
    /// Radians about +Y, counter-clockwise seen from above.
    pub rotation: f32,
    /// The strength the file's values were multiplied by.
    pub strength: f32,
    constant: bool,
    rows: Option<Distribution1D>,
    columns: Vec<Option<Distribution1D>>,
    /// The integral of the radiance over the sphere, per channel, in W m^-2 (radiance times steradians).
    pub integral: Rgb,
}

impl Environment {
    /// A constant radiance from every direction.
    pub fn constant(radiance: Rgb) -> Self {
        Environment {
            name: "constant".into(),
            width: 1,
            height: 1,
            radiance: vec![radiance],
            rotation: 0.0,
            strength: 1.0,
            constant: true,
            rows: None,
            columns: Vec::new(),
            integral: radiance * (4.0 * PI),
        }
    }

    /// An equirectangular image of radiance (`texels` row by row from the top), times `strength`, turned by
    /// `rotation` radians. Non-finite or negative texels are errors, named by position.
    pub fn from_image(
        name: &str,
        width: u32,
        height: u32,
        texels: Vec<Rgb>,
        strength: f32,
        rotation: f32,
    ) -> Result<Self, String> {
        if width == 0 || height == 0 || texels.len() != (width * height) as usize {
            return Err(format!(
                "{name}: an environment image needs texels ({width}x{height}, {} values)",
                texels.len()
            ));
        }
        if let Some(i) = texels.iter().position(|t| !(t.is_finite() && t.min_component() >= 0.0)) {
            let (x, y) = (i as u32 % width, i as u32 / width);
            return Err(format!(
                "{name}: texel ({x}, {y}) is {:?}; radiance must be finite and non-negative",
                texels[i].to_array()
            ));
        }
        let radiance: Vec<Rgb> = texels.into_iter().map(|t| t * strength).collect();
        let mut row_weights = Vec::with_capacity(height as usize);
        let mut columns = Vec::with_capacity(height as usize);
        let mut integral = Rgb::BLACK;
        let texel_solid_angle = 2.0 * PI / width as f32 * (PI / height as f32);
        for j in 0..height {
            let sin = (PI * (j as f32 + 0.5) / height as f32).sin();
            let row = &radiance[(j * width) as usize..((j + 1) * width) as usize];
            let d = Distribution1D::new(row.iter().map(|t| t.luminance() as f64 * sin as f64));
            row_weights.push(d.as_ref().map_or(0.0, |d| d.total()));
            columns.push(d);
            for t in row {
                integral += *t * (texel_solid_angle * sin);
            }
        }
        Ok(Environment {
            name: name.to_string(),
            width,
            height,
            radiance,
            rotation,
            strength,
            constant: false,
            rows: Distribution1D::new(row_weights),
            columns,
            integral,
        })
    }

    /// True for a constant environment.
    pub fn is_constant(&self) -> bool {
        self.constant
    }

    /// The image coordinates of a unit direction.
    #[inline]
    fn uv(&self, d: Vec3) -> Vec2 {
        let (s, c) = self.rotation.sin_cos();
        // Undo the rotation: turn d clockwise about +Y.
        let (x, z) = (c * d.x - s * d.z, s * d.x + c * d.z);
        let u = 0.5 + (-z).atan2(-x) / (2.0 * PI);
        let v = d.y.clamp(-1.0, 1.0).acos() / PI;
        Vec2::new(u.rem_euclid(1.0), v)
    }

    /// The unit direction of image coordinates `(u, v)`, and `sin theta` there.
    #[inline]
    fn direction(&self, uv: Vec2) -> (Vec3, f32) {
        let phi = 2.0 * PI * (uv.x - 0.5);
        let theta = PI * uv.y;
        let (sin_t, cos_t) = theta.sin_cos();
        // The inverse of `uv`: atan2(-z, -x) = phi.
        let (x, z) = (-sin_t * phi.cos(), -sin_t * phi.sin());
        let (s, c) = self.rotation.sin_cos();
        // Turn back counter-clockwise about +Y.
        (Vec3::new(c * x + s * z, cos_t, -s * x + c * z), sin_t)
    }

    #[inline]
    fn texel_index(&self, uv: Vec2) -> usize {
        let i = ((uv.x * self.width as f32) as u32).min(self.width - 1);
        let j = ((uv.y * self.height as f32) as u32).min(self.height - 1);
        (j * self.width + i) as usize
    }

    /// The radiance arriving from direction `d` (a unit vector pointing away from the scene).
    #[inline]
    pub fn radiance(&self, d: Vec3) -> Rgb {
        if self.constant {
            return self.radiance[0];
        }
        self.radiance[self.texel_index(self.uv(d))]
    }

    /// Samples a direction towards the environment: direction, radiance and solid-angle density.
    #[inline]
    pub fn sample(&self, u: Vec2) -> Option<(Vec3, Rgb, f32)> {
        if self.constant {
            let d = warp::uniform_sphere(u);
            return Some((d, self.radiance[0], warp::uniform_sphere_pdf()));
        }
        let rows = self.rows.as_ref()?;
        let (j, p_row, v_in) = rows.sample(u.y);
        let columns = self.columns[j].as_ref()?;
        let (i, p_col, u_in) = columns.sample(u.x);
        let uv = Vec2::new((i as f32 + u_in) / self.width as f32, (j as f32 + v_in) / self.height as f32);
        let (d, sin_t) = self.direction(uv);
        if sin_t <= 0.0 {
            return None;
        }
        let pdf = p_row * p_col * (self.width * self.height) as f32 / (2.0 * PI * PI * sin_t);
        Some((d, self.radiance[j * self.width as usize + i], pdf))
    }

    /// The solid-angle density with which [`Environment::sample`] picks direction `d`.
    #[inline]
    pub fn pdf(&self, d: Vec3) -> f32 {
        if self.constant {
            return warp::uniform_sphere_pdf();
        }
        let (Some(rows), uv) = (self.rows.as_ref(), self.uv(d)) else { return 0.0 };
        // sin theta as the horizontal length, which stays accurate near the poles where 1 - y^2 cancels.
        let sin_t = (d.x * d.x + d.z * d.z).sqrt();
        if sin_t <= 0.0 {
            return 0.0;
        }
        let k = self.texel_index(uv);
        let (i, j) = (k % self.width as usize, k / self.width as usize);
        let Some(columns) = self.columns[j].as_ref() else { return 0.0 };
        rows.pmf(j) * columns.pmf(i) * (self.width * self.height) as f32 / (2.0 * PI * PI * sin_t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small image with a bright spot and a gradient.
    fn test_image(rotation: f32) -> Environment {
        let (w, h) = (16, 8);
        let texels = (0..w * h)
            .map(|k| {
                let (i, j) = (k % w, k / w);
                let spot = if (i, j) == (5, 2) { 40.0 } else { 0.0 };
                Rgb::new(0.1 + i as f32 * 0.05 + spot, 0.2 + j as f32 * 0.1, 0.3)
            })
            .collect();
        Environment::from_image("test", w, h, texels, 1.5, rotation).unwrap()
    }

    #[test]
    fn directions_and_coordinates_are_inverse() {
        let env = test_image(0.7);
        for k in 0..200 {
            let uv = Vec2::new((k % 20) as f32 / 20.0 + 0.013, (k / 20) as f32 / 10.0 + 0.021);
            let (d, _) = env.direction(uv);
            assert!((d.length() - 1.0).abs() < 1e-5);
            let back = env.uv(d);
            assert!((back - uv).length() < 1e-4, "{uv:?} -> {d:?} -> {back:?}");
        }
        // Blender's layout without rotation: the centre looks along -X, the top is +Y, a quarter to the right -Z.
        let env = test_image(0.0);
        assert!((env.direction(Vec2::new(0.5, 0.5)).0 - Vec3::NEG_X).length() < 1e-6);
        assert!((env.direction(Vec2::new(0.75, 0.5)).0 - Vec3::NEG_Z).length() < 1e-6);
        assert!((env.direction(Vec2::new(0.3, 0.0)).0 - Vec3::Y).length() < 1e-6);
        // Rotating by 90 degrees counter-clockwise seen from above turns -X into +Z.
        let env = test_image(std::f32::consts::FRAC_PI_2);
        assert!((env.direction(Vec2::new(0.5, 0.5)).0 - Vec3::Z).length() < 1e-6);
    }

    #[test]
    fn sampling_density_matches_the_pdf_and_integrates_the_radiance() {
        // E[L / pdf] over samples is the integral of L over the sphere; the density the sampler reports is the
        // one `pdf` computes for the same direction.
        let env = test_image(0.3);
        let n = 200_000;
        let mut sum = [0.0f64; 3];
        let mut rng = caustic_sampling::PathRng::new(1, 2, 3);
        use caustic_sampling::Sampler;
        for _ in 0..n {
            let Some((d, l, pdf)) = env.sample(rng.next_2d()) else { continue };
            let q = env.pdf(d);
            assert!((q / pdf - 1.0).abs() < 1e-3, "{pdf} vs {q} at {d:?}");
            assert_eq!(env.radiance(d), l);
            for c in 0..3 {
                sum[c] += (l.to_array()[c] / pdf) as f64 / n as f64;
            }
        }
        for c in 0..3 {
            let want = env.integral.to_array()[c] as f64;
            assert!((sum[c] / want - 1.0).abs() < 0.01, "channel {c}: {} vs {want}", sum[c]);
        }
    }

    #[test]
    fn a_constant_environment_integrates_to_four_pi() {
        let env = Environment::constant(Rgb::splat(2.0));
        assert!((env.integral.r - 8.0 * PI).abs() < 1e-4);
        let (d, l, pdf) = env.sample(Vec2::new(0.3, 0.6)).unwrap();
        assert_eq!((l, pdf), (Rgb::splat(2.0), env.pdf(d)));
    }

    #[test]
    fn bad_texels_are_refused_by_position() {
        let mut t = vec![Rgb::WHITE; 8];
        t[5] = Rgb::new(f32::NAN, 0.0, 0.0);
        let e = Environment::from_image("sky.exr", 4, 2, t, 1.0, 0.0).unwrap_err();
        assert!(e.contains("sky.exr") && e.contains("(1, 1)"), "{e}");
    }
}
