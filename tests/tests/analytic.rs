//! Integrators on scenes with known answers: a point light over a diffuse
//! plane, the same light inside a clear glass sphere, a directional light,
//! and white furnaces with glass and mirror spheres inside; each also with
//! spectral transport and dispersive glass, which must not change them.

use caustic_math::{Vec2, Vec3};
use caustic_render::{Integrator, PhotonMappingSettings, Transport};
use caustic_tests::{
    all_valid, block_means_over_renders, region_stats, render_with, render_with_transport, scene,
    spectral_second_moment,
};

const ALBEDO: f32 = 0.5;
const INTENSITY: f32 = 10.0;
const LIGHT: [f32; 3] = [0.3, -0.2, 1.0];

fn point_light_scene(camera: &str, extra: &str) -> String {
    format!(
        r#"
{camera}
[materials.floor]
type = "diffuse"
reflectance = {ALBEDO}

[materials.glass]
type = "dielectric"
ior = 1.5

[[shapes]]
type = "quad"
material = "floor"
scale = 100.0

[[lights]]
type = "point"
position = [{}, {}, {}]
intensity = {INTENSITY}
{extra}
"#,
        LIGHT[0], LIGHT[1], LIGHT[2]
    )
}

const TOP_CAMERA: &str = r#"
[camera]
position = [0.0, 0.0, 4.0]
look_at = [0.0, 0.0, 0.0]
fov = 30.0
resolution = [32, 32]
"#;

const SIDE_CAMERA: &str = r#"
[camera]
position = [0.0, -3.0, 0.5]
look_at = [0.3, -0.2, 0.0]
fov = 30.0
resolution = [32, 32]
"#;

/// Radiance of the plane z = 0 at `p` under the point light:
/// L = a / pi * I cos(theta) / d^2.
fn exact_radiance(p: Vec3) -> f32 {
    let l = Vec3::from(LIGHT) - p;
    let d2 = l.length_squared();
    ALBEDO / std::f32::consts::PI * INTENSITY * (l.z / d2.sqrt()) / d2
}

/// The exact radiance at 8 x 8 sub-pixel positions of pixel (x, y): their
/// mean, minimum and maximum. `None` when a ray misses the plane or passes
/// through the sphere of radius `block` around the light.
fn exact_pixel(s: &caustic_scene::Scene, x: u32, y: u32, block: f32) -> Option<(f64, f64, f64)> {
    let (mut sum, mut lo, mut hi) = (0.0f64, f64::MAX, f64::MIN);
    for i in 0..8 {
        for j in 0..8 {
            let film = Vec2::new(x as f32 + (i as f32 + 0.5) / 8.0, y as f32 + (j as f32 + 0.5) / 8.0);
            let r = s.camera.generate_ray(film, Vec2::ZERO);
            if r.d.z >= 0.0 {
                return None;
            }
            let t = -r.o.z / r.d.z;
            let p = r.at(t);
            // Skip pixels whose ray passes near the light sphere.
            let c = Vec3::from(LIGHT);
            let closest = r.at((c - r.o).dot(r.d).clamp(0.0, t));
            if (closest - c).length() < block * 1.5 {
                return None;
            }
            let l = exact_radiance(p) as f64;
            sum += l;
            lo = lo.min(l);
            hi = hi.max(l);
        }
    }
    Some((sum / 64.0, lo, hi))
}

#[test]
fn path_tracer_point_light_over_plane_is_exact() {
    let s = scene(&point_light_scene(TOP_CAMERA, ""));
    let out = render_with(&s, Integrator::Pt, 16, PhotonMappingSettings::default(), 2);
    assert!(all_valid(&out.image));
    // With next-event estimation the only randomness is the position in
    // the pixel, so every pixel lies between the extremes of the exact
    // radiance over the pixel (widened by f32 rounding).
    for y in 0..32 {
        for x in 0..32 {
            let (_, lo, hi) = exact_pixel(&s, x, y, 0.0).unwrap();
            let v = out.image.get(x, y).average() as f64;
            assert!(v >= lo * (1.0 - 1e-4) && v <= hi * (1.0 + 1e-4), "pixel ({x}, {y}): {v} not in [{lo}, {hi}]");
        }
    }
}

#[test]
fn path_tracer_directional_light_on_plane_is_exact() {
    let s = scene(
        r#"
[camera]
position = [0.0, 0.0, 4.0]
look_at = [0.0, 0.0, 0.0]
fov = 30.0
resolution = [16, 16]
[materials.floor]
type = "diffuse"
reflectance = 0.6
[[shapes]]
type = "quad"
material = "floor"
scale = 100.0
[[lights]]
type = "directional"
direction = [0.6, 0.0, -0.8]
irradiance = 3.0
"#,
    );
    let out = render_with(&s, Integrator::Pt, 4, PhotonMappingSettings::default(), 2);
    // L = a / pi * E cos(theta) with cos(theta) = 0.8, the same everywhere.
    let exact = 0.6 / std::f32::consts::PI * 3.0 * 0.8;
    for p in &out.image.pixels {
        assert!((p.average() - exact).abs() < 1e-5 * exact, "{p:?} vs {exact}");
    }
}

/// PPM estimate of a region against the exact radiance. The tolerance is
/// four standard deviations of the region mean plus a bias bound: a point
/// with N accumulated photons has relative standard deviation 1/sqrt(N);
/// points closer than 2R share photons, so the region holds about
/// area / (pi R^2) independent estimates. The radius bias of a disc
/// average of a smooth density is below R^2 |lap E| / (8 E), under 0.2% here
/// (R < 0.05, and E varies on the scale of the light height, 1).
fn check_ppm_region(s: &caustic_scene::Scene, out: &caustic_render::RenderOutput, block: f32) -> f64 {
    check_ppm_region_noisier(s, out, block, 1.0)
}

/// [`check_ppm_region`] for photons whose flux has `variance_factor` times
/// the relative variance of an RGB photon's (spectral photons through glass).
fn check_ppm_region_noisier(
    s: &caustic_scene::Scene,
    out: &caustic_render::RenderOutput,
    block: f32,
    variance_factor: f64,
) -> f64 {
    let mut ratio = Vec::new();
    let mut pixels_area = 0.0f64;
    for y in 0..32 {
        for x in 0..32 {
            if let Some((mean, _, _)) = exact_pixel(s, x, y, block) {
                ratio.push(out.image.get(x, y).average() as f64 / mean);
                // World area of this pixel on the plane (by finite differences).
                let at = |fx: f32, fy: f32| {
                    let r = s.camera.generate_ray(Vec2::new(fx, fy), Vec2::ZERO);
                    r.at(-r.o.z / r.d.z)
                };
                let (a, b, c) = (at(x as f32, y as f32), at(x as f32 + 1.0, y as f32), at(x as f32, y as f32 + 1.0));
                pixels_area += (b - a).cross(c - a).length() as f64;
            }
        }
    }
    assert!(ratio.len() > 200, "too few pixels see the plane: {}", ratio.len());
    let mean = ratio.iter().sum::<f64>() / ratio.len() as f64;
    let n_photons = out.stats.extra["mean_photon_count"].as_f64().unwrap();
    let radius = out.stats.extra["mean_radius"].as_f64().unwrap();
    let independent = (pixels_area / (std::f64::consts::PI * radius * radius)).clamp(1.0, ratio.len() as f64);
    let sigma = (variance_factor / (n_photons * independent)).sqrt();
    let tol = 4.0 * sigma + 0.002;
    eprintln!("ppm/exact = {mean}, tolerance {tol} (N = {n_photons}, R = {radius})");
    assert!((mean - 1.0).abs() < tol, "ppm/exact = {mean}, tolerance {tol} (N = {n_photons}, R = {radius})");
    mean
}

fn ppm_settings() -> PhotonMappingSettings {
    PhotonMappingSettings { spp: 1, photons_per_pass: 100_000, ..Default::default() }
}

#[test]
fn ppm_point_light_over_plane_matches_the_formula() {
    // Budget: 30 passes of 1e5 photons, 32 x 32 points, with the default density rule for the initial radius.
    let s = scene(&point_light_scene(TOP_CAMERA, ""));
    let out = render_with(&s, Integrator::Ppm, 30, ppm_settings(), 2);
    assert!(all_valid(&out.image));
    check_ppm_region(&s, &out, 0.0);
}

#[test]
fn ppm_point_light_over_plane_matches_the_formula_with_the_footprint_rule() {
    // The same with every initial radius two pixel footprints.
    let s = scene(&point_light_scene(TOP_CAMERA, ""));
    let settings = PhotonMappingSettings { radius_rule: caustic_render::RadiusRule::Footprint, ..ppm_settings() };
    let out = render_with(&s, Integrator::Ppm, 30, settings, 2);
    assert!(all_valid(&out.image));
    check_ppm_region(&s, &out, 0.0);
}

#[test]
fn ppm_point_light_over_plane_matches_the_formula_with_merged_camera_samples() {
    // Four camera samples a pixel, merged where they land on one patch of the plane (all of them here): the merged
    // points' summed weights and weighted BSDF values keep the image's expectation.
    let s = scene(&point_light_scene(TOP_CAMERA, ""));
    let settings = PhotonMappingSettings { spp: 4, merge_samples: true, ..ppm_settings() };
    let out = render_with(&s, Integrator::Ppm, 30, settings, 2);
    assert!(all_valid(&out.image));
    let points = out.stats.extra["measurement_points"].as_u64().unwrap();
    assert!(points <= 32 * 32 + 64, "the samples of a pixel were not merged: {points} points");
    check_ppm_region(&s, &out, 0.0);
}

#[test]
fn sppm_point_light_over_plane_matches_the_formula() {
    // Budget: 30 passes of 1e5 photons, one new camera sample per pixel and
    // pass. Each pixel's estimate converges to the mean of the exact
    // radiance over the pixel, which `exact_pixel` gives; the tolerance is
    // the same as ppm's, from the pixels' photon counts and radii.
    let s = scene(&point_light_scene(TOP_CAMERA, ""));
    let out = render_with(&s, Integrator::Sppm, 30, ppm_settings(), 2);
    assert!(all_valid(&out.image));
    check_ppm_region(&s, &out, 0.0);
}

const GLASS_AROUND_LIGHT: &str = r#"
[[shapes]]
type = "sphere"
material = "glass"
segments = 192
scale = 0.15
translate = [0.3, -0.2, 1.0]
"#;

#[test]
fn a_point_light_in_a_glass_sphere_lights_the_plane_the_same_and_pt_sees_nothing() {
    // Radial photons cross the sphere at normal incidence, and what the
    // surfaces reflect back passes through the centre and leaves on the
    // other side: the emission stays isotropic, so the plane must look the
    // same as without the sphere. Budget: 30 passes of 1e5 photons.
    let bare = scene(&point_light_scene(SIDE_CAMERA, ""));
    let cased = scene(&point_light_scene(SIDE_CAMERA, GLASS_AROUND_LIGHT));
    let a = render_with(&bare, Integrator::Ppm, 30, ppm_settings(), 2);
    let b = render_with(&cased, Integrator::Ppm, 30, ppm_settings(), 2);
    let ra = check_ppm_region(&bare, &a, 0.15);
    let rb = check_ppm_region(&cased, &b, 0.15);
    assert!((ra - rb).abs() < 0.03, "bare {ra}, in glass {rb}");
    // A path tracer cannot connect the plane to a point light behind glass:
    // shadow rays are blocked and BSDF samples never hit a point.
    let pt = render_with(&cased, Integrator::Pt, 4, PhotonMappingSettings::default(), 2);
    let (mean, _) = region_stats(&pt.image, 0, 0, 32, 32, |_, _, p| p.average() as f64);
    assert_eq!(mean, 0.0, "the path tracer saw light through the glass");
}

fn furnace(extra: &str) -> String {
    format!(
        r#"
[camera]
position = [0.0, 0.0, 0.9]
look_at = [0.0, 0.0, -1.0]
fov = 70.0
resolution = [32, 32]

[materials.wall]
type = "diffuse"
reflectance = 0.5
emission = 1.0

[materials.glass]
type = "dielectric"
ior = 1.5

[materials.mirror]
type = "mirror"
reflectance = 1.0

[[shapes]]
type = "cuboid"
material = "wall"
flip_normals = true
{extra}
"#
    )
}

const FURNACE_SPHERES: &str = r#"
[[shapes]]
type = "sphere"
material = "glass"
scale = 0.3
translate = [0.4, 0.0, -0.3]

[[shapes]]
type = "sphere"
material = "mirror"
scale = 0.3
translate = [-0.4, 0.0, -0.3]
"#;

/// In a closed box of albedo a emitting L_e everywhere, L = L_e / (1 - a) = 2.
const FURNACE_L: f64 = 2.0;

#[test]
fn path_tracer_white_furnace_with_glass_and_mirror_inside() {
    for extra in ["", FURNACE_SPHERES] {
        let s = scene(&furnace(extra));
        let out = render_with(&s, Integrator::Pt, 64, PhotonMappingSettings::default(), 2);
        assert!(all_valid(&out.image));
        // Pixels are independent here, so the standard error of the mean
        // over pixels is the sample deviation over sqrt(n); five of them.
        for (x0, x1) in [(0, 32), (2, 14), (18, 30)] {
            let (mean, se) = region_stats(&out.image, x0, 8, x1, 24, |_, _, p| p.average() as f64);
            assert!((mean - FURNACE_L).abs() < 5.0 * se + 1e-6, "columns {x0}..{x1}: {mean} +- {se}");
        }
    }
}

#[test]
fn ppm_white_furnace_with_glass_and_mirror_inside() {
    // Budget: 20 passes of 1e5 photons. The radius estimate is biased only
    // where a disc reaches past the edge of a face, so the test looks at
    // the back wall's centre, directly and through the two spheres. The
    // footprint rule keeps every radius within 0.02 scene radii; the density
    // rule would double the radii of this dimly lit room at 1e5 photons a
    // pass, and the discs seen through the spheres would reach past more
    // edges. This test checks the transport, not the radius rule.
    for extra in ["", FURNACE_SPHERES] {
        let s = scene(&furnace(extra));
        let settings =
            PhotonMappingSettings { spp: 1, radius_rule: caustic_render::RadiusRule::Footprint, ..ppm_settings() };
        let out = render_with(&s, Integrator::Ppm, 20, settings, 2);
        assert!(all_valid(&out.image));
        let n = out.stats.extra["mean_photon_count"].as_f64().unwrap();
        let r = out.stats.extra["mean_radius"].as_f64().unwrap();
        // The indirect half of each pixel (L - L_e = 1) has relative
        // deviation 1/sqrt(N). An 8 x 8 region of the back wall (1.9 away,
        // 70 degree field over 32 pixels) covers (8 x 0.083)^2 of wall and
        // so about that area / (pi R^2) independent estimates; regions seen
        // through the spheres are minified and hold more, so this is
        // conservative for them.
        let footprint = 2.0 * (35f64).to_radians().tan() * 1.9 / 32.0;
        let independent = ((8.0 * footprint).powi(2) / (std::f64::consts::PI * r * r)).clamp(1.0, 64.0);
        let tol = 4.0 / (n * independent).sqrt() + 0.002;
        for (x0, x1) in [(12, 20), (3, 11), (21, 29)] {
            let (mean, _) = region_stats(&out.image, x0, 12, x1, 20, |_, _, p| p.average() as f64);
            eprintln!("furnace columns {x0}..{x1}: {mean}, tolerance {tol}");
            assert!((mean - FURNACE_L).abs() < tol, "columns {x0}..{x1}: {mean}, tolerance {tol}");
        }
    }
}

#[test]
fn sppm_white_furnace_with_glass_and_mirror_inside() {
    // As for ppm, but every pass chooses reflection or refraction at the
    // glass at random and averages the emission seen over the passes. The
    // direct half (L_e = 1) is exact for every path, so only the indirect
    // half (1, relative deviation 1/sqrt(N)) is noisy; the tolerance is the
    // one derived for ppm. Budget: 20 passes of 1e5 photons.
    for extra in ["", FURNACE_SPHERES] {
        let s = scene(&furnace(extra));
        let out = render_with(&s, Integrator::Sppm, 20, ppm_settings(), 2);
        assert!(all_valid(&out.image));
        let n = out.stats.extra["mean_photon_count"].as_f64().unwrap();
        let r = out.stats.extra["mean_radius"].as_f64().unwrap();
        let footprint = 2.0 * (35f64).to_radians().tan() * 1.9 / 32.0;
        let independent = ((8.0 * footprint).powi(2) / (std::f64::consts::PI * r * r)).clamp(1.0, 64.0);
        let tol = 4.0 / (n * independent).sqrt() + 0.002;
        for (x0, x1) in [(12, 20), (3, 11), (21, 29)] {
            let (mean, _) = region_stats(&out.image, x0, 12, x1, 20, |_, _, p| p.average() as f64);
            eprintln!("sppm furnace columns {x0}..{x1}: {mean}, tolerance {tol}");
            assert!((mean - FURNACE_L).abs() < tol, "columns {x0}..{x1}: {mean}, tolerance {tol}");
        }
    }
}

#[test]
fn sppm_is_bit_identical_at_one_and_two_threads() {
    let s = scene(&furnace(FURNACE_SPHERES));
    let a = render_with(&s, Integrator::Sppm, 3, ppm_settings(), 1);
    let b = render_with(&s, Integrator::Sppm, 3, ppm_settings(), 2);
    assert!(a.image.pixels == b.image.pixels, "sppm images differ between 1 and 2 threads");
}

#[test]
fn pppm_point_light_over_plane_matches_the_formula() {
    let s = scene(&point_light_scene(TOP_CAMERA, ""));
    let out = render_with(&s, Integrator::Pppm, 30, ppm_settings(), 2);
    assert!(all_valid(&out.image));
    let mut ratio = 0.0;
    let mut n = 0;
    for y in 8..24 {
        for x in 8..24 {
            let (mean, _, _) = exact_pixel(&s, x, y, 0.0).unwrap();
            ratio += out.image.get(x, y).average() as f64 / mean;
            n += 1;
        }
    }
    let ratio = ratio / n as f64;
    // Pass i gathers with radius r_i; near the centre its photon count is
    // Poisson with mean N_pass pi r_i^2 cos(theta) / (4 pi d^2), so the
    // average of P passes has relative variance sum_i (1 / E[M_i]) / P^2.
    // The 16 x 16 central pixels (0.067 wide) hold about
    // (16 x 0.067)^2 / (pi r^2) independent estimates at the mean radius.
    let r0 = out.stats.extra["initial_radius"].as_f64().unwrap();
    let passes = 30u64;
    let h = LIGHT[2] as f64;
    let var: f64 = (1..=passes)
        .map(|i| {
            let r2 = caustic_estimator::pppm_radius2(r0 * r0, i, 0.7);
            1.0 / (100_000.0 * r2 / (4.0 * h * h))
        })
        .sum::<f64>()
        / (passes * passes) as f64;
    let r_mean = (caustic_estimator::pppm_radius2(r0 * r0, passes / 2, 0.7)).sqrt();
    let independent = ((16.0f64 * 0.067).powi(2) / (std::f64::consts::PI * r_mean * r_mean)).clamp(1.0, 256.0);
    let tol = 4.0 * (var / independent).sqrt() + 0.002;
    eprintln!("pppm/exact = {ratio}, tolerance {tol}");
    assert!((ratio - 1.0).abs() < tol, "pppm/exact = {ratio}, tolerance {tol}");
}

#[test]
fn non_finite_samples_are_dropped_and_counted_never_written() {
    // Loading rejects NaN, so the scene is corrupted after loading: the
    // furnace walls emit NaN in one channel, which reaches the camera
    // directly, and the area light's photons carry it.
    let mut s = scene(&furnace(FURNACE_SPHERES));
    for m in &mut s.materials {
        if m.is_emissive() {
            m.emission.g = f32::NAN;
        }
    }
    for l in &mut s.lights.lights {
        if let caustic_scene::Light::Area { radiance, .. } = l {
            radiance.g = f32::NAN;
        }
    }
    for integrator in [Integrator::Pt, Integrator::Ppm] {
        let out = render_with(
            &s,
            integrator,
            2,
            PhotonMappingSettings { spp: 1, photons_per_pass: 10_000, ..Default::default() },
            2,
        );
        assert!(all_valid(&out.image), "{integrator:?} wrote a non-finite pixel");
        assert!(out.stats.nonfinite_samples > 0, "{integrator:?} did not count the dropped samples");
        if integrator == Integrator::Ppm {
            // Every photon comes from the corrupted light: all 2 x 10^4 are
            // dropped and counted, besides the 32 x 32 camera samples.
            assert!(out.stats.nonfinite_samples >= 20_000, "{} dropped", out.stats.nonfinite_samples);
        }
    }
}

/// The glass sphere around the light, dispersive.
const FLINT_AROUND_LIGHT: &str = r#"
[materials.flint]
type = "dielectric"
ior = 1.7
abbe = 20.0

[[shapes]]
type = "sphere"
material = "flint"
segments = 192
scale = 0.15
translate = [0.3, -0.2, 1.0]
"#;

#[test]
fn spectral_photons_through_clear_and_dispersive_glass_light_the_plane_as_rgb_ones() {
    // The scene of the glass sphere around the point light, whose answer
    // is the bare plane's. Spectral photons choose their wavelength at the
    // sphere, so each carries the one-wavelength estimate of white and its
    // relative variance grows by E[X^2]; the dispersive sphere refracts
    // radial photons at normal incidence, so dispersion must not move
    // anything either. Budget: 30 passes of 1e5 photons each.
    let k = spectral_second_moment();
    eprintln!("E[X^2] = {k}");
    let rgb = scene(&point_light_scene(SIDE_CAMERA, GLASS_AROUND_LIGHT));
    let a = render_with(&rgb, Integrator::Ppm, 30, ppm_settings(), 2);
    let ra = check_ppm_region(&rgb, &a, 0.15);
    let b = render_with_transport(&rgb, Integrator::Ppm, 30, ppm_settings(), 2, Transport::Spectral);
    assert_eq!(b.stats.extra["transport"], "spectral");
    let rb = check_ppm_region_noisier(&rgb, &b, 0.15, k);
    let flint = scene(&point_light_scene(SIDE_CAMERA, FLINT_AROUND_LIGHT));
    let c = render_with(&flint, Integrator::Ppm, 30, ppm_settings(), 2);
    assert_eq!(c.stats.extra["transport"], "spectral", "auto must choose spectral for dispersive glass");
    let rc = check_ppm_region_noisier(&flint, &c, 0.15, k);
    eprintln!("rgb {ra}, spectral {rb}, dispersive {rc}");
}

#[test]
fn sppm_spectral_white_furnace_with_dispersive_glass_inside() {
    // A white furnace is white at every wavelength, so a dispersive sphere
    // in it must leave L = 2. Photons and camera paths through the glass
    // carry one wavelength each: the photon half of the tolerance derived
    // for RGB grows by sqrt(E[X^2]), and the emission seen through the
    // glass (exact for RGB) now has relative variance E[X^2] - 1 per path,
    // averaged over 20 passes of 64 independent pixels.
    let k = spectral_second_moment();
    let spheres = FURNACE_SPHERES.replace("material = \"glass\"", "material = \"flint\"");
    let extra = format!("{spheres}\n[materials.flint]\ntype = \"dielectric\"\nior = 1.7\nabbe = 20.0\n");
    let s = scene(&furnace(&extra));
    let out = render_with(&s, Integrator::Sppm, 20, ppm_settings(), 2);
    assert_eq!(out.stats.extra["transport"], "spectral");
    let n = out.stats.extra["mean_photon_count"].as_f64().unwrap();
    let r = out.stats.extra["mean_radius"].as_f64().unwrap();
    let footprint = 2.0 * (35f64).to_radians().tan() * 1.9 / 32.0;
    let independent = ((8.0 * footprint).powi(2) / (std::f64::consts::PI * r * r)).clamp(1.0, 64.0);
    let tol = 4.0 * (k / (n * independent)).sqrt() + 4.0 * ((k - 1.0) / (20.0 * 64.0)).sqrt() + 0.002;
    for (x0, x1) in [(12, 20), (3, 11), (21, 29)] {
        let (mean, _) = region_stats(&out.image, x0, 12, x1, 20, |_, _, p| p.average() as f64);
        eprintln!("spectral furnace columns {x0}..{x1}: {mean}, tolerance {tol}");
        assert!((mean - FURNACE_L).abs() < tol, "columns {x0}..{x1}: {mean}, tolerance {tol}");
    }
}

/// relMSE of `image` against the exact pixel means, by the suite's definition
/// without trimming (every pixel of the top camera sees the plane).
fn exact_relmse(s: &caustic_scene::Scene, image: &caustic_render::Image) -> f64 {
    let mut sum = 0.0;
    let mut n = 0;
    for y in 0..image.height {
        for x in 0..image.width {
            let (mean, _, _) = exact_pixel(s, x, y, 0.0).expect("the top camera sees the plane everywhere");
            for v in image.get(x, y).to_array() {
                sum += (v as f64 - mean).powi(2) / (mean * mean + 0.01);
                n += 1;
            }
        }
    }
    sum / n as f64
}

/// The estimated relMSE against the error measured with the formula, over
/// `seeds` renders of `passes` passes: the means over the seeds must agree
/// within four standard errors of their difference, estimated from the
/// spread of the seeds' measured and estimated errors.
fn estimate_matches_measured(integrator: Integrator, passes: u64, pm: PhotonMappingSettings) {
    let s = scene(&point_light_scene(TOP_CAMERA, ""));
    let seeds = 6u64;
    let (mut est, mut meas) = (Vec::new(), Vec::new());
    for seed in 0..seeds {
        let options = caustic_render::RenderOptions {
            integrator,
            passes: Some(passes),
            seed: 100 + seed,
            threads: 2,
            photon_mapping: pm,
            error_estimate: true,
            ..Default::default()
        };
        let out = caustic_render::render(&s, &options, &mut caustic_render::Silent, &Default::default()).unwrap();
        let e = out.error.as_ref().expect("an error estimate");
        est.push(e.relmse(&out.image));
        meas.push(exact_relmse(&s, &out.image));
        let per_pass = &out.stats.estimated_relmse;
        assert_eq!(per_pass.len() as u64, passes);
        let valid = |v: &Option<f64>| v.is_some_and(|v| v.is_finite() && v >= 0.0);
        if integrator == Integrator::Pm {
            // pm has an image, and an estimate, once its last batch is traced and the map gathered.
            assert!(per_pass[..per_pass.len() - 1].iter().all(Option::is_none) && valid(per_pass.last().unwrap()));
        } else {
            assert!(per_pass[..2].iter().all(Option::is_none) && per_pass[2..].iter().all(valid));
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let diff: Vec<f64> = est.iter().zip(&meas).map(|(e, m)| e - m).collect();
    let d = mean(&diff);
    let sd = (diff.iter().map(|x| (x - d).powi(2)).sum::<f64>() / (seeds - 1) as f64).sqrt();
    let se = sd / (seeds as f64).sqrt();
    eprintln!("{}: estimated {est:?}, measured {meas:?}", integrator.name());
    assert!(
        d.abs() < 4.0 * se,
        "estimated {} against measured {} (difference {d}, standard error {se})",
        mean(&est),
        mean(&meas)
    );
}

#[test]
fn ppm_error_estimate_matches_the_formula() {
    let pm = PhotonMappingSettings { spp: 4, photons_per_pass: 20_000, merge_samples: false, ..Default::default() };
    estimate_matches_measured(Integrator::Ppm, 12, pm);
}

#[test]
fn ppm_error_estimate_matches_the_formula_with_merged_camera_samples() {
    // A merged point's samples add no spread: its position error comes from the image's gradient.
    let pm = PhotonMappingSettings { spp: 4, photons_per_pass: 20_000, merge_samples: true, ..Default::default() };
    estimate_matches_measured(Integrator::Ppm, 12, pm);
}

#[test]
fn ppm_error_estimate_matches_the_formula_with_one_camera_sample_per_pixel() {
    // One sample per pixel has no spread either; on these 32 x 32 pixels its position error is a third of the total.
    let pm = PhotonMappingSettings { spp: 1, photons_per_pass: 20_000, ..Default::default() };
    estimate_matches_measured(Integrator::Ppm, 12, pm);
}

#[test]
fn pppm_error_estimate_matches_the_formula() {
    // Unmerged: merged, pppm's estimate reads 0.82 of the measured error on these coarse pixels
    // (docs/photon-mapping.md, "Assumptions, and where it fails").
    let pm = PhotonMappingSettings { spp: 4, photons_per_pass: 20_000, merge_samples: false, ..Default::default() };
    estimate_matches_measured(Integrator::Pppm, 12, pm);
}

#[test]
fn sppm_error_estimate_matches_the_formula() {
    let pm = PhotonMappingSettings { photons_per_pass: 20_000, ..Default::default() };
    estimate_matches_measured(Integrator::Sppm, 12, pm);
}

#[test]
fn pm_error_estimate_matches_the_formula() {
    // 12 batches of 20,000 photons in one map, gathered once; each batch is an estimate at the same radius.
    let pm = PhotonMappingSettings { spp: 4, photons_per_pass: 20_000, pm_photons: 240_000, ..Default::default() };
    estimate_matches_measured(Integrator::Pm, 12, pm);
}

#[test]
fn path_tracer_error_estimate_matches_the_formula() {
    // With next-event estimation of the point light the only noise is the position in the pixel.
    estimate_matches_measured(Integrator::Pt, 8, PhotonMappingSettings::default());
}

#[test]
fn a_target_error_stops_the_render_and_a_smaller_one_runs_longer() {
    let s = scene(&point_light_scene(TOP_CAMERA, ""));
    let run = |target: f64| {
        let options = caustic_render::RenderOptions {
            integrator: Integrator::Ppm,
            passes: Some(200),
            seed: 3,
            threads: 2,
            photon_mapping: PhotonMappingSettings { spp: 4, photons_per_pass: 20_000, ..Default::default() },
            error_estimate: true,
            target_error: Some(target),
            ..Default::default()
        };
        caustic_render::render(&s, &options, &mut caustic_render::Silent, &Default::default()).unwrap()
    };
    // 12 passes measure about 1.3e-3 (the tests above).
    let loose = run(2e-3);
    let tight = run(8e-4);
    for out in [&loose, &tight] {
        assert!(out.stats.passes >= caustic_render::MIN_ESTIMATE_PASSES && out.stats.passes < 200);
        assert_eq!(out.stats.extra["stopped_at_target_error"], true);
    }
    assert!(loose.stats.estimated_relmse.last().unwrap().unwrap() <= 2e-3);
    assert!(tight.stats.estimated_relmse.last().unwrap().unwrap() <= 8e-4);
    assert!(tight.stats.passes > loose.stats.passes, "{} vs {} passes", tight.stats.passes, loose.stats.passes);
}

/// The exact mean radiance of each block of 4 x 4 pixels of the top view of the point light over the plane.
fn exact_blocks(s: &caustic_scene::Scene) -> Vec<f64> {
    let mut out = Vec::new();
    for by in 0..8 {
        for bx in 0..8 {
            let mut sum = 0.0;
            for y in by * 4..(by + 1) * 4 {
                for x in bx * 4..(bx + 1) * 4 {
                    sum += exact_pixel(s, x, y, 0.0).unwrap().0;
                }
            }
            out.push(sum / 16.0);
        }
    }
    out
}

/// Every block of `got` within 4.5 of its standard errors of `exact` (the errors are from 16 renders: a block
/// leaves that band with probability about 5e-4 under Student's t with 15 degrees of freedom).
fn assert_blocks_match(got: &[(f64, f64)], exact: &[f64], what: &str) {
    for (i, (&(m, se), &e)) in got.iter().zip(exact).enumerate() {
        assert!((m - e).abs() <= 4.5 * se + 1e-6 * e, "{what}: block {i}: {m} +- {se}, exact {e}");
    }
}

#[test]
fn bdpt_vcm_and_mlt_point_light_over_plane_match_the_formula() {
    // vcm's merging blurs the radiance over its radius (about 0.03 here, where it varies by under 1% across a
    // radius), a bias below this budget's noise.
    let s = scene(&point_light_scene(TOP_CAMERA, ""));
    for (name, integrator, passes) in
        [("bdpt", Integrator::Bdpt, 2), ("vcm", Integrator::Vcm, 2), ("mlt", Integrator::Mlt, 16)]
    {
        let got = block_means_over_renders(&s, integrator, 16, passes, 100, 4);
        assert_blocks_match(&got, &exact_blocks(&s), name);
    }
}

#[test]
fn bdpt_sees_the_plane_lit_through_the_glass_around_a_point_light() {
    // The glass sphere leaves the light's emission isotropic (see the ppm test above), so the plane looks as bare:
    // light tracing and the connections of light vertices beyond the glass reach it, which pt cannot.
    let cased = scene(&point_light_scene(TOP_CAMERA, GLASS_AROUND_LIGHT));
    let bare = scene(&point_light_scene(TOP_CAMERA, ""));
    let got = block_means_over_renders(&cased, Integrator::Bdpt, 16, 2, 200, 4);
    // The blocks the sphere hides from the camera (it is between the camera and the plane there) are left out.
    let exact = exact_blocks(&bare);
    let seen: Vec<usize> = (0..64)
        .filter(|&i| {
            let (bx, by) = (i as u32 % 8, i as u32 / 8);
            (by * 4..(by + 1) * 4).all(|y| (bx * 4..(bx + 1) * 4).all(|x| exact_pixel(&bare, x, y, 0.15).is_some()))
        })
        .collect();
    assert!(seen.len() > 40, "only {} blocks clear of the sphere", seen.len());
    let pick = |v: &[(f64, f64)]| seen.iter().map(|&i| v[i]).collect::<Vec<_>>();
    let pick_exact = seen.iter().map(|&i| exact[i]).collect::<Vec<_>>();
    assert_blocks_match(&pick(&got), &pick_exact, "bdpt through glass");
}

/// A glass ball of radius 0.3 whose centre is 0.5625 above the floor, under a point light 2.25 above the centre:
/// the ball, a lens of focal length n r / (2 (n - 1)) = 0.45 about its centre, images the light onto the floor
/// (1 / 0.45 - 1 / 2.25 = 1 / 0.5625), a caustic in the middle of the ball's shadow. The camera looks at it from
/// the side, under the ball.
const CAUSTIC_BALL: &str = r#"
[camera]
position = [0.0, -2.0, 1.2]
look_at = [0.0, 0.0, 0.0]
fov = 20.0
resolution = [32, 32]

[materials.floor]
type = "diffuse"
reflectance = 0.5

[materials.glass]
type = "dielectric"
ior = 1.5

[[shapes]]
type = "quad"
material = "floor"
scale = 100.0

[[shapes]]
type = "sphere"
material = "glass"
segments = 192
scale = 0.3
translate = [0.0, 0.0, 0.5625]

[[lights]]
type = "point"
position = [0.0, 0.0, 2.8125]
intensity = 10.0
"#;

#[test]
fn bdpt_vcm_and_mlt_render_the_caustic_of_a_glass_ball_that_pt_cannot() {
    // The 8 x 8 pixels around the image's centre see the floor inside the ball's shadow (it reaches 0.37 from the
    // axis; these pixels 0.1 across and 0.2 along the view), lit there by the caustic (L S S D E paths, which a
    // path tracer cannot sample from a point light) and by light the lit floor sends through the ball (L D S S D
    // E, which it can). The patch's mean over 16 renders of each of bdpt, vcm and mlt must match ppm's (the mean
    // of 4 renders of 3 million photons; its blur stays inside the dark shadow, so the patch keeps its energy)
    // within 4.5 combined standard errors, and be several times pt's, which lacks the caustic.
    let s = scene(CAUSTIC_BALL);
    let patch = |img: &caustic_render::Image| region_stats(img, 12, 12, 20, 20, |_, _, p| p.average() as f64).0;
    let mean_se = |v: &[f64]| {
        let n = v.len() as f64;
        let m = v.iter().sum::<f64>() / n;
        (m, (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt())
    };
    let run = |integrator, passes, seed, pm| {
        let options = caustic_render::RenderOptions {
            integrator,
            passes: Some(passes),
            seed,
            photon_mapping: pm,
            ..Default::default()
        };
        caustic_render::render(&s, &options, &mut caustic_render::Silent, &Default::default()).unwrap().image
    };
    let ppm: Vec<f64> = (0..4).map(|k| patch(&run(Integrator::Ppm, 30, 10 + k, ppm_settings()))).collect();
    let ppm = mean_se(&ppm);
    let pt = patch(&run(Integrator::Pt, 256, 1, PhotonMappingSettings::default()));
    assert!(ppm.0 > 4.0 * pt, "the caustic is missing: ppm {} against pt {pt}", ppm.0);
    for (integrator, passes) in [(Integrator::Bdpt, 64), (Integrator::Vcm, 64), (Integrator::Mlt, 256)] {
        let v: Vec<f64> =
            (0..16).map(|k| patch(&run(integrator, passes, 100 + k, PhotonMappingSettings::default()))).collect();
        let got = mean_se(&v);
        let z = (got.0 - ppm.0).abs() / (got.1 * got.1 + ppm.1 * ppm.1).sqrt();
        assert!(
            z < 4.5,
            "{}: {} +- {} against ppm {} +- {} (z {z:.2}; pt {pt})",
            integrator.name(),
            got.0,
            got.1,
            ppm.0,
            ppm.1
        );
    }
}

#[test]
fn bdpt_vcm_and_mlt_white_furnace_with_glass_and_mirror_inside() {
    for (integrator, passes) in [(Integrator::Bdpt, 2), (Integrator::Vcm, 2), (Integrator::Mlt, 16)] {
        for extra in ["", FURNACE_SPHERES] {
            let s = scene(&furnace(extra));
            let got = block_means_over_renders(&s, integrator, 16, passes, 300, 8);
            let exact = vec![FURNACE_L; got.len()];
            let what =
                format!("{} {}", integrator.name(), if extra.is_empty() { "furnace" } else { "furnace with spheres" });
            assert_blocks_match(&got, &exact, &what);
        }
    }
}

/// Keeps every image a render shows it.
#[derive(Default)]
struct Images(Vec<(u64, caustic_render::Image)>);

impl caustic_render::Observer for Images {
    fn pass_done(&mut self, _report: &caustic_render::PassReport) {}
    fn wants_image(&mut self, _report: &caustic_render::PassReport) -> bool {
        true
    }
    fn image(&mut self, report: &caustic_render::PassReport, image: &caustic_render::Image) {
        self.0.push((report.pass, image.clone()));
    }
}

#[test]
fn the_preview_of_a_time_budget_matches_the_formula_and_changes_nothing() {
    // A budget of 10 s whose start lies 11 s back: the first image is overdue, so the render shows a preview from
    // the first of four camera samples per pixel (before pass 1), then runs the one pass a budget always runs. The preview gathers 1/16 of a full pass,
    // 100,000 photons, within R = 0.05 of every point.
    use caustic_render::{render, RenderOptions, Silent};
    let s = scene(&point_light_scene(TOP_CAMERA, ""));
    let pm = PhotonMappingSettings { spp: 4, photons_per_pass: 1_600_000, radius: Some(0.05), ..Default::default() };
    let options = |started| RenderOptions {
        time: Some(caustic_render::PREVIEW_MIN_BUDGET),
        started: Some(started),
        seed: 7,
        threads: 2,
        photon_mapping: pm,
        ..Default::default()
    };
    let started = || std::time::Instant::now() - std::time::Duration::from_secs_f64(11.0);
    let mut shown = Images::default();
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let out = render(&s, &options(started()), &mut shown, &cancel).expect("render");
    let silent = render(&s, &options(started()), &mut Silent, &cancel).expect("render");
    assert_eq!((out.stats.passes, silent.stats.passes), (1, 1));
    assert!(out.stats.extra.contains_key("preview_seconds") && !silent.stats.extra.contains_key("preview_seconds"));
    // The render after the preview is the render without it, bit for bit.
    let bits = |img: &caustic_render::Image| {
        img.pixels.iter().flat_map(|p| [p.r, p.g, p.b].map(f32::to_bits)).collect::<Vec<_>>()
    };
    assert!(bits(&out.image) == bits(&silent.image), "the preview changed the render");
    // The preview, then the first pass's image.
    assert_eq!(shown.0.iter().map(|(pass, _)| *pass).collect::<Vec<_>>(), [0, 1]);
    let preview = &shown.0[0].1;
    assert!(all_valid(preview));
    // Its region mean against the exact radiance: a disc of radius R at a plane point at distance d from the light,
    // at angle theta, holds n = P cos(theta) / (4 pi d^2) pi R^2 photons on average, each pixel's estimate has
    // relative variance 1/n, and the region holds about area / (pi R^2) independent discs. Bias below 0.2% (as in
    // `check_ppm_region`).
    let (photons, r) = (100_000.0f64, 0.05f64);
    let (mut ratio, mut inv_n, mut area) = (Vec::new(), Vec::new(), 0.0f64);
    for y in 0..32 {
        for x in 0..32 {
            if let Some((mean, _, _)) = exact_pixel(&s, x, y, 0.0) {
                ratio.push(preview.get(x, y).average() as f64 / mean);
                let at = |fx: f32, fy: f32| {
                    let ray = s.camera.generate_ray(Vec2::new(fx, fy), Vec2::ZERO);
                    ray.at(-ray.o.z / ray.d.z)
                };
                let p = at(x as f32 + 0.5, y as f32 + 0.5);
                let l = Vec3::from(LIGHT) - p;
                let d2 = l.length_squared() as f64;
                let cos = l.z as f64 / d2.sqrt();
                inv_n.push(1.0 / (photons * cos / (4.0 * std::f64::consts::PI * d2) * std::f64::consts::PI * r * r));
                let (a, b, c) = (at(x as f32, y as f32), at(x as f32 + 1.0, y as f32), at(x as f32, y as f32 + 1.0));
                area += (b - a).cross(c - a).length() as f64;
            }
        }
    }
    let mean = ratio.iter().sum::<f64>() / ratio.len() as f64;
    let independent = (area / (std::f64::consts::PI * r * r)).clamp(1.0, ratio.len() as f64);
    let sigma = (inv_n.iter().sum::<f64>() / inv_n.len() as f64 / independent).sqrt();
    let tol = 4.0 * sigma + 0.002;
    eprintln!("preview/exact = {mean}, tolerance {tol}");
    assert!((mean - 1.0).abs() < tol, "preview/exact = {mean}, tolerance {tol}");
}
