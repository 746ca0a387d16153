//! The GGX (Trowbridge-Reitz) microfacet distribution shared by the rough
//! conductor and the rough dielectric (Walter et al. 2007), with Smith's
//! height-correlated masking-shadowing and the sampling of visible normals
//! of Heitz (2018, "Sampling the GGX Distribution of Visible Normals").
//!
//! Microfacet normals `wm` lie in the upper hemisphere (+z) of the local
//! frame. Roughness in scene files is perceptual: `alpha = roughness^2`, as
//! in glTF, clamped below to [`MIN_ALPHA`].

use caustic_math::{Vec2, Vec3, PI};

/// The smallest `alpha` used. Below it the lobe is narrower than f32 can
/// resolve reliably around the mirror direction (the peak of `D` is
/// `1 / (pi alpha^2)`, and the half vector of nearly opposite directions
/// loses its digits), so a roughness of 0 gives a very sharp but finite
/// lobe instead of NaN.
pub const MIN_ALPHA: f32 = 1e-3;

/// `alpha` from a perceptual roughness in `[0, 1]`: `roughness^2`, clamped
/// to at least [`MIN_ALPHA`].
#[inline]
pub fn roughness_to_alpha(roughness: f32) -> f32 {
    (roughness * roughness).max(MIN_ALPHA)
}

/// An anisotropic GGX distribution with widths `alpha_x`, `alpha_y` along
/// the local x and y axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ggx {
    pub alpha_x: f32,
    pub alpha_y: f32,
}

impl Ggx {
    /// An isotropic distribution of width `alpha` (clamped to [`MIN_ALPHA`]).
    #[inline]
    pub fn isotropic(alpha: f32) -> Self {
        let a = alpha.max(MIN_ALPHA);
        Self { alpha_x: a, alpha_y: a }
    }

    /// The density of microfacet normals per unit projected area,
    /// `D(wm) = 1 / (pi ax ay ((x/ax)^2 + (y/ay)^2 + z^2)^2)` for unit `wm`;
    /// this form has no tangent, so it is finite at the pole and at grazing.
    #[inline]
    pub fn d(&self, wm: Vec3) -> f32 {
        if wm.z <= 0.0 {
            return 0.0;
        }
        let (x, y) = (wm.x / self.alpha_x, wm.y / self.alpha_y);
        let q = x * x + y * y + wm.z * wm.z;
        1.0 / (PI * self.alpha_x * self.alpha_y * q * q)
    }

    /// Smith's auxiliary function `Lambda(w) = (sqrt(1 + alpha^2 tan^2) - 1) / 2`.
    #[inline]
    pub fn lambda(&self, w: Vec3) -> f32 {
        let z2 = w.z * w.z;
        if z2 == 0.0 {
            return f32::INFINITY;
        }
        let a2t2 = ((self.alpha_x * w.x).powi(2) + (self.alpha_y * w.y).powi(2)) / z2;
        0.5 * ((1.0 + a2t2).sqrt() - 1.0)
    }

    /// Masking of one direction, `G1 = 1 / (1 + Lambda)`.
    #[inline]
    pub fn g1(&self, w: Vec3) -> f32 {
        1.0 / (1.0 + self.lambda(w))
    }

    /// Height-correlated masking-shadowing, `G2 = 1 / (1 + Lambda(wo) + Lambda(wi))`,
    /// which is symmetric in its arguments.
    #[inline]
    pub fn g(&self, wo: Vec3, wi: Vec3) -> f32 {
        // The sum is bracketed so that swapping the arguments rounds the same.
        1.0 / (1.0 + (self.lambda(wo) + self.lambda(wi)))
    }

    /// The density of normals visible from `w`,
    /// `D_w(wm) = G1(w) max(0, w . wm) D(wm) / |cos w|`, for `w` in either
    /// hemisphere (from below, the normals visible from `-w`, which is what
    /// [`Ggx::sample_visible`] samples then).
    #[inline]
    pub fn d_visible(&self, w: Vec3, wm: Vec3) -> f32 {
        let w = if w.z < 0.0 { -w } else { w };
        let c = w.dot(wm);
        if w.z == 0.0 || c <= 0.0 {
            return 0.0;
        }
        self.g1(w) * c * self.d(wm) / w.z
    }

    /// Samples a microfacet normal from [`Ggx::d_visible`] (Heitz 2018):
    /// stretch `w` to the configuration of a unit-roughness hemisphere,
    /// sample the projected hemisphere seen from there, and unstretch.
    #[inline]
    pub fn sample_visible(&self, w: Vec3, u: Vec2) -> Vec3 {
        let mut wh = Vec3::new(self.alpha_x * w.x, self.alpha_y * w.y, w.z).normalize();
        if wh.z < 0.0 {
            wh = -wh;
        }
        let t1 = if wh.z < 0.99999 { Vec3::Z.cross(wh).normalize() } else { Vec3::X };
        let t2 = wh.cross(t1);
        let r = u.x.sqrt();
        let phi = 2.0 * PI * u.y;
        let (s, c) = phi.sin_cos();
        let p1 = r * c;
        let mut p2 = r * s;
        // Squeeze the disk onto the part of the hemisphere that `wh` sees.
        let h = (1.0 - p1 * p1).max(0.0).sqrt();
        let blend = 0.5 * (1.0 + wh.z);
        p2 = (1.0 - blend) * h + blend * p2;
        let p3 = (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt();
        let nh = p1 * t1 + p2 * t2 + p3 * wh;
        Vec3::new(self.alpha_x * nh.x, self.alpha_y * nh.y, nh.z.max(1e-6)).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use caustic_sampling::testing::{assert_chi_square, SphereGrid};
    use caustic_sampling::{PathRng, Sampler};

    /// `D` is normalised in projected area: the integral of `D(wm) cos wm`
    /// over the hemisphere is one (midpoint rule in cos theta and phi).
    #[test]
    fn distribution_is_normalised() {
        for (ax, ay) in [(0.05f32, 0.05f32), (0.3, 0.3), (1.0, 1.0), (0.2, 0.6)] {
            let g = Ggx { alpha_x: ax, alpha_y: ay };
            let (nt, np) = (4000, 64);
            let mut sum = 0.0f64;
            for i in 0..nt {
                // Cells concentrated near the pole, where narrow lobes live:
                // z = 1 - t^2 with t uniform, so dz = 2 t dt.
                let t = (i as f64 + 0.5) / nt as f64;
                let z = 1.0 - t * t;
                let dz = 2.0 * t / nt as f64;
                for j in 0..np {
                    let phi = 2.0 * std::f64::consts::PI * (j as f64 + 0.5) / np as f64;
                    let s = (1.0 - z * z).max(0.0).sqrt();
                    let wm = Vec3::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, z as f32);
                    sum += g.d(wm) as f64 * z * dz * 2.0 * std::f64::consts::PI / np as f64;
                }
            }
            assert!((sum - 1.0).abs() < 2e-3, "alpha ({ax}, {ay}): {sum}");
        }
    }

    /// Visible normals are sampled from `D_w`: chi-square of the sampled
    /// normals against the density, for several widths and directions,
    /// grazing and from below included.
    #[test]
    fn visible_normals_follow_their_density() {
        let grid = SphereGrid { n_theta: 16, n_phi: 32 };
        let mut rng = PathRng::new(21, 0, 0);
        for (ax, ay) in [(0.3f32, 0.3f32), (0.6, 0.6), (1.0, 1.0), (0.3, 0.8)] {
            let g = Ggx { alpha_x: ax, alpha_y: ay };
            for theta in [0.2f32, 1.0, 1.5, 2.6] {
                let w = Vec3::new(theta.sin() * 0.8, theta.sin() * 0.6, theta.cos());
                let n = 200_000;
                let mut hist = vec![0.0f64; grid.n_theta * grid.n_phi];
                for _ in 0..n {
                    hist[grid.cell(g.sample_visible(w, rng.next_2d()))] += 1.0;
                }
                // From below the sampled normals are those seen from -w.
                let expected = grid.expected_adaptive(|m| g.d_visible(w, m), n);
                assert_chi_square(&hist, &expected, &format!("alpha ({ax}, {ay}), w {w:?}"));
            }
        }
    }

    #[test]
    fn tiny_roughness_stays_finite() {
        let g = Ggx::isotropic(roughness_to_alpha(0.0));
        let mut rng = PathRng::new(22, 0, 0);
        for w in [Vec3::Z, Vec3::new(0.999, 0.0, 0.0447).normalize(), Vec3::new(0.0, 0.6, -0.8)] {
            for _ in 0..1000 {
                let wm = g.sample_visible(w, rng.next_2d());
                let (d, dv) = (g.d(wm), g.d_visible(w, wm));
                assert!(wm.is_finite() && d.is_finite() && dv.is_finite() && g.g(w, wm).is_finite());
            }
        }
    }
}
