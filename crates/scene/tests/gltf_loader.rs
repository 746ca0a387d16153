//! The glTF 2.0 loader: the material, light, camera and hierarchy mapping on
//! small files written at test time (as .gltf with data-URI or external
//! buffers, and as .glb), and malformed files that must fail cleanly.

use crate::common;
use caustic_scene::glb_container as glb;
use common::{base64, load_safely_with, temp_dir};

use caustic_materials::{Material, MaterialKind};
use caustic_math::{Quat, Rgb, Vec3};
use caustic_scene::{load, Light, LightUnits, LoadOptions, Scene};
use serde_json::{json, Value};
use std::path::Path;

// ---------------------------------------------------------------------------
// A small glTF writer.

/// A glTF document under construction with one binary buffer.
#[derive(Default)]
struct Doc {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
    meshes: Vec<Value>,
    materials: Vec<Value>,
    nodes: Vec<Value>,
    cameras: Vec<Value>,
    lights: Vec<Value>,
    roots: Vec<usize>,
}

impl Doc {
    fn view(&mut self, bytes: &[u8]) -> usize {
        while self.bin.len() % 4 != 0 {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.views.push(json!({"buffer": 0, "byteOffset": offset, "byteLength": bytes.len()}));
        self.views.len() - 1
    }

    fn positions(&mut self, p: &[[f32; 3]]) -> usize {
        let bytes: Vec<u8> = p.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes);
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for q in p {
            for k in 0..3 {
                // NaN coordinates are skipped so that min and max stay valid JSON.
                if q[k].is_finite() {
                    lo[k] = lo[k].min(q[k]);
                    hi[k] = hi[k].max(q[k]);
                }
            }
        }
        self.accessors.push(json!({
            "bufferView": view, "componentType": 5126, "count": p.len(), "type": "VEC3",
            "min": lo, "max": hi
        }));
        self.accessors.len() - 1
    }

    fn indices(&mut self, i: &[u32]) -> usize {
        let bytes: Vec<u8> = i.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes);
        self.accessors.push(json!({"bufferView": view, "componentType": 5125, "count": i.len(), "type": "SCALAR"}));
        self.accessors.len() - 1
    }

    fn mesh(&mut self, p: &[[f32; 3]], i: &[u32], material: Option<usize>) -> usize {
        let pos = self.positions(p);
        let idx = self.indices(i);
        let mut prim = json!({"attributes": {"POSITION": pos}, "indices": idx});
        if let Some(m) = material {
            prim["material"] = json!(m);
        }
        self.meshes.push(json!({"primitives": [prim]}));
        self.meshes.len() - 1
    }

    fn material(&mut self, m: Value) -> usize {
        self.materials.push(m);
        self.materials.len() - 1
    }

    fn node(&mut self, n: Value) -> usize {
        self.nodes.push(n);
        self.nodes.len() - 1
    }

    fn root(&mut self, n: Value) -> usize {
        let i = self.node(n);
        self.roots.push(i);
        i
    }

    fn light(&mut self, l: Value) -> usize {
        self.lights.push(l);
        self.lights.len() - 1
    }

    /// The JSON document; `uri` is the buffer's URI (none for a GLB).
    fn json(&self, uri: Option<String>) -> Value {
        let mut buffer = json!({"byteLength": self.bin.len()});
        if let Some(u) = uri {
            buffer["uri"] = json!(u);
        }
        let mut doc = json!({
            "asset": {"version": "2.0", "generator": "caustic tests"},
            "scene": 0,
            "scenes": [{"nodes": self.roots}],
            "nodes": self.nodes,
            "meshes": self.meshes,
            "accessors": self.accessors,
            "bufferViews": self.views,
            "buffers": [buffer],
            "extensionsUsed": [
                "KHR_lights_punctual", "KHR_materials_transmission", "KHR_materials_ior",
                "KHR_materials_emissive_strength"
            ],
        });
        if !self.materials.is_empty() {
            doc["materials"] = json!(self.materials);
        }
        if !self.cameras.is_empty() {
            doc["cameras"] = json!(self.cameras);
        }
        if !self.lights.is_empty() {
            doc["extensions"] = json!({"KHR_lights_punctual": {"lights": self.lights}});
        }
        doc
    }

    fn data_uri(&self) -> String {
        format!("data:application/octet-stream;base64,{}", base64(&self.bin))
    }

    fn write_gltf(&self, path: &Path) {
        std::fs::write(path, serde_json::to_string_pretty(&self.json(Some(self.data_uri()))).unwrap()).unwrap();
    }

    fn write_glb(&self, path: &Path) {
        std::fs::write(path, glb(&serde_json::to_vec(&self.json(None)).unwrap(), &self.bin)).unwrap();
    }
}

/// A fresh directory for one test's files.
/// The error of a load that must fail, checked to name the file.
fn load_err(path: &Path) -> String {
    match load_safely_with(path, &LoadOptions::default()) {
        Ok(_) => panic!("{} loaded but should have failed", path.display()),
        Err(e) => {
            let msg = e.to_string();
            let name = path.file_name().unwrap().to_str().unwrap();
            assert!(msg.contains(name), "error does not name the file: {msg}");
            msg
        }
    }
}

// ---------------------------------------------------------------------------
// Geometry.

/// A square of side 2*h in the xz-plane at height y, facing +y (up) when
/// `up`, else -y.
fn horizontal_quad(h: f32, y: f32, up: bool) -> (Vec<[f32; 3]>, Vec<u32>) {
    let p = vec![[-h, y, h], [h, y, h], [h, y, -h], [-h, y, -h]];
    let i = if up { vec![0, 1, 2, 0, 2, 3] } else { vec![0, 2, 1, 0, 3, 2] };
    (p, i)
}

/// The cube [-1, 1]^3 with outward-facing counter-clockwise faces.
fn cube() -> (Vec<[f32; 3]>, Vec<u32>) {
    let axes = [
        (Vec3::X, Vec3::Y, Vec3::Z),
        (-Vec3::X, Vec3::Z, Vec3::Y),
        (Vec3::Y, Vec3::Z, Vec3::X),
        (-Vec3::Y, Vec3::X, Vec3::Z),
        (Vec3::Z, Vec3::X, Vec3::Y),
        (-Vec3::Z, Vec3::Y, Vec3::X),
    ];
    let mut p = Vec::new();
    let mut i = Vec::new();
    for (n, u, v) in axes {
        let base = p.len() as u32;
        for c in [n - u - v, n + u - v, n + u + v, n - u + v] {
            p.push(c.to_array());
        }
        i.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
    }
    (p, i)
}

const PHOTOMETRIC: LoadOptions = LoadOptions {
    light_units: LightUnits::Photometric,
    accel: caustic_geometry::AccelBackend::Obvhs,
    texture_memory: None,
    environment: None,
};
const RAW: LoadOptions = LoadOptions {
    light_units: LightUnits::Raw,
    accel: caustic_geometry::AccelBackend::Obvhs,
    texture_memory: None,
    environment: None,
};

fn quat(q: Quat) -> [f32; 4] {
    q.to_array()
}

/// The test scene: a floor, an emissive panel, a glass cube, a mirror under
/// a scaled parent, point, spot and directional lights and a camera.
fn test_scene() -> Doc {
    let mut d = Doc::default();
    let floor_mat = d.material(json!({
        "name": "floor",
        "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.7, 0.6, 1.0], "metallicFactor": 0.0}
    }));
    let light_mat = d.material(json!({
        "name": "panel",
        "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1.0], "metallicFactor": 0.0},
        "emissiveFactor": [1.0, 1.0, 1.0],
        "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 5.0}}
    }));
    let glass_mat = d.material(json!({
        "name": "glass",
        "pbrMetallicRoughness": {"baseColorFactor": [0.9, 1.0, 0.95, 1.0], "metallicFactor": 0.0, "roughnessFactor": 0.0},
        "extensions": {
            "KHR_materials_transmission": {"transmissionFactor": 1.0},
            "KHR_materials_ior": {"ior": 1.33}
        }
    }));
    let mirror_mat = d.material(json!({
        "name": "mirror",
        "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.9, 0.9, 1.0], "metallicFactor": 1.0, "roughnessFactor": 0.0},
        "doubleSided": true
    }));

    let (p, i) = horizontal_quad(2.0, 0.0, true);
    let floor = d.mesh(&p, &i, Some(floor_mat));
    d.root(json!({"name": "floor", "mesh": floor}));

    let (p, i) = horizontal_quad(0.5, 0.0, false);
    let panel = d.mesh(&p, &i, Some(light_mat));
    d.root(json!({"name": "panel", "mesh": panel, "translation": [0.0, 3.0, 0.0]}));

    let (p, i) = cube();
    let glass = d.mesh(&p, &i, Some(glass_mat));
    d.root(json!({"name": "glass cube", "mesh": glass, "translation": [1.0, 0.5, 0.0], "scale": [0.5, 0.5, 0.5]}));

    // A unit square in the xy-plane facing +z, under a parent that scales by 2.
    let mirror = d.mesh(
        &[[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0]],
        &[0, 1, 2, 0, 2, 3],
        Some(mirror_mat),
    );
    let child = d.node(json!({"name": "mirror", "mesh": mirror, "translation": [0.0, 0.5, 0.0]}));
    d.root(
        json!({"name": "mirror frame", "children": [child], "scale": [2.0, 2.0, 2.0], "translation": [0.0, 0.0, -2.0]}),
    );

    let point = d.light(json!({"name": "bulb", "type": "point", "intensity": 683.0, "range": 10.0}));
    d.root(json!({"name": "bulb", "translation": [0.0, 2.0, 1.0], "extensions": {"KHR_lights_punctual": {"light": point}}}));
    let spot = d.light(json!({
        "name": "spot", "type": "spot", "color": [1.0, 0.5, 0.25], "intensity": 100.0,
        "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.5}
    }));
    let down = quat(Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2));
    d.root(json!({"name": "spot", "translation": [1.0, 2.0, 0.0], "rotation": down, "extensions": {"KHR_lights_punctual": {"light": spot}}}));
    let sun = d.light(json!({"name": "sun", "type": "directional", "intensity": 683.0}));
    let west = quat(Quat::from_rotation_y(std::f32::consts::FRAC_PI_2));
    d.root(json!({"name": "sun", "rotation": west, "extensions": {"KHR_lights_punctual": {"light": sun}}}));

    d.cameras.push(
        json!({"name": "view", "type": "perspective", "perspective": {"yfov": 0.7, "aspectRatio": 1.5, "znear": 0.01}}),
    );
    let turn = quat(Quat::from_rotation_y(30f32.to_radians()));
    d.root(json!({"name": "camera", "camera": 0, "translation": [0.0, 1.0, 5.0], "rotation": turn}));
    d
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).length() < 1e-4
}

fn close_rgb(a: Rgb, b: Rgb) -> bool {
    (a.r - b.r).abs() < 1e-5 && (a.g - b.g).abs() < 1e-5 && (a.b - b.b).abs() < 1e-5
}

/// The material of the triangles whose centroids satisfy `pick`, checked to
/// be the same for all of them, with the bounds of those triangles.
fn material_where(scene: &Scene, pick: impl Fn(Vec3) -> bool) -> (Material, Vec3, Vec3) {
    let mut found = None;
    let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for (t, p) in scene.triangles.positions.iter().enumerate() {
        let c = (p[0] + p[1] + p[2]) / 3.0;
        if pick(c) {
            let m = scene.triangles.material[t];
            assert_eq!(*found.get_or_insert(m), m, "triangles of one primitive have different materials");
            for q in p {
                lo = lo.min(*q);
                hi = hi.max(*q);
            }
        }
    }
    let m = found.expect("no triangle matches");
    (*scene.material(m), lo, hi)
}

fn check_test_scene(scene: &Scene) {
    // Floor: Lambertian with the base colour, single sided (the glTF default).
    let (floor, lo, hi) = material_where(scene, |c| c.y.abs() < 1e-6 && c.z.abs() > 0.6);
    assert_eq!(floor.kind, MaterialKind::Diffuse { reflectance: Rgb::new(0.8, 0.7, 0.6) });
    assert!(!floor.two_sided);
    assert!(floor.emission.is_black());
    assert!(close(lo, Vec3::new(-2.0, 0.0, -2.0)) && close(hi, Vec3::new(2.0, 0.0, 2.0)));

    // Panel: emissiveFactor 1 times emissive strength 5, keeping its BSDF.
    let (panel, lo, hi) = material_where(scene, |c| (c.y - 3.0).abs() < 1e-5);
    assert!(close_rgb(panel.emission, Rgb::splat(5.0)));
    assert_eq!(panel.kind, MaterialKind::Diffuse { reflectance: Rgb::splat(0.5) });
    assert!(close(lo, Vec3::new(-0.5, 3.0, -0.5)) && close(hi, Vec3::new(0.5, 3.0, 0.5)));

    // Glass cube: transmission with IOR 1.33 tinted by the base colour,
    // placed by translation and scale.
    let (glass, lo, hi) =
        material_where(scene, |c| c.x > 0.45 && c.x < 1.55 && c.y > 0.0 && c.y < 1.0 + 1e-5 && c.z.abs() < 0.55);
    assert_eq!(glass.kind, MaterialKind::Dielectric { ior: 1.33, tint: Rgb::new(0.9, 1.0, 0.95), cauchy_b: 0.0 });
    assert!(close(lo, Vec3::new(0.5, 0.0, -0.5)) && close(hi, Vec3::new(1.5, 1.0, 0.5)), "{lo} {hi}");

    // Mirror: the child's translation, then the parent's scale of 2 and
    // translation, give x in [-1, 1], y in [0, 2] at z = -2.
    let (mirror, lo, hi) = material_where(scene, |c| (c.z + 2.0).abs() < 1e-5);
    assert_eq!(mirror.kind, MaterialKind::Mirror { reflectance: Rgb::splat(0.9) });
    assert!(mirror.two_sided);
    assert!(close(lo, Vec3::new(-1.0, 0.0, -2.0)) && close(hi, Vec3::new(1.0, 2.0, -2.0)), "{lo} {hi}");
    // The mirror still faces +z after the transforms.
    let t = scene.triangles.positions.iter().find(|p| (p[0].z + 2.0).abs() < 1e-5).unwrap();
    assert!((t[1] - t[0]).cross(t[2] - t[0]).z > 0.0);

    // The floor faces up: its winding survives the load.
    let t = scene
        .triangles
        .positions
        .iter()
        .find(|p| p[0].y.abs() < 1e-6 && p[1].y.abs() < 1e-6 && p[2].y.abs() < 1e-6)
        .unwrap();
    assert!((t[1] - t[0]).cross(t[2] - t[0]).y > 0.0);

    assert!(close(scene.bounds.0, Vec3::new(-2.0, 0.0, -2.0)), "{:?}", scene.bounds);
    assert!(close(scene.bounds.1, Vec3::new(2.0, 3.0, 2.0)), "{:?}", scene.bounds);

    // Camera: glTF cameras look along local -Z; rotated 30 degrees about +y.
    let cam = &scene.camera;
    assert!(close(cam.position, Vec3::new(0.0, 1.0, 5.0)));
    let a = 30f32.to_radians();
    assert!(close(cam.forward, Vec3::new(-a.sin(), 0.0, -a.cos())), "{}", cam.forward);
    assert!(close(cam.up, Vec3::Y));
    assert!((cam.fov_y - 0.7).abs() < 1e-6);
    assert_eq!((cam.width, cam.height), (768, 512));
}

fn check_lights(scene: &Scene, scale: f32) {
    let lights = &scene.lights.lights;
    assert_eq!(lights.len(), 4, "{lights:?}");
    // The emissive panel comes first, as an area light of area 1.
    match lights[0] {
        Light::Area { radiance, area, count, .. } => {
            assert!(close_rgb(radiance, Rgb::splat(5.0)));
            assert!((area - 1.0).abs() < 1e-5);
            assert_eq!(count, 2);
        }
        other => panic!("expected the area light first, got {other:?}"),
    }
    // Then the punctual lights in node order.
    match lights[1] {
        Light::Point { position, intensity } => {
            assert!(close(position, Vec3::new(0.0, 2.0, 1.0)));
            assert!(close_rgb(intensity, Rgb::splat(683.0 * scale)), "{intensity:?}");
        }
        other => panic!("expected the point light, got {other:?}"),
    }
    match lights[2] {
        Light::Spot { position, direction, intensity, cos_inner, cos_outer } => {
            assert!(close(position, Vec3::new(1.0, 2.0, 0.0)));
            assert!(close(direction, Vec3::NEG_Y), "{direction}");
            assert!(close_rgb(intensity, Rgb::new(100.0, 50.0, 25.0) * scale));
            assert!((cos_inner - 0.2f32.cos()).abs() < 1e-6);
            assert!((cos_outer - 0.5f32.cos()).abs() < 1e-6);
        }
        other => panic!("expected the spot light, got {other:?}"),
    }
    match lights[3] {
        Light::Directional { direction, irradiance } => {
            assert!(close(direction, Vec3::NEG_X), "{direction}");
            assert!(close_rgb(irradiance, Rgb::splat(683.0 * scale)));
        }
        other => panic!("expected the directional light, got {other:?}"),
    }
}

// ---------------------------------------------------------------------------
// Valid files.

#[test]
fn gltf_with_a_data_uri_maps_materials_lights_camera_and_hierarchy() {
    let dir = temp_dir("gltf", "data_uri");
    let path = dir.join("scene.gltf");
    test_scene().write_gltf(&path);
    let scene = load_safely_with(&path, &PHOTOMETRIC).unwrap();
    check_test_scene(&scene);
    // Photometric: 683 cd is 1 W/sr, 683 lux is 1 W/m^2.
    check_lights(&scene, 1.0 / 683.0);
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn raw_light_units_take_intensities_as_radiometric() {
    let dir = temp_dir("gltf", "raw_units");
    let path = dir.join("scene.gltf");
    test_scene().write_gltf(&path);
    let scene = load_safely_with(&path, &RAW).unwrap();
    check_lights(&scene, 1.0);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn glb_loads_the_same_scene() {
    let dir = temp_dir("gltf", "glb");
    let path = dir.join("scene.glb");
    test_scene().write_glb(&path);
    let scene = load_safely_with(&path, &PHOTOMETRIC).unwrap();
    check_test_scene(&scene);
    check_lights(&scene, 1.0 / 683.0);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn gltf_with_an_external_buffer_file_loads() {
    let dir = temp_dir("gltf", "external");
    let doc = test_scene();
    std::fs::write(dir.join("scene data.bin"), &doc.bin).unwrap();
    let path = dir.join("scene.gltf");
    std::fs::write(&path, serde_json::to_vec(&doc.json(Some("scene%20data.bin".into()))).unwrap()).unwrap();
    let scene = load_safely_with(&path, &PHOTOMETRIC).unwrap();
    check_test_scene(&scene);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn rough_metal_and_rough_transmission_map_to_the_glossy_materials() {
    let dir = temp_dir("gltf", "glossy");
    let path = dir.join("glossy.gltf");
    minimal(|d| {
        let metal = d.material(json!({
            "name": "brushed",
            "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.6, 0.3, 1.0], "metallicFactor": 1.0, "roughnessFactor": 0.5}
        }));
        let frosted = d.material(json!({
            "name": "frosted",
            "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 0.25},
            "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0}, "KHR_materials_ior": {"ior": 1.33}}
        }));
        let a = d.mesh(&[[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, 1.0, -1.0]], &[0, 1, 2], Some(metal));
        d.root(json!({"mesh": a}));
        let b = d.mesh(&[[0.0, 0.0, -2.0], [1.0, 0.0, -2.0], [0.0, 1.0, -2.0]], &[0, 1, 2], Some(frosted));
        d.root(json!({"mesh": b}));
    })
    .write_gltf(&path);
    let scene = load_safely_with(&path, &PHOTOMETRIC).unwrap();
    let (metal, _, _) = material_where(&scene, |c| (c.z + 1.0).abs() < 1e-6);
    let MaterialKind::Conductor { eta, k, roughness } = metal.kind else { panic!("{:?}", metal.kind) };
    assert_eq!(roughness, 0.5);
    // The fitted index reflects the base colour at normal incidence.
    let f0 = caustic_materials::fresnel::conductor_rgb(1.0, eta, k);
    assert!((f0 - Rgb::new(0.9, 0.6, 0.3)).map(f32::abs).max_component() < 1e-3, "{f0:?}");
    let (glass, _, _) = material_where(&scene, |c| (c.z + 2.0).abs() < 1e-6);
    assert_eq!(
        glass.kind,
        MaterialKind::RoughDielectric { ior: 1.33, tint: Rgb::WHITE, roughness: 0.25, cauchy_b: 0.0 }
    );
    let _ = std::fs::remove_dir_all(dir);
}

/// A minimal scene: one emissive triangle, plus whatever `extra` adds.
fn minimal(extra: impl FnOnce(&mut Doc)) -> Doc {
    let mut d = Doc::default();
    let m = d.material(json!({"name": "lamp", "emissiveFactor": [1.0, 1.0, 1.0]}));
    let lamp = d.mesh(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], &[0, 1, 2], Some(m));
    d.root(json!({"mesh": lamp}));
    extra(&mut d);
    d
}

#[test]
fn a_primitive_without_material_gets_the_gltf_default_material() {
    let dir = temp_dir("gltf", "default_material");
    let path = dir.join("default.gltf");
    minimal(|d| {
        let plain = d.mesh(&[[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, 1.0, -1.0]], &[0, 1, 2], None);
        d.root(json!({"mesh": plain}));
    })
    .write_gltf(&path);
    let scene = load_safely_with(&path, &PHOTOMETRIC).unwrap();
    let (m, _, _) = material_where(&scene, |c| (c.z + 1.0).abs() < 1e-6);
    // White, metallic 1, roughness 1: by the rule a white Lambertian, single sided.
    assert_eq!(m.kind, MaterialKind::Diffuse { reflectance: Rgb::WHITE });
    assert!(!m.two_sided);
    assert!(m.emission.is_black());
    // The lamp material names no metallicFactor or roughnessFactor either
    // (defaults 1 and 1), so it is a white rough conductor.
    let (lamp, _, _) = material_where(&scene, |c| c.z.abs() < 1e-6);
    assert!(matches!(lamp.kind, MaterialKind::Conductor { roughness, .. } if roughness == 1.0), "{:?}", lamp.kind);
    // No camera: the builder frames the scene, and says so.
    assert!(scene.warnings.iter().any(|w| w.contains("no camera")), "{:?}", scene.warnings);
    assert_eq!((scene.camera.width, scene.camera.height), (512, 512));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_rough_metal_is_a_conductor() {
    let dir = temp_dir("gltf", "rough_metal");
    let path = dir.join("metal.gltf");
    minimal(|d| {
        let m = d.material(json!({
            "name": "brushed",
            "pbrMetallicRoughness": {
                "baseColorFactor": [0.6, 0.6, 0.6, 1.0], "metallicFactor": 1.0, "roughnessFactor": 0.4
            }
        }));
        let a = d.mesh(&[[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, 1.0, -1.0]], &[0, 1, 2], Some(m));
        let b = d.mesh(&[[0.0, 0.0, -2.0], [1.0, 0.0, -2.0], [0.0, 1.0, -2.0]], &[0, 1, 2], Some(m));
        d.root(json!({"mesh": a}));
        d.root(json!({"mesh": b}));
    })
    .write_gltf(&path);
    let scene = load_safely_with(&path, &PHOTOMETRIC).unwrap();
    let (m, _, _) = material_where(&scene, |c| (c.z + 1.0).abs() < 1e-6);
    assert!(matches!(m.kind, MaterialKind::Conductor { roughness, .. } if roughness == 0.4), "{:?}", m.kind);
    assert_eq!(scene.warnings.len(), 1, "only the missing camera: {:?}", scene.warnings);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn non_triangle_primitives_are_skipped_with_a_warning() {
    let dir = temp_dir("gltf", "lines");
    let path = dir.join("lines.gltf");
    minimal(|d| {
        let pos = d.positions(&[[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]);
        d.meshes.push(json!({"name": "wire", "primitives": [{"attributes": {"POSITION": pos}, "mode": 1}]}));
        d.root(json!({"mesh": d.meshes.len() - 1}));
    })
    .write_gltf(&path);
    let scene = load_safely_with(&path, &PHOTOMETRIC).unwrap();
    assert_eq!(scene.triangles.positions.len(), 1);
    assert!(scene.warnings.iter().any(|w| w.contains("wire") && w.contains("TRIANGLES")), "{:?}", scene.warnings);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn primitives_without_indices_use_sequential_ones_and_instances_share_a_mesh() {
    let dir = temp_dir("gltf", "instances");
    let path = dir.join("instances.gltf");
    let mut d = Doc::default();
    let m = d.material(json!({"emissiveFactor": [2.0, 2.0, 2.0], "pbrMetallicRoughness": {"metallicFactor": 0.0}}));
    let pos = d.positions(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
    d.meshes.push(json!({"primitives": [{"attributes": {"POSITION": pos}, "material": m}]}));
    d.root(json!({"mesh": 0, "translation": [0.0, 0.0, 1.0]}));
    // A mirroring instance: the winding is flipped so the front stays in front.
    d.root(json!({"mesh": 0, "scale": [-1.0, 1.0, 1.0]}));
    d.write_gltf(&path);
    let scene = load_safely_with(&path, &PHOTOMETRIC).unwrap();
    assert_eq!(scene.triangles.positions.len(), 2);
    assert_eq!(scene.lights.lights.len(), 2);
    for t in &scene.triangles.positions {
        // Both instances face +z.
        assert!((t[1] - t[0]).cross(t[2] - t[0]).z > 0.0, "{t:?}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn an_orthographic_camera_falls_back_to_the_framing_camera() {
    let dir = temp_dir("gltf", "ortho");
    let path = dir.join("ortho.gltf");
    minimal(|d| {
        d.cameras.push(
            json!({"type": "orthographic", "orthographic": {"xmag": 1.0, "ymag": 1.0, "znear": 0.1, "zfar": 10.0}}),
        );
        d.root(json!({"camera": 0, "translation": [0.0, 0.0, 3.0]}));
    })
    .write_gltf(&path);
    let scene = load_safely_with(&path, &PHOTOMETRIC).unwrap();
    assert!(scene.warnings.iter().any(|w| w.contains("orthographic")), "{:?}", scene.warnings);
    // The framing camera looks at the scene from +z.
    assert!(close(scene.camera.forward, Vec3::NEG_Z));
    assert_eq!((scene.camera.width, scene.camera.height), (512, 512));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn the_first_camera_in_depth_first_order_is_used_and_has_a_square_image_without_aspect() {
    let dir = temp_dir("gltf", "camera_order");
    let path = dir.join("cameras.gltf");
    minimal(|d| {
        d.cameras.push(json!({"type": "perspective", "perspective": {"yfov": 0.5, "znear": 0.1}}));
        d.cameras.push(json!({"type": "perspective", "perspective": {"yfov": 0.9, "znear": 0.1}}));
        // The child of the first root is reached before the second root.
        let deep = d.node(json!({"camera": 0, "translation": [0.0, 0.0, 4.0]}));
        d.root(json!({"children": [deep], "translation": [1.0, 0.0, 0.0]}));
        d.root(json!({"camera": 1, "translation": [0.0, 0.0, 9.0]}));
    })
    .write_gltf(&path);
    let scene = load_safely_with(&path, &PHOTOMETRIC).unwrap();
    assert!(close(scene.camera.position, Vec3::new(1.0, 0.0, 4.0)));
    assert!((scene.camera.fov_y - 0.5).abs() < 1e-6);
    assert_eq!((scene.camera.width, scene.camera.height), (512, 512));
    let _ = std::fs::remove_dir_all(dir);
}

// ---------------------------------------------------------------------------
// Malformed files: each is an error naming the file, never a panic.

#[test]
fn not_json_is_an_error() {
    let dir = temp_dir("gltf", "not_json");
    let path = dir.join("garbage.gltf");
    std::fs::write(&path, "this is not JSON {").unwrap();
    let msg = load_err(&path);
    assert!(msg.contains("glTF"), "{msg}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn json_that_is_not_gltf_is_an_error() {
    let dir = temp_dir("gltf", "not_gltf");
    let path = dir.join("other.gltf");
    std::fs::write(&path, r#"{"name": "a package manifest", "version": "1.0.0"}"#).unwrap();
    let msg = load_err(&path);
    assert!(msg.contains("asset"), "{msg}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_buffer_pointing_at_a_missing_file_is_an_error() {
    let dir = temp_dir("gltf", "missing_buffer");
    let path = dir.join("missing.gltf");
    let doc = minimal(|_| {});
    std::fs::write(&path, serde_json::to_vec(&doc.json(Some("nowhere.bin".into()))).unwrap()).unwrap();
    let msg = load_err(&path);
    assert!(msg.contains("nowhere.bin"), "{msg}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn an_accessor_out_of_range_is_an_error() {
    let dir = temp_dir("gltf", "accessor_range");
    let path = dir.join("range.gltf");
    let doc = minimal(|_| {});
    let mut json = doc.json(Some(doc.data_uri()));
    json["accessors"][0]["count"] = json!(1000);
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    let msg = load_err(&path);
    assert!(msg.contains("out of range"), "{msg}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_nan_position_is_an_error() {
    let dir = temp_dir("gltf", "nan");
    let path = dir.join("nan.gltf");
    let mut d = Doc::default();
    let m = d.material(json!({"emissiveFactor": [1.0, 1.0, 1.0]}));
    let mesh = d.mesh(&[[0.0, 0.0, 0.0], [f32::NAN, 0.0, 0.0], [0.0, 1.0, 0.0]], &[0, 1, 2], Some(m));
    d.root(json!({"mesh": mesh}));
    d.write_gltf(&path);
    let msg = load_err(&path);
    assert!(msg.contains("not finite"), "{msg}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_zero_area_emissive_primitive_is_an_error() {
    let dir = temp_dir("gltf", "zero_area");
    let path = dir.join("flat.gltf");
    let mut d = Doc::default();
    let m = d.material(json!({"emissiveFactor": [1.0, 1.0, 1.0]}));
    let mesh = d.mesh(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]], &[0, 1, 2], Some(m));
    d.root(json!({"mesh": mesh}));
    d.write_gltf(&path);
    let msg = load_err(&path);
    assert!(msg.contains("zero-area light"), "{msg}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_node_cycle_is_an_error() {
    let dir = temp_dir("gltf", "cycle");
    let path = dir.join("cycle.gltf");
    let doc = minimal(|d| {
        d.root(json!({"name": "a", "children": [2]}));
        d.node(json!({"name": "b", "children": [1]}));
    });
    doc.write_gltf(&path);
    let msg = load_err(&path);
    assert!(msg.contains("cycle"), "{msg}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_scene_with_no_light_is_an_error() {
    let dir = temp_dir("gltf", "no_light");
    let path = dir.join("dark.gltf");
    let mut d = Doc::default();
    let mesh = d.mesh(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], &[0, 1, 2], None);
    d.root(json!({"mesh": mesh}));
    d.write_gltf(&path);
    let msg = load_err(&path);
    assert!(msg.contains("no light"), "{msg}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn truncated_and_corrupted_glb_files_never_panic() {
    let dir = temp_dir("gltf", "glb_corrupt");
    let good = {
        let d = test_scene();
        glb(&serde_json::to_vec(&d.json(None)).unwrap(), &d.bin)
    };
    let path = dir.join("broken.glb");
    // Every truncation point in the headers, then a sample through the rest.
    let cuts = (0..40).chain((40..good.len()).step_by(37));
    for cut in cuts {
        std::fs::write(&path, &good[..cut]).unwrap();
        load_err(&path);
    }
    // A header that declares a length shorter than itself.
    let mut short = good.clone();
    short[8..12].copy_from_slice(&4u32.to_le_bytes());
    std::fs::write(&path, &short).unwrap();
    load_err(&path);
    // Byte flips anywhere may load or fail, but must not panic.
    let mut state = 0x2545_f491_4f6c_dd1du64;
    for _ in 0..200 {
        let mut bytes = good.clone();
        for _ in 0..3 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let at = (state % bytes.len() as u64) as usize;
            bytes[at] ^= (state >> 32) as u8 | 1;
        }
        std::fs::write(&path, &bytes).unwrap();
        let _ = load_safely_with(&path, &PHOTOMETRIC);
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// A change to a valid document.
type Mutation = Box<dyn Fn(&mut Value)>;

#[test]
fn inconsistent_accessors_and_nodes_never_panic() {
    let dir = temp_dir("gltf", "mutations");
    let path = dir.join("mutated.gltf");
    let doc = test_scene();
    let base = doc.json(Some(doc.data_uri()));
    let mutations: Vec<(&str, Mutation)> = vec![
        ("zero count", Box::new(|j| j["accessors"][0]["count"] = json!(0))),
        ("huge count", Box::new(|j| j["accessors"][0]["count"] = json!(1u64 << 60))),
        ("byte positions", Box::new(|j| j["accessors"][0]["componentType"] = json!(5121))),
        ("vec2 positions", Box::new(|j| j["accessors"][0]["type"] = json!("VEC2"))),
        ("mat4 positions", Box::new(|j| j["accessors"][0]["type"] = json!("MAT4"))),
        ("float indices", Box::new(|j| j["accessors"][1]["componentType"] = json!(5126))),
        ("vec3 indices", Box::new(|j| j["accessors"][1]["type"] = json!("VEC3"))),
        ("tiny stride", Box::new(|j| j["bufferViews"][0]["byteStride"] = json!(4))),
        ("huge offset", Box::new(|j| j["accessors"][0]["byteOffset"] = json!(1u64 << 62))),
        ("view outside buffer", Box::new(|j| j["bufferViews"][0]["byteOffset"] = json!(1u64 << 40))),
        ("huge view", Box::new(|j| j["bufferViews"][0]["byteLength"] = json!(u64::MAX))),
        ("index past vertices", Box::new(|j| j["accessors"][1]["bufferView"] = json!(0))),
        (
            "no buffer view",
            Box::new(|j| j["accessors"][0].as_object_mut().unwrap().remove("bufferView").map(|_| ()).unwrap()),
        ),
        (
            "sparse without view",
            Box::new(|j| {
                j["accessors"][0].as_object_mut().unwrap().remove("bufferView");
                j["accessors"][0]["sparse"] = json!({"count": 5, "indices": {"bufferView": 1, "componentType": 5125}, "values": {"bufferView": 0}});
            }),
        ),
        ("zero quaternion", Box::new(|j| j["nodes"][5]["rotation"] = json!([0.0, 0.0, 0.0, 0.0]))),
        ("huge scale", Box::new(|j| j["nodes"][2]["scale"] = json!([1e39, 1.0, 1.0]))),
        ("zero scale camera", Box::new(|j| j["nodes"][8]["scale"] = json!([0.0, 0.0, 0.0]))),
        ("zero scale light", Box::new(|j| j["nodes"][6]["scale"] = json!([0.0, 0.0, 0.0]))),
        ("self child", Box::new(|j| j["nodes"][0]["children"] = json!([0]))),
        ("child out of range", Box::new(|j| j["nodes"][0]["children"] = json!([99]))),
        ("light out of range", Box::new(|j| j["nodes"][5]["extensions"]["KHR_lights_punctual"]["light"] = json!(99))),
        (
            "spot without cone",
            Box::new(|j| {
                j["extensions"]["KHR_lights_punctual"]["lights"][1]
                    .as_object_mut()
                    .unwrap()
                    .remove("spot")
                    .map(|_| ())
                    .unwrap()
            }),
        ),
        (
            "inverted cone",
            Box::new(|j| j["extensions"]["KHR_lights_punctual"]["lights"][1]["spot"]["innerConeAngle"] = json!(1.0)),
        ),
        (
            "negative intensity",
            Box::new(|j| j["extensions"]["KHR_lights_punctual"]["lights"][0]["intensity"] = json!(-1.0)),
        ),
        ("zero aspect", Box::new(|j| j["cameras"][0]["perspective"]["aspectRatio"] = json!(0.0))),
        ("huge fov", Box::new(|j| j["cameras"][0]["perspective"]["yfov"] = json!(4.0))),
        (
            "albedo above one",
            Box::new(|j| j["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = json!([2.0, 0.0, 0.0, 1.0])),
        ),
        ("negative emission", Box::new(|j| j["materials"][1]["emissiveFactor"] = json!([-1.0, 0.0, 0.0]))),
        ("zero ior", Box::new(|j| j["materials"][2]["extensions"]["KHR_materials_ior"]["ior"] = json!(0.0))),
        (
            "no scenes",
            Box::new(|j| {
                j.as_object_mut().unwrap().remove("scenes");
                j.as_object_mut().unwrap().remove("scene");
            }),
        ),
        ("bad percent escape", Box::new(|j| j["buffers"][0]["uri"] = json!("%FF%FE.bin"))),
        ("unsupported scheme", Box::new(|j| j["buffers"][0]["uri"] = json!("https://example.com/a.bin"))),
        ("bad base64", Box::new(|j| j["buffers"][0]["uri"] = json!("data:application/octet-stream;base64,@@@@"))),
        ("short buffer", Box::new(|j| j["buffers"][0]["byteLength"] = json!(1u64 << 20))),
        ("required extension", Box::new(|j| j["extensionsRequired"] = json!(["KHR_draco_mesh_compression"]))),
        ("glTF 1", Box::new(|j| j["asset"]["version"] = json!("1.0"))),
        ("bad mode", Box::new(|j| j["meshes"][0]["primitives"][0]["mode"] = json!(99))),
        ("material out of range", Box::new(|j| j["meshes"][0]["primitives"][0]["material"] = json!(99))),
    ];
    let mut loaded = 0;
    for (what, mutate) in &mutations {
        let mut j = base.clone();
        mutate(&mut j);
        std::fs::write(&path, serde_json::to_vec(&j).unwrap()).unwrap();
        let r = std::panic::catch_unwind(|| load(&path, &PHOTOMETRIC));
        match r {
            Err(_) => panic!("mutation `{what}` panicked"),
            Ok(Ok(_)) => loaded += 1,
            Ok(Err(e)) => assert!(e.to_string().contains("mutated.gltf"), "mutation `{what}`: {e}"),
        }
    }
    // Most mutations are fatal; a few (a view-less accessor, no scenes) are
    // repaired with a warning.
    assert!(loaded < mutations.len() / 2, "{loaded} of {} mutations loaded", mutations.len());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn khr_materials_dispersion_is_read_written_and_validated() {
    let dir = temp_dir("gltf", "dispersion");
    let path = dir.join("dispersion.gltf");
    minimal(|d| {
        let prism = d.material(json!({
            "name": "prism",
            "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 0.0},
            "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0}, "KHR_materials_ior": {"ior": 1.6},
                           "KHR_materials_dispersion": {"dispersion": 0.5}}
        }));
        let a = d.mesh(&[[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, 1.0, -1.0]], &[0, 1, 2], Some(prism));
        d.root(json!({"mesh": a}));
    })
    .write_gltf(&path);
    let scene = load_safely_with(&path, &PHOTOMETRIC).unwrap();
    let (glass, _, _) = material_where(&scene, |c| (c.z + 1.0).abs() < 1e-6);
    let MaterialKind::Dielectric { ior, cauchy_b, .. } = glass.kind else { panic!("{:?}", glass.kind) };
    // dispersion = 20 / V_d, so V_d = 40.
    assert_eq!(ior, 1.6);
    assert!((caustic_materials::abbe_from_cauchy_b(ior, cauchy_b) - 40.0).abs() < 1e-3, "{cauchy_b}");
    // The writer stores it back, and reading the file again gives it.
    let glb = dir.join("again.glb");
    caustic_scene::write_glb(&scene, &glb).unwrap();
    let again = load_safely_with(&glb, &PHOTOMETRIC).unwrap();
    let (glass, _, _) = material_where(&again, |c| (c.z + 1.0).abs() < 1e-6);
    let MaterialKind::Dielectric { cauchy_b: b2, .. } = glass.kind else { panic!("{:?}", glass.kind) };
    assert!((b2 - cauchy_b).abs() < 1e-6 * cauchy_b, "{b2} against {cauchy_b}");
    for (i, value) in [json!(-0.5), json!("strong"), json!(1000.0)].into_iter().enumerate() {
        let path = dir.join(format!("bad{i}.gltf"));
        minimal(|d| {
            let prism = d.material(json!({
                "name": "prism",
                "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 0.0},
                "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0},
                               "KHR_materials_dispersion": {"dispersion": value}}
            }));
            let a = d.mesh(&[[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, 1.0, -1.0]], &[0, 1, 2], Some(prism));
            d.root(json!({"mesh": a}));
        })
        .write_gltf(&path);
        let e = load_err(&path);
        assert!(e.contains("material `prism`"), "{value}: {e}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn every_extension_used_is_read_or_reported_once_and_an_unreadable_required_one_is_an_error() {
    let dir = temp_dir("gltf", "extensions");
    let path = dir.join("extensions.gltf");
    minimal(|d| {
        let glass = d.material(json!({
            "name": "green glass",
            "pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 1.0], "roughnessFactor": 0.0},
            "extensions": {
                "KHR_materials_transmission": {"transmissionFactor": 1.0},
                "KHR_materials_volume": {"attenuationColor": [0.5, 0.8, 1.0], "attenuationDistance": 0.25},
                "KHR_materials_specular": {"specularFactor": 0.5},
                "KHR_materials_clearcoat": {"clearcoatFactor": 1.0}
            }
        }));
        let (p, i) = cube();
        let m = d.mesh(&p, &i, Some(glass));
        d.root(json!({"mesh": m, "translation": [0.0, 0.0, -3.0]}));
    })
    .write_gltf(&path);
    let mut doc: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let used = doc["extensionsUsed"].as_array_mut().unwrap();
    for e in ["KHR_materials_volume", "KHR_materials_specular", "KHR_materials_clearcoat", "EXT_made_up"] {
        used.push(json!(e));
    }
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let scene = load_safely_with(&path, &PHOTOMETRIC).unwrap();
    // Read: the volume's absorption, -ln(colour) / distance per channel.
    let glass = scene.materials.iter().find(|m| m.is_dielectric()).expect("the glass");
    let want = [0.5f32, 0.8, 1.0].map(|c| -c.ln() / 0.25);
    for (g, w) in glass.absorption.back.to_array().iter().zip(want) {
        assert!((g - w).abs() <= 1e-5 * (1.0 + w), "absorption {:?}, want {want:?}", glass.absorption.back);
    }
    assert!(scene.extensions.contains(&("KHR_materials_volume".to_string(), true)), "{:?}", scene.extensions);
    // Reported once each, saying what is rendered instead.
    for (name, what) in [
        ("KHR_materials_specular", "Fresnel"),
        ("KHR_materials_clearcoat", "base material"),
        ("EXT_made_up", "not known"),
    ] {
        let n = scene.warnings.iter().filter(|w| w.contains(name)).count();
        assert_eq!(n, 1, "{name}: {:?}", scene.warnings);
        assert!(scene.warnings.iter().any(|w| w.contains(name) && w.contains(what)), "{:?}", scene.warnings);
        assert!(scene.extensions.contains(&(name.to_string(), false)));
    }
    let info = caustic_scene::SceneFeatures::of(&scene).to_string();
    assert!(info.contains("absorbing glass: yes (green glass"), "{info}");
    assert!(info.contains("KHR_materials_volume") && info.contains("EXT_made_up"), "{info}");
    // A required extension that cannot be read is an error naming it and the file.
    doc["extensionsRequired"] = json!(["EXT_made_up"]);
    std::fs::write(&path, serde_json::to_vec(&doc).unwrap()).unwrap();
    let e = load_err(&path);
    assert!(e.contains("requires the extension EXT_made_up"), "{e}");
    let _ = std::fs::remove_dir_all(dir);
}
