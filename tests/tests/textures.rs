//! Textures seen in renders: a checker on a plane under a directional light matches the image texel for texel,
//! and a normal map moves a mirror's reflection where the law of reflection says.

use caustic_render::{Image, Integrator, PhotonMappingSettings, RenderOptions, Silent};
use caustic_scene::{LoadOptions, Scene};
use std::path::Path;
use std::sync::atomic::AtomicBool;

fn temp_dir(test: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("caustic-texture-tests-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn load(toml: &str, dir: &Path) -> Scene {
    caustic_scene::load_toml_str(toml, Path::new("<test scene>"), dir, &LoadOptions::default())
        .unwrap_or_else(|e| panic!("{e}"))
}

fn render(scene: &Scene, integrator: Integrator, passes: u64) -> Image {
    let options = RenderOptions {
        integrator,
        passes: Some(passes),
        seed: 5,
        photon_mapping: PhotonMappingSettings { photons_per_pass: 20_000, ..Default::default() },
        ..Default::default()
    };
    caustic_render::render(scene, &options, &mut Silent, &AtomicBool::new(false)).expect("render").image
}

/// Writes `tilt.png` into `dir`: a 1 x 1 normal map tilting every normal by `deg` degrees towards +u.
fn write_tilt(dir: &Path, deg: f32) {
    let (s, c) = deg.to_radians().sin_cos();
    let enc = |v: f32| ((v * 0.5 + 0.5) * 255.0).round() as u8;
    image::RgbaImage::from_pixel(1, 1, image::Rgba([enc(s), 128, enc(c), 255])).save(dir.join("tilt.png")).unwrap();
}

/// The sRGB decoding of an 8-bit value.
fn linear(v: u8) -> f64 {
    let c = v as f64 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

#[test]
fn a_checker_texture_on_a_plane_matches_the_image_texel_for_texel() {
    // A 4 x 4 checker of two colours on the quad [-1, 1]^2 facing +z, under a directional light of irradiance pi
    // straight down: a Lambertian surface of albedo rho has radiance rho there. The camera 20 above sees
    // [-0.8, 0.8]^2 at 64 x 64 pixels, nearly orthographically.
    let dir = temp_dir("checker");
    let (a, b) = ([230u8, 40, 40, 255], [40u8, 90, 200, 255]);
    let checker = image::RgbaImage::from_fn(4, 4, |x, y| image::Rgba(if (x + y) % 2 == 0 { a } else { b }));
    checker.save(dir.join("checker.png")).unwrap();
    let toml = r#"
[camera]
position = [0.0, 0.0, 20.0]
look_at = [0.0, 0.0, 0.0]
fov = 4.5812
resolution = [64, 64]

[textures.checker]
file = "checker.png"
filter = "nearest"

[materials.floor]
type = "diffuse"
reflectance = 1.0
texture = "checker"

[[shapes]]
type = "quad"
material = "floor"

[[lights]]
type = "directional"
direction = [0.0, 0.0, -1.0]
irradiance = 3.14159265
"#;
    let scene = load(toml, &dir);
    // Every integrator looks textures up through the same `Scene::material_at`; pt's estimate of a directional
    // light on a lone plane has no variance, so its image is the texture exactly.
    {
        let integrator = Integrator::Pt;
        let img = render(&scene, integrator, 4);
        let (mut checked, mut worst) = (0, 0.0f64);
        for py in 0..64 {
            for px in 0..64 {
                let x = -0.8 + 1.6 * (px as f64 + 0.5) / 64.0;
                let y = 0.8 - 1.6 * (py as f64 + 0.5) / 64.0;
                // Pixels within 0.06 of a texel edge straddle two texels.
                let near_edge = |v: f64| ((v + 1.0) * 2.0 - ((v + 1.0) * 2.0).round()).abs() < 0.12;
                if near_edge(x) || near_edge(y) {
                    continue;
                }
                let (i, j) = (((x + 1.0) * 2.0).floor() as u32, ((1.0 - y) * 2.0).floor() as u32);
                let texel = if (i + j) % 2 == 0 { a } else { b };
                let got = img.get(px, py).to_array();
                for c in 0..3 {
                    let want = linear(texel[c]);
                    worst = worst.max((got[c] as f64 - want).abs() / want);
                }
                checked += 1;
            }
        }
        assert!(checked > 2000, "{checked}");
        assert!(worst < 2e-3, "{integrator:?}: worst relative error {worst}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// A mirror quad whose normal map tilts every normal by `tilt_deg` towards +u (+x), seen from 20 above, and a
/// sphere light of radiance 1 in the direction a ray straight down is reflected to when the tilt is 10 degrees:
/// 20 degrees from the vertical towards +x.
fn tilted_mirror(dir: &Path, tilt_deg: f32) -> Scene {
    write_tilt(dir, tilt_deg);
    let (ls, lc) = 20f32.to_radians().sin_cos();
    load(
        &format!(
            r#"
[camera]
position = [0.0, 0.0, 20.0]
look_at = [0.0, 0.0, 0.0]
fov = 0.5
resolution = [8, 8]

[materials.mirror]
type = "mirror"
reflectance = 1.0
normal_texture = "tilt.png"

[[shapes]]
type = "quad"
material = "mirror"

[[lights]]
type = "sphere"
center = [{:?}, 0.0, {:?}]
radius = 0.5
radiance = 1.0
"#,
            5.0 * ls,
            5.0 * lc
        ),
        dir,
    )
}

#[test]
fn a_normal_map_moves_a_mirrors_reflection_by_the_law_of_reflection() {
    // Reflected about a normal tilted by t, a ray straight down leaves at 2t from the vertical. With t = 10
    // degrees every pixel sees the sphere (radiance 1) in the mirror; untilted or tilted the other way they see
    // the black sky; tilted by 5 degrees the reflection points 10 degrees off and misses the sphere (5.7 degrees
    // wide seen from the mirror, centred 20 degrees off).
    let dir = temp_dir("normal_map");
    for (tilt, want) in [(10.0, 1.0), (0.0, 0.0), (-10.0, 0.0), (5.0, 0.0)] {
        let scene = tilted_mirror(&dir, tilt);
        assert!(scene.normal_mapped);
        let img = render(&scene, Integrator::Pt, 2);
        let mean = img.pixels.iter().map(|p| p.to_array()[1] as f64).sum::<f64>() / img.pixels.len() as f64;
        // The 8-bit texel quantises the tilt by about 0.2 degrees, far from the sphere's edge.
        assert!((mean - want).abs() < 1e-3, "tilt {tilt}: mean radiance {mean}, want {want}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_normal_mapped_lambertian_plane_reflects_the_irradiance_through_its_mapped_normal() {
    // Light straight down (irradiance pi) on a white plane whose normal map tilts every normal by 30 degrees:
    // L = cos 30 deg, for pt's next-event estimation and for the photons of ppm and sppm alike, which carry the
    // ratio of the cosines to the mapped and the geometric normal. ppm and sppm: the image's mean within 4.5
    // standard errors of the mean over renders of different seeds.
    let dir = temp_dir("lambert_normal_map");
    write_tilt(&dir, 30.0);
    let (s, c) = 30f32.to_radians().sin_cos();
    let enc = |v: f32| ((v * 0.5 + 0.5) * 255.0).round() as u8;
    let toml = r#"
[camera]
position = [0.0, 0.0, 20.0]
look_at = [0.0, 0.0, 0.0]
fov = 4.0
resolution = [16, 16]

[materials.floor]
type = "diffuse"
reflectance = 1.0
normal_texture = "tilt.png"

[[shapes]]
type = "quad"
material = "floor"

[[lights]]
type = "directional"
direction = [0.0, 0.0, -1.0]
irradiance = 3.14159265
"#;
    let scene = load(toml, &dir);
    // The texel quantises the tilt: the cosine the renderer sees is that of the decoded normal.
    let want = decoded_z(enc(s), 128, enc(c));
    let mean = |img: &Image| img.pixels.iter().map(|p| p.to_array()[1] as f64).sum::<f64>() / img.pixels.len() as f64;
    let pt = mean(&render(&scene, Integrator::Pt, 2));
    assert!((pt - want).abs() < 1e-3, "pt: {pt}, want {want}");
    for integrator in [Integrator::Ppm, Integrator::Sppm] {
        let v: Vec<f64> = (0..8)
            .map(|seed| {
                let options = RenderOptions {
                    integrator,
                    passes: Some(4),
                    seed,
                    photon_mapping: PhotonMappingSettings { photons_per_pass: 20_000, ..Default::default() },
                    ..Default::default()
                };
                mean(&caustic_render::render(&scene, &options, &mut Silent, &AtomicBool::new(false)).unwrap().image)
            })
            .collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let se = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() as f64 - 1.0) / v.len() as f64).sqrt();
        // Without the correction the mean would be 1, many standard errors away.
        assert!((m - want).abs() < 4.5 * se + 2e-3, "{integrator:?}: {m} +- {se}, want {want}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The z of a normal decoded from an 8-bit texel as the renderer decodes it, normalised.
fn decoded_z(r: u8, g: u8, b: u8) -> f64 {
    let d = |v: u8| 2.0 * v as f64 / 255.0 - 1.0;
    let (x, y, z) = (d(r), d(g), d(b));
    z / (x * x + y * y + z * z).sqrt()
}
