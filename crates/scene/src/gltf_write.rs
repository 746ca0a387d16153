//! Writes a loaded [`Scene`] as binary glTF 2.0 (`.glb`), so that other
//! tools can open the scenes written in the native format.
//!
//! The mapping is the inverse of the reader's (see `gltf_format`):
//! - Triangles are grouped by material into one mesh each, with their
//!   shading normals, and shared vertices indexed again.
//! - Diffuse materials get `metallicFactor` 0 and `roughnessFactor` 1, mirrors
//!   `metallicFactor` 1 and `roughnessFactor` 0, and smooth dielectrics
//!   `KHR_materials_transmission` 1 with `KHR_materials_ior`, tinted by
//!   `baseColorFactor`; with roughness, rough metals get `metallicFactor` 1
//!   and their colour at normal incidence, and frosted glass the
//!   transmission with its `roughnessFactor`. Emission is `emissiveFactor` scaled by
//!   `KHR_materials_emissive_strength`.
//! - Point, spot and directional lights become `KHR_lights_punctual` lights
//!   in photometric units (683 lm/W), as the specification requires.
//! - glTF has no analytic spheres: a spherical light becomes an emissive
//!   UV sphere of [`SPHERE_LIGHT_SEGMENTS`] segments, enlarged by the 0.1%
//!   that gives it the sphere's area, so it emits the same power.
//! - The camera becomes a perspective camera with the image's aspect ratio.
//!   glTF cannot say the resolution or the lens aperture; the reader gives
//!   images 512 pixels high.

use crate::gltf_format::LUMENS_PER_WATT;
use crate::{Light, Scene};
use caustic_geometry::procedural;
use caustic_materials::MaterialKind;
use caustic_math::{Quat, Rgb, Vec3};
use serde_json::{json, Value};
use std::collections::HashMap;
use std::path::Path;

/// Segments of the mesh that stands in for a spherical light.
pub const SPHERE_LIGHT_SEGMENTS: u32 = 64;

const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;

/// One mesh under construction: indexed vertices of one material.
#[derive(Default)]
struct MeshData {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    indices: Vec<u32>,
    lookup: HashMap<[u32; 6], u32>,
}

impl MeshData {
    fn vertex(&mut self, p: Vec3, n: Vec3) -> u32 {
        let key = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits(), n.x.to_bits(), n.y.to_bits(), n.z.to_bits()];
        let next = self.positions.len() as u32;
        *self.lookup.entry(key).or_insert_with(|| {
            self.positions.push(p);
            self.normals.push(n);
            next
        })
    }
}

/// The scene as the bytes of a `.glb` file.
pub fn to_glb(scene: &Scene) -> Vec<u8> {
    let mut meshes: Vec<(usize, MeshData)> = Vec::new();
    let mut by_material: HashMap<usize, usize> = HashMap::new();
    let mut mesh_for = |material: usize, meshes: &mut Vec<(usize, MeshData)>| {
        *by_material.entry(material).or_insert_with(|| {
            meshes.push((material, MeshData::default()));
            meshes.len() - 1
        })
    };
    let t = &scene.triangles;
    for i in 0..t.positions.len() {
        let m = mesh_for(t.material[i].0 as usize, &mut meshes);
        for c in 0..3 {
            let v = meshes[m].1.vertex(t.positions[i][c], t.normals[i][c]);
            meshes[m].1.indices.push(v);
        }
    }
    let unit_sphere = procedural::sphere(SPHERE_LIGHT_SEGMENTS);
    let unit_area: f64 = unit_sphere
        .indices
        .iter()
        .map(|t| {
            let p = t.map(|i| unit_sphere.positions[i as usize].as_dvec3());
            0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length()
        })
        .sum();
    let enlarge = (4.0 * std::f64::consts::PI / unit_area).sqrt() as f32;
    for s in &scene.spheres {
        let mut sphere = unit_sphere.clone();
        let transform = caustic_math::Mat4::from_scale_rotation_translation(
            Vec3::splat(s.sphere.radius * enlarge),
            Quat::IDENTITY,
            s.sphere.center,
        );
        sphere.transform(&transform);
        let m = mesh_for(s.material.0 as usize, &mut meshes);
        let data = &mut meshes[m].1;
        for tri in &sphere.indices {
            for &v in tri {
                let v = v as usize;
                let n = sphere.normals.get(v).copied().unwrap_or(Vec3::ZERO);
                let idx = data.vertex(sphere.positions[v], n);
                data.indices.push(idx);
            }
        }
    }

    let mut bin: Vec<u8> = Vec::new();
    let mut views: Vec<Value> = Vec::new();
    let mut accessors: Vec<Value> = Vec::new();
    let push_view = |bytes: &[u8], target: u32, bin: &mut Vec<u8>, views: &mut Vec<Value>| {
        while bin.len() % 4 != 0 {
            bin.push(0);
        }
        let offset = bin.len();
        bin.extend_from_slice(bytes);
        views.push(json!({ "buffer": 0, "byteOffset": offset, "byteLength": bytes.len(), "target": target }));
        views.len() - 1
    };
    let vec3_bytes =
        |v: &[Vec3]| v.iter().flat_map(|p| [p.x, p.y, p.z]).flat_map(f32::to_le_bytes).collect::<Vec<u8>>();

    let mut gltf_meshes = Vec::new();
    let mut nodes = Vec::new();
    let mut used_materials: Vec<usize> = Vec::new();
    for (material, data) in &meshes {
        if data.indices.is_empty() {
            continue;
        }
        let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
        for p in &data.positions {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        let pv = push_view(&vec3_bytes(&data.positions), ARRAY_BUFFER, &mut bin, &mut views);
        accessors
            .push(json!({ "bufferView": pv, "componentType": FLOAT, "count": data.positions.len(), "type": "VEC3",
            "min": [lo.x, lo.y, lo.z], "max": [hi.x, hi.y, hi.z] }));
        let pos_acc = accessors.len() - 1;
        let nv = push_view(&vec3_bytes(&data.normals), ARRAY_BUFFER, &mut bin, &mut views);
        accessors
            .push(json!({ "bufferView": nv, "componentType": FLOAT, "count": data.normals.len(), "type": "VEC3" }));
        let nrm_acc = accessors.len() - 1;
        let ibytes: Vec<u8> = data.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
        let iv = push_view(&ibytes, ELEMENT_ARRAY_BUFFER, &mut bin, &mut views);
        accessors.push(
            json!({ "bufferView": iv, "componentType": UNSIGNED_INT, "count": data.indices.len(), "type": "SCALAR" }),
        );
        let idx_acc = accessors.len() - 1;
        let mat_index = match used_materials.iter().position(|m| m == material) {
            Some(i) => i,
            None => {
                used_materials.push(*material);
                used_materials.len() - 1
            }
        };
        let name = scene.material_names.get(*material).cloned().unwrap_or_default();
        gltf_meshes.push(json!({ "name": name, "primitives": [{
            "attributes": { "POSITION": pos_acc, "NORMAL": nrm_acc },
            "indices": idx_acc, "material": mat_index, "mode": 4 }] }));
        nodes.push(json!({ "name": name, "mesh": gltf_meshes.len() - 1 }));
    }

    let materials: Vec<Value> = used_materials.iter().map(|&m| material_json(scene, m)).collect();

    let mut lights = Vec::new();
    for light in &scene.lights.lights {
        let (kind, position, direction, power, extra) = match *light {
            Light::Point { position, intensity } => ("point", Some(position), None, intensity, json!({})),
            Light::Spot { position, direction, intensity, cos_inner, cos_outer } => (
                "spot",
                Some(position),
                Some(direction),
                intensity,
                json!({ "spot": { "innerConeAngle": cos_inner.clamp(-1.0, 1.0).acos(),
                                   "outerConeAngle": cos_outer.clamp(-1.0, 1.0).acos() } }),
            ),
            Light::Directional { direction, irradiance } => {
                ("directional", None, Some(direction), irradiance, json!({}))
            }
            // An environment has no glTF form: the writer leaves it out, and it is passed with `--environment`.
            Light::Area { .. } | Light::Sphere { .. } | Light::Environment => continue,
        };
        let (colour, strength) = normalise(power);
        let mut l = json!({ "type": kind, "color": colour, "intensity": strength * LUMENS_PER_WATT });
        if let (Some(obj), Some(e)) = (l.as_object_mut(), extra.as_object()) {
            obj.extend(e.clone());
        }
        lights.push(l);
        let mut node = json!({ "name": format!("{kind} light"), "extensions": { "KHR_lights_punctual": { "light": lights.len() - 1 } } });
        if let Some(p) = position {
            node["translation"] = json!([p.x, p.y, p.z]);
        }
        if let Some(d) = direction {
            // glTF lights shine along their node's -Z.
            let q = Quat::from_rotation_arc(Vec3::NEG_Z, d.normalize());
            node["rotation"] = json!([q.x, q.y, q.z, q.w]);
        }
        nodes.push(node);
    }

    let c = &scene.camera;
    let basis = caustic_math::Mat3::from_cols(c.right, c.up, -c.forward);
    let q = Quat::from_mat3(&basis).normalize();
    let cameras = vec![json!({ "type": "perspective", "name": "camera", "perspective": {
        "yfov": c.fov_y, "aspectRatio": c.width as f32 / c.height as f32, "znear": 1e-3 } })];
    nodes.push(json!({ "name": "camera", "camera": 0,
        "translation": [c.position.x, c.position.y, c.position.z], "rotation": [q.x, q.y, q.z, q.w] }));

    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let mut used_ext = vec!["KHR_materials_transmission", "KHR_materials_ior", "KHR_materials_emissive_strength"];
    let mut root = json!({
        "asset": { "version": "2.0", "generator": concat!("caustic ", env!("CARGO_PKG_VERSION")) },
        "scene": 0,
        "scenes": [{ "nodes": (0..nodes.len()).collect::<Vec<_>>() }],
        "nodes": nodes,
        "meshes": gltf_meshes,
        "materials": materials,
        "cameras": cameras,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{ "byteLength": bin.len() }],
    });
    if !lights.is_empty() {
        used_ext.push("KHR_lights_punctual");
        root["extensions"] = json!({ "KHR_lights_punctual": { "lights": lights } });
    }
    if scene.materials.iter().any(|m| m.is_dispersive()) {
        used_ext.push("KHR_materials_dispersion");
    }
    if scene.materials.iter().any(|m| m.is_dielectric() && !m.absorption.back.is_black()) {
        used_ext.push("KHR_materials_volume");
    }
    root["extensionsUsed"] = json!(used_ext);

    glb_container(&serde_json::to_vec(&root).expect("glTF JSON serialises"), &bin)
}

/// A GLB container of a JSON chunk and a BIN chunk: the 12-byte header, the JSON padded with spaces and the BIN
/// padded with zeros to multiples of four bytes. The bytes are written as given, whatever they hold.
pub fn glb_container(json: &[u8], bin: &[u8]) -> Vec<u8> {
    let (json_pad, bin_pad) = ((4 - json.len() % 4) % 4, (4 - bin.len() % 4) % 4);
    let (json_len, bin_len) = (json.len() + json_pad, bin.len() + bin_pad);
    let total = 12 + 8 + json_len + 8 + bin_len;
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_len as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(json);
    out.resize(out.len() + json_pad, b' ');
    out.extend_from_slice(&(bin_len as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(bin);
    out.resize(out.len() + bin_pad, 0);
    out
}

/// Writes the scene as a `.glb` file.
pub fn write_glb(scene: &Scene, path: &Path) -> Result<(), String> {
    std::fs::write(path, to_glb(scene)).map_err(|e| format!("{}: cannot write: {e}", path.display()))
}

/// A colour as a glTF `color` in `[0, 1]` and the factor it was divided by.
fn normalise(c: Rgb) -> ([f32; 3], f32) {
    let m = c.r.max(c.g).max(c.b);
    if m > 0.0 {
        ([c.r / m, c.g / m, c.b / m], m)
    } else {
        ([0.0; 3], 0.0)
    }
}

fn material_json(scene: &Scene, id: usize) -> Value {
    let m = &scene.materials[id];
    let name = scene.material_names.get(id).cloned().unwrap_or_default();
    let rgba = |c: Rgb| [c.r, c.g, c.b, 1.0];
    let mut v = match m.kind {
        MaterialKind::Diffuse { reflectance } => json!({ "pbrMetallicRoughness": {
            "baseColorFactor": rgba(reflectance), "metallicFactor": 0.0, "roughnessFactor": 1.0 },
            "doubleSided": m.two_sided }),
        MaterialKind::Mirror { reflectance } => json!({ "pbrMetallicRoughness": {
            "baseColorFactor": rgba(reflectance), "metallicFactor": 1.0, "roughnessFactor": 0.0 },
            "doubleSided": m.two_sided }),
        MaterialKind::Dielectric { ior, tint, .. } => json!({ "pbrMetallicRoughness": {
            "baseColorFactor": rgba(tint), "metallicFactor": 0.0, "roughnessFactor": 0.0 },
            "doubleSided": true,
            "extensions": { "KHR_materials_transmission": { "transmissionFactor": 1.0 },
                            "KHR_materials_ior": { "ior": ior } } }),
        MaterialKind::Conductor { eta, k, roughness } => {
            // glTF describes a metal by its colour at normal incidence.
            let f0 = |e: f32, k: f32| ((e - 1.0).powi(2) + k * k) / ((e + 1.0).powi(2) + k * k);
            let base = Rgb::new(f0(eta.r, k.r), f0(eta.g, k.g), f0(eta.b, k.b));
            json!({ "pbrMetallicRoughness": {
                "baseColorFactor": rgba(base), "metallicFactor": 1.0, "roughnessFactor": roughness },
                "doubleSided": true })
        }
        MaterialKind::RoughDielectric { ior, tint, roughness, .. } => json!({ "pbrMetallicRoughness": {
            "baseColorFactor": rgba(tint), "metallicFactor": 0.0, "roughnessFactor": roughness },
            "doubleSided": true,
            "extensions": { "KHR_materials_transmission": { "transmissionFactor": 1.0 },
                            "KHR_materials_ior": { "ior": ior } } }),
    };
    v["name"] = json!(name);
    if let MaterialKind::Dielectric { ior, cauchy_b, .. } | MaterialKind::RoughDielectric { ior, cauchy_b, .. } = m.kind
    {
        if cauchy_b > 0.0 {
            let abbe = caustic_materials::abbe_from_cauchy_b(ior, cauchy_b);
            v["extensions"]["KHR_materials_dispersion"] = json!({ "dispersion": 20.0 / abbe });
        }
    }
    let sigma = m.absorption.back;
    if m.is_dielectric() && !sigma.is_black() {
        // attenuationColor at the distance 1 / sigma_max, so the colour stays in [1 / e, 1].
        let d = 1.0 / sigma.max_component();
        let c = [(-sigma.r * d).exp(), (-sigma.g * d).exp(), (-sigma.b * d).exp()];
        v["extensions"]["KHR_materials_volume"] = json!({ "attenuationColor": c, "attenuationDistance": d });
    }
    let (colour, strength) = normalise(m.emission);
    if strength > 0.0 {
        v["emissiveFactor"] = json!(colour);
        if strength != 1.0 {
            let ext = v.as_object_mut().expect("object").entry("extensions").or_insert_with(|| json!({}));
            ext["KHR_materials_emissive_strength"] = json!({ "emissiveStrength": strength });
        }
    }
    v
}
