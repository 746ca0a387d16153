//! Wavefront OBJ with MTL materials.
//!
//! Every object (or group, or run of faces with one material) becomes a mesh
//! with a material from the MTL library: `Kd` is the diffuse reflectance,
//! `Ke` the emitted radiance, `illum 3` a mirror (reflectance `Ks`, else
//! white), `illum 4`, `6` or `7` a smooth dielectric with IOR `Ni` (default
//! 1.5) and tint `Tf` (default white). OBJ materials are two-sided.
//! Textures: `map_Kd` multiplies the diffuse reflectance (or a mirror's or
//! glass's colour), `map_Ke` the emission, `norm` is a tangent-space normal
//! map, and so is `map_Bump`/`bump` when its image is one (most exporters,
//! Blender's among them, write normal maps there; a height map is reported
//! and ignored); `-o` and `-s` offset and scale the coordinates, `-clamp on`
//! clamps them and `-bm` scales a normal map. Paths are relative to the OBJ
//! file's directory. OBJ's `vt` counts v from the bottom of the image; it is
//! flipped on load to glTF's convention, which Caustic uses. An OBJ
//! has no camera (the builder frames the bounds) and no punctual lights, so
//! a scene needs an emissive material to be renderable.
//!
//! The text is checked line by line before `tobj` parses it, so that a bad
//! face or number is reported with its line and never reaches the parser's
//! unchecked index arithmetic.

use crate::texture::{load_image_file, Image, MaterialTextures, TextureRef, Wrap};
use crate::{LoadOptions, Scene, SceneBuilder, SceneError};
use caustic_geometry::Mesh;
use caustic_materials::{Material, MaterialId, MaterialKind};
use caustic_math::{Rgb, Vec2, Vec3};
use std::cell::RefCell;
use std::collections::HashMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

/// Loads an OBJ file and its MTL materials as a scene.
pub fn load(path: &Path, options: &LoadOptions) -> Result<Scene, SceneError> {
    let obj = parse(path, true)?;
    let mut b = SceneBuilder::new(path);
    b.set_texture_budget(options.texture_budget());
    for w in &obj.warnings {
        b.warn(w.clone());
    }
    for name in &obj.used_names {
        if !obj.materials.iter().any(|m| &m.name == name) {
            b.warn(format!(
                "material `{name}` is used (`usemtl`) but no material library defines it; those faces are white diffuse"
            ));
        }
    }
    let mut ids: HashMap<Option<usize>, MaterialId> = HashMap::new();
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut images = ImageCache { dir, ids: HashMap::new() };
    for model in &obj.models {
        let Some(mesh) = model_mesh(model, &mut |m| b.warn(m)) else { continue };
        let index = model.mesh.material_id.filter(|&i| i < obj.materials.len());
        let id = match ids.get(&index) {
            Some(&id) => id,
            None => {
                let id = match index {
                    Some(i) => {
                        let m = &obj.materials[i];
                        let material = convert_material(m);
                        let textures = images.textures(m, &mut b)?;
                        let id = b.add_material(&m.name, material)?;
                        if let Some(t) = textures {
                            b.set_textures(id, t)?;
                        }
                        id
                    }
                    None => b.add_material(
                        "OBJ default material",
                        Material::new(MaterialKind::Diffuse { reflectance: Rgb::WHITE }),
                    )?,
                };
                ids.insert(index, id);
                id
            }
        };
        let what = match index {
            Some(i) => format!("object `{}` (material `{}`)", model.name, obj.materials[i].name),
            None => format!("object `{}`", model.name),
        };
        b.add_mesh(mesh, id, &what)?;
    }
    if let Some(e) = &options.environment {
        b.load_environment(e)?;
    }
    b.build(options.accel)
}

/// Reads the geometry of an OBJ file, ignoring materials: every object is
/// merged into one mesh, with normals and texture coordinates only if every
/// object has them.
pub fn read_meshes(path: &Path) -> Result<Mesh, SceneError> {
    let obj = parse(path, false)?;
    let mut merged = Mesh::default();
    for model in &obj.models {
        if let Some(mesh) = model_mesh(model, &mut |_| {}) {
            merged.append(&mesh);
        }
    }
    if merged.indices.is_empty() {
        return Err(SceneError::new(
            path,
            "the OBJ file has no triangles: it needs `f` lines with at least three vertices each",
        ));
    }
    Ok(merged)
}

/// The parsed file: models (one per object and material), the materials of
/// every library it loaded, and what was repaired on the way.
struct ObjData {
    models: Vec<tobj::Model>,
    materials: Vec<tobj::Material>,
    used_names: Vec<String>,
    warnings: Vec<String>,
}

fn parse(path: &Path, with_materials: bool) -> Result<ObjData, SceneError> {
    let err = |m: String| SceneError::new(path, m);
    let bytes = std::fs::read(path).map_err(|e| err(format!("cannot read the file: {e}")))?;
    let mut warnings = Vec::new();
    let text = String::from_utf8_lossy(&bytes);
    if matches!(text, std::borrow::Cow::Owned(_)) {
        warnings.push("the file is not valid UTF-8; unreadable characters were replaced".to_string());
    }
    let checked = check_obj(&text).map_err(err)?;
    if checked.lines_skipped > 0 {
        warnings.push(format!("{} polyline (`l`) statements ignored: only faces are rendered", checked.lines_skipped));
    }
    if checked.small_faces > 0 {
        warnings.push(format!("{} faces with fewer than three vertices ignored", checked.small_faces));
    }

    let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let mtl_error: RefCell<Option<SceneError>> = RefCell::new(None);
    let mtl_warnings: RefCell<Vec<String>> = RefCell::new(Vec::new());
    let loader = |lib: &Path| -> tobj::MTLLoadResult {
        if !with_materials {
            return Ok((Vec::new(), Default::default()));
        }
        match read_library(&dir, lib) {
            Ok(Some((text, file, lossy))) => {
                if lossy {
                    mtl_warnings
                        .borrow_mut()
                        .push(format!("{}: not valid UTF-8; unreadable characters were replaced", file.display()));
                }
                let result = check_mtl(&text).and_then(|clean| {
                    tobj::load_mtl_buf(&mut Cursor::new(clean)).map_err(|e| format!("malformed material library: {e}"))
                });
                result.map_err(|m| {
                    mtl_error.borrow_mut().get_or_insert_with(|| {
                        SceneError::new(&file, format!("{m} (material library of {})", path.display()))
                    });
                    tobj::LoadError::MaterialParseError
                })
            }
            Ok(None) => {
                mtl_warnings.borrow_mut().push(format!(
                    "material library `{}` not found in {}; its materials are white diffuse",
                    lib.display(),
                    dir.display()
                ));
                Err(tobj::LoadError::OpenFileFailed)
            }
            Err(e) => {
                mtl_error.borrow_mut().get_or_insert(e);
                Err(tobj::LoadError::ReadError)
            }
        }
    };
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ignore_points: true, ignore_lines: true };
    let result = tobj::load_obj_buf(&mut Cursor::new(checked.text), &opts, loader);
    if let Some(e) = mtl_error.into_inner() {
        return Err(e);
    }
    let (models, materials) = result.map_err(|e| err(format!("malformed OBJ file: {e}")))?;
    warnings.extend(mtl_warnings.into_inner());
    Ok(ObjData { models, materials: materials.unwrap_or_default(), used_names: checked.used_names, warnings })
}

/// Reads a material library named by `mtllib`: `Ok(None)` when it does not
/// exist. A name that is not a file but splits at spaces into files is read
/// as several libraries, as the OBJ specification allows.
fn read_library(dir: &Path, lib: &Path) -> Result<Option<(String, PathBuf, bool)>, SceneError> {
    let read = |file: &Path| -> Result<(String, bool), SceneError> {
        let bytes =
            std::fs::read(file).map_err(|e| SceneError::new(file, format!("cannot read the material library: {e}")))?;
        let text = String::from_utf8_lossy(&bytes);
        let lossy = matches!(text, std::borrow::Cow::Owned(_));
        Ok((text.into_owned(), lossy))
    };
    let whole = dir.join(lib);
    if whole.is_file() {
        let (text, lossy) = read(&whole)?;
        return Ok(Some((text, whole, lossy)));
    }
    let parts: Vec<PathBuf> = lib.to_string_lossy().split_whitespace().map(|p| dir.join(p)).collect();
    if parts.len() > 1 && parts.iter().all(|p| p.is_file()) {
        let mut all = String::new();
        let mut any_lossy = false;
        for p in &parts {
            let (text, lossy) = read(p)?;
            all.push_str(&text);
            all.push('\n');
            any_lossy |= lossy;
        }
        return Ok(Some((all, whole, any_lossy)));
    }
    Ok(None)
}

/// The OBJ text after checking, with what was set aside.
struct CheckedObj {
    text: String,
    used_names: Vec<String>,
    lines_skipped: usize,
    small_faces: usize,
}

fn parse_numbers(words: &[&str]) -> Option<Vec<f32>> {
    words.iter().map(|w| w.parse::<f32>().ok()).collect()
}

/// Checks vertex and face statements (reporting the first problem with its
/// line number), drops polylines and pads one-number texture coordinates.
fn check_obj(text: &str) -> Result<CheckedObj, String> {
    let (mut nv, mut nvt, mut nvn) = (0usize, 0usize, 0usize);
    for line in text.lines() {
        match line.split_whitespace().next() {
            Some("v") => nv += 1,
            Some("vt") => nvt += 1,
            Some("vn") => nvn += 1,
            _ => {}
        }
    }
    let totals = [nv, nvt, nvn];
    let mut seen = [0usize; 3];
    let mut out = CheckedObj {
        text: String::with_capacity(text.len()),
        used_names: Vec::new(),
        lines_skipped: 0,
        small_faces: 0,
    };
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let words: Vec<&str> = line.split_whitespace().collect();
        let rest = words.get(1..).unwrap_or(&[]);
        let mut replaced: Option<String> = None;
        match words.first().copied() {
            Some("v") => {
                let nums = parse_numbers(rest);
                match nums.as_deref() {
                    Some([_, _, _]) => {}
                    // Vertex colours are not used, and dropping them keeps the
                    // parser from rejecting files that colour only some vertices.
                    Some([_, _, _, _, _, _]) => replaced = Some(format!("v {} {} {}", rest[0], rest[1], rest[2])),
                    Some([_, _, _, w]) if *w != 0.0 => {}
                    Some([_, _, _, _]) => return Err(format!("line {n}: the vertex weight w is 0: `{line}`")),
                    _ => {
                        return Err(format!(
                            "line {n}: a vertex needs three numbers (optionally a weight or an RGB colour): `{}`",
                            line.trim()
                        ))
                    }
                }
                seen[0] += 1;
            }
            Some("vt") => {
                match parse_numbers(rest).as_deref() {
                    Some([u]) => replaced = Some(format!("vt {u} 0")),
                    Some([_, _, ..]) => {}
                    _ => {
                        return Err(format!(
                            "line {n}: a texture coordinate needs one to three numbers: `{}`",
                            line.trim()
                        ))
                    }
                }
                seen[1] += 1;
            }
            Some("vn") => {
                if !matches!(parse_numbers(rest).as_deref(), Some([_, _, _])) {
                    return Err(format!("line {n}: a normal needs three numbers: `{}`", line.trim()));
                }
                seen[2] += 1;
            }
            Some("f") => {
                for v in rest {
                    check_face_vertex(v, &seen, &totals).map_err(|e| format!("line {n}: face vertex `{v}`: {e}"))?;
                }
                if rest.len() < 3 {
                    out.small_faces += 1;
                    replaced = Some(String::new());
                }
            }
            Some("l") => {
                out.lines_skipped += 1;
                replaced = Some(String::new());
            }
            Some("usemtl") => {
                let name = line.split_once(' ').map_or("", |(_, r)| r.trim());
                if name.is_empty() {
                    return Err(format!("line {n}: `usemtl` needs a material name (separated by a space)"));
                }
                if !out.used_names.iter().any(|u| u == name) {
                    out.used_names.push(name.to_string());
                }
            }
            _ => {}
        }
        out.text.push_str(replaced.as_deref().unwrap_or(line));
        out.text.push('\n');
    }
    Ok(out)
}

/// Checks one `v`, `v/vt`, `v//vn` or `v/vt/vn` reference. Indices count
/// from 1; negative ones count back from the last element defined so far.
fn check_face_vertex(v: &str, seen: &[usize; 3], totals: &[usize; 3]) -> Result<(), String> {
    const KIND: [&str; 3] = ["vertex", "texture coordinate", "normal"];
    let parts: Vec<&str> = v.split('/').collect();
    if parts.len() > 3 || parts[0].is_empty() {
        return Err("expected v, v/vt, v//vn or v/vt/vn".into());
    }
    for (k, p) in parts.iter().enumerate() {
        if p.is_empty() {
            continue;
        }
        let x: i64 = p.parse().map_err(|_| format!("`{p}` is not an integer"))?;
        // Texture coordinates and normals are ignored when the file has none,
        // so only their form is checked then.
        if k > 0 && totals[k] == 0 {
            continue;
        }
        let ok = match x {
            0 => return Err("index 0: OBJ indices start at 1".into()),
            x if x < 0 => x.unsigned_abs() <= seen[k] as u64,
            x => x as u64 <= totals[k] as u64,
        };
        if !ok {
            return Err(format!(
                "{} index {x} is out of range: the file defines {} of them",
                KIND[k],
                if x < 0 { seen[k] } else { totals[k] }
            ));
        }
    }
    Ok(())
}

/// Checks colour and number statements of a material library and expands a
/// one-number colour to grey, as the MTL format allows.
fn check_mtl(text: &str) -> Result<String, String> {
    let mut out = String::with_capacity(text.len());
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let words: Vec<&str> = line.split_whitespace().collect();
        let rest = words.get(1..).unwrap_or(&[]);
        let mut replaced = None;
        match words.first().copied() {
            Some(key @ ("Ka" | "Kd" | "Ks" | "Ke" | "Tf")) => {
                if matches!(rest.first(), Some(&"spectral") | Some(&"xyz")) {
                    return Err(format!(
                        "line {n}: `{key} {}` colours are not supported; give one or three RGB numbers",
                        rest[0]
                    ));
                }
                match parse_numbers(rest).as_deref() {
                    Some([g]) => replaced = Some(format!("{key} {g} {g} {g}")),
                    Some([_, _, _]) => {}
                    _ => {
                        return Err(format!("line {n}: `{key}` needs one or three numbers: `{}`", line.trim()));
                    }
                }
            }
            Some(key @ ("Ns" | "Ni" | "d")) if rest.first().and_then(|w| w.parse::<f32>().ok()).is_none() => {
                return Err(format!("line {n}: `{key}` needs a number: `{}`", line.trim()));
            }
            Some("illum") if rest.first().and_then(|w| w.parse::<u8>().ok()).is_none() => {
                return Err(format!("line {n}: `illum` needs an illumination model number 0 to 10: `{}`", line.trim()));
            }
            Some("newmtl") if line.trim().len() <= "newmtl".len() => {
                return Err(format!("line {n}: `newmtl` needs a material name"));
            }
            _ => {}
        }
        out.push_str(replaced.as_deref().unwrap_or(line));
        out.push('\n');
    }
    Ok(out)
}

/// A model's triangles as a mesh, or `None` when it has none. Normals or
/// texture coordinates given for only some of its vertices are dropped.
fn model_mesh(model: &tobj::Model, warn: &mut dyn FnMut(String)) -> Option<Mesh> {
    let m = &model.mesh;
    let positions: Vec<Vec3> = m.positions.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
    let indices: Vec<[u32; 3]> = m.indices.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    if indices.is_empty() {
        return None;
    }
    let mut normals: Vec<Vec3> = m.normals.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
    if !normals.is_empty() && normals.len() != positions.len() {
        warn(format!("object `{}`: only some vertices have normals; normals ignored", model.name));
        normals.clear();
    }
    let mut uvs: Vec<Vec2> = m.texcoords.chunks_exact(2).map(|c| Vec2::new(c[0], 1.0 - c[1])).collect();
    if !uvs.is_empty() && uvs.len() != positions.len() {
        warn(format!("object `{}`: only some vertices have texture coordinates; ignored", model.name));
        uvs.clear();
    }
    Some(Mesh { positions, normals, uvs, indices, ..Default::default() })
}

/// An RGB colour from an MTL parameter tobj did not interpret: one number
/// (grey) or three.
fn param_rgb(m: &tobj::Material, key: &str) -> Option<Rgb> {
    let words: Vec<&str> = m.unknown_param.get(key)?.split_whitespace().collect();
    match parse_numbers(&words).as_deref() {
        Some([g]) => Some(Rgb::splat(*g)),
        Some([r, g, b, ..]) => Some(Rgb::new(*r, *g, *b)),
        _ => None,
    }
}

fn convert_material(m: &tobj::Material) -> Material {
    let kd = m.diffuse.map_or(Rgb::WHITE, Rgb::from_array);
    let emission = m.emissive.map(Rgb::from_array).or_else(|| param_rgb(m, "Ke")).unwrap_or(Rgb::BLACK);
    let kind = match m.illumination_model {
        Some(3) => {
            let ks = m.specular.map(Rgb::from_array).filter(|c| !c.is_black());
            MaterialKind::Mirror { reflectance: ks.unwrap_or(Rgb::WHITE) }
        }
        Some(4 | 6 | 7) => MaterialKind::Dielectric {
            ior: m.optical_density.unwrap_or(1.5),
            tint: param_rgb(m, "Tf").unwrap_or(Rgb::WHITE),
            cauchy_b: 0.0,
        },
        _ => MaterialKind::Diffuse { reflectance: kd },
    };
    Material { kind, emission, two_sided: true, absorption: caustic_materials::Absorption::NONE }
}

/// Texture images of an OBJ's materials, each file decoded once.
struct ImageCache<'a> {
    dir: &'a Path,
    ids: HashMap<PathBuf, u32>,
}

impl ImageCache<'_> {
    /// The textures of MTL material `m`, or `None` without any.
    fn textures(&mut self, m: &tobj::Material, b: &mut SceneBuilder) -> Result<Option<MaterialTextures>, SceneError> {
        let what = |key: &str| format!("material `{}` {key}", m.name);
        let mut t = MaterialTextures { normal_scale: 1.0, alpha_factor: 1.0, ..Default::default() };
        if let Some(spec) = &m.diffuse_texture {
            t.base_color = Some(self.map(spec, &what("map_Kd"), b)?.0);
        }
        if let Some(spec) = m.unknown_param.get("map_Ke") {
            t.emissive = Some(self.map(spec, &what("map_Ke"), b)?.0);
        }
        let normal = match (m.unknown_param.get("norm"), &m.normal_texture) {
            (Some(spec), _) => Some((spec, "norm", true)),
            (None, Some(spec)) => Some((spec, "map_Bump", false)),
            (None, None) => None,
        };
        if let Some((spec, key, declared)) = normal {
            let (r, scale) = self.map(spec, &what(key), b)?;
            if declared || looks_like_a_normal_map(&b.images()[r.image as usize]) {
                t.normal = Some(r);
                t.normal_scale = scale;
            } else {
                b.warn(format!(
                    "{}: the image is a height map, not a normal map; bump mapping is not supported, so it is ignored",
                    what(key)
                ));
            }
        }
        let any = t.base_color.is_some() || t.emissive.is_some() || t.normal.is_some();
        Ok(any.then_some(t))
    }

    /// A texture map statement's image and options (`-o`, `-s`, `-clamp`, `-bm`; others are skipped), and the
    /// bump multiplier.
    fn map(&mut self, spec: &str, what: &str, b: &mut SceneBuilder) -> Result<(TextureRef, f32), SceneError> {
        let words: Vec<&str> = spec.split_whitespace().collect();
        let (mut offset, mut scale, mut clamp, mut bm) = ([0.0f32; 2], [1.0f32; 2], false, 1.0f32);
        let mut i = 0;
        // Each option takes a fixed number of arguments, up to three numbers for -o and -s.
        while i < words.len() && words[i].starts_with('-') && words.len() - i > 1 {
            let option = words[i];
            let numbers = |i: usize, max: usize| {
                let mut v = Vec::new();
                while v.len() < max && i + 1 + v.len() < words.len() - 1 {
                    match words[i + 1 + v.len()].parse::<f32>() {
                        Ok(x) if x.is_finite() => v.push(x),
                        _ => break,
                    }
                }
                v
            };
            match option {
                "-o" | "-s" => {
                    let v = numbers(i, 3);
                    let target = if option == "-o" { &mut offset } else { &mut scale };
                    for (k, x) in v.iter().take(2).enumerate() {
                        target[k] = *x;
                    }
                    i += 1 + v.len();
                }
                "-clamp" => {
                    clamp = words.get(i + 1) == Some(&"on");
                    i += 2;
                }
                "-bm" => {
                    bm = numbers(i, 1).first().copied().unwrap_or(1.0);
                    i += 2;
                }
                "-blendu" | "-blendv" | "-cc" | "-imfchan" | "-type" | "-texres" | "-boost" => i += 2,
                "-mm" => i += 3,
                "-t" => i += 1 + numbers(i, 3).len(),
                _ => break,
            }
        }
        let file = words.get(i..).map(|w| w.join(" ")).unwrap_or_default();
        if file.is_empty() {
            return Err(b.error(format!("{what}: `{spec}` names no image file")));
        }
        let path = self.dir.join(file.replace('\\', "/"));
        let image = match self.ids.get(&path) {
            Some(&i) => i,
            None => {
                let image = load_image_file(&path).map_err(|e| b.error(format!("{what}: {e}")))?;
                let i = b.add_image(image);
                self.ids.insert(path, i);
                i
            }
        };
        let mut r = TextureRef::new(image);
        if clamp {
            r.sampler.wrap_u = Wrap::ClampToEdge;
            r.sampler.wrap_v = Wrap::ClampToEdge;
        }
        // MTL's offset and scale act on OBJ's coordinates, whose v runs up: in
        // the flipped coordinates v' = 1 - v they become v' -> s v' + (1 - s - o).
        r.transform = [scale[0], 0.0, 0.0, scale[1], offset[0], 1.0 - scale[1] - offset[1]];
        Ok((r, bm))
    }
}

/// True for an image whose texels, read as tangent-space normals, point
/// mostly out of the surface with no preferred tilt: blue high, red and
/// green around one half. A height map is grey (all three equal).
fn looks_like_a_normal_map(image: &Image) -> bool {
    let n = image.texels.len().max(1) as f64;
    let mean = |c: usize| image.texels.iter().map(|t| t[c] as f64).sum::<f64>() / (255.0 * n);
    let (r, g, bl) = (mean(0), mean(1), mean(2));
    bl > 0.7 && (r - 0.5).abs() < 0.15 && (g - 0.5).abs() < 0.15
}
