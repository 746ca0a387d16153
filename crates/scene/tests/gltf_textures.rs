//! glTF textures: images from data URIs, buffer views and files, samplers,
//! `KHR_texture_transform`, texture coordinate sets, the per-texel choice of
//! model, alpha masks, normal maps, emissive textures on lights and the
//! texture memory budget, on quads written at test time.

use crate::common::{base64, load_safely_with, temp_dir};
use caustic_materials::MaterialKind;
use caustic_math::{Ray, Rgb, Vec2, Vec3};
use caustic_scene::{Light, LoadOptions, Scene};
use serde_json::{json, Value};
use std::path::Path;

/// A PNG of `w x h` RGBA texels.
fn png(w: u32, h: u32, texels: &[[u8; 4]]) -> Vec<u8> {
    let img = image::RgbaImage::from_raw(w, h, texels.iter().flatten().copied().collect()).unwrap();
    let mut out = std::io::Cursor::new(Vec::new());
    image::DynamicImage::ImageRgba8(img).write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

/// The 2 x 2 test image: red, green on the top row; blue, white (alpha 0) below.
fn quadrants() -> Vec<u8> {
    png(2, 2, &[[255, 0, 0, 255], [0, 255, 0, 255], [0, 0, 255, 255], [255, 255, 255, 0]])
}

/// A glTF file of one or more quads over [-1, 1]^2 facing +z at the given heights, each with the material of
/// that index, texture coordinates (set 0 the image upright seen from +z, set 1 the same mirrored in u), normals,
/// a point light above, and the images, textures and samplers given.
fn quads(
    dir: &Path,
    materials: Value,
    heights: &[(f32, usize)],
    images: Value,
    textures: Value,
    samplers: Value,
) -> std::path::PathBuf {
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let mut push = |bytes: Vec<u8>, count: usize, ty: &str, component: u32, extra: Value| {
        while bin.len() % 4 != 0 {
            bin.push(0);
        }
        views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
        bin.extend(bytes);
        let mut a = json!({"bufferView": views.len() - 1, "componentType": component, "count": count, "type": ty});
        if let Value::Object(m) = extra {
            a.as_object_mut().unwrap().extend(m);
        }
        accessors.push(a);
        accessors.len() - 1
    };
    let floats = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let mut meshes = Vec::new();
    let mut nodes = Vec::new();
    for &(z, m) in heights {
        let p = [-1.0, -1.0, z, 1.0, -1.0, z, 1.0, 1.0, z, -1.0, 1.0, z];
        let pos = push(floats(&p), 4, "VEC3", 5126, json!({"min": [-1.0, -1.0, z], "max": [1.0, 1.0, z]}));
        let n = push(floats(&[0.0, 0.0, 1.0].repeat(4)), 4, "VEC3", 5126, json!({}));
        let uv0 = push(floats(&[0.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0]), 4, "VEC2", 5126, json!({}));
        let uv1 = push(floats(&[1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0]), 4, "VEC2", 5126, json!({}));
        let idx =
            push([0u32, 1, 2, 0, 2, 3].iter().flat_map(|i| i.to_le_bytes()).collect(), 6, "SCALAR", 5125, json!({}));
        meshes.push(json!({"primitives": [{
            "attributes": {"POSITION": pos, "NORMAL": n, "TEXCOORD_0": uv0, "TEXCOORD_1": uv1},
            "indices": idx, "material": m
        }]}));
        nodes.push(json!({"mesh": meshes.len() - 1}));
    }
    nodes.push(json!({"translation": [0.0, 0.0, 3.0], "extensions": {"KHR_lights_punctual": {"light": 0}}}));
    let doc = json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_lights_punctual", "KHR_texture_transform", "KHR_materials_emissive_strength"],
        "extensions": {"KHR_lights_punctual": {"lights": [{"type": "point", "intensity": 100.0}]}},
        "scene": 0,
        "scenes": [{"nodes": (0..nodes.len()).collect::<Vec<_>>()}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len(), "uri": format!("data:application/octet-stream;base64,{}", base64(&bin))}],
        "images": images,
        "textures": textures,
        "samplers": samplers,
    });
    let path = dir.join("quads.gltf");
    std::fs::write(&path, serde_json::to_vec_pretty(&doc).unwrap()).unwrap();
    path
}

fn data_uri(bytes: &[u8]) -> String {
    format!("data:image/png;base64,{}", base64(bytes))
}

const NEAREST: i64 = 9728;

/// The hit straight down onto the highest surface at (x, y).
fn down(scene: &Scene, x: f32, y: f32) -> caustic_scene::SurfaceHit {
    scene.intersect(&Ray::new(Vec3::new(x, y, 2.0), -Vec3::Z)).expect("a hit")
}

fn reflectance(scene: &Scene, x: f32, y: f32) -> Rgb {
    match scene.material_at(&down(scene, x, y)).kind {
        MaterialKind::Diffuse { reflectance } => reflectance,
        other => panic!("not diffuse: {other:?}"),
    }
}

fn close(a: Rgb, b: Rgb) -> bool {
    (a.r - b.r).abs().max((a.g - b.g).abs()).max((a.b - b.b).abs()) < 1e-3
}

#[test]
fn a_base_colour_texture_is_looked_up_where_the_ray_hits() {
    let dir = temp_dir("gltf", "base_colour");
    let materials = json!([{"pbrMetallicRoughness": {
        "baseColorFactor": [0.5, 0.5, 0.5, 1.0], "metallicFactor": 0.0, "baseColorTexture": {"index": 0}
    }}]);
    let path = quads(
        &dir,
        materials,
        &[(0.0, 0)],
        json!([{"uri": data_uri(&quadrants())}]),
        json!([{"source": 0, "sampler": 0}]),
        json!([{"magFilter": NEAREST}]),
    );
    let scene = load_safely_with(&path, &LoadOptions::default()).unwrap();
    assert!(scene.textured && !scene.alpha_tested && !scene.normal_mapped);
    // Upright seen from +z: red top-left (x < 0, y > 0), green top-right, blue bottom-left, white bottom-right.
    assert!(close(reflectance(&scene, -0.5, 0.5), Rgb::new(0.5, 0.0, 0.0)));
    assert!(close(reflectance(&scene, 0.5, 0.5), Rgb::new(0.0, 0.5, 0.0)));
    assert!(close(reflectance(&scene, -0.5, -0.5), Rgb::new(0.0, 0.0, 0.5)));
    assert!(close(reflectance(&scene, 0.5, -0.5), Rgb::new(0.5, 0.5, 0.5)));
    assert_eq!(scene.textures.images.len(), 1);
    assert_eq!((scene.textures.images[0].width, scene.textures.images[0].height), (2, 2));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn images_from_files_and_buffer_views_are_decoded_once_and_shared() {
    let dir = temp_dir("gltf", "image_sources");
    std::fs::write(dir.join("my texture.png"), quadrants()).unwrap();
    let tex = |i: usize| json!({"pbrMetallicRoughness": {"metallicFactor": 0.0, "baseColorTexture": {"index": i}}});
    let path = quads(
        &dir,
        json!([tex(0), tex(1)]),
        &[(0.0, 0), (-1.0, 1)],
        json!([{"uri": "my%20texture.png"}]),
        json!([{"source": 0, "sampler": 0}, {"source": 0}]),
        json!([{"magFilter": NEAREST}]),
    );
    let scene = load_safely_with(&path, &LoadOptions::default()).unwrap();
    assert_eq!(scene.textures.images.len(), 1, "two textures of one image share it");
    assert!(close(reflectance(&scene, 0.5, 0.5), Rgb::new(0.0, 1.0, 0.0)));
    // The same image from a buffer view of a second buffer.
    let mut doc: Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    let bytes = quadrants();
    let uri = format!("data:application/octet-stream;base64,{}", base64(&bytes));
    doc["buffers"].as_array_mut().unwrap().push(json!({"byteLength": bytes.len(), "uri": uri}));
    doc["bufferViews"].as_array_mut().unwrap().push(json!({"buffer": 1, "byteLength": bytes.len()}));
    let view = doc["bufferViews"].as_array().unwrap().len() - 1;
    doc["images"] = json!([{"bufferView": view, "mimeType": "image/png"}]);
    let viewed = dir.join("viewed.gltf");
    std::fs::write(&viewed, serde_json::to_vec(&doc).unwrap()).unwrap();
    let scene = load_safely_with(&viewed, &LoadOptions::default()).unwrap();
    assert!(close(reflectance(&scene, 0.5, 0.5), Rgb::new(0.0, 1.0, 0.0)));
    assert!(close(reflectance(&scene, -0.5, -0.5), Rgb::new(0.0, 0.0, 1.0)));
    // A missing file is an error naming it.
    std::fs::remove_file(dir.join("my texture.png")).unwrap();
    let e = load_safely_with(&path, &LoadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("my texture.png") && e.contains("baseColorTexture"), "{e}");
    // Bytes that are not an image are an error too.
    std::fs::write(dir.join("my texture.png"), b"not an image at all").unwrap();
    let e = load_safely_with(&path, &LoadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("not a PNG or JPEG"), "{e}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn samplers_transforms_and_coordinate_sets_are_followed() {
    let dir = temp_dir("gltf", "transform");
    // Set 1 mirrors u: the top-left of the quad reads green.
    let set1 =
        json!({"pbrMetallicRoughness": {"metallicFactor": 0.0, "baseColorTexture": {"index": 0, "texCoord": 1}}});
    // Scaling u by 0.5 (and offsetting by 0.5) maps the whole quad onto the image's right column.
    let transformed = json!({"pbrMetallicRoughness": {"metallicFactor": 0.0, "baseColorTexture": {"index": 0,
        "extensions": {"KHR_texture_transform": {"scale": [0.5, 1.0], "offset": [0.5, 0.0]}}}}});
    let path = quads(
        &dir,
        json!([set1, transformed]),
        &[(0.0, 0)],
        json!([{"uri": data_uri(&quadrants())}]),
        json!([{"source": 0, "sampler": 0}]),
        json!([{"magFilter": NEAREST}]),
    );
    let scene = load_safely_with(&path, &LoadOptions::default()).unwrap();
    assert!(close(reflectance(&scene, -0.5, 0.5), Rgb::new(0.0, 1.0, 0.0)));
    let path = quads(
        &dir,
        json!([set1, transformed]),
        &[(0.0, 1)],
        json!([{"uri": data_uri(&quadrants())}]),
        json!([{"source": 0, "sampler": 0}]),
        json!([{"magFilter": NEAREST}]),
    );
    let scene = load_safely_with(&path, &LoadOptions::default()).unwrap();
    assert!(close(reflectance(&scene, -0.9, 0.5), Rgb::new(0.0, 1.0, 0.0)));
    assert!(close(reflectance(&scene, -0.9, -0.5), Rgb::WHITE));
    // Bilinear by default: the quad's centre is the average of the four texels (sRGB-decoded).
    let path = quads(
        &dir,
        json!([{"pbrMetallicRoughness": {"metallicFactor": 0.0, "baseColorTexture": {"index": 0}}}]),
        &[(0.0, 0)],
        json!([{"uri": data_uri(&quadrants())}]),
        json!([{"source": 0}]),
        json!([]),
    );
    let scene = load_safely_with(&path, &LoadOptions::default()).unwrap();
    assert!(close(reflectance(&scene, 0.0, 0.0), Rgb::splat(0.5)), "{:?}", reflectance(&scene, 0.0, 0.0));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn the_metallic_roughness_texture_chooses_the_model_per_texel() {
    let dir = temp_dir("gltf", "metal_mask");
    // Blue (metal) 255 on the left column, 0 on the right; green (roughness) 0 everywhere.
    let mr = png(2, 2, &[[0, 0, 255, 255], [0, 0, 0, 255], [0, 0, 255, 255], [0, 0, 0, 255]]);
    let m = json!([{"pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.7, 0.6, 1.0], "metallicFactor": 1.0,
        "roughnessFactor": 1.0, "metallicRoughnessTexture": {"index": 0}}}]);
    let path = quads(
        &dir,
        m,
        &[(0.0, 0)],
        json!([{"uri": data_uri(&mr)}]),
        json!([{"source": 0, "sampler": 0}]),
        json!([{"magFilter": NEAREST}]),
    );
    let scene = load_safely_with(&path, &LoadOptions::default()).unwrap();
    let left = scene.material_at(&down(&scene, -0.5, 0.0)).kind;
    let right = scene.material_at(&down(&scene, 0.5, 0.0)).kind;
    assert!(
        matches!(left, MaterialKind::Mirror { reflectance } if close(reflectance, Rgb::new(0.8, 0.7, 0.6))),
        "{left:?}"
    );
    assert!(
        matches!(right, MaterialKind::Diffuse { reflectance } if close(reflectance, Rgb::new(0.8, 0.7, 0.6))),
        "{right:?}"
    );
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn an_alpha_mask_cuts_the_surface_away_for_every_ray() {
    let dir = temp_dir("gltf", "alpha_mask");
    let masked = json!({"alphaMode": "MASK", "alphaCutoff": 0.5,
        "pbrMetallicRoughness": {"metallicFactor": 0.0, "baseColorTexture": {"index": 0}}});
    let floor = json!({"pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.2, 0.2, 1.0], "metallicFactor": 0.0}});
    let path = quads(
        &dir,
        json!([masked, floor]),
        &[(0.0, 0), (-1.0, 1)],
        json!([{"uri": data_uri(&quadrants())}]),
        json!([{"source": 0, "sampler": 0}]),
        json!([{"magFilter": NEAREST}]),
    );
    for accel in caustic_geometry::AccelBackend::AVAILABLE {
        let scene = load_safely_with(&path, &LoadOptions { accel: *accel, ..Default::default() }).unwrap();
        assert!(scene.alpha_tested);
        // The bottom-right texel has alpha 0: rays there reach the floor below, the others stop on the quad.
        assert!((down(&scene, 0.5, -0.5).p.z + 1.0).abs() < 1e-5, "{accel:?}");
        assert!(down(&scene, -0.5, -0.5).p.z.abs() < 1e-5, "{accel:?}");
        // Shadow rays agree, from below the quad up.
        let up = |x: f32, y: f32| scene.occluded(&Ray::with_max(Vec3::new(x, y, -0.5), Vec3::Z, 1.0));
        assert!(!up(0.5, -0.5) && up(-0.5, -0.5) && up(0.5, 0.5), "{accel:?}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_normal_map_tilts_the_shading_normal_in_the_mikktspace_frame() {
    let dir = temp_dir("gltf", "normal_map");
    // Every texel tilts the normal 30 degrees towards +u (+x on this quad).
    let (s, c) = 30f32.to_radians().sin_cos();
    let enc = |v: f32| ((v * 0.5 + 0.5) * 255.0).round() as u8;
    let n = png(1, 1, &[[enc(s), enc(0.0), enc(c), 255]]);
    let m = json!([{"pbrMetallicRoughness": {"metallicFactor": 0.0}, "normalTexture": {"index": 0, "scale": 1.0}}]);
    let path = quads(&dir, m, &[(0.0, 0)], json!([{"uri": data_uri(&n)}]), json!([{"source": 0}]), json!([]));
    let scene = load_safely_with(&path, &LoadOptions::default()).unwrap();
    assert!(scene.normal_mapped && !scene.textured);
    let hit = down(&scene, 0.3, -0.2);
    let tilt = hit.ns.dot(Vec3::Z).acos().to_degrees();
    assert!((tilt - 30.0).abs() < 0.5 && hit.ns.x > 0.0 && hit.ns.y.abs() < 0.01, "{:?}, {tilt} degrees", hit.ns);
    assert_eq!(hit.ng, Vec3::Z);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn an_emissive_texture_scales_what_the_light_emits_where_it_is_sampled() {
    let dir = temp_dir("gltf", "emissive");
    // The left column emits, the right does not.
    let e = png(2, 2, &[[255, 255, 255, 255], [0, 0, 0, 255], [255, 255, 255, 255], [0, 0, 0, 255]]);
    let m = json!([{"emissiveFactor": [1.0, 1.0, 1.0], "emissiveTexture": {"index": 0},
        "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4.0}}}]);
    let path = quads(
        &dir,
        m,
        &[(0.0, 0)],
        json!([{"uri": data_uri(&e)}]),
        json!([{"source": 0, "sampler": 0}]),
        json!([{"magFilter": NEAREST}]),
    );
    let scene = load_safely_with(&path, &LoadOptions::default()).unwrap();
    let Some((i, area)) = scene.lights.lights.iter().enumerate().find_map(|(i, l)| match *l {
        Light::Area { radiance, .. } => {
            assert!(close(radiance, Rgb::splat(4.0)));
            Some((i, l))
        }
        _ => None,
    }) else {
        panic!("no area light")
    };
    let _ = i;
    // Half the quad emits: the light's power is half that of the untextured quad.
    let power = scene.lights.power(area);
    let full = std::f64::consts::PI * 4.0 * 4.0;
    assert!((power / full - 0.5).abs() < 0.02, "{power} of {full}");
    // Samples from above see 4 where they land on the left half and 0 on the right.
    let p = Vec3::new(0.0, 0.0, 1.0);
    let (mut lit, mut dark) = (0, 0);
    for k in 0..64 {
        let u = Vec2::new((k % 8) as f32 / 8.0 + 0.0625, (k / 8) as f32 / 8.0 + 0.0625);
        let s = scene.lights.sample_li(area, p, 0.3, u).unwrap();
        let q = p + s.wi * s.distance;
        if q.x < -0.05 {
            assert!(close(s.li, Rgb::splat(4.0)), "{q:?} {:?}", s.li);
            lit += 1;
        } else if q.x > 0.05 {
            assert!(s.li.is_black(), "{q:?} {:?}", s.li);
            dark += 1;
        }
    }
    assert!(lit > 10 && dark > 10);
    // And a ray that sees the quad sees the texel's emission.
    assert!(close(scene.material_at(&down(&scene, -0.5, 0.0)).emission, Rgb::splat(4.0)));
    assert!(scene.material_at(&down(&scene, 0.5, 0.0)).emission.is_black());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn textures_beyond_the_memory_budget_are_reduced_with_a_warning() {
    let dir = temp_dir("gltf", "budget");
    let big = png(256, 256, &vec![[200, 100, 50, 255]; 256 * 256]);
    let m = json!([{"pbrMetallicRoughness": {"metallicFactor": 0.0, "baseColorTexture": {"index": 0}}}]);
    let path = quads(&dir, m, &[(0.0, 0)], json!([{"uri": data_uri(&big)}]), json!([{"source": 0}]), json!([]));
    let scene =
        load_safely_with(&path, &LoadOptions { texture_memory: Some(64 * 64 * 4), ..Default::default() }).unwrap();
    let image = &scene.textures.images[0];
    assert_eq!((image.width, image.height, image.reduced), (64, 64, 2));
    assert!(scene.warnings.iter().any(|w| w.contains("budget") && w.contains("64x64")), "{:?}", scene.warnings);
    // A uniform image keeps its colour.
    let full = load_safely_with(&path, &LoadOptions::default()).unwrap();
    assert!(close(reflectance(&scene, 0.1, 0.2), reflectance(&full, 0.1, 0.2)));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn blend_is_stochastic_coverage_that_every_query_of_a_ray_agrees_on() {
    let dir = temp_dir("gltf", "alpha_blend");
    // A quad of alpha 0.25 everywhere: the factor's 0.25 times the opaque texture's 1.
    let tex = png(1, 1, &[[255, 255, 255, 255]]);
    let blended = json!({"alphaMode": "BLEND",
        "pbrMetallicRoughness": {"metallicFactor": 0.0, "baseColorFactor": [1.0, 1.0, 1.0, 0.25], "baseColorTexture": {"index": 0}}});
    let floor = json!({"pbrMetallicRoughness": {"metallicFactor": 0.0}});
    let path = quads(
        &dir,
        json!([blended, floor]),
        &[(0.0, 0), (-1.0, 1)],
        json!([{"uri": data_uri(&tex)}]),
        json!([{"source": 0}]),
        json!([]),
    );
    let scene = load_safely_with(&path, &LoadOptions::default()).unwrap();
    assert!(scene.alpha_tested);
    let (n, mut stopped) = (20_000, 0);
    for k in 0..n {
        let (x, y) = ((k % 141) as f32 / 141.0 * 1.8 - 0.9, (k / 141) as f32 / 142.0 * 1.8 - 0.9);
        let ray = Ray::new(Vec3::new(x, y, 2.0), -Vec3::Z);
        let hit = scene.intersect(&ray).unwrap();
        let on_quad = hit.p.z.abs() < 1e-5;
        stopped += on_quad as u32;
        // The same ray's shadow query, cut at the floor, agrees with its closest hit.
        assert_eq!(scene.occluded(&Ray::with_max(ray.o, ray.d, 2.5)), on_quad, "ray {k}");
    }
    // Coverage 0.25: binomial standard deviation sqrt(n p (1 - p)) = 61 rays.
    let expected = 0.25 * n as f64;
    assert!((stopped as f64 - expected).abs() < 4.5 * (n as f64 * 0.25 * 0.75).sqrt(), "{stopped} of {n}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn jpeg_textures_are_read() {
    let dir = temp_dir("gltf", "jpeg");
    let img = image::RgbImage::from_pixel(8, 8, image::Rgb([200, 100, 50]));
    let mut jpeg = std::io::Cursor::new(Vec::new());
    image::DynamicImage::ImageRgb8(img).write_to(&mut jpeg, image::ImageFormat::Jpeg).unwrap();
    let m = json!([{"pbrMetallicRoughness": {"metallicFactor": 0.0, "baseColorTexture": {"index": 0}}}]);
    let uri = format!("data:image/jpeg;base64,{}", base64(jpeg.get_ref()));
    let path = quads(&dir, m, &[(0.0, 0)], json!([{"uri": uri}]), json!([{"source": 0}]), json!([]));
    let scene = load_safely_with(&path, &LoadOptions::default()).unwrap();
    // JPEG is lossy: within a few 8-bit steps of sRGB (200, 100, 50), linear (0.578, 0.127, 0.032).
    let r = reflectance(&scene, 0.1, 0.2);
    assert!((r.r - 0.578).abs() < 0.03 && (r.g - 0.127).abs() < 0.02 && (r.b - 0.032).abs() < 0.01, "{r:?}");
    let _ = std::fs::remove_dir_all(dir);
}
