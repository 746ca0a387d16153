//! Warps from `[0, 1)^2` to spheres, hemispheres, cones, disks and
//! triangles, each with its density. Directional densities are per unit
//! solid angle; the disk's is per unit area.

use caustic_math::{Vec2, Vec3, INV_2PI, INV_4PI, INV_PI, PI};

/// Uniform direction on the unit sphere.
#[inline]
pub fn uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Density of [`uniform_sphere`]: `1 / (4 pi)`.
#[inline]
pub fn uniform_sphere_pdf() -> f32 {
    INV_4PI
}

/// Uniform direction on the hemisphere around +z.
#[inline]
pub fn uniform_hemisphere(u: Vec2) -> Vec3 {
    let z = u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Density of [`uniform_hemisphere`]: `1 / (2 pi)`.
#[inline]
pub fn uniform_hemisphere_pdf() -> f32 {
    INV_2PI
}

/// Shirley and Chiu's concentric map to the unit disk, which keeps strata
/// compact and has no seam at the centre.
#[inline]
pub fn concentric_disk(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o.x == 0.0 && o.y == 0.0 {
        return Vec2::ZERO;
    }
    let (r, theta) =
        if o.x.abs() > o.y.abs() { (o.x, 0.25 * PI * (o.y / o.x)) } else { (o.y, 0.5 * PI - 0.25 * PI * (o.x / o.y)) };
    Vec2::new(r * theta.cos(), r * theta.sin())
}

/// Density of [`concentric_disk`] per unit area: `1 / pi`.
#[inline]
pub fn concentric_disk_pdf() -> f32 {
    INV_PI
}

/// Cosine-weighted direction on the hemisphere around +z (Malley's method).
#[inline]
pub fn cosine_hemisphere(u: Vec2) -> Vec3 {
    let d = concentric_disk(u);
    let z = (1.0 - d.length_squared()).max(0.0).sqrt();
    Vec3::new(d.x, d.y, z)
}

/// Density of [`cosine_hemisphere`] for a direction with `cos_theta = z`.
#[inline]
pub fn cosine_hemisphere_pdf(cos_theta: f32) -> f32 {
    cos_theta.max(0.0) * INV_PI
}

/// Uniform direction in the cone around +z of half-angle `acos(cos_max)`.
#[inline]
pub fn uniform_cone(u: Vec2, cos_max: f32) -> Vec3 {
    let z = 1.0 - u.x * (1.0 - cos_max);
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Density of [`uniform_cone`]: `1 / (2 pi (1 - cos_max))`.
#[inline]
pub fn uniform_cone_pdf(cos_max: f32) -> f32 {
    1.0 / (2.0 * PI * (1.0 - cos_max))
}

/// Uniform barycentric coordinates `(b0, b1)` on a triangle (`b2 = 1 - b0 - b1`),
/// by the square-root parameterisation; the density is `1 / area`.
#[inline]
pub fn uniform_triangle(u: Vec2) -> Vec2 {
    let su = u.x.sqrt();
    Vec2::new(1.0 - su, u.y * su)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{PathRng, Sampler};

    /// Chi-square test on the sphere: the samples' histogram over a
    /// (cos theta, phi) grid against the pdf integrated over each cell.
    fn check_directions(sample: impl Fn(Vec2) -> Vec3, pdf: impl Fn(Vec3) -> f32, seed: u64) {
        let grid = crate::testing::SphereGrid { n_theta: 10, n_phi: 20 };
        let n = 200_000usize;
        let mut hist = vec![0.0f64; 200];
        let mut rng = PathRng::new(seed, 0, 0);
        for _ in 0..n {
            let d = sample(rng.next_2d());
            assert!((d.length() - 1.0).abs() < 1e-4);
            assert!(pdf(d) > 0.0, "sample with zero density: {d:?}");
            hist[grid.cell(d)] += 1.0;
        }
        let expected = grid.expected(&pdf, n, 16);
        let total: f64 = expected.iter().sum::<f64>() / n as f64;
        assert!((total - 1.0).abs() < 2e-2, "pdf integrates to {total}");
        crate::testing::assert_chi_square(&hist, &expected, "warp");
    }

    #[test]
    #[should_panic(expected = "chi-square")]
    fn the_harness_rejects_a_sampler_that_disagrees_with_its_pdf() {
        // Uniform hemisphere samples checked against the cosine density.
        check_directions(uniform_hemisphere, |d| cosine_hemisphere_pdf(d.z), 5);
    }

    #[test]
    fn sphere_warp_matches_its_pdf() {
        check_directions(uniform_sphere, |_| uniform_sphere_pdf(), 1);
    }

    #[test]
    fn hemisphere_warp_matches_its_pdf() {
        check_directions(uniform_hemisphere, |d| if d.z > 0.0 { uniform_hemisphere_pdf() } else { 0.0 }, 2);
    }

    #[test]
    fn cosine_warp_matches_its_pdf() {
        check_directions(cosine_hemisphere, |d| cosine_hemisphere_pdf(d.z), 3);
    }

    #[test]
    fn cone_warp_matches_its_pdf() {
        let cos_max = 0.3f32;
        check_directions(
            |u| uniform_cone(u, cos_max),
            |d| if d.z >= cos_max { uniform_cone_pdf(cos_max) } else { 0.0 },
            4,
        );
    }

    /// Area warps: histogram over a grid of the bounding square against the
    /// density integrated over each cell.
    fn check_area(sample: impl Fn(Vec2) -> Vec2, inside: impl Fn(Vec2) -> bool, density: f32, lo: Vec2, hi: Vec2) {
        const N: usize = 16;
        let n = 200_000usize;
        let mut hist = vec![0.0f64; N * N];
        let mut rng = PathRng::new(9, 0, 0);
        for _ in 0..n {
            let p = sample(rng.next_2d());
            assert!(inside(p), "{p:?} outside the domain");
            let c = ((p - lo) / (hi - lo) * N as f32).as_uvec2().min(caustic_math::UVec2::splat(N as u32 - 1));
            hist[c.y as usize * N + c.x as usize] += 1.0;
        }
        let sub = 16;
        let (mut chi2, mut dof, mut total) = (0.0, 0, 0.0);
        let cell = (hi - lo) / N as f32;
        for y in 0..N {
            for x in 0..N {
                let mut inside_count = 0;
                for i in 0..sub {
                    for j in 0..sub {
                        let p = lo
                            + cell
                                * Vec2::new(
                                    x as f32 + (i as f32 + 0.5) / sub as f32,
                                    y as f32 + (j as f32 + 0.5) / sub as f32,
                                );
                        if inside(p) {
                            inside_count += 1;
                        }
                    }
                }
                let e = (density * cell.x * cell.y) as f64 * inside_count as f64 / (sub * sub) as f64;
                total += e;
                let expected = e * n as f64;
                if expected > 20.0 {
                    chi2 += (hist[y * N + x] - expected).powi(2) / expected;
                    dof += 1;
                }
            }
        }
        assert!((total - 1.0).abs() < 2e-2, "density integrates to {total}");
        let k = dof as f64;
        // Partially covered edge cells carry discretisation error in their
        // expected counts; they are excluded by the expected > 20 rule only
        // when tiny, so allow the usual 5 sigma.
        assert!(chi2 < k + 5.0 * (2.0 * k).sqrt(), "chi2 {chi2} with {dof} cells");
    }

    #[test]
    fn disk_warp_is_uniform() {
        check_area(
            concentric_disk,
            |p| p.length() <= 1.0 + 1e-6,
            concentric_disk_pdf(),
            Vec2::splat(-1.0),
            Vec2::splat(1.0),
        );
    }

    #[test]
    fn triangle_warp_is_uniform() {
        // Barycentrics (b0, b1) of the unit right triangle have density 2.
        check_area(
            uniform_triangle,
            |b| b.x >= 0.0 && b.y >= 0.0 && b.x + b.y <= 1.0 + 1e-6,
            2.0,
            Vec2::ZERO,
            Vec2::ONE,
        );
    }
}
