//! A glTF file written by another tool (trimesh 5.2.5, see
//! `tests/data/make_trimesh_scene.py`) loads with the documented mapping
//! and renders.

use caustic_materials::MaterialKind;
use caustic_math::Vec3;
use caustic_render::{Integrator, PhotonMappingSettings};
use caustic_scene::{Light, LoadOptions};
use caustic_tests::{all_valid, render_with};
use std::path::Path;

fn load() -> caustic_scene::Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/trimesh-scene.glb");
    caustic_scene::load(&path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn materials_camera_and_lights_follow_the_mapping() {
    let s = load();
    let kinds: Vec<MaterialKind> = s.triangles.material.iter().map(|m| s.materials[m.0 as usize].kind).collect();
    // Floor: metallic 0, roughness 1: Lambertian with the base colour.
    assert!(kinds
        .iter()
        .any(|k| matches!(k, MaterialKind::Diffuse { reflectance } if (reflectance.g - 0.50196).abs() < 1e-4)));
    // Ball: metallic 1, roughness 0: a perfect mirror with the base colour.
    assert!(kinds
        .iter()
        .any(|k| matches!(k, MaterialKind::Mirror { reflectance } if (reflectance.r - 0.90196).abs() < 1e-4)));
    // The emissive box is the scene's one light, an area light with radiance emissiveFactor.
    assert_eq!(s.lights.lights.len(), 1);
    let Light::Area { radiance, area, .. } = s.lights.lights[0] else { panic!("expected an area light") };
    assert!((radiance.to_array()[1] - 0.8).abs() < 1e-6);
    assert!((area - (2.0 * 0.25 + 4.0 * 0.5 * 0.02)).abs() < 1e-4, "area {area}");
    // The camera: yfov 45 degrees, aspect 4:3 at a height of 512, placed by its node matrix.
    assert_eq!((s.camera.width, s.camera.height), (683, 512));
    assert!((s.camera.fov_y - std::f32::consts::FRAC_PI_4).abs() < 1e-6);
    assert!((s.camera.position - Vec3::new(0.0, 2.417702, 3.510330)).length() < 1e-4);
    assert!((s.camera.forward - Vec3::new(0.0, -0.479426, -0.877583)).length() < 1e-4);
}

#[test]
fn it_renders_with_the_emitter_at_its_radiance() {
    let mut s = load();
    s.camera.width = 96;
    s.camera.height = 72;
    let out = render_with(
        &s,
        Integrator::Ppm,
        4,
        PhotonMappingSettings { photons_per_pass: 100_000, ..Default::default() },
        2,
    );
    assert!(all_valid(&out.image));
    // A pixel entirely on the emitter's top face sees exactly its
    // radiance (1, 0.8, 0.6): the face is black, so nothing is reflected.
    let brightest = out.image.pixels.iter().copied().max_by(|a, b| a.r.total_cmp(&b.r)).unwrap();
    assert!(
        (brightest.r - 1.0).abs() < 1e-5 && (brightest.g - 0.8).abs() < 1e-5 && (brightest.b - 0.6).abs() < 1e-5,
        "{brightest:?}"
    );
    // The floor is lit.
    assert!(out.image.mean().g > 1e-3);
}
