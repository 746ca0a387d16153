//! Glass where renderers usually break: chains of total internal
//! reflection, photons trapped for hundreds of bounces and ended only by
//! Russian roulette, very high indices of refraction, a diffuse object
//! inside glass, and two glass volumes touching.

use caustic_materials::{fresnel, Bsdf, Dielectric, TransportMode};
use caustic_math::{Ray, Rgb, Vec2, Vec3};
use caustic_render::{Image, Integrator, PhotonMappingSettings};
use caustic_sampling::PathRng;
use caustic_tests::{all_valid, region_stats, render_with, scene, SceneToml};
use caustic_tracer::{russian_roulette, scatter, PhotonSettings, PhotonTracer, Shading};

/// Fraction of uniformly distributed directions whose three components are
/// all below `c` in magnitude: in an axis-aligned glass box the magnitudes
/// never change under reflection, so with `c` the cosine of the critical
/// angle these directions are trapped for ever. With `z` uniform on
/// `[-1, 1]` and `rho = sqrt(1 - z^2)`, the azimuths with both
/// `|rho cos phi|` and `|rho sin phi|` below `c` are all of them when
/// `rho <= c`, and otherwise `(2 / pi) (asin a - acos a)` of them (none when
/// negative), with `a = c / rho`.
fn trapped_fraction(c: f64) -> f64 {
    let n = 200_000;
    let mut sum = 0.0;
    for i in 0..n {
        let z = -c + 2.0 * c * (i as f64 + 0.5) / n as f64;
        let rho = (1.0 - z * z).sqrt();
        let g =
            if rho <= c { 1.0 } else { (2.0 / std::f64::consts::PI * ((c / rho).asin() - (c / rho).acos())).max(0.0) };
        sum += g;
    }
    0.5 * sum * 2.0 * c / n as f64
}

#[test]
fn trapped_fraction_is_right_at_its_limits() {
    assert!((trapped_fraction(1.0) - 1.0).abs() < 1e-6);
    assert!(trapped_fraction(1.0 / 3f64.sqrt() - 1e-9) < 1e-6);
}

/// A clear glass cube of half-side 0.5 at the origin, with a point light of
/// flux 1 inside it, in a nearly black diffuse sphere that records the
/// photons that escape.
fn light_in_a_glass_cube(ior: f64, light: Vec3) -> String {
    format!(
        r#"
[camera]
position = [0.0, 0.0, 2.5]
look_at = [0.0, 0.0, 0.0]
resolution = [8, 8]
[materials.glass]
type = "dielectric"
ior = {ior}
[materials.catcher]
type = "diffuse"
reflectance = 1e-6
[[shapes]]
type = "cuboid"
material = "glass"
scale = 0.5
[[shapes]]
type = "sphere"
material = "catcher"
scale = 3.0
[[lights]]
type = "point"
position = [{}, {}, {}]
intensity = {}
"#,
        light.x,
        light.y,
        light.z,
        1.0 / (4.0 * std::f64::consts::PI)
    )
}

#[test]
fn photons_trapped_in_glass_are_ended_by_russian_roulette_without_bias() {
    // In a glass box a photon keeps the magnitudes of its direction's
    // components, so it escapes (after any number of Fresnel reflections)
    // exactly when one of them exceeds the cosine of the critical angle; the
    // rest reflect totally for ever and only Russian roulette ends them. The
    // escaping flux is therefore 1 - trapped_fraction(cos theta_c), and the
    // depth limit is raised so far that only the roulette ends paths.
    // Budget: 10^5 photons, a few tens of bounces each.
    for ior in [1.5f64, 2.4] {
        let s = scene(&light_in_a_glass_cube(ior, Vec3::new(0.03, -0.02, 0.01)));
        let settings = PhotonSettings { photons_per_pass: 100_000, max_depth: 1_000_000, rr_depth: 0, seed: 3 };
        let mut tracer = PhotonTracer::default();
        let mut hits = Vec::new();
        let st = tracer.trace(&s, &settings, 0, &mut hits, |h| *h);
        assert_eq!(st.nonfinite, 0);
        let n = st.emitted as f64;
        let values: Vec<f64> = hits.iter().map(|h| h.flux.average() as f64).collect();
        assert!(values.iter().all(|v| v.is_finite() && *v > 0.0));
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| v * v).sum::<f64>() / n - mean * mean;
        let se = (var / n).sqrt();
        let c = (1.0 - 1.0 / (ior * ior)).sqrt();
        let expected = 1.0 - trapped_fraction(c);
        let heaviest = values.iter().cloned().fold(0.0, f64::max);
        eprintln!("ior {ior}: escaped {mean} +- {se}, expected {expected}, heaviest photon {heaviest}");
        assert!((mean - expected).abs() < 5.0 * se, "ior {ior}: escaped {mean} +- {se}, expected {expected}");
    }
}

#[test]
fn a_total_internal_reflection_chain_in_a_slab_reflects_until_roulette_ends_it() {
    // A ray inside a thin slab whose direction components are all below the
    // critical cosine (0.745 for glass) reflects totally at every hit. Each
    // bounce must be a reflection of weight 1 that lands on another face
    // (never the one it left: that would be self-intersection), and the
    // roulette must keep E[beta after k bounces] = 1.
    let s = scene(
        r#"
[camera]
position = [0.0, 0.0, 3.0]
look_at = [0.0, 0.0, 0.0]
resolution = [8, 8]
[materials.glass]
type = "dielectric"
ior = 1.5
[[shapes]]
type = "cuboid"
material = "glass"
scale = [1.0, 1.0, 0.05]
[[lights]]
type = "point"
position = [0.0, 0.0, 2.0]
intensity = 1.0
"#,
    );
    let d0 = Vec3::new(0.6, 0.55, 0.58).normalize();
    let chains = 10_000u64;
    let k = 50;
    let mut sum_at_k = 0.0f64;
    let mut sum2_at_k = 0.0f64;
    let mut longest = 0;
    for chain in 0..chains {
        let mut rng = PathRng::new(17, 0, chain);
        let mut ray = Ray::new(Vec3::new(0.1, -0.2, 0.01), d0);
        let mut beta = Rgb::WHITE;
        let mut last_normal = Vec3::ZERO;
        let mut depth = 0u32;
        loop {
            let hit = s.intersect(&ray).expect("a ray inside a closed slab always hits it");
            assert!(hit.t.is_finite() && hit.t > 0.0);
            assert!(hit.p.abs().cmple(Vec3::new(1.0, 1.0, 0.05) * (1.0 + 1e-5)).all(), "escaped to {:?}", hit.p);
            assert!(hit.ng.dot(last_normal) < 0.5, "hit the face it left, at t = {}", hit.t);
            assert!(!hit.front, "a trapped ray meets faces from inside");
            last_normal = hit.ng;
            let sh = Shading::at(&s, &hit, ray.d);
            let sc = scatter(&hit, &sh, ray.d, TransportMode::Importance, &mut rng).expect("total reflection");
            assert_eq!(sc.weight, Rgb::WHITE);
            assert!(sc.ray.d.dot(hit.ng) < 0.0, "the reflection stays inside");
            let mut w = sc.weight;
            depth += 1;
            if !russian_roulette(&mut w, depth, 0, &mut rng) {
                break;
            }
            beta *= w;
            assert!(beta.is_valid());
            if depth == k {
                sum_at_k += beta.average() as f64;
                sum2_at_k += (beta.average() as f64).powi(2);
            }
            assert!(depth < 100_000, "roulette never ended the chain");
            ray = sc.ray;
        }
        longest = longest.max(depth);
    }
    let mean = sum_at_k / chains as f64;
    let se = ((sum2_at_k / chains as f64 - mean * mean) / chains as f64).sqrt();
    eprintln!("E[beta at bounce {k}] = {mean} +- {se}, longest chain {longest}");
    assert!((mean - 1.0).abs() < 5.0 * se, "E[beta at bounce {k}] = {mean} +- {se}");
    assert!(longest > 150, "the longest of {chains} chains had only {longest} bounces");
}

#[test]
fn very_high_indices_keep_fresnel_in_range_and_conserve_energy() {
    for ior in [4.0f32, 10.0, 1.0 / 10.0] {
        let mut cosines: Vec<f32> = (0..=2000).map(|i| -1.0 + i as f32 / 1000.0).collect();
        cosines.extend([0.0, -0.0, 1e-30, -1e-30, 1e-7, -1e-7, 1.0, -1.0]);
        for c in cosines {
            let f = fresnel::dielectric(c, ior);
            assert!((0.0..=1.0).contains(&f), "F({c}, {ior}) = {f}");
            let sin = (1.0 - c * c).max(0.0).sqrt();
            let wo = Vec3::new(sin, 0.0, c);
            if let Some((wi, etap)) = fresnel::refract(wo, ior) {
                assert!(wi.is_finite() && (wi.length() - 1.0).abs() < 1e-5 && etap > 0.0, "{wo:?} {ior}");
                assert!(wi.z * wo.z <= 0.0, "refraction crosses the surface");
            }
            if c == 0.0 {
                continue;
            }
            // Importance transport: reflection and refraction weigh 1 each,
            // so the albedo is exactly 1 whatever the lobe chosen.
            let b = Bsdf::Dielectric(Dielectric { ior, tint: Rgb::WHITE });
            for u in [0.0, 0.3, 0.999_999] {
                if let Some(s) = b.sample(wo, u, Vec2::ZERO, TransportMode::Importance) {
                    assert_eq!(s.weight, Rgb::WHITE);
                    assert!(s.wi.is_finite() && s.pdf > 0.0 && s.pdf <= 1.0, "{wo:?} {ior}: {s:?}");
                }
            }
        }
        // Normal incidence: ((n - 1) / (n + 1))^2 from either side.
        let r0 = ((ior - 1.0) / (ior + 1.0)).powi(2);
        assert!((fresnel::dielectric(1.0, ior) - r0).abs() < 1e-6);
        assert!((fresnel::dielectric(-1.0, ior) - r0).abs() < 1e-6);
    }
}

/// A point light over a diffuse floor, optionally inside a glass sphere of
/// the given index, seen from above.
fn light_over_floor(glass_ior: Option<f32>) -> String {
    let glass = glass_ior.map_or(String::new(), |ior| {
        format!(
            r#"
[materials.glass]
type = "dielectric"
ior = {ior}
[[shapes]]
type = "sphere"
material = "glass"
segments = 128
scale = 0.15
translate = [0.0, 0.0, 1.0]
"#
        )
    });
    SceneToml::camera([0.0, 0.0, 4.0], [0.0; 3], 16, Some(30.0))
        .diffuse_floor("floor", 0.5, 100.0, [0.0; 3])
        .point_light([0.0, 0.0, 1.0], 10.0)
        .with(&glass)
        .toml()
        .to_string()
}

#[test]
fn a_light_inside_a_sphere_of_index_4_or_10_lights_the_floor_as_without_it() {
    // Photons from the centre cross the sphere at normal incidence, where
    // indices of 4 and 10 reflect 36% and 67%; reflected photons pass
    // through the centre and meet the other side at normal incidence again,
    // so all of them leave radially sooner or later and the floor is lit as
    // if the sphere were not there. Budget: 3 renders of 10 passes of 3e4
    // photons at 16 x 16. Pixels seeing the sphere (the central 6 x 6) are
    // left out.
    let pm = PhotonMappingSettings { spp: 1, photons_per_pass: 30_000, ..Default::default() };
    let bare = render_with(&scene(&light_over_floor(None)), Integrator::Ppm, 10, pm, 2);
    let n = bare.stats.extra["mean_photon_count"].as_f64().unwrap();
    let r = bare.stats.extra["mean_radius"].as_f64().unwrap();
    // The outer ring of pixels covers about 2.14^2 - 0.8^2 = 3.9 of floor,
    // about 3.9 / (pi R^2) independent estimates, each with relative
    // deviation 1/sqrt(N); the difference of two renders has sqrt(2) times it.
    let independent = (3.9 / (std::f64::consts::PI * r * r)).clamp(1.0, 220.0);
    let tol = 5.0 * (2.0 / (n * independent)).sqrt();
    let ring = |img: &Image| {
        let mut sum = 0.0;
        for y in 0..16 {
            for x in 0..16 {
                if !((5..11).contains(&x) && (5..11).contains(&y)) {
                    sum += img.get(x, y).average() as f64;
                }
            }
        }
        sum
    };
    let reference = ring(&bare.image);
    for ior in [4.0f32, 10.0] {
        let out = render_with(&scene(&light_over_floor(Some(ior))), Integrator::Ppm, 10, pm, 2);
        assert!(all_valid(&out.image));
        assert_eq!(out.stats.nonfinite_samples, 0);
        let ratio = ring(&out.image) / reference;
        eprintln!("ior {ior}: floor with sphere / without = {ratio}, tolerance {tol}");
        assert!((ratio - 1.0).abs() < tol, "ior {ior}: ratio {ratio}, tolerance {tol}");
    }
}

#[test]
fn the_torus_in_the_glass_cube_renders_finite_and_lit() {
    // Budget: 2 renders of 4 passes of 5e4 photons at 32 x 24 pixels.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/torus-glass-cube/scene.toml");
    let mut s = caustic_scene::load(&path, &Default::default()).unwrap_or_else(|e| panic!("{e}"));
    s.camera.width = 32;
    s.camera.height = 24;
    let pm = PhotonMappingSettings { spp: 1, photons_per_pass: 50_000, ..Default::default() };
    let lit = render_with(&s, Integrator::Ppm, 4, pm, 2);
    assert!(all_valid(&lit.image));
    assert_eq!(lit.stats.nonfinite_samples, 0);
    // The same render with a black torus: the pixels where the torus is seen
    // lose most of their light.
    let torus = s.material_names.iter().position(|n| n == "torus").expect("a torus material");
    s.materials[torus].kind = caustic_materials::MaterialKind::Diffuse { reflectance: Rgb::BLACK };
    let dark = render_with(&s, Integrator::Ppm, 4, pm, 2);
    let mut torus_pixels = 0;
    let mut torus_sum = 0.0;
    for (a, b) in lit.image.pixels.iter().zip(&dark.image.pixels) {
        if a.average() > 2.0 * b.average() + 1e-3 {
            torus_pixels += 1;
            torus_sum += a.average() as f64;
        }
    }
    let (floor, _) = region_stats(&lit.image, 0, 20, 32, 24, |_, _, p| p.average() as f64);
    eprintln!("{torus_pixels} torus pixels, mean {}, floor {floor}", torus_sum / torus_pixels.max(1) as f64);
    assert!(torus_pixels >= 20, "only {torus_pixels} pixels see a lit torus");
    assert!(torus_sum / torus_pixels as f64 > 0.05 * floor, "the torus is almost black");
}

/// A glass block `[-0.5, 0.5]^2 x [z0, z0 + 1]` over a floor at z = 0:
/// either one cuboid of index 1.5, or two touching halves split at x = 0 of
/// indices `n1` (x < 0) and `n2`.
fn glass_block(split: Option<(f32, f32)>, z0: f32) -> caustic_scene::Scene {
    let zc = z0 + 0.5;
    let shapes = match split {
        None => format!(
            r#"
[materials.a]
type = "dielectric"
ior = 1.5
[[shapes]]
type = "cuboid"
material = "a"
scale = 0.5
translate = [0.0, 0.0, {zc}]
"#
        ),
        Some((n1, n2)) => format!(
            r#"
[materials.a]
type = "dielectric"
ior = {n1}
[materials.b]
type = "dielectric"
ior = {n2}
[[shapes]]
type = "cuboid"
material = "a"
scale = [0.25, 0.5, 0.5]
translate = [-0.25, 0.0, {zc}]
[[shapes]]
type = "cuboid"
material = "b"
scale = [0.25, 0.5, 0.5]
translate = [0.25, 0.0, {zc}]
"#
        ),
    };
    SceneToml::camera([0.4, -2.2, 2.4], [0.0, 0.0, 0.3], 8, None)
        .diffuse_floor("floor", 0.6, 3.0, [0.0; 3])
        .point_light([0.7, -0.3, 2.5], 20.0)
        .with(&shapes)
        .build()
}

/// Numbers from a list, for choosing lobes on purpose.
struct Fixed(f32);

impl caustic_sampling::Sampler for Fixed {
    fn next_1d(&mut self) -> f32 {
        self.0
    }
}

/// Follows a ray through glass, always refracting where it can (the lobe
/// number 0.999 picks refraction unless F > 0.999), until it leaves the
/// glass: returns the first non-dielectric hit (point, direction, material
/// name), where it escaped, or where it still was after 40 dielectric hits
/// (a direction trapped by total reflection), and those hits.
fn follow(s: &caustic_scene::Scene, mut ray: Ray) -> (Vec3, Vec3, String, u32) {
    let mut hits = 0;
    loop {
        let Some(hit) = s.intersect(&ray) else { return (ray.o, ray.d, "nothing".into(), hits) };
        let name = s.material_names[hit.material.0 as usize].clone();
        if !s.material(hit.material).is_delta() {
            return (hit.p, ray.d, name, hits);
        }
        // Interfaces between touching glass do not count, so that a path
        // through the halves ends where the same path through the whole does.
        if !name.starts_with("interface") {
            hits += 1;
        }
        if hits == 40 {
            return (hit.p, ray.d, "trapped".into(), hits);
        }
        let sh = Shading::at(s, &hit, ray.d);
        let sc = scatter(&hit, &sh, ray.d, TransportMode::Importance, &mut Fixed(0.999)).expect("a scattered ray");
        assert!(sc.weight.is_valid());
        ray = sc.ray;
    }
}

/// Rays that start in the left half and cross x = 0 at angles from normal
/// to beyond the critical angle of glass and air (41.8 degrees), aimed down
/// at the floor.
fn crossing_rays() -> Vec<Ray> {
    let mut rays = Vec::new();
    for i in 0..24 {
        let theta = (i as f32 + 0.5) / 24.0 * 1.4;
        for phi in [0.3f32, 1.2] {
            let d = Vec3::new(theta.cos(), theta.sin() * phi.cos(), -theta.sin() * phi.sin());
            if d.z < -0.05 {
                rays.push(Ray::new(Vec3::new(-0.3, 0.02, 0.9), d.normalize()));
            }
        }
    }
    rays
}

#[test]
fn two_glass_halves_of_one_index_touching_behave_as_one_block() {
    // Glass touching glass of the same index is no interface at all: a ray
    // crossing the shared face must go on exactly as in the single block,
    // even beyond the critical angle of glass and air, where a face taken
    // for glass-air would reflect it totally.
    let (whole, halves) = (glass_block(None, 0.3), glass_block(Some((1.5, 1.5)), 0.3));
    let rays = crossing_rays();
    assert!(rays.len() > 20);
    for r in rays {
        let (p1, d1, m1, _) = follow(&whole, r);
        let (p2, d2, m2, _) = follow(&halves, r);
        assert_eq!(m1, m2, "ray {:?}", r.d);
        assert!(
            (p1 - p2).length() < 1e-4 && (d1 - d2).length() < 1e-4,
            "ray {:?}: {p1:?} {d1:?} vs {p2:?} {d2:?}",
            r.d
        );
    }
}

#[test]
fn touching_glass_of_two_indices_refracts_by_their_ratio() {
    // Between indices 1.5 and 1.8 the shared face is one interface of
    // relative index 1.8 / 1.5: Snell's law with that ratio, the Fresnel
    // reflectance of that ratio, and total reflection from the denser side
    // beyond asin(1.5 / 1.8) = 56.4 degrees.
    for (n1, n2) in [(1.5f32, 1.8f32), (1.8, 1.5)] {
        let s = glass_block(Some((n1, n2)), 0.3);
        for r in crossing_rays() {
            // Find the interface: the first hit of a ray that starts inside
            // the left half and heads for x = 0.
            let t_plane = -r.o.x / r.d.x;
            let hit = s.intersect(&r).expect("a hit");
            if (hit.t - t_plane).abs() > 1e-4 {
                continue; // leaves through another face first
            }
            let sh = Shading::at(&s, &hit, r.d);
            let cos_i = r.d.x;
            let sin_t = n1 / n2 * (1.0 - cos_i * cos_i).sqrt();
            let f = fresnel::dielectric(cos_i, n2 / n1);
            let sc = scatter(&hit, &sh, r.d, TransportMode::Importance, &mut Fixed(0.999));
            if sin_t >= 1.0 {
                let sc = sc.expect("total reflection");
                assert!(sc.ray.d.x < 0.0, "{n1} -> {n2} beyond the critical angle must reflect");
                continue;
            }
            let sc = sc.expect("refraction");
            if f < 0.999 {
                assert!(sc.ray.d.x > 0.0);
                let sin_out = (1.0 - sc.ray.d.x * sc.ray.d.x).sqrt();
                assert!((sin_out - sin_t).abs() < 1e-4, "{n1} -> {n2}: sin {sin_out} vs Snell {sin_t}");
                assert!((sc.pdf - (1.0 - f)).abs() < 1e-4, "{n1} -> {n2}: 1 - F = {} vs {}", sc.pdf, 1.0 - f);
            }
        }
    }
}

#[test]
fn glass_resting_on_a_floor_passes_its_light_to_the_floor() {
    // The block's bottom face and the floor coincide at z = 0. Whichever the
    // intersector reports, a ray leaving the glass downwards must land on
    // the floor, never pass under it.
    assert!(glass_block(None, 0.3).coincident.is_empty(), "a block in the air touches nothing");
    for split in [None, Some((1.5, 1.5))] {
        let s = glass_block(split, 0.0);
        assert!(!s.coincident.is_empty());
        for r in crossing_rays() {
            let (p, _, m, _) = follow(&s, r);
            if p.z.abs() < 1e-4 {
                assert_eq!(m, "floor", "ray {:?} reached z = 0 but not the floor", r.d);
            } else {
                assert!(p.z > 0.0 || m != "nothing", "ray {:?} leaked below the floor to {p:?}", r.d);
            }
        }
        // And straight down, at many points of the bottom face.
        for i in 0..400 {
            let o = Vec3::new(-0.49 + 0.98 * (i % 20) as f32 / 19.0, -0.49 + 0.98 * (i / 20) as f32 / 19.0, 0.5);
            let (p, _, m, _) = follow(&s, Ray::new(o, Vec3::new(0.01, 0.02, -1.0).normalize()));
            assert_eq!(m, "floor", "from {o:?}: ended at {p:?}");
            assert!(p.z.abs() < 1e-5);
        }
    }
}
