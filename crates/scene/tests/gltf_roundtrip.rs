//! Every shipped scene written as glTF by `to_glb` reads back as the same
//! scene: the same triangles, materials, lights and camera.

use caustic_materials::MaterialKind;
use caustic_scene::{load, LoadOptions, Scene};
use std::path::PathBuf;

fn scene_files() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path().join("scene.toml")).filter(|p| p.exists()).collect();
    files.sort();
    assert!(files.len() >= 6, "the reference scenes are missing from {}", dir.display());
    files
}

fn total_power(s: &Scene) -> f64 {
    s.lights.lights.iter().map(|l| s.lights.power(l)).sum()
}

fn kind_name(k: &MaterialKind) -> &'static str {
    match k {
        MaterialKind::Diffuse { .. } => "diffuse",
        MaterialKind::Mirror { .. } => "mirror",
        MaterialKind::Dielectric { .. } => "dielectric",
        MaterialKind::Conductor { .. } => "conductor",
        MaterialKind::RoughDielectric { .. } => "rough dielectric",
    }
}

#[test]
fn every_scene_survives_a_round_trip_through_glb() {
    let tmp = std::env::temp_dir().join(format!("caustic-roundtrip-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    for file in scene_files() {
        let name = file.parent().unwrap().file_name().unwrap().to_string_lossy().into_owned();
        let a = load(&file, &LoadOptions::default()).unwrap();
        let glb = tmp.join(format!("{name}.glb"));
        caustic_scene::write_glb(&a, &glb).unwrap();
        let b = load(&glb, &LoadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(b.warnings.is_empty(), "{name}: warnings {:?}", b.warnings);

        // Spherical lights become meshes; everything else keeps its triangles.
        let sphere_tris =
            a.spheres.len() * caustic_geometry::procedural::sphere(caustic_scene::SPHERE_LIGHT_SEGMENTS).indices.len();
        assert_eq!(b.triangles.positions.len(), a.triangles.positions.len() + sphere_tris, "{name}: triangle count");
        let area = |s: &Scene| -> f64 {
            s.triangles.positions.iter().map(|p| 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length() as f64).sum()
        };
        let sphere_area: f64 =
            a.spheres.iter().map(|s| 4.0 * std::f64::consts::PI * (s.sphere.radius as f64).powi(2)).sum();
        let (ea, eb) = (area(&a) + sphere_area, area(&b));
        assert!((ea - eb).abs() <= 2e-3 * ea, "{name}: surface area {ea} against {eb}");

        let mut ka: Vec<_> = a.materials.iter().map(|m| kind_name(&m.kind)).collect();
        let mut kb: Vec<_> = b.materials.iter().map(|m| kind_name(&m.kind)).collect();
        ka.sort();
        ka.dedup();
        kb.sort();
        kb.dedup();
        assert_eq!(ka, kb, "{name}: material kinds");

        // Every light keeps its power: faceted sphere lights are enlarged to
        // the sphere's area, and the rest differ only by the float rounding
        // of the 683 lm/W conversion and of summing triangle areas.
        let (pa, pb) = (total_power(&a), total_power(&b));
        assert!((pa - pb).abs() <= 1e-4 * pa, "{name}: light power {pa} against {pb}");

        let (ca, cb) = (&a.camera, &b.camera);
        assert!((ca.position - cb.position).length() < 1e-5, "{name}: camera position");
        assert!((ca.forward - cb.forward).length() < 1e-5, "{name}: camera direction");
        assert!((ca.up - cb.up).length() < 1e-5, "{name}: camera up");
        assert!((ca.fov_y - cb.fov_y).abs() < 1e-6, "{name}: field of view");
        let (ra, rb) = (ca.width as f32 / ca.height as f32, cb.width as f32 / cb.height as f32);
        assert!((ra - rb).abs() < 1e-2, "{name}: aspect ratio {ra} against {rb}");
    }
    std::fs::remove_dir_all(&tmp).ok();
}

#[test]
fn absorbing_glass_survives_a_round_trip_through_glb_as_khr_materials_volume() {
    let text = r#"
[camera]
position = [0.0, 0.0, 4.0]
look_at = [0.0, 0.0, 0.0]
[materials.tinted]
type = "dielectric"
ior = 1.5
absorption = [0.2, 0.7, 15.0]
[materials.floor]
type = "diffuse"
reflectance = 0.5
[[shapes]]
type = "sphere"
material = "tinted"
[[shapes]]
type = "quad"
material = "floor"
scale = 5.0
translate = [0.0, 0.0, -1.0]
[[lights]]
type = "point"
position = [0.0, 0.0, 2.5]
intensity = 10.0
"#;
    let path = std::path::Path::new("tinted.toml");
    let a = caustic_scene::load_toml_str(text, path, std::path::Path::new("."), &LoadOptions::default()).unwrap();
    let tmp = std::env::temp_dir().join(format!("caustic-roundtrip-volume-{}.glb", std::process::id()));
    caustic_scene::write_glb(&a, &tmp).unwrap();
    let bytes = std::fs::read(&tmp).unwrap();
    assert!(String::from_utf8_lossy(&bytes).contains("KHR_materials_volume"));
    let b = load(&tmp, &LoadOptions::default()).unwrap();
    std::fs::remove_file(&tmp).ok();
    assert!(b.absorbing);
    let glass = b.materials.iter().find(|m| m.is_dielectric()).expect("the glass");
    let got = glass.absorption.back.to_array();
    for (g, w) in got.iter().zip([0.2f32, 0.7, 15.0]) {
        assert!((g - w).abs() <= 1e-5 * w, "absorption {got:?}, want [0.2, 0.7, 15]");
    }
}
