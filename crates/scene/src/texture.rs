//! Textures: images decoded once and shared, glTF's samplers and texture
//! transforms, and what each material's textures change at a hit.
//!
//! Conventions, those of glTF for every format: texture coordinate (0, 0) is
//! the top-left corner of the image's first (top) row and (1, 1) the
//! bottom-right corner of its last; texel centres sit at half-integers
//! (`x = u W - 0.5`). OBJ's `vt` counts v from the bottom and is flipped on
//! load. Colour textures (base colour, emission) hold sRGB-encoded values and
//! are decoded to linear RGB before filtering; data textures (metallic and
//! roughness, normals, transmission) and alpha are linear.
//!
//! Filtering follows the sampler's `magFilter`: NEAREST returns the texel
//! under the point, LINEAR blends the four around it. Caustic keeps no mip
//! levels: every pass jitters each pixel's samples over the pixel, so the
//! progressive image converges to the texture's average over the pixel's
//! footprint, the value a mip level only approximates, and `minFilter` is
//! not needed for that. A texture seen from far away is noisier in the
//! first passes than with mips, and equally sharp when converged.
//!
//! Texels are stored as 8 bits per channel (RGBA, 4 bytes a texel); a
//! 16-bit image is rounded to 8 bits on load.

use caustic_materials::{Material, MaterialKind};
use caustic_math::{Rgb, Vec2, Vec3};

/// Sentinel for "no texture".
pub const NO_TEXTURE: u32 = u32::MAX;

/// How texture coordinates outside [0, 1] map into the image.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Wrap {
    #[default]
    Repeat,
    ClampToEdge,
    MirroredRepeat,
}

/// How a lookup between texel centres is answered.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Filter {
    Nearest,
    #[default]
    Linear,
}

/// A glTF sampler: wrap modes along u and v and the filter (see the module
/// documentation for why the minification filter is not used).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TextureSampler {
    pub wrap_u: Wrap,
    pub wrap_v: Wrap,
    pub filter: Filter,
}

/// A decoded image: RGBA texels, row by row from the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Where it came from (a file, or an image of a glTF file), for messages.
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub texels: Vec<[u8; 4]>,
    /// How many times the image was halved to fit the texture memory budget.
    pub reduced: u32,
}

impl Image {
    /// Bytes its texels take.
    pub fn bytes(&self) -> usize {
        self.texels.len() * 4
    }

    /// The image halved in both directions (each texel the average of up to
    /// four), for a scene whose textures exceed the memory budget.
    pub fn halved(&self) -> Image {
        let (w, h) = (self.width.div_ceil(2).max(1), self.height.div_ceil(2).max(1));
        let mut texels = Vec::with_capacity((w * h) as usize);
        for y in 0..h {
            for x in 0..w {
                let mut sum = [0u32; 4];
                let mut n = 0;
                for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let (sx, sy) = (2 * x + dx, 2 * y + dy);
                    if sx < self.width && sy < self.height {
                        let t = self.texels[(sy * self.width + sx) as usize];
                        for c in 0..4 {
                            sum[c] += t[c] as u32;
                        }
                        n += 1;
                    }
                }
                texels.push(sum.map(|s| ((s + n / 2) / n) as u8));
            }
        }
        Image { name: self.name.clone(), width: w, height: h, texels, reduced: self.reduced + 1 }
    }

    /// Texel `i` and the one after it along u (`along_u`) or v, both wrapped into the image.
    #[inline]
    fn neighbours(&self, i: i64, along_u: bool, mode: Wrap) -> (usize, usize) {
        let n = if along_u { self.width } else { self.height } as i64;
        let a = wrap(i, n, mode);
        let b = match mode {
            Wrap::Repeat => {
                if a + 1 == n {
                    0
                } else {
                    a + 1
                }
            }
            _ => wrap(i + 1, n, mode),
        };
        (a as usize, b as usize)
    }

    #[inline]
    fn texel(&self, x: i64, y: i64, sampler: &TextureSampler) -> [u8; 4] {
        let x = wrap(x, self.width as i64, sampler.wrap_u);
        let y = wrap(y, self.height as i64, sampler.wrap_v);
        self.texels[(y * self.width as i64 + x) as usize]
    }
}

/// The largest image decoded, in bytes of RGBA8 texels; a file claiming
/// more is refused before decoding, instead of exhausting memory.
pub const MAX_IMAGE_BYTES: u64 = 4 << 30;

/// Decodes a PNG or JPEG image (the format is read from its first bytes)
/// to 8-bit RGBA; `name` names it in messages.
pub fn decode_image(bytes: &[u8], name: &str) -> Result<Image, String> {
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| format!("{name}: cannot read the image: {e}"))?;
    let Some(format) = reader.format() else {
        return Err(format!("{name}: not a PNG or JPEG image (unrecognised first bytes)"));
    };
    if !matches!(format, image::ImageFormat::Png | image::ImageFormat::Jpeg) {
        return Err(format!("{name}: a {format:?} image; Caustic reads PNG and JPEG textures"));
    }
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(2 * MAX_IMAGE_BYTES);
    reader.limits(limits);
    let (w, h) = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .ok()
        .and_then(|r| r.into_dimensions().ok())
        .ok_or_else(|| format!("{name}: cannot read the image's size"))?;
    if w as u64 * h as u64 * 4 > MAX_IMAGE_BYTES || w == 0 || h == 0 {
        return Err(format!(
            "{name}: a {w}x{h} image would take {:.1} GB decoded; Caustic decodes images of at most {} GB",
            w as f64 * h as f64 * 4e-9,
            MAX_IMAGE_BYTES >> 30
        ));
    }
    let decoded = reader.decode().map_err(|e| format!("{name}: cannot decode the image: {e}"))?;
    let rgba = decoded.to_rgba8();
    let texels = rgba.pixels().map(|p| p.0).collect();
    Ok(Image { name: name.to_string(), width: w, height: h, texels, reduced: 0 })
}

/// Reads and decodes an image file.
pub fn load_image_file(path: &std::path::Path) -> Result<Image, String> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| format!("{name}: cannot read the texture: {e}"))?;
    decode_image(&bytes, &name)
}

#[inline]
fn wrap(i: i64, n: i64, mode: Wrap) -> i64 {
    match mode {
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::ClampToEdge => i.clamp(0, n - 1),
        Wrap::MirroredRepeat => {
            let m = i.rem_euclid(2 * n);
            if m >= n {
                2 * n - 1 - m
            } else {
                m
            }
        }
    }
}

/// One use of an image: which image, how it is sampled, which texture
/// coordinate set it reads, and `KHR_texture_transform`'s affine map of the
/// coordinates, `uv' = [a b; c d] uv + (e, f)`, stored as `[a, b, c, d, e, f]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureRef {
    pub image: u32,
    pub sampler: TextureSampler,
    pub tex_coord: u8,
    pub transform: [f32; 6],
}

impl TextureRef {
    /// The identity transform.
    pub const IDENTITY: [f32; 6] = [1.0, 0.0, 0.0, 1.0, 0.0, 0.0];

    /// A reference to `image` through set 0 with the default sampler.
    pub fn new(image: u32) -> Self {
        TextureRef { image, sampler: TextureSampler::default(), tex_coord: 0, transform: Self::IDENTITY }
    }

    /// `KHR_texture_transform`'s matrix: translation x rotation x scale,
    /// with the rotation `[cos sin; -sin cos]` the extension specifies.
    pub fn transform_from(offset: [f32; 2], rotation: f32, scale: [f32; 2]) -> [f32; 6] {
        let (s, c) = rotation.sin_cos();
        [c * scale[0], s * scale[1], -s * scale[0], c * scale[1], offset[0], offset[1]]
    }

    /// The coordinates this reference looks up at a hit with sets `uv`.
    #[inline]
    pub fn coords(&self, uv: [Vec2; 2]) -> Vec2 {
        let p = uv[(self.tex_coord as usize).min(1)];
        let [a, b, c, d, e, f] = self.transform;
        Vec2::new(a * p.x + b * p.y + e, c * p.x + d * p.y + f)
    }
}

/// glTF's alpha modes. `Blend` is rendered as stochastic coverage: a ray
/// passes a surface of alpha `a` with probability `1 - a`, decided by a hash
/// of the ray and the triangle so that every query of one ray agrees.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum AlphaMode {
    #[default]
    Opaque,
    Mask {
        cutoff: f32,
    },
    Blend,
}

/// A glTF material's metallic-roughness parameters, kept so that textures
/// can change the scattering model per texel by the same rules the loader
/// applies to the factors ([`Pbr::kind`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pbr {
    pub base: Rgb,
    pub metallic: f32,
    pub roughness: f32,
    pub transmission: f32,
    pub ior: f32,
    pub cauchy_b: f32,
}

impl Pbr {
    /// The model for these parameters, glTF's mapping onto Caustic's: any
    /// transmission is glass tinted by the base colour (smooth at roughness
    /// 0, GGX otherwise); else metallic of at least 0.5 is a metal of
    /// reflectance `base` at normal incidence (a mirror at roughness 0);
    /// else Lambertian. A transmission texture decides per texel, glass
    /// where the factor times its red channel is at least 0.5.
    pub fn kind(&self) -> MaterialKind {
        let (base, roughness) = (self.base, self.roughness);
        if self.transmission > 0.0 {
            if roughness == 0.0 {
                MaterialKind::Dielectric { ior: self.ior, tint: base, cauchy_b: self.cauchy_b }
            } else {
                MaterialKind::RoughDielectric { ior: self.ior, tint: base, roughness, cauchy_b: self.cauchy_b }
            }
        } else if self.metallic >= 0.5 {
            if roughness == 0.0 {
                MaterialKind::Mirror { reflectance: base }
            } else {
                // glTF gives a metal's colour at normal incidence; the conductor
                // Fresnel of the index fitted to it (edge tint = base colour)
                // reflects exactly that and whitens towards grazing angles.
                let (eta, k) = caustic_materials::fresnel::conductor_from_tint(base, base);
                MaterialKind::Conductor { eta, k, roughness }
            }
        } else {
            MaterialKind::Diffuse { reflectance: base }
        }
    }
}

/// The textures of one material. With `pbr` (glTF), the base colour,
/// metallic-roughness and transmission textures scale the factors and the
/// model is chosen again from the result; without it (TOML, MTL), the base
/// colour texture multiplies the reflectance of a diffuse surface or a
/// mirror and the tint of glass.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MaterialTextures {
    pub base_color: Option<TextureRef>,
    pub metallic_roughness: Option<TextureRef>,
    pub emissive: Option<TextureRef>,
    pub normal: Option<TextureRef>,
    /// glTF's `normalTexture.scale`: the tangent-space x and y of the normal are multiplied by it.
    pub normal_scale: f32,
    pub transmission: Option<TextureRef>,
    pub alpha: AlphaMode,
    /// The base colour factor's alpha, times the base colour texture's.
    pub alpha_factor: f32,
    pub pbr: Option<Pbr>,
}

impl MaterialTextures {
    /// True when nothing of the material's BSDF or emission changes with position (only its normal or alpha may).
    fn is_constant(&self) -> bool {
        self.base_color.is_none()
            && self.metallic_roughness.is_none()
            && self.emissive.is_none()
            && self.transmission.is_none()
    }
}

/// Every image of a scene and the textures of each material, indexed by
/// material id (materials past the end, such as the interfaces that
/// `coincident.rs` adds, have none).
#[derive(Clone, Debug)]
pub struct Textures {
    pub images: Vec<Image>,
    pub materials: Vec<Option<MaterialTextures>>,
    srgb: Box<[f32; 256]>,
}

impl Default for Textures {
    fn default() -> Self {
        Textures::new(Vec::new(), Vec::new())
    }
}

/// The sRGB transfer function, decoded.
pub(crate) fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

impl Textures {
    pub fn new(images: Vec<Image>, materials: Vec<Option<MaterialTextures>>) -> Self {
        let mut srgb = Box::new([0.0f32; 256]);
        for (i, v) in srgb.iter_mut().enumerate() {
            *v = srgb_to_linear(i as f32 / 255.0);
        }
        Textures { images, materials, srgb }
    }

    /// Bytes of decoded texels.
    pub fn bytes(&self) -> usize {
        self.images.iter().map(Image::bytes).sum()
    }

    /// The textures of material `m`, if it has any.
    #[inline]
    pub fn of(&self, m: u32) -> Option<&MaterialTextures> {
        self.materials.get(m as usize).and_then(Option::as_ref)
    }

    /// The filtered RGBA value of `t` at the hit's coordinate sets `uv`, its RGB decoded from sRGB when `srgb`.
    #[inline]
    pub fn lookup(&self, t: &TextureRef, uv: [Vec2; 2], srgb: bool) -> [f32; 4] {
        let image = &self.images[t.image as usize];
        let st = t.coords(uv);
        // Coordinates that are not finite (from a degenerate file) read texel 0.
        let st = if st.is_finite() { st } else { Vec2::ZERO };
        let decode = |texel: [u8; 4]| -> [f32; 4] {
            let c = |v: u8| if srgb { self.srgb[v as usize] } else { v as f32 / 255.0 };
            [c(texel[0]), c(texel[1]), c(texel[2]), texel[3] as f32 / 255.0]
        };
        // Texel coordinates, clamped so that the conversion to integers cannot overflow.
        let x = (st.x as f64 * image.width as f64).clamp(-1e15, 1e15);
        let y = (st.y as f64 * image.height as f64).clamp(-1e15, 1e15);
        match t.sampler.filter {
            Filter::Nearest => decode(image.texel(x.floor() as i64, y.floor() as i64, &t.sampler)),
            Filter::Linear => {
                let (x, y) = (x - 0.5, y - 0.5);
                let (x0, y0) = (x.floor(), y.floor());
                let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
                // The two columns and rows, each wrapped once (one remainder per axis for repeat, the neighbour
                // found from it), rather than four wraps per axis.
                let (xs, ys) = (
                    image.neighbours(x0 as i64, true, t.sampler.wrap_u),
                    image.neighbours(y0 as i64, false, t.sampler.wrap_v),
                );
                let w = image.width as usize;
                let at = |xi: usize, yi: usize| decode(image.texels[yi * w + xi]);
                let (t00, t10, t01, t11) = (at(xs.0, ys.0), at(xs.1, ys.0), at(xs.0, ys.1), at(xs.1, ys.1));
                std::array::from_fn(|c| {
                    let top = t00[c] + (t10[c] - t00[c]) * fx;
                    let bottom = t01[c] + (t11[c] - t01[c]) * fx;
                    top + (bottom - top) * fy
                })
            }
        }
    }

    /// The material at a hit with coordinate sets `uv`: `material` with its textures applied.
    #[inline]
    pub fn apply(&self, material: &Material, t: &MaterialTextures, uv: [Vec2; 2]) -> Material {
        let mut m = *material;
        if t.is_constant() {
            return m;
        }
        let rgb = |tex: &Option<TextureRef>, srgb: bool| {
            tex.as_ref().map(|r| {
                let [r, g, b, _] = self.lookup(r, uv, srgb);
                Rgb::new(r, g, b)
            })
        };
        let base_tex = rgb(&t.base_color, true);
        if let Some(pbr) = t.pbr {
            let mut p = pbr;
            if let Some(c) = base_tex {
                p.base *= c;
            }
            if let Some(r) = &t.metallic_roughness {
                let [_, g, b, _] = self.lookup(r, uv, false);
                p.roughness *= g;
                p.metallic *= b;
            }
            if let Some(r) = &t.transmission {
                let t = p.transmission * self.lookup(r, uv, false)[0];
                p.transmission = if t >= 0.5 { 1.0 } else { 0.0 };
            }
            m.kind = p.kind();
        } else if let Some(c) = base_tex {
            m.kind = match m.kind {
                MaterialKind::Diffuse { reflectance } => MaterialKind::Diffuse { reflectance: reflectance * c },
                MaterialKind::Mirror { reflectance } => MaterialKind::Mirror { reflectance: reflectance * c },
                MaterialKind::Dielectric { ior, tint, cauchy_b } => {
                    MaterialKind::Dielectric { ior, tint: tint * c, cauchy_b }
                }
                MaterialKind::RoughDielectric { ior, tint, roughness, cauchy_b } => {
                    MaterialKind::RoughDielectric { ior, tint: tint * c, roughness, cauchy_b }
                }
                other => other,
            };
        }
        if let Some(e) = rgb(&t.emissive, true) {
            m.emission *= e;
        }
        m
    }

    /// The coverage of a surface with textures `t` at `uv`: alpha, the factor times the base colour texture's.
    #[inline]
    pub fn alpha(&self, t: &MaterialTextures, uv: [Vec2; 2]) -> f32 {
        match &t.base_color {
            Some(r) => t.alpha_factor * self.lookup(r, uv, true)[3],
            None => t.alpha_factor,
        }
    }

    /// The shading normal a normal map gives: the texel, decoded from [0, 1]
    /// to [-1, 1] with x and y scaled by `normal_scale`, in the frame of the
    /// tangent `tangent` (with the bitangent's sign in `w`) around `ns`.
    /// `None` when the tangent frame is degenerate.
    #[inline]
    pub fn mapped_normal(
        &self,
        t: &MaterialTextures,
        uv: [Vec2; 2],
        ns: Vec3,
        tangent: caustic_math::Vec4,
    ) -> Option<Vec3> {
        let r = t.normal.as_ref()?;
        let [x, y, z, _] = self.lookup(r, uv, false);
        let local = Vec3::new((2.0 * x - 1.0) * t.normal_scale, (2.0 * y - 1.0) * t.normal_scale, 2.0 * z - 1.0);
        // Gram-Schmidt: the interpolated tangent made perpendicular to the interpolated normal.
        let tan = (tangent.truncate() - ns * ns.dot(tangent.truncate())).try_normalize()?;
        let sign = if tangent.w < 0.0 { -1.0 } else { 1.0 };
        let bitangent = ns.cross(tan) * sign;
        (tan * local.x + bitangent * local.y + ns * local.z).try_normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2 x 2 image: red, green on the top row, blue, white below, opaque
    /// except the white texel (alpha 0).
    fn quad_image() -> Image {
        Image {
            name: "test".into(),
            width: 2,
            height: 2,
            texels: vec![[255, 0, 0, 255], [0, 255, 0, 255], [0, 0, 255, 255], [255, 255, 255, 0]],
            reduced: 0,
        }
    }

    fn at(textures: &Textures, r: &TextureRef, u: f32, v: f32) -> [f32; 4] {
        textures.lookup(r, [Vec2::new(u, v), Vec2::new(1.0 - u, 1.0 - v)], false)
    }

    #[test]
    fn lookups_at_known_coordinates() {
        let textures = Textures::new(vec![quad_image()], vec![]);
        let mut r = TextureRef::new(0);
        r.sampler.filter = Filter::Nearest;
        // (0, 0) is the top-left texel, v grows downwards.
        assert_eq!(at(&textures, &r, 0.25, 0.25), [1.0, 0.0, 0.0, 1.0]);
        assert_eq!(at(&textures, &r, 0.75, 0.25), [0.0, 1.0, 0.0, 1.0]);
        assert_eq!(at(&textures, &r, 0.25, 0.75), [0.0, 0.0, 1.0, 1.0]);
        assert_eq!(at(&textures, &r, 0.75, 0.75), [1.0, 1.0, 1.0, 0.0]);
        // Repeat, clamp and mirror outside [0, 1].
        assert_eq!(at(&textures, &r, 1.25, 0.25), [1.0, 0.0, 0.0, 1.0]);
        r.sampler.wrap_u = Wrap::ClampToEdge;
        assert_eq!(at(&textures, &r, 1.25, 0.25), [0.0, 1.0, 0.0, 1.0]);
        assert_eq!(at(&textures, &r, -3.0, 0.25), [1.0, 0.0, 0.0, 1.0]);
        r.sampler.wrap_u = Wrap::MirroredRepeat;
        assert_eq!(at(&textures, &r, 1.25, 0.25), [0.0, 1.0, 0.0, 1.0]);
        assert_eq!(at(&textures, &r, 1.75, 0.25), [1.0, 0.0, 0.0, 1.0]);
        // Set 1 reads the other coordinates.
        r.tex_coord = 1;
        assert_eq!(at(&textures, &r, 0.25, 0.25), [1.0, 1.0, 1.0, 0.0]);
    }

    #[test]
    fn bilinear_blends_between_texel_centres() {
        let textures = Textures::new(vec![quad_image()], vec![]);
        let r = TextureRef::new(0);
        // Texel centres return the texel.
        assert_eq!(at(&textures, &r, 0.25, 0.25), [1.0, 0.0, 0.0, 1.0]);
        // Halfway between red and green (clamped rows: the top row only).
        let mut c = r;
        c.sampler.wrap_v = Wrap::ClampToEdge;
        let mid = at(&textures, &c, 0.5, 0.0);
        assert!(mid.iter().zip([0.5, 0.5, 0.0, 1.0]).all(|(a, b)| (a - b).abs() < 1e-6), "{mid:?}");
        // The image's centre is the average of all four.
        let centre = at(&textures, &r, 0.5, 0.5);
        assert!(centre.iter().zip([0.5, 0.5, 0.5, 0.75]).all(|(a, b)| (a - b).abs() < 1e-6), "{centre:?}");
    }

    #[test]
    fn colour_textures_are_decoded_from_srgb() {
        let image = Image { name: "grey".into(), width: 1, height: 1, texels: vec![[188, 188, 188, 128]], reduced: 0 };
        let textures = Textures::new(vec![image], vec![]);
        let r = TextureRef::new(0);
        let v = textures.lookup(&r, [Vec2::splat(0.5); 2], true);
        // sRGB 188 is linear 0.5029; alpha stays linear.
        assert!((v[0] - 0.5029).abs() < 1e-3 && (v[3] - 128.0 / 255.0).abs() < 1e-6, "{v:?}");
    }

    #[test]
    fn texture_transform_follows_the_extension() {
        // Rotating by 90 degrees maps (u, v) to (v, -u); the offset then moves it.
        let m = TextureRef::transform_from([0.5, 1.0], std::f32::consts::FRAC_PI_2, [2.0, 3.0]);
        let r = TextureRef { transform: m, ..TextureRef::new(0) };
        let p = r.coords([Vec2::new(0.1, 0.2), Vec2::ZERO]);
        assert!((p - Vec2::new(0.5 + 3.0 * 0.2, 1.0 - 2.0 * 0.1)).length() < 1e-6, "{p:?}");
    }

    #[test]
    fn halving_averages_texels() {
        let h = quad_image().halved();
        assert_eq!((h.width, h.height, h.reduced), (1, 1, 1));
        assert_eq!(h.texels[0], [128, 128, 128, 191]);
    }

    #[test]
    fn a_normal_map_tilts_the_normal_in_the_tangent_frame() {
        // A texel tilting the normal 45 degrees towards +u.
        let v = (0.5 + 0.5 * std::f32::consts::FRAC_1_SQRT_2) * 255.0;
        let image = Image {
            name: "n".into(),
            width: 1,
            height: 1,
            texels: vec![[v.round() as u8, 128, v.round() as u8, 255]],
            reduced: 0,
        };
        let t = MaterialTextures { normal: Some(TextureRef::new(0)), normal_scale: 1.0, ..Default::default() };
        let textures = Textures::new(vec![image], vec![Some(t)]);
        let n = textures.mapped_normal(&t, [Vec2::ZERO; 2], Vec3::Z, caustic_math::Vec4::new(1.0, 0.0, 0.0, 1.0));
        let n = n.unwrap();
        assert!((n.x - std::f32::consts::FRAC_1_SQRT_2).abs() < 0.01 && n.y.abs() < 0.01, "{n:?}");
    }
}
