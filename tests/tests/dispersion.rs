//! Dispersion end to end: white light through a dense flint prism lands on
//! a wall as a spectrum, blue deviated beyond red by the amounts Snell's law
//! gives for the Cauchy index of the glass.

use caustic_materials::{cauchy_b_from_abbe, cauchy_ior};
use caustic_math::{Vec2, Vec3};
use caustic_render::{Integrator, PhotonMappingSettings};
use caustic_tests::{render_with, scene};

const N_D: f32 = 1.785;
const ABBE: f32 = 25.8;

/// The prism of `scenes/prism` lit as there, and a wall across the exit
/// beam, seen face on from in front of it.
fn prism_scene() -> String {
    let obj = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/prism/prism.obj");
    format!(
        r#"
[camera]
position = [0.48, 0.5, -0.237]
look_at = [1.318, 0.5, -0.785]
fov = 12.0
resolution = [96, 24]

[materials.wall]
type = "diffuse"
reflectance = 0.8

[materials.flint]
type = "dielectric"
ior = {N_D}
abbe = {ABBE}

[[shapes]]
type = "quad"
material = "wall"
scale = [0.5, 0.3, 1.0]
rotate = [0.0, -56.81, 0.0]
translate = [1.318, 0.5, -0.785]

[[shapes]]
type = "mesh"
file = "{obj}"
material = "flint"

[[lights]]
type = "spot"
position = [-0.8994, 0.5, -0.5113]
look_at = [-0.0625, 0.5, 0.0361]
intensity = 300.0
inner_angle = 0.3
outer_angle = 0.5
"#
    )
}

/// Where the beam's axis at `lambda` meets the wall, by Snell's law in the
/// horizontal plane through the prism (x, z), from the prism's corners.
fn snell_spot(lambda: f32) -> Vec3 {
    let n = cauchy_ior(N_D, cauchy_b_from_abbe(N_D, ABBE), lambda) as f64;
    let apex = (0.0, 0.144_337_567f64);
    let (left, right) = ((-0.125, -0.072_168_784f64), (0.125, -0.072_168_784f64));
    let refract = |d: (f64, f64), nrm: (f64, f64), eta: f64| {
        // nrm faces the incoming ray; eta = n_incident / n_transmitted.
        let c = -(d.0 * nrm.0 + d.1 * nrm.1);
        let k = 1.0 - eta * eta * (1.0 - c * c);
        assert!(k > 0.0, "total internal reflection");
        let t = eta * c - k.sqrt();
        (eta * d.0 + t * nrm.0, eta * d.1 + t * nrm.1)
    };
    let intersect = |o: (f64, f64), d: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        // o + t d = a + s (b - a)
        let e = (b.0 - a.0, b.1 - a.1);
        let den = d.0 * e.1 - d.1 * e.0;
        let t = ((a.0 - o.0) * e.1 - (a.1 - o.1) * e.0) / den;
        (o.0 + t * d.0, o.1 + t * d.1)
    };
    let outward = |a: (f64, f64), b: (f64, f64)| {
        let (ex, ez) = (b.0 - a.0, b.1 - a.1);
        let l = (ex * ex + ez * ez).sqrt();
        let m = ((a.0 + b.0) / 2.0, (a.1 + b.1) / 2.0);
        let nrm = (ez / l, -ex / l);
        if nrm.0 * m.0 + nrm.1 * m.1 > 0.0 {
            nrm
        } else {
            (-nrm.0, -nrm.1)
        }
    };
    let light = (-0.8994f64, -0.5113f64);
    let aim = (-0.0625f64, 0.0361f64);
    let l = ((aim.0 - light.0).powi(2) + (aim.1 - light.1).powi(2)).sqrt();
    let d0 = ((aim.0 - light.0) / l, (aim.1 - light.1) / l);
    let p1 = intersect(light, d0, apex, left);
    let n1 = outward(apex, left);
    let d1 = refract(d0, n1, 1.0 / n);
    let p2 = intersect(p1, d1, apex, right);
    let n2 = outward(apex, right);
    let d2 = refract(d1, (-n2.0, -n2.1), n);
    // The wall: centre (1.318, -0.785), normal (-0.8369, 0.5474).
    let (c, wn) = ((1.318f64, -0.785f64), (-0.836_9f64, 0.547_4f64));
    let t = ((c.0 - p2.0) * wn.0 + (c.1 - p2.1) * wn.1) / (d2.0 * wn.0 + d2.1 * wn.1);
    Vec3::new((p2.0 + t * d2.0) as f32, 0.5, (p2.1 + t * d2.1) as f32)
}

/// The image column whose centre row sees the wall nearest `p`.
fn column_of(s: &caustic_scene::Scene, p: Vec3) -> f64 {
    let y = s.camera.height as f32 / 2.0;
    let wall_n = Vec3::new(-0.8369, 0.0, 0.5474);
    let wall_c = Vec3::new(1.318, 0.5, -0.785);
    let mut best = (f32::INFINITY, 0.0);
    for i in 0..=10 * s.camera.width {
        let x = i as f32 / 10.0;
        let r = s.camera.generate_ray(Vec2::new(x, y), Vec2::ZERO);
        let t = (wall_c - r.o).dot(wall_n) / r.d.dot(wall_n);
        let d = (r.at(t) - p).length();
        if d < best.0 {
            best = (d, x as f64);
        }
    }
    best.1
}

#[test]
fn a_prism_spreads_white_light_with_blue_deviated_beyond_red() {
    let s = scene(&prism_scene());
    // Budget: 12 passes of 1e5 photons; auto transport is spectral here.
    let pm = PhotonMappingSettings { spp: 1, photons_per_pass: 100_000, ..Default::default() };
    let out = render_with(&s, Integrator::Ppm, 12, pm, 2);
    assert_eq!(out.stats.extra["transport"], "spectral");
    let (blue, red) = (column_of(&s, snell_spot(450.0)), column_of(&s, snell_spot(650.0)));
    let centroid = |k: usize| {
        let (mut sum, mut w) = (0.0f64, 0.0f64);
        for y in 0..s.camera.height {
            for x in 0..s.camera.width {
                let v = out.image.get(x, y).to_array()[k].max(0.0) as f64;
                sum += v * (x as f64 + 0.5);
                w += v;
            }
        }
        assert!(w > 0.0, "channel {k} is black");
        sum / w
    };
    let (cb, cr) = (centroid(2), centroid(0));
    eprintln!("Snell: 450 nm at column {blue}, 650 nm at {red}; centroids: blue {cb}, red {cr}");
    // The channel centroids average over the wavelengths each channel
    // sees, so they lie between the monochromatic spots but on the same
    // side of each other: blue must be displaced from red the way Snell's
    // law moves 450 nm from 650 nm, by at least a quarter of that distance.
    assert!((blue - red).abs() > 4.0, "the predicted spread is too small to test: {blue} vs {red}");
    assert!((cb - cr) * (blue - red) > 0.0, "blue centroid {cb}, red {cr}; Snell: blue {blue}, red {red}");
    assert!((cb - cr).abs() > 0.25 * (blue - red).abs(), "blue centroid {cb}, red {cr}; Snell: blue {blue}, red {red}");
}
