//! The native scene format: a TOML file with a camera, named materials,
//! shapes (procedural or mesh files) and lights. `docs/scene-format.md`
//! documents every key.

use crate::texture::{load_image_file, AlphaMode, Filter, MaterialTextures, TextureRef, Wrap};
use crate::{
    Camera, EnvironmentKind, EnvironmentSource, Light, LoadOptions, Scene, SceneBuilder, SceneError, DEFAULT_RESOLUTION,
};
use caustic_geometry::{procedural, Mesh};
use caustic_materials::{Material, MaterialKind};
use caustic_math::{Mat4, Quat, Rgb, Vec3};
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// A colour given as one number (grey) or three.
#[derive(Deserialize, Clone, Copy, Debug)]
#[serde(untagged, expecting = "a colour: one number or [r, g, b]")]
enum Color {
    Grey(f32),
    Rgb([f32; 3]),
}

impl Color {
    fn rgb(self) -> Rgb {
        match self {
            Color::Grey(v) => Rgb::splat(v),
            Color::Rgb(c) => Rgb::from_array(c),
        }
    }
}

/// A scale given as one number (uniform) or three.
#[derive(Deserialize, Clone, Copy, Debug)]
#[serde(untagged, expecting = "a scale: one number or [x, y, z]")]
enum Scale {
    Uniform(f32),
    PerAxis([f32; 3]),
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct File {
    camera: Option<CameraDesc>,
    #[serde(default)]
    materials: BTreeMap<String, MaterialDesc>,
    #[serde(default)]
    textures: BTreeMap<String, TextureDesc>,
    #[serde(default)]
    shapes: Vec<ShapeDesc>,
    #[serde(default)]
    lights: Vec<LightDesc>,
    environment: Option<EnvironmentDesc>,
}

/// `[environment]`: an equirectangular image or a constant radiance arriving from every direction.
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct EnvironmentDesc {
    file: Option<String>,
    radiance: Option<Color>,
    #[serde(default = "default_strength")]
    strength: f32,
    #[serde(default)]
    rotation: f32,
}

fn default_strength() -> f32 {
    1.0
}

impl EnvironmentDesc {
    fn source(&self, dir: &Path) -> Result<EnvironmentSource, String> {
        let kind = match (&self.file, self.radiance) {
            (Some(f), None) => EnvironmentKind::File(dir.join(f)),
            (None, Some(c)) => EnvironmentKind::Constant(c.rgb()),
            _ => return Err("give either `file` (an .exr, .hdr, .png or .jpg image) or `radiance`".into()),
        };
        Ok(EnvironmentSource { kind, strength: self.strength, rotation_degrees: self.rotation })
    }
}

#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct CameraDesc {
    position: [f32; 3],
    look_at: [f32; 3],
    #[serde(default = "default_up")]
    up: [f32; 3],
    #[serde(default = "default_fov")]
    fov: f32,
    #[serde(default)]
    aperture: f32,
    focus_distance: Option<f32>,
    resolution: Option<[u32; 2]>,
}

/// An image and how it is sampled; materials name it in their `texture`,
/// `emission_texture` and `normal_texture` keys (which also take a file name
/// directly, for the defaults).
#[derive(Deserialize, Debug)]
#[serde(deny_unknown_fields)]
struct TextureDesc {
    file: String,
    /// "linear" (the default) or "nearest".
    filter: Option<String>,
    /// "repeat" (the default), "clamp" or "mirror"; one for both directions or [u, v].
    wrap: Option<WrapDesc>,
    scale: Option<[f32; 2]>,
    offset: Option<[f32; 2]>,
    /// Degrees, counter-clockwise, as glTF's KHR_texture_transform (in radians there).
    rotation: Option<f32>,
    /// The texture coordinate set, 0 or 1.
    uv: Option<u32>,
}

#[derive(Deserialize, Clone, Debug)]
#[serde(untagged, expecting = "a wrap mode (\"repeat\", \"clamp\" or \"mirror\") or two of them")]
enum WrapDesc {
    Both(String),
    PerAxis([String; 2]),
}

/// The texture keys of a material.
#[derive(Default)]
struct Maps<'a> {
    color: Option<&'a str>,
    emission: Option<&'a str>,
    normal: Option<&'a str>,
    normal_scale: Option<f32>,
    alpha_cutoff: Option<f32>,
}

fn default_up() -> [f32; 3] {
    [0.0, 1.0, 0.0]
}

fn default_fov() -> f32 {
    40.0
}

fn default_true() -> bool {
    true
}

fn default_ior() -> f32 {
    1.5
}

#[derive(Deserialize, Debug)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
enum MaterialDesc {
    Diffuse {
        reflectance: Color,
        emission: Option<Color>,
        #[serde(default = "default_true")]
        two_sided: bool,
        texture: Option<String>,
        emission_texture: Option<String>,
        normal_texture: Option<String>,
        normal_scale: Option<f32>,
        alpha_cutoff: Option<f32>,
    },
    Mirror {
        reflectance: Option<Color>,
        emission: Option<Color>,
        texture: Option<String>,
        emission_texture: Option<String>,
        normal_texture: Option<String>,
        normal_scale: Option<f32>,
    },
    Dielectric {
        #[serde(default = "default_ior")]
        ior: f32,
        tint: Option<Color>,
        /// 0 is the smooth dielectric; anything else the rough one.
        #[serde(default)]
        roughness: f32,
        /// Abbe number V_d; dispersion from `ior` (n_d) and V_d.
        abbe: Option<f32>,
        /// Cauchy coefficient B in square micrometres, instead of `abbe`.
        cauchy_b: Option<f32>,
        /// Beer-Lambert absorption of the volume inside, per unit of scene length and channel.
        absorption: Option<Color>,
        /// The same as glTF says it: the colour light keeps after `attenuation_distance` inside.
        attenuation_color: Option<Color>,
        attenuation_distance: Option<f32>,
        texture: Option<String>,
        normal_texture: Option<String>,
        normal_scale: Option<f32>,
    },
    Conductor {
        roughness: f32,
        eta: Option<Color>,
        k: Option<Color>,
        reflectance: Option<Color>,
        edge_tint: Option<Color>,
        normal_texture: Option<String>,
        normal_scale: Option<f32>,
    },
}

impl MaterialDesc {
    fn maps(&self) -> Maps<'_> {
        fn s(o: &Option<String>) -> Option<&str> {
            o.as_deref()
        }
        match self {
            MaterialDesc::Diffuse { texture, emission_texture, normal_texture, normal_scale, alpha_cutoff, .. } => {
                Maps {
                    color: s(texture),
                    emission: s(emission_texture),
                    normal: s(normal_texture),
                    normal_scale: *normal_scale,
                    alpha_cutoff: *alpha_cutoff,
                }
            }
            MaterialDesc::Mirror { texture, emission_texture, normal_texture, normal_scale, .. } => Maps {
                color: s(texture),
                emission: s(emission_texture),
                normal: s(normal_texture),
                normal_scale: *normal_scale,
                alpha_cutoff: None,
            },
            MaterialDesc::Dielectric { texture, normal_texture, normal_scale, .. } => {
                Maps { color: s(texture), normal: s(normal_texture), normal_scale: *normal_scale, ..Default::default() }
            }
            MaterialDesc::Conductor { normal_texture, normal_scale, .. } => {
                Maps { normal: s(normal_texture), normal_scale: *normal_scale, ..Default::default() }
            }
        }
    }
}

#[derive(Deserialize, Debug, Default)]
#[serde(deny_unknown_fields)]
struct ShapeDesc {
    #[serde(rename = "type")]
    kind: String,
    material: String,
    name: Option<String>,
    segments: Option<u32>,
    file: Option<String>,
    major_radius: Option<f32>,
    minor_radius: Option<f32>,
    caps: Option<bool>,
    #[serde(default)]
    flip_normals: bool,
    translate: Option<[f32; 3]>,
    rotate: Option<[f32; 3]>,
    scale: Option<Scale>,
    matrix: Option<[f32; 16]>,
}

#[derive(Deserialize, Debug)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
enum LightDesc {
    Point {
        position: [f32; 3],
        intensity: Color,
    },
    Spot {
        position: [f32; 3],
        direction: Option<[f32; 3]>,
        look_at: Option<[f32; 3]>,
        intensity: Color,
        #[serde(default)]
        inner_angle: f32,
        #[serde(default = "default_outer")]
        outer_angle: f32,
    },
    Directional {
        direction: [f32; 3],
        irradiance: Color,
    },
    Sphere {
        center: [f32; 3],
        radius: f32,
        radiance: Color,
    },
}

fn default_outer() -> f32 {
    45.0
}

/// Loads a native scene file.
pub fn load(path: &Path, options: &LoadOptions) -> Result<Scene, SceneError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| SceneError::new(path, format!("cannot read the file: {e}")))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    load_str(&text, path, dir, options)
}

/// Loads a native scene from text; `dir` resolves relative mesh paths.
pub fn load_str(text: &str, path: &Path, dir: &Path, options: &LoadOptions) -> Result<Scene, SceneError> {
    let file: File = toml::from_str(text).map_err(|e| SceneError::new(path, describe_toml_error(text, &e)))?;
    let mut b = SceneBuilder::new(path);
    b.set_texture_budget(options.texture_budget());
    let mut images = HashMap::new();
    for (name, desc) in &file.materials {
        let m = material(desc).map_err(|e| SceneError::new(path, format!("material `{name}`: {e}")))?;
        let id = b.add_material(name, m)?;
        let t = material_textures(&desc.maps(), &file.textures, dir, &mut images, &mut b)
            .map_err(|e| SceneError::new(path, format!("material `{name}`: {e}")))?;
        if let Some(t) = t {
            b.set_textures(id, t)?;
        }
    }
    for (i, s) in file.shapes.iter().enumerate() {
        let what = match &s.name {
            Some(n) => format!("shape `{n}`"),
            None => format!("shapes[{i}] (type = \"{}\")", s.kind),
        };
        let Some(mat) = b.material(&s.material) else {
            let known = b.material_names().join(", ");
            return Err(SceneError::new(path, format!("{what}: unknown material `{}` (defined: {known})", s.material)));
        };
        let mesh = shape_mesh(s, dir).map_err(|e| SceneError::new(path, format!("{what}: {e}")))?;
        b.add_mesh(mesh, mat, &what)?;
    }
    for (i, l) in file.lights.iter().enumerate() {
        let what = format!("lights[{i}]");
        add_light(&mut b, l, &what).map_err(|e| match e {
            Ok(msg) => SceneError::new(path, format!("{what}: {msg}")),
            Err(e) => e,
        })?;
    }
    if let Some(c) = &file.camera {
        let (w, h) = c.resolution.map(|r| (r[0], r[1])).unwrap_or(DEFAULT_RESOLUTION);
        let cam = Camera::look_at(c.position.into(), c.look_at.into(), c.up.into(), c.fov.to_radians(), w, h)
            .ok_or_else(|| {
                SceneError::new(path, "camera: `look_at` equals `position`, or `up` is parallel to the view")
            })?;
        let cam = Camera {
            aperture_radius: c.aperture,
            focus_distance: c.focus_distance.unwrap_or(cam.focus_distance),
            ..cam
        };
        b.set_camera(cam)?;
    }
    if let Some(env) = &file.environment {
        let source = env.source(dir).map_err(|e| SceneError::new(path, format!("environment: {e}")))?;
        b.load_environment(&source)?;
    }
    if let Some(e) = &options.environment {
        b.load_environment(e)?;
    }
    // Light units concern glTF punctual lights only; native lights are radiometric.
    b.build(options.accel)
}

/// One line: where in the file the problem is, and what it is.
fn describe_toml_error(text: &str, e: &toml::de::Error) -> String {
    let message = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let before = &text[..span.start.min(text.len())];
            let line = before.matches('\n').count() + 1;
            let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
            format!("malformed scene at line {line}, column {column}: {message}")
        }
        None => format!("malformed scene: {message}"),
    }
}

/// The textures a material's keys name: each a `[textures]` entry, or else an image file with the defaults.
fn material_textures(
    maps: &Maps,
    table: &BTreeMap<String, TextureDesc>,
    dir: &Path,
    images: &mut HashMap<PathBuf, u32>,
    b: &mut SceneBuilder,
) -> Result<Option<MaterialTextures>, String> {
    let mut reference = |key: &str, value: Option<&str>| -> Result<Option<TextureRef>, String> {
        let Some(value) = value else { return Ok(None) };
        let plain = TextureDesc {
            file: value.to_string(),
            filter: None,
            wrap: None,
            scale: None,
            offset: None,
            rotation: None,
            uv: None,
        };
        let desc = table.get(value).unwrap_or(&plain);
        let what = if table.contains_key(value) { format!("{key} `{value}`") } else { key.to_string() };
        let file = dir.join(&desc.file);
        let image = match images.get(&file) {
            Some(&i) => i,
            None => {
                let image = load_image_file(&file).map_err(|e| {
                    if table.is_empty() || table.contains_key(value) {
                        format!("{what}: {e}")
                    } else {
                        let known: Vec<&str> = table.keys().map(String::as_str).collect();
                        format!(
                            "{what}: `{value}` is neither a texture of [textures] ({}) nor a readable image: {e}",
                            known.join(", ")
                        )
                    }
                })?;
                let i = b.add_image(image);
                images.insert(file, i);
                i
            }
        };
        texture_ref(desc, image).map(Some).map_err(|e| format!("{what}: {e}"))
    };
    let t = MaterialTextures {
        base_color: reference("texture", maps.color)?,
        emissive: reference("emission_texture", maps.emission)?,
        normal: reference("normal_texture", maps.normal)?,
        normal_scale: maps.normal_scale.unwrap_or(1.0),
        alpha: match maps.alpha_cutoff {
            Some(cutoff) => AlphaMode::Mask { cutoff },
            None => AlphaMode::Opaque,
        },
        alpha_factor: 1.0,
        ..Default::default()
    };
    if maps.alpha_cutoff.is_some() && t.base_color.is_none() {
        return Err("`alpha_cutoff` cuts by the alpha of `texture`, which the material has not".into());
    }
    let any = t.base_color.is_some() || t.emissive.is_some() || t.normal.is_some();
    Ok(any.then_some(t))
}

fn texture_ref(d: &TextureDesc, image: u32) -> Result<TextureRef, String> {
    let mut r = TextureRef::new(image);
    r.sampler.filter = match d.filter.as_deref() {
        None | Some("linear") => Filter::Linear,
        Some("nearest") => Filter::Nearest,
        Some(other) => return Err(format!("unknown filter `{other}` (expected \"linear\" or \"nearest\")")),
    };
    let wrap = |w: &str| match w {
        "repeat" => Ok(Wrap::Repeat),
        "clamp" => Ok(Wrap::ClampToEdge),
        "mirror" => Ok(Wrap::MirroredRepeat),
        other => Err(format!("unknown wrap mode `{other}` (expected \"repeat\", \"clamp\" or \"mirror\")")),
    };
    (r.sampler.wrap_u, r.sampler.wrap_v) = match &d.wrap {
        None => (Wrap::Repeat, Wrap::Repeat),
        Some(WrapDesc::Both(w)) => (wrap(w)?, wrap(w)?),
        Some(WrapDesc::PerAxis([u, v])) => (wrap(u)?, wrap(v)?),
    };
    r.tex_coord = match d.uv {
        None | Some(0) => 0,
        Some(1) => 1,
        Some(n) => return Err(format!("uv {n}: only texture coordinate sets 0 and 1 exist")),
    };
    let (offset, scale, rotation) =
        (d.offset.unwrap_or([0.0; 2]), d.scale.unwrap_or([1.0; 2]), d.rotation.unwrap_or(0.0));
    r.transform = TextureRef::transform_from(offset, rotation.to_radians(), scale);
    Ok(r)
}

fn material(m: &MaterialDesc) -> Result<Material, String> {
    Ok(match m {
        MaterialDesc::Diffuse { reflectance, emission, two_sided, .. } => Material {
            kind: MaterialKind::Diffuse { reflectance: reflectance.rgb() },
            emission: emission.map_or(Rgb::BLACK, Color::rgb),
            two_sided: *two_sided,
            absorption: caustic_materials::Absorption::NONE,
        },
        MaterialDesc::Mirror { reflectance, emission, .. } => Material {
            kind: MaterialKind::Mirror { reflectance: reflectance.map_or(Rgb::WHITE, Color::rgb) },
            emission: emission.map_or(Rgb::BLACK, Color::rgb),
            two_sided: true,
            absorption: caustic_materials::Absorption::NONE,
        },
        MaterialDesc::Dielectric {
            ior,
            tint,
            roughness,
            abbe,
            cauchy_b,
            absorption,
            attenuation_color,
            attenuation_distance,
            ..
        } => {
            let sigma = match (absorption, attenuation_color, attenuation_distance) {
                (None, None, None) => Rgb::BLACK,
                (Some(a), None, None) => a.rgb(),
                (None, Some(c), Some(d)) => {
                    let c = c.rgb();
                    if !(c.is_finite() && c.min_component() >= 0.0 && c.max_component() <= 1.0) {
                        return Err(format!("attenuation_color {:?} must lie in [0, 1]", c.to_array()));
                    }
                    if d.is_nan() || *d <= 0.0 {
                        return Err(format!("attenuation_distance {d} must be a positive length (inf: no absorption)"));
                    }
                    caustic_materials::Absorption::from_attenuation(c, *d)
                }
                _ => return Err("give either `absorption`, or `attenuation_color` with `attenuation_distance`".into()),
            };
            let absorption = caustic_materials::Absorption { back: sigma, front: Rgb::BLACK };
            let tint = tint.map_or(Rgb::WHITE, Color::rgb);
            let cauchy_b = match (abbe, cauchy_b) {
                (Some(_), Some(_)) => return Err("give at most one of `abbe` and `cauchy_b`".into()),
                (Some(v), None) => {
                    // An Abbe number is positive; infinity would mean no
                    // dispersion, which is said by leaving the key out.
                    if !(v.is_finite() && *v > 0.0) {
                        return Err(format!("abbe {v} must be a positive finite number"));
                    }
                    caustic_materials::cauchy_b_from_abbe(*ior, *v)
                }
                (None, Some(b)) => *b,
                (None, None) => 0.0,
            };
            // Any roughness but exactly 0 (NaN and negative values too) makes
            // the rough dielectric, whose validation rejects what is invalid.
            let kind = if *roughness == 0.0 {
                MaterialKind::Dielectric { ior: *ior, tint, cauchy_b }
            } else {
                MaterialKind::RoughDielectric { ior: *ior, tint, roughness: *roughness, cauchy_b }
            };
            Material { absorption, ..Material::new(kind) }
        }
        MaterialDesc::Conductor { roughness, eta, k, reflectance, edge_tint, .. } => {
            let (eta, k) = match (eta, k, reflectance) {
                (Some(eta), Some(k), None) if edge_tint.is_none() => (eta.rgb(), k.rgb()),
                (None, None, Some(r)) => {
                    let r = r.rgb();
                    // The inversion needs reflectances in [0, 1]; report them
                    // as the builder would report any other colour.
                    if !(r.is_finite() && r.min_component() >= 0.0 && r.max_component() <= 1.0) {
                        return Err(format!("reflectance {:?} must lie in [0, 1]", r.to_array()));
                    }
                    let g = edge_tint.map_or(r, Color::rgb);
                    if !(g.is_finite() && g.min_component() >= 0.0 && g.max_component() <= 1.0) {
                        return Err(format!("edge_tint {:?} must lie in [0, 1]", g.to_array()));
                    }
                    caustic_materials::fresnel::conductor_from_tint(r, g)
                }
                _ => {
                    return Err(
                        "a conductor takes either `eta` and `k`, or `reflectance` (and optionally `edge_tint`)".into()
                    )
                }
            };
            Material::new(MaterialKind::Conductor { eta, k, roughness: *roughness })
        }
    })
}

fn shape_mesh(s: &ShapeDesc, dir: &Path) -> Result<Mesh, String> {
    let segments = s.segments.unwrap_or(64);
    if !(3..=1 << 14).contains(&segments) {
        return Err(format!("segments = {segments} must be between 3 and 16384"));
    }
    let unused = |name: &str, present: bool| {
        if present {
            Err(format!("`{name}` does not apply to a {}", s.kind))
        } else {
            Ok(())
        }
    };
    if s.kind != "mesh" {
        unused("file", s.file.is_some())?;
    }
    if s.kind != "torus" {
        unused("major_radius", s.major_radius.is_some())?;
        unused("minor_radius", s.minor_radius.is_some())?;
    }
    if s.kind != "cylinder" {
        unused("caps", s.caps.is_some())?;
    }
    let mut mesh = match s.kind.as_str() {
        "sphere" => procedural::sphere(segments),
        "cuboid" | "box" | "cube" => procedural::cuboid(),
        "quad" | "rectangle" => procedural::quad(),
        "disk" => procedural::disk(segments),
        "cylinder" => procedural::cylinder(segments, s.caps.unwrap_or(true)),
        "torus" => {
            let major = s.major_radius.unwrap_or(1.0);
            let minor = s.minor_radius.unwrap_or(0.25);
            if !(major > 0.0 && minor > 0.0 && minor < major && major.is_finite()) {
                return Err(format!("torus radii must satisfy 0 < minor_radius ({minor}) < major_radius ({major})"));
            }
            procedural::torus(major, minor, segments)
        }
        "mesh" => {
            let file = s.file.as_ref().ok_or("a mesh shape needs `file`")?;
            let full = dir.join(file);
            let ext = full.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
            if ext != "obj" {
                return Err(format!(
                    "mesh file `{file}`: only OBJ meshes can be placed by a native scene (load glTF scenes directly)"
                ));
            }
            crate::obj_format::read_meshes(&full).map_err(|e| e.to_string())?
        }
        other => {
            return Err(format!(
                "unknown shape type `{other}` (expected sphere, cuboid, quad, disk, cylinder, torus or mesh)"
            ))
        }
    };
    if s.flip_normals {
        mesh.flip();
    }
    let m = transform(s)?;
    mesh.transform(&m);
    Ok(mesh)
}

/// `matrix`, or else scale, then rotate about x, y and z (degrees, in that
/// order), then translate.
fn transform(s: &ShapeDesc) -> Result<Mat4, String> {
    if let Some(m) = s.matrix {
        if s.translate.is_some() || s.rotate.is_some() || s.scale.is_some() {
            return Err("give either `matrix` or translate/rotate/scale, not both".into());
        }
        let m = Mat4::from_cols_array(&m).transpose();
        if !m.is_finite() || m.determinant() == 0.0 {
            return Err("`matrix` must be finite and invertible".into());
        }
        return Ok(m);
    }
    let scale = match s.scale {
        None => Vec3::ONE,
        Some(Scale::Uniform(v)) => Vec3::splat(v),
        Some(Scale::PerAxis(v)) => Vec3::from(v),
    };
    if !scale.is_finite() || scale.x * scale.y * scale.z == 0.0 {
        return Err(format!("scale {:?} must be finite and non-zero", scale.to_array()));
    }
    let r = Vec3::from(s.rotate.unwrap_or([0.0; 3]));
    let t = Vec3::from(s.translate.unwrap_or([0.0; 3]));
    if !r.is_finite() || !t.is_finite() {
        return Err("translate and rotate must be finite".into());
    }
    let rot = Quat::from_rotation_z(r.z.to_radians())
        * Quat::from_rotation_y(r.y.to_radians())
        * Quat::from_rotation_x(r.x.to_radians());
    Ok(Mat4::from_scale_rotation_translation(scale, rot, t))
}

/// Adds a light; `Ok(message)` is an error in the light's own terms.
fn add_light(b: &mut SceneBuilder, l: &LightDesc, what: &str) -> Result<(), Result<String, SceneError>> {
    match l {
        LightDesc::Point { position, intensity } => {
            b.add_light(Light::Point { position: (*position).into(), intensity: intensity.rgb() }, what).map_err(Err)
        }
        LightDesc::Spot { position, direction, look_at, intensity, inner_angle, outer_angle } => {
            let p = Vec3::from(*position);
            let d = match (direction, look_at) {
                (Some(d), None) => Vec3::from(*d),
                (None, Some(t)) => Vec3::from(*t) - p,
                _ => return Err(Ok("give exactly one of `direction` and `look_at`".into())),
            };
            let d = d.try_normalize().ok_or(Ok("the direction is zero".to_string()))?;
            if !(0.0..=180.0).contains(outer_angle) || !(0.0..=*outer_angle).contains(inner_angle) {
                return Err(Ok(format!(
                    "need 0 <= inner_angle ({inner_angle}) <= outer_angle ({outer_angle}) <= 180 degrees"
                )));
            }
            let light = Light::Spot {
                position: p,
                direction: d,
                intensity: intensity.rgb(),
                cos_inner: inner_angle.to_radians().cos(),
                cos_outer: outer_angle.to_radians().cos(),
            };
            b.add_light(light, what).map_err(Err)
        }
        LightDesc::Directional { direction, irradiance } => {
            let d = Vec3::from(*direction).try_normalize().ok_or(Ok("the direction is zero".to_string()))?;
            b.add_light(Light::Directional { direction: d, irradiance: irradiance.rgb() }, what).map_err(Err)
        }
        LightDesc::Sphere { center, radius, radiance } => {
            b.add_sphere_light((*center).into(), *radius, radiance.rgb(), what).map_err(Err)
        }
    }
}
