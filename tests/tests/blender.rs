//! A scene exported by Blender 3.4's own glTF exporter (`tests/data/blender-room/make.py` builds it): the camera,
//! lights, textures, normal map, tinted glass and HDR sky land where Blender put them, and it renders.

use caustic_materials::MaterialKind;
use caustic_math::{Ray, Rgb, Vec3};
use caustic_render::{Integrator, RenderOptions, Silent};
use caustic_scene::{EnvironmentKind, EnvironmentSource, Light, LoadOptions, Scene};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/blender-room")
}

fn load() -> Scene {
    let environment = Some(EnvironmentSource {
        kind: EnvironmentKind::File(fixture().join("sky.hdr")),
        strength: 1.0,
        rotation_degrees: 0.0,
    });
    let options = LoadOptions { environment, ..Default::default() };
    caustic_scene::load(&fixture().join("room.gltf"), &options).unwrap_or_else(|e| panic!("{e}"))
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).length() < 1e-4
}

#[test]
fn blenders_camera_lights_and_materials_are_where_blender_put_them() {
    let scene = load();
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    // Blender's Z-up (0, -5, 2.5), pitched 70 degrees up from looking down, is glTF's Y-up (0, 2.5, 5) looking
    // 20 degrees below the horizon along -Z, with Blender's 50 mm lens on a 36 mm sensor at 16:9.
    let c = &scene.camera;
    assert!(close(c.position, Vec3::new(0.0, 2.5, 5.0)), "{:?}", c.position);
    let (s, co) = 20f32.to_radians().sin_cos();
    assert!(close(c.forward, Vec3::new(0.0, -s, -co)), "{:?}", c.forward);
    let want_fov = 2.0 * (18.0f32 / 50.0 * 9.0 / 16.0).atan();
    assert!((c.fov_y - want_fov).abs() < 1e-3, "{} vs {want_fov}", c.fov_y);
    assert_eq!((c.width, c.height), (910, 512));
    // Blender's 400 W point light: 400 / 4 pi W/sr, from the exporter's candela at 683 lm/W.
    let point = scene.lights.lights.iter().find_map(|l| match *l {
        Light::Point { position, intensity } => Some((position, intensity)),
        _ => None,
    });
    let (p, i) = point.expect("a point light");
    assert!(close(p, Vec3::new(-1.0, 3.0, 1.0)), "{p:?}");
    assert!((i.g - 400.0 / (4.0 * std::f32::consts::PI)).abs() < 0.05, "{i:?}");
    assert!(scene
        .lights
        .lights
        .iter()
        .any(|l| matches!(l, Light::Spot { position, .. } if close(*position, Vec3::new(1.5, 3.0, 1.5)))));
    assert!(scene.lights.environment.as_ref().is_some_and(|e| (e.width, e.height) == (32, 16)));
    // The glass ball: tinted by its base colour, centred where Blender put it.
    let hit = scene.intersect(&Ray::new(Vec3::new(0.3, 3.0, -0.3), Vec3::NEG_Y)).expect("the ball from above");
    assert!((hit.p.y - 1.2).abs() < 0.01, "{:?}", hit.p);
    assert!(matches!(scene.material_at(&hit).kind, MaterialKind::Dielectric { ior, tint, .. }
        if (ior - 1.5).abs() < 1e-6 && (tint.g - 0.6).abs() < 1e-6 && (tint.b - 0.3).abs() < 1e-6));
    // The floor's checker, texel by texel (closest filtering), and the wall's normal map.
    let floor = |x: f32, z: f32| {
        let hit = scene.intersect(&Ray::new(Vec3::new(x, 0.5, z), Vec3::NEG_Y)).expect("the floor");
        match scene.material_at(&hit).kind {
            MaterialKind::Diffuse { reflectance } => reflectance,
            other => panic!("{other:?}"),
        }
    };
    // The script's pixel values are sRGB-encoded, as Blender takes them for a byte image: 0.9 is linear 0.791.
    let decode = |v: f32| if v <= 0.04045 { v / 12.92 } else { ((v + 0.055) / 1.055).powf(2.4) };
    let (white, blue) = (Rgb::splat(decode(0.9)), Rgb::new(decode(0.05), decode(0.1), decode(0.6)));
    let near = |a: Rgb, b: Rgb| (a.r - b.r).abs().max((a.g - b.g).abs()).max((a.b - b.b).abs()) < 0.02;
    // The 16 x 16 image has squares of 2 texels over the 4 m floor: 0.5 m squares, alternating.
    let a = floor(-1.75, 1.75);
    let b = floor(-1.25, 1.75);
    assert!((near(a, white) && near(b, blue)) || (near(a, blue) && near(b, white)), "{a:?} {b:?}");
    assert!(near(floor(-0.75, 1.75), a) && near(floor(-1.25, 1.25), a));
    assert!(scene.normal_mapped);
    let wall = scene.intersect(&Ray::new(Vec3::new(-1.5, 1.3, 3.0), Vec3::NEG_Z)).expect("the wall");
    assert!((wall.p.z + 2.0).abs() < 1e-4 && wall.ns.dot(wall.ng) < 0.99, "{:?} {:?}", wall.ns, wall.ng);
}

#[test]
fn blenders_scene_renders_with_every_integrator() {
    let mut scene = load();
    scene.camera.width = 48;
    scene.camera.height = 27;
    for integrator in [Integrator::Ppm, Integrator::Pt, Integrator::Bdpt] {
        let options = RenderOptions { integrator, passes: Some(2), seed: 1, ..Default::default() };
        let img = caustic_render::render(&scene, &options, &mut Silent, &AtomicBool::new(false)).unwrap().image;
        assert!(img.pixels.iter().all(|p| p.is_finite()), "{integrator:?}");
        // The bottom rows see the lit floor: bright on average and blue where the checker is.
        let bottom: Vec<Rgb> =
            (20..27).flat_map(|y| (0..48).map(move |x| (x, y))).map(|(x, y)| img.get(x, y)).collect();
        let mean = bottom.iter().fold(Rgb::BLACK, |a, p| a + *p) * (1.0 / bottom.len() as f32);
        assert!(mean.b > mean.r && mean.g > 0.05, "{integrator:?}: {mean:?}");
    }
}
