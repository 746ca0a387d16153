//! The OBJ + MTL loader: material mapping, files without materials, broken
//! files (which must fail with the file and line named, never panic), and
//! the merged geometry that native `type = "mesh"` shapes read.

use crate::common;
use common::{load_safely, temp_dir};

use caustic_materials::{Material, MaterialKind};
use caustic_math::{Rgb, Vec3};
use caustic_scene::{Light, Scene};
use std::path::Path;

/// The error of a load that must fail, checked to name `file`.
fn load_err(path: &Path, file: &str) -> String {
    match load_safely(path) {
        Ok(_) => panic!("{} loaded but should have failed", path.display()),
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains(file), "error does not name `{file}`: {msg}");
            msg
        }
    }
}

/// The material of the triangles whose centroids satisfy `pick`.
fn material_where(scene: &Scene, pick: impl Fn(Vec3) -> bool) -> Material {
    let t =
        scene.triangles.positions.iter().position(|p| pick((p[0] + p[1] + p[2]) / 3.0)).expect("no triangle matches");
    *scene.material(scene.triangles.material[t])
}

const MTL: &str = "\
# Materials of the test scene.
newmtl floor
Kd 0.5 0.6 0.7

newmtl lamp
Kd 0.8 0.8 0.8
Ke 10 10 10

newmtl glass
illum 7
Ni 1.5
Tf 0.9 0.95 1.0
Kd 0 0 0

newmtl mirror
illum 3
Ks 0.8 0.85 0.9
Kd 0.1 0.1 0.1

newmtl chrome
illum 3

newmtl grey
Kd 0.25
map_Kd grey.png
";

/// Four objects, each on its own height: a floor quad at y = 0 with vertex
/// normals, a lamp triangle at y = 2 facing down, a glass pentagon at y = 1,
/// mirror and chrome triangles at y = 3 and 4 and a grey one at y = 5.
const OBJ: &str = "\
mtllib scene.mtl
v -1 0 1
v 1 0 1
v 1 0 -1
v -1 0 -1
vn 0 1 0
o floor
usemtl floor
f 1//1 2//1 3//1 4//1
o lamp
usemtl lamp
v 0 2 0
v 0.5 2 0
v 0 2 0.5
f -3 -2 -1
o glass
usemtl glass
v 0 1 0
v 1 1 0
v 1.3 1 0.8
v 0.5 1 1.3
v -0.3 1 0.8
f 8 9 10 11 12
o mirror
usemtl mirror
v 0 3 0
v 1 3 0
v 0 3 1
f 13 15 14
o chrome
usemtl chrome
v 0 4 0
v 1 4 0
v 0 4 1
f 16 18 17
o grey
usemtl grey
v 0 5 0
v 1 5 0
v 0 5 1
f 19 21 20
";

#[test]
fn obj_with_mtl_maps_every_material_kind() {
    let dir = temp_dir("obj", "materials");
    std::fs::write(dir.join("scene.mtl"), MTL).unwrap();
    let path = dir.join("scene.obj");
    std::fs::write(&path, OBJ).unwrap();
    image::RgbaImage::from_pixel(1, 1, image::Rgba([188, 188, 188, 255])).save(dir.join("grey.png")).unwrap();
    let scene = load_safely(&path).unwrap();

    let at = |y: f32| move |c: Vec3| (c.y - y).abs() < 1e-5;
    let floor = material_where(&scene, at(0.0));
    assert_eq!(floor.kind, MaterialKind::Diffuse { reflectance: Rgb::new(0.5, 0.6, 0.7) });
    assert!(floor.two_sided);
    assert!(floor.emission.is_black());

    let lamp = material_where(&scene, at(2.0));
    assert_eq!(lamp.kind, MaterialKind::Diffuse { reflectance: Rgb::splat(0.8) });
    assert_eq!(lamp.emission, Rgb::splat(10.0));

    let glass = material_where(&scene, at(1.0));
    assert_eq!(glass.kind, MaterialKind::Dielectric { ior: 1.5, tint: Rgb::new(0.9, 0.95, 1.0), cauchy_b: 0.0 });

    let mirror = material_where(&scene, at(3.0));
    assert_eq!(mirror.kind, MaterialKind::Mirror { reflectance: Rgb::new(0.8, 0.85, 0.9) });
    // A mirror without Ks reflects everything.
    let chrome = material_where(&scene, at(4.0));
    assert_eq!(chrome.kind, MaterialKind::Mirror { reflectance: Rgb::WHITE });
    // One number is a grey.
    let grey = material_where(&scene, at(5.0));
    assert_eq!(grey.kind, MaterialKind::Diffuse { reflectance: Rgb::splat(0.25) });

    // The quad and the pentagon are triangulated: 2 + 1 + 3 + 1 + 1 + 1.
    assert_eq!(scene.triangles.positions.len(), 9);
    // The lamp is the only light, an area light facing down: `f -3 -2 -1`
    // winds counter-clockwise seen from below.
    assert_eq!(scene.lights.lights.len(), 1);
    match scene.lights.lights[0] {
        Light::Area { radiance, count, .. } => {
            assert_eq!(radiance, Rgb::splat(10.0));
            assert_eq!(count, 1);
        }
        other => panic!("expected an area light, got {other:?}"),
    }
    let e = &scene.lights.emitters[0];
    assert!((e.n - Vec3::NEG_Y).length() < 1e-5, "{}", e.n);
    // The floor keeps its vertex normals.
    let t = scene.triangles.positions.iter().position(|p| p[0].y == 0.0).unwrap();
    assert_eq!(scene.triangles.normals[t], [Vec3::Y; 3]);

    // No camera in an OBJ: the builder frames the bounds.
    assert!(scene.warnings.iter().any(|w| w.contains("no camera")), "{:?}", scene.warnings);
    // map_Kd multiplies Kd: sRGB 188 is linear 0.503.
    let t = scene.triangles.positions.iter().position(|p| p[0].y == 5.0).unwrap();
    let hit = scene.intersect(&caustic_math::Ray::new(Vec3::new(0.2, 6.0, 0.2), Vec3::NEG_Y)).unwrap();
    assert_eq!(hit.prim as usize, t);
    let MaterialKind::Diffuse { reflectance } = scene.material_at(&hit).kind else { panic!() };
    assert!((reflectance.r - 0.25 * 0.503).abs() < 1e-3, "{reflectance:?}");
    assert!((scene.bounds.0 - Vec3::new(-1.0, 0.0, -1.0)).length() < 1e-5);
    assert!((scene.bounds.1 - Vec3::new(1.3, 5.0, 1.3)).length() < 1e-5);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn obj_without_mtl_is_white_diffuse_and_has_no_light() {
    // An OBJ without materials has no emitter and no punctual lights, so the
    // builder refuses it: this is the expected outcome, not a loader bug.
    let dir = temp_dir("obj", "no_mtl");
    let path = dir.join("plain.obj");
    std::fs::write(&path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let msg = load_err(&path, "plain.obj");
    assert!(msg.contains("no light"), "{msg}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_missing_mtl_warns_and_uses_white_diffuse() {
    let dir = temp_dir("obj", "missing_mtl");
    std::fs::write(dir.join("lights.mtl"), "newmtl lamp\nKe 1 1 1\n").unwrap();
    let path = dir.join("scene.obj");
    std::fs::write(
        &path,
        "mtllib nowhere.mtl\nmtllib lights.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nusemtl wood\nf 1 2 3\nusemtl lamp\nf 1 4 2\n",
    )
    .unwrap();
    let scene = load_safely(&path).unwrap();
    assert!(
        scene.warnings.iter().any(|w| w.contains("nowhere.mtl") && w.contains("not found")),
        "{:?}",
        scene.warnings
    );
    assert!(scene.warnings.iter().any(|w| w.contains("wood")), "{:?}", scene.warnings);
    let wood = material_where(&scene, |c| c.z.abs() < 1e-6);
    assert_eq!(wood.kind, MaterialKind::Diffuse { reflectance: Rgb::WHITE });
    assert!(wood.two_sided);
    let lamp = material_where(&scene, |c| c.z > 0.1);
    assert_eq!(lamp.emission, Rgb::WHITE);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_face_indices_are_errors_with_the_line() {
    let dir = temp_dir("obj", "bad_faces");
    let head = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n";
    std::fs::write(dir.join("m.mtl"), "newmtl lamp\nKe 1 1 1\n").unwrap();
    let cases = [
        ("past_the_end.obj", "f 1 2 99\n", "out of range"),
        ("before_the_start.obj", "f -1 -2 -4\n", "out of range"),
        ("zero.obj", "f 0 1 2\n", "start at 1"),
        ("not_a_number.obj", "f 1 two 3\n", "not an integer"),
        ("bad_texcoord.obj", "f 1/-5 2/-5 3/-5\n", "texture coordinate"),
        ("bad_normal.obj", "f 1//-9 2//1 3//1\n", "normal"),
        ("too_many_slashes.obj", "f 1/1/1/1 2 3\n", "expected"),
        ("bad_vertex.obj", "v 1 x 3\nf 1 2 3\n", "three numbers"),
        ("short_vertex.obj", "v 1 2\nf 1 2 3\n", "three numbers"),
        ("zero_weight.obj", "v 1 2 3 0\nf 1 2 3\n", "weight"),
        ("bad_normal_line.obj", "vn 0 1\nf 1 2 3\n", "normal"),
        ("bad_texcoord_line.obj", "vt\nf 1 2 3\n", "texture coordinate"),
        ("empty_usemtl.obj", "usemtl\nf 1 2 3\n", "usemtl"),
    ];
    for (file, tail, expect) in cases {
        let path = dir.join(file);
        std::fs::write(&path, format!("{head}{tail}")).unwrap();
        let msg = load_err(&path, file);
        assert!(msg.contains("line 7") || msg.contains("line 8"), "{file}: {msg}");
        assert!(msg.contains(expect), "{file}: {msg}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn malformed_mtl_is_an_error_naming_the_library() {
    let dir = temp_dir("obj", "bad_mtl");
    let obj = "mtllib bad.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n";
    let cases = [
        ("newmtl a\nKd 0.5 0.5\n", "line 2"),
        ("newmtl a\nKd\n", "line 2"),
        ("newmtl a\nKe one two three\n", "line 2"),
        ("newmtl a\nKd spectral wood.spd\n", "spectral"),
        ("newmtl a\nNi\n", "line 2"),
        ("newmtl a\nillum glass\n", "line 2"),
        ("newmtl\n", "line 1"),
    ];
    for (mtl, expect) in cases {
        std::fs::write(dir.join("bad.mtl"), mtl).unwrap();
        let path = dir.join("scene.obj");
        std::fs::write(&path, obj).unwrap();
        let msg = load_err(&path, "bad.mtl");
        assert!(msg.contains(expect), "{mtl:?}: {msg}");
        assert!(msg.contains("scene.obj"), "{msg}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn invalid_material_values_are_errors() {
    let dir = temp_dir("obj", "bad_values");
    let obj = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n";
    let cases = [
        ("newmtl a\nKd 1.5 0 0\nKe 1 1 1\n", "exceeds 1"),
        ("newmtl a\nKd -0.5 0 0\nKe 1 1 1\n", "negative"),
        ("newmtl a\nKe nan 1 1\n", "not a finite"),
        ("newmtl a\nillum 7\nNi -1\n", "ior"),
    ];
    for (mtl, expect) in cases {
        std::fs::write(dir.join("m.mtl"), mtl).unwrap();
        let path = dir.join("values.obj");
        std::fs::write(&path, obj).unwrap();
        let msg = load_err(&path, "values.obj");
        assert!(msg.contains(expect), "{mtl:?}: {msg}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn nan_vertices_and_degenerate_lights_are_errors() {
    let dir = temp_dir("obj", "nan");
    std::fs::write(dir.join("m.mtl"), "newmtl lamp\nKe 1 1 1\n").unwrap();
    let path = dir.join("nan.obj");
    std::fs::write(&path, "mtllib m.mtl\nusemtl lamp\nv 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let msg = load_err(&path, "nan.obj");
    assert!(msg.contains("not finite"), "{msg}");
    let path = dir.join("flat.obj");
    std::fs::write(&path, "mtllib m.mtl\nusemtl lamp\nv 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n").unwrap();
    let msg = load_err(&path, "flat.obj");
    assert!(msg.contains("zero-area light"), "{msg}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn polylines_and_short_faces_are_skipped_with_a_warning() {
    let dir = temp_dir("obj", "lines");
    std::fs::write(dir.join("m.mtl"), "newmtl lamp\nKe 1 1 1\n").unwrap();
    let path = dir.join("lines.obj");
    std::fs::write(&path, "mtllib m.mtl\nusemtl lamp\nv 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2 3\nf 1 2\nf 1 2 3\n").unwrap();
    let scene = load_safely(&path).unwrap();
    assert_eq!(scene.triangles.positions.len(), 1);
    assert!(scene.warnings.iter().any(|w| w.contains("polyline")), "{:?}", scene.warnings);
    assert!(scene.warnings.iter().any(|w| w.contains("fewer than three")), "{:?}", scene.warnings);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn corrupted_obj_and_mtl_files_never_panic() {
    let dir = temp_dir("obj", "corrupt");
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let noise =
        [" ", "/", "-", "0", "9", "-1", "//", "\n", "f ", "v ", "vt ", "vn ", "Kd ", "illum ", "x", "nan", "1e40"];
    let path = dir.join("scene.obj");
    for _ in 0..300 {
        let mut obj = OBJ.to_string();
        let mut mtl = MTL.to_string();
        for text in [&mut obj, &mut mtl] {
            for _ in 0..3 {
                let at = (next() % text.len() as u64) as usize;
                let at = (0..=at).rev().find(|&i| text.is_char_boundary(i)).unwrap();
                let n = noise[(next() % noise.len() as u64) as usize];
                text.insert_str(at, n);
            }
        }
        std::fs::write(dir.join("scene.mtl"), &mtl).unwrap();
        std::fs::write(&path, &obj).unwrap();
        if let Err(e) = load_safely(&path) {
            let msg = e.to_string();
            assert!(msg.contains("scene.obj") || msg.contains("scene.mtl"), "{msg}");
        }
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn non_utf8_text_is_repaired_with_a_warning() {
    let dir = temp_dir("obj", "latin1");
    std::fs::write(dir.join("m.mtl"), b"newmtl l\xe4mp\nKe 1 1 1\n").unwrap();
    let path = dir.join("latin1.obj");
    std::fs::write(&path, b"# caf\xe9\nmtllib m.mtl\nusemtl l\xe4mp\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let scene = load_safely(&path).unwrap();
    assert_eq!(scene.lights.lights.len(), 1);
    assert!(scene.warnings.iter().any(|w| w.contains("UTF-8")), "{:?}", scene.warnings);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_missing_obj_file_is_an_error() {
    let dir = temp_dir("obj", "missing");
    let path = dir.join("absent.obj");
    load_err(&path, "absent.obj");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn mtl_texture_maps_follow_their_options_and_the_flipped_v() {
    let dir = temp_dir("obj", "texture_maps");
    // Red on the image's top row, blue on its bottom row.
    let img = image::RgbaImage::from_fn(1, 2, |_, y| {
        if y == 0 {
            image::Rgba([255, 0, 0, 255])
        } else {
            image::Rgba([0, 0, 255, 255])
        }
    });
    img.save(dir.join("rows.png")).unwrap();
    // A grey image under map_Bump is a height map.
    image::RgbaImage::from_pixel(2, 2, image::Rgba([90, 90, 90, 255])).save(dir.join("height.png")).unwrap();
    let mtl = "newmtl rows\nKd 1 1 1\nmap_Kd -clamp on rows.png\nmap_Bump -bm 0.5 height.png\nnewmtl lamp\nKe 1 1 1\n";
    std::fs::write(dir.join("m.mtl"), mtl).unwrap();
    // A quad at z = 0 with v = 0 at y = -1 and v = 1 at y = 1, and a lamp above.
    let obj = "mtllib m.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl rows\nf 1/1 2/2 3/3 4/4\nv 0 0 3\nv 1 0 3\nv 0 1 3\nusemtl lamp\nf 5 7 6\n";
    let path = dir.join("rows.obj");
    std::fs::write(&path, obj).unwrap();
    let scene = load_safely(&path).unwrap();
    let colour = |y: f32| {
        let hit = scene.intersect(&caustic_math::Ray::new(Vec3::new(0.0, y, 1.0), Vec3::NEG_Z)).unwrap();
        match scene.material_at(&hit).kind {
            MaterialKind::Diffuse { reflectance } => reflectance,
            other => panic!("{other:?}"),
        }
    };
    // OBJ's v = 1 is the image's top row.
    assert!(colour(0.9).r > 0.99 && colour(0.9).b < 0.01, "{:?}", colour(0.9));
    assert!(colour(-0.9).b > 0.99 && colour(-0.9).r < 0.01, "{:?}", colour(-0.9));
    assert!(!scene.normal_mapped);
    assert!(scene.warnings.iter().any(|w| w.contains("map_Bump") && w.contains("height map")), "{:?}", scene.warnings);
    let _ = std::fs::remove_dir_all(dir);
}
