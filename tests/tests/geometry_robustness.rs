//! Geometry where ray tracers usually break: grazing rays on triangles and
//! spheres, rays spawned on a surface at any scale and far from the origin,
//! coincident faces, degenerate triangles in input, and inverted normals.

use caustic_materials::TransportMode;
use caustic_math::{reflect, spawn_ray, Frame, Ray, Vec2, Vec3};
use caustic_render::{Image, Integrator, PhotonMappingSettings, RenderOptions, Silent};
use caustic_sampling::{warp, PathRng, Sampler};
use caustic_scene::{Scene, SurfaceHit};
use caustic_tests::{all_valid, render_with, scene, SceneToml};

fn camera(at: Vec3, size: f64) -> String {
    format!(
        "[camera]\nposition = [{:e}, {:e}, {:e}]\nlook_at = [{:e}, {:e}, {:e}]\nresolution = [8, 8]\n",
        at.x as f64,
        at.y as f64,
        at.z as f64 + 5.0 * size,
        at.x,
        at.y,
        at.z
    )
}

/// A single convex object of size `s` centred at `c`: a mesh sphere, or a
/// cube, lit by a point light so that the scene is valid.
fn convex(kind: &str, s: f64, c: Vec3) -> Scene {
    scene(&format!(
        r#"
{}
[materials.m]
type = "diffuse"
reflectance = 0.5
[[shapes]]
type = "{kind}"
material = "m"
segments = 48
scale = {s:e}
translate = [{:e}, {:e}, {:e}]
[[lights]]
type = "point"
position = [{:e}, {:e}, {:e}]
intensity = 1.0
"#,
        camera(c, s),
        c.x,
        c.y,
        c.z,
        c.x,
        c.y,
        c.z as f64 + 3.0 * s
    ))
}

fn assert_sane(h: &SurfaceHit, what: &str) {
    assert!(h.p.is_finite() && h.p_err.is_finite() && h.t.is_finite() && h.t > 0.0, "{what}: {h:?}");
    assert!((h.ng.length() - 1.0).abs() < 1e-4 && (h.ns.length() - 1.0).abs() < 1e-4, "{what}: {h:?}");
    assert!(h.uv.is_finite(), "{what}: {h:?}");
}

#[test]
fn rays_leaving_a_convex_surface_never_hit_it_again_at_any_scale_or_distance_from_the_origin() {
    // From a convex object, a ray leaving on the outside must hit nothing,
    // and one leaving on the inside must cross the whole object before it
    // hits again. Mirror, diffuse and straight-through continuations, from
    // hits of rays aimed from all around, including grazing ones.
    let placements = [
        (1e-3, Vec3::ZERO),
        (1.0, Vec3::ZERO),
        (1e3, Vec3::ZERO),
        (1.0, Vec3::new(1e4, -1e4, 1e4)),
        (1e-2, Vec3::new(10.0, 0.0, -10.0)),
        (1e3, Vec3::new(3e5, 0.0, 0.0)),
    ];
    for kind in ["sphere", "cuboid"] {
        for (s, c) in placements {
            let sc = convex(kind, s, c);
            let mut rng = PathRng::new(5, 0, 0);
            let mut hits = 0;
            for _ in 0..4000 {
                // A ray from a sphere of radius 3s around the object towards a
                // random point of its bounding box.
                let o = c + warp::uniform_sphere(rng.next_2d()) * (3.0 * s) as f32;
                let target = c + (Vec3::new(rng.next_1d(), rng.next_1d(), rng.next_1d()) * 2.0 - 1.0) * s as f32;
                let ray = Ray::new(o, (target - o).normalize());
                let Some(h) = sc.intersect(&ray) else { continue };
                hits += 1;
                assert_sane(&h, kind);
                let n = if h.front { h.ng } else { -h.ng };
                let out_dirs = [
                    reflect(-ray.d, n),
                    Frame::from_normal(n).to_world(warp::cosine_hemisphere(rng.next_2d())),
                    // Nearly tangent to the surface.
                    (Frame::from_normal(n).to_world(Vec3::new(1.0, 0.0, 1e-4))).normalize(),
                ];
                for d in out_dirs {
                    if d.dot(h.ng) * n.dot(h.ng) <= 0.0 {
                        continue;
                    }
                    let r = spawn_ray(h.p, h.p_err, h.ng, d);
                    let again = sc.intersect(&r);
                    assert!(again.is_none(), "{kind} s={s} c={c:?}: outgoing ray hit again: {again:?} from {h:?}");
                }
                // Straight on through the surface.
                let r = spawn_ray(h.p, h.p_err, h.ng, ray.d);
                let far = sc.intersect(&r).unwrap_or_else(|| panic!("{kind} s={s}: inward ray escaped from {h:?}"));
                assert_sane(&far, kind);
                assert!(far.prim != h.prim || far.t > 1e-3 * s as f32, "{kind} s={s}: self-hit at t = {}", far.t);
            }
            assert!(hits > 1000, "{kind} s={s}: {hits} hits");
        }
    }
}

#[test]
fn grazing_rays_on_triangles_and_spheres_hit_sanely_or_miss() {
    // Rays at cos(theta) from 1e-1 down to 1e-7 to a quad, and rays passing
    // a sphere light within 1e-7 radii of its silhouette: any hit is on the
    // surface with finite values, and the continuation does not hit again.
    let s = SceneToml::camera([0.0, -5.0, 1.0], [0.0; 3], 8, None)
        .diffuse_floor("m", 0.5, 10.0, [0.0; 3])
        .light("type = \"sphere\"\ncenter = [0.0, 0.0, 3.0]\nradius = 0.5\nradiance = 1.0\n")
        .build();
    let mut quad_hits = 0;
    for k in 1..=14 {
        let cos = 10f32.powf(-(k as f32) / 2.0);
        for a in 0..16 {
            let phi = a as f32 * 0.39;
            let d = Vec3::new((1.0 - cos * cos).sqrt() * phi.cos(), (1.0 - cos * cos).sqrt() * phi.sin(), -cos);
            let o = Vec3::new(0.3, -0.2, 0.0) - d * 5.0;
            let ray = Ray::new(o, d);
            let Some(h) = s.intersect(&ray) else { continue };
            assert_sane(&h, "quad");
            assert!(h.p.z.abs() <= h.p_err.z + 1e-6, "off the plane: {h:?}");
            quad_hits += 1;
            let r = spawn_ray(h.p, h.p_err, h.ng, reflect(-d, h.ng));
            if let Some(again) = s.intersect(&r) {
                assert!(again.prim != h.prim && again.p.z > 1.0, "cos {cos}: reflected ray hit {again:?}");
            }
        }
    }
    assert!(quad_hits >= 14 * 16 - 16, "{quad_hits} grazing hits on a 20 x 20 quad");
    let (c, radius) = (Vec3::new(0.0, 0.0, 3.0), 0.5f32);
    for k in 0..40 {
        let eps = 10f32.powf(-(k % 8) as f32) * if k >= 20 { -1.0 } else { 1.0 };
        let phi = k as f32 * 0.7;
        let side = Vec3::new(phi.cos(), phi.sin(), 0.0);
        let o = c + side * radius * (1.0 - eps) + Vec3::new(-phi.sin(), phi.cos(), 0.0) * 4.0;
        let ray = Ray::new(o, Vec3::new(phi.sin(), -phi.cos(), 0.0));
        if let Some(h) = s.intersect(&ray) {
            assert_sane(&h, "sphere");
            if h.prim as usize >= s.triangles.positions.len() {
                assert!(((h.p - c).length() - radius).abs() < 1e-5, "off the sphere: {h:?}");
                let r = spawn_ray(h.p, h.p_err, h.ng, reflect(-ray.d, h.ng));
                assert!(s.intersect(&r).is_none_or(|a| a.prim != h.prim), "grazing sphere self-hit {h:?}");
            }
        }
    }
}

/// Two quads in the plane z = 0 (the second with the given winding), with a
/// point light above and a camera below looking up at their underside.
fn coincident_quads(second_flipped: bool) -> String {
    format!(
        r#"
[camera]
position = [0.1, 0.05, -3.0]
look_at = [0.0, 0.0, 0.0]
fov = 30.0
resolution = [16, 16]
[materials.white]
type = "diffuse"
reflectance = 0.8
[materials.red]
type = "diffuse"
reflectance = [0.8, 0.1, 0.1]
[[shapes]]
type = "quad"
material = "white"
scale = 2.0
[[shapes]]
type = "quad"
material = "red"
scale = 2.0
rotate = [0.0, 0.0, 30.0]
flip_normals = {second_flipped}
[[lights]]
type = "point"
position = [0.2, 0.1, 1.5]
intensity = 5.0
"#
    )
}

#[test]
fn light_never_leaks_through_two_coincident_quads() {
    // Photons land on the top of the pair and leave upwards; the underside
    // seen by the camera must receive none. Budget: per winding, 10 passes
    // of 2e4 photons at 16 x 16, and 4096 rays.
    for flipped in [false, true] {
        let s = scene(&coincident_quads(flipped));
        let pm = PhotonMappingSettings { spp: 1, photons_per_pass: 20_000, ..Default::default() };
        let out = render_with(&s, Integrator::Ppm, 10, pm, 2);
        assert!(all_valid(&out.image));
        assert!(out.stats.extra["photons_deposited"].as_f64().unwrap() > 5_000.0);
        assert!(out.image.pixels.iter().all(|p| p.average() == 0.0), "light leaked (flipped = {flipped})");
        // From above, a hit is always reported, on one of the two quads, the
        // same one every time for the same ray.
        let s2 = scene(&coincident_quads(flipped));
        let mut rng = PathRng::new(9, 0, 0);
        for _ in 0..4096 {
            let p = Vec3::new(rng.next_1d() * 2.0 - 1.0, rng.next_1d() * 2.0 - 1.0, 0.0) * 1.3;
            let o = Vec3::new(0.2, 0.1, 1.5);
            let ray = Ray::new(o, (p - o).normalize());
            let (a, b) = (s.intersect(&ray).expect("a hit"), s2.intersect(&ray).expect("a hit"));
            assert_sane(&a, "coincident");
            assert_eq!((a.prim, a.t.to_bits()), (b.prim, b.t.to_bits()));
            assert!(a.p.z.abs() <= a.p_err.z + 1e-6);
        }
    }
}

#[test]
fn degenerate_triangles_in_an_obj_are_skipped_with_a_warning_and_never_make_nan() {
    // A square made of two good triangles, three triangles with a repeated
    // corner or collinear corners, and a sliver of area 1e-6; lit by an
    // emissive triangle of the same file that has a degenerate twin of its
    // own. Budget: 4 pt and 4 ppm passes at 8 x 8.
    let dir = std::env::temp_dir().join(format!("caustic-degenerate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("m.mtl"), "newmtl white\nKd 0.7 0.7 0.7\nnewmtl lamp\nKd 0 0 0\nKe 4 4 4\n").unwrap();
    let obj = "mtllib m.mtl\n\
        v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nv 0 0 0\nv 0.5 0.5 0\nv 1e-6 1e-6 0\n\
        v -0.5 -0.5 2\nv 0.5 -0.5 2\nv 0 0.5 2\n\
        usemtl white\nf 1 2 3\nf 1 3 4\nf 1 1 2\nf 1 5 6\nf 5 6 3\nf 5 2 7\n\
        usemtl lamp\nf 8 10 9\nf 8 8 10\n";
    std::fs::write(dir.join("d.obj"), obj).unwrap();
    let mut s = caustic_scene::load(&dir.join("d.obj"), &Default::default()).unwrap_or_else(|e| panic!("{e}"));
    s.camera.width = 8;
    s.camera.height = 8;
    assert!(s.warnings.iter().any(|w| w.contains("degenerate")), "{:?}", s.warnings);
    // The sliver (corners 5, 2 and 7) is kept: it has a positive area.
    assert_eq!(s.triangles.positions.len(), 4, "two squares' halves, the sliver and the lamp");
    assert!(s.triangles.positions.iter().all(|t| (t[1] - t[0]).cross(t[2] - t[0]).length_squared() > 0.0));
    for integrator in [Integrator::Pt, Integrator::Ppm] {
        let out = render_with(
            &s,
            integrator,
            4,
            PhotonMappingSettings { spp: 1, photons_per_pass: 20_000, ..Default::default() },
            2,
        );
        assert!(all_valid(&out.image), "{integrator:?}");
        assert_eq!(out.stats.nonfinite_samples, 0, "{integrator:?}");
        assert!(out.image.pixels.iter().any(|p| p.average() > 0.0), "{integrator:?} black");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A diffuse cube and a diffuse sphere on a floor under a point light, with
/// the objects' winding optionally reversed.
fn two_sided_objects(flip: bool) -> Scene {
    scene(&format!(
        r#"
[camera]
position = [0.0, -3.0, 2.0]
look_at = [0.0, 0.0, 0.3]
fov = 40.0
resolution = [16, 16]
[materials.white]
type = "diffuse"
reflectance = 0.7
[[shapes]]
type = "quad"
material = "white"
scale = 2.0
[[shapes]]
type = "cuboid"
material = "white"
scale = 0.3
translate = [-0.5, 0.0, 0.3]
flip_normals = {flip}
[[shapes]]
type = "sphere"
material = "white"
segments = 32
scale = 0.35
translate = [0.5, 0.2, 0.35]
flip_normals = {flip}
[[lights]]
type = "point"
position = [0.3, -0.6, 2.0]
intensity = 6.0
"#
    ))
}

fn ppm(s: &Scene, seed: u64) -> Image {
    let options = RenderOptions {
        integrator: Integrator::Ppm,
        passes: Some(10),
        seed,
        threads: 2,
        photon_mapping: PhotonMappingSettings { spp: 1, photons_per_pass: 30_000, ..Default::default() },
        ..Default::default()
    };
    caustic_render::render(s, &options, &mut Silent, &Default::default()).expect("render").image
}

fn squared_difference(a: &Image, b: &Image) -> f64 {
    a.pixels.iter().zip(&b.pixels).map(|(p, q)| ((p.average() - q.average()) as f64).powi(2)).sum()
}

#[test]
fn inverted_two_sided_diffuse_objects_render_the_same() {
    // The noise is measured by two seeds of the original; the flipped scene
    // must differ from it by no more (sums of squares over 256 pixels vary
    // by about 9%; 1.5 is far outside). Budget: 3 renders of 10 passes of
    // 3e4 photons at 16 x 16.
    let (a, b) = (two_sided_objects(false), two_sided_objects(true));
    let (a1, a2, b2) = (ppm(&a, 1), ppm(&a, 2), ppm(&b, 2));
    assert!(all_valid(&b2));
    let noise = squared_difference(&a1, &a2);
    let flipped = squared_difference(&a1, &b2);
    eprintln!("flipped / noise = {}", flipped / noise);
    assert!(flipped < 1.5 * noise, "flipped winding changes the image: {flipped} vs noise {noise}");
}

#[test]
fn glass_with_inward_normals_is_a_cavity_of_the_inverse_index() {
    // The documented rule: a dielectric's outside is where its normals
    // point. A glass sphere of index 1.5 with its winding reversed is
    // therefore the same interface as one of index 1 / 1.5 with normals
    // outward: every ray follows the same path through both.
    let glass = |ior: f32, flip: bool| {
        SceneToml::camera([0.0, -3.0, 1.0], [0.0; 3], 8, None)
            .diffuse_floor("floor", 0.5, 5.0, [0.0, 0.0, -1.0])
            .point_light([0.0, 0.0, 3.0], 1.0)
            .with(&format!(
                "[materials.g]\ntype = \"dielectric\"\nior = {ior}\n[[shapes]]\ntype = \"sphere\"\nmaterial = \"g\"\nsegments = 64\nflip_normals = {flip}\n"
            ))
            .build()
    };
    let (flipped, inverse) = (glass(1.5, true), glass(1.0 / 1.5, false));
    let mut rng = PathRng::new(3, 0, 0);
    for _ in 0..500 {
        let o = Vec3::new(0.0, -3.0, 1.0);
        let target = Vec3::new(rng.next_1d() - 0.5, rng.next_1d() - 0.5, rng.next_1d() - 0.5) * 2.0;
        let u = rng.next_1d();
        let (mut ra, mut rb) = (Ray::new(o, (target - o).normalize()), Ray::new(o, (target - o).normalize()));
        for _ in 0..8 {
            let (Some(ha), Some(hb)) = (flipped.intersect(&ra), inverse.intersect(&rb)) else {
                assert!(flipped.intersect(&ra).is_none() && inverse.intersect(&rb).is_none());
                break;
            };
            assert!((ha.p - hb.p).length() < 1e-4, "{:?} vs {:?}", ha.p, hb.p);
            if !flipped.material(ha.material).is_delta() {
                break;
            }
            let (sa, sb) =
                (caustic_tracer::Shading::at(&flipped, &ha, ra.d), caustic_tracer::Shading::at(&inverse, &hb, rb.d));
            let mut fa = Fixed(u);
            let mut fb = Fixed(u);
            let ca = caustic_tracer::scatter(&ha, &sa, ra.d, TransportMode::Radiance, &mut fa);
            let cb = caustic_tracer::scatter(&hb, &sb, rb.d, TransportMode::Radiance, &mut fb);
            let (Some(ca), Some(cb)) = (ca, cb) else { break };
            assert!(
                (ca.ray.d - cb.ray.d).length() < 1e-4
                    && (ca.weight.r - cb.weight.r).abs() < 1e-4 * ca.weight.r.max(1.0)
            );
            ra = ca.ray;
            rb = cb.ray;
        }
    }
}

/// One number for every draw, to choose the same lobe in two scenes.
struct Fixed(f32);

impl Sampler for Fixed {
    fn next_1d(&mut self) -> f32 {
        self.0
    }
    fn next_2d(&mut self) -> Vec2 {
        Vec2::splat(self.0)
    }
}
