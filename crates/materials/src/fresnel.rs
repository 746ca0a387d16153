//! The Fresnel equations: dielectric interfaces, conductors with a complex
//! index of refraction, and refraction about a given normal.

/// Unpolarised Fresnel reflectance of a dielectric interface.
///
/// `cos_i` is the cosine between the incident direction and the normal on the
/// side of the outside medium; `eta` is `n_inside / n_outside`. A negative
/// `cos_i` means the light arrives from inside. Returns 1 under total
/// internal reflection.
#[inline]
pub fn dielectric(cos_i: f32, eta: f32) -> f32 {
    let (mut cos_i, mut eta) = (cos_i.clamp(-1.0, 1.0), eta);
    if cos_i < 0.0 {
        eta = 1.0 / eta;
        cos_i = -cos_i;
    }
    let sin2_i = 1.0 - cos_i * cos_i;
    let sin2_t = sin2_i / (eta * eta);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).max(0.0).sqrt();
    let r_parl = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    let r_perp = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    0.5 * (r_parl * r_parl + r_perp * r_perp)
}

/// Refracts the local direction `wo` (normal +z) through an interface with
/// relative index `eta = n_inside / n_outside`. Returns the refracted
/// direction and the relative index `etap` actually crossed (eta from the
/// front, 1/eta from the back), or `None` under total internal reflection.
#[inline]
pub fn refract(wo: caustic_math::Vec3, eta: f32) -> Option<(caustic_math::Vec3, f32)> {
    let (cos_o, etap, sign) = if wo.z >= 0.0 { (wo.z, eta, 1.0) } else { (-wo.z, 1.0 / eta, -1.0) };
    let sin2_o = (1.0 - cos_o * cos_o).max(0.0);
    let sin2_t = sin2_o / (etap * etap);
    if sin2_t >= 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let n = caustic_math::Vec3::new(0.0, 0.0, sign);
    let wi = -wo / etap + (cos_o / etap - cos_t) * n;
    Some((wi.normalize(), etap))
}

/// Refracts `wo` about the unit normal `n` (any side) through an interface
/// with relative index `eta = n_inside / n_outside`, where "inside" is the
/// side opposite to `n`'s positive half-space. Returns the refracted
/// direction and the relative index `etap` crossed, or `None` under total
/// internal reflection. This is [`refract`] with a microfacet normal in
/// place of +z.
#[inline]
pub fn refract_about(wo: caustic_math::Vec3, n: caustic_math::Vec3, eta: f32) -> Option<(caustic_math::Vec3, f32)> {
    let mut cos_o = wo.dot(n);
    let (mut etap, mut n) = (eta, n);
    if cos_o < 0.0 {
        etap = 1.0 / eta;
        cos_o = -cos_o;
        n = -n;
    }
    let sin2_t = (1.0 - cos_o * cos_o).max(0.0) / (etap * etap);
    if sin2_t >= 1.0 {
        return None;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let wi = -wo / etap + (cos_o / etap - cos_t) * n;
    Some((wi.normalize(), etap))
}

/// A complex number, just enough of one for the conductor Fresnel equations.
#[derive(Clone, Copy, Debug)]
struct Complex {
    re: f32,
    im: f32,
}

impl Complex {
    fn add(self, o: Complex) -> Complex {
        Complex { re: self.re + o.re, im: self.im + o.im }
    }
    fn sub(self, o: Complex) -> Complex {
        Complex { re: self.re - o.re, im: self.im - o.im }
    }
    fn mul(self, o: Complex) -> Complex {
        Complex { re: self.re * o.re - self.im * o.im, im: self.re * o.im + self.im * o.re }
    }
    fn scale(self, s: f32) -> Complex {
        Complex { re: self.re * s, im: self.im * s }
    }
    fn norm2(self) -> f32 {
        self.re * self.re + self.im * self.im
    }
    fn div(self, o: Complex) -> Complex {
        let d = o.norm2();
        Complex { re: (self.re * o.re + self.im * o.im) / d, im: (self.im * o.re - self.re * o.im) / d }
    }
    /// The principal square root, computed in the form that avoids
    /// cancellation when the real part dominates.
    fn sqrt(self) -> Complex {
        let n = self.norm2().sqrt();
        if n == 0.0 {
            return Complex { re: 0.0, im: 0.0 };
        }
        let t1 = (0.5 * (n + self.re.abs())).sqrt();
        let t2 = 0.5 * self.im / t1;
        if self.re >= 0.0 {
            Complex { re: t1, im: t2 }
        } else {
            Complex { re: t2.abs(), im: t1.copysign(self.im) }
        }
    }
}

/// Unpolarised Fresnel reflectance of a conductor with complex index
/// `eta + i k` (relative to the outside medium), for light arriving at the
/// cosine `cos_i` (its absolute value is used: a conductor is opaque, so
/// only the angle matters).
#[inline]
pub fn conductor(cos_i: f32, eta: f32, k: f32) -> f32 {
    let cos_i = cos_i.abs().min(1.0);
    let n = Complex { re: eta, im: k };
    let sin2_i = 1.0 - cos_i * cos_i;
    let sin2_t = Complex { re: sin2_i, im: 0.0 }.div(n.mul(n));
    let cos_t = Complex { re: 1.0, im: 0.0 }.sub(sin2_t).sqrt();
    let ci = Complex { re: cos_i, im: 0.0 };
    let r_parl = n.scale(cos_i).sub(cos_t).div(n.scale(cos_i).add(cos_t));
    let r_perp = ci.sub(n.mul(cos_t)).div(ci.add(n.mul(cos_t)));
    (0.5 * (r_parl.norm2() + r_perp.norm2())).clamp(0.0, 1.0)
}

/// [`conductor`] per RGB channel.
#[inline]
pub fn conductor_rgb(cos_i: f32, eta: caustic_math::Rgb, k: caustic_math::Rgb) -> caustic_math::Rgb {
    caustic_math::Rgb::new(conductor(cos_i, eta.r, k.r), conductor(cos_i, eta.g, k.g), conductor(cos_i, eta.b, k.b))
}

/// The complex index `(eta, k)` of a conductor whose reflectance at normal
/// incidence is `r` and whose colour towards grazing angles is `g` (the
/// "edge tint"), by the inversion of Gulbrandsen (2014, "Artist Friendly
/// Metallic Fresnel"). The conductor Fresnel reflectance of the result at
/// normal incidence is exactly `r`. Both are clamped to `[0, 0.9999]`,
/// since a reflectance of exactly one needs an infinite `k`.
pub fn conductor_from_tint(r: caustic_math::Rgb, g: caustic_math::Rgb) -> (caustic_math::Rgb, caustic_math::Rgb) {
    let one = |r: f32, g: f32| {
        let (r, g) = (r.clamp(0.0, 0.9999), g.clamp(0.0, 0.9999));
        let n_min = (1.0 - r) / (1.0 + r);
        let n_max = (1.0 + r.sqrt()) / (1.0 - r.sqrt());
        let n = g * n_min + (1.0 - g) * n_max;
        let k2 = (r * (n + 1.0) * (n + 1.0) - (n - 1.0) * (n - 1.0)) / (1.0 - r);
        (n, k2.max(0.0).sqrt())
    };
    let (er, kr) = one(r.r, g.r);
    let (eg, kg) = one(r.g, g.g);
    let (eb, kb) = one(r.b, g.b);
    (caustic_math::Rgb::new(er, eg, eb), caustic_math::Rgb::new(kr, kg, kb))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_incidence_on_glass_reflects_four_percent() {
        assert!((dielectric(1.0, 1.5) - 0.04).abs() < 1e-6);
        assert!((dielectric(-1.0, 1.5) - 0.04).abs() < 1e-6);
    }

    #[test]
    fn brewster_angle_has_no_parallel_reflection() {
        // At Brewster's angle the parallel component vanishes, leaving half of
        // the perpendicular reflectance: r_perp = cos(2 theta_B) there.
        let eta = 1.5f32;
        let theta_b = eta.atan();
        let r_perp = ((theta_b.cos() - eta * (1.0 - theta_b.sin().powi(2) / (eta * eta)).sqrt())
            / (theta_b.cos() + eta * (1.0 - theta_b.sin().powi(2) / (eta * eta)).sqrt()))
        .powi(2);
        assert!((dielectric(theta_b.cos(), eta) - 0.5 * r_perp).abs() < 1e-6);
        assert!((r_perp - (2.0 * theta_b).cos().powi(2)).abs() < 1e-5);
    }

    #[test]
    fn total_internal_reflection_beyond_the_critical_angle() {
        let eta = 1.5f32;
        let critical = (1.0 / eta).asin();
        assert_eq!(dielectric(-(critical + 0.01).cos(), eta), 1.0);
        assert!(dielectric(-(critical - 0.01).cos(), eta) < 1.0);
        let wo = caustic_math::Vec3::new((critical + 0.01).sin(), 0.0, -(critical + 0.01).cos());
        assert!(refract(wo, eta).is_none());
    }

    #[test]
    fn refraction_obeys_snell() {
        let eta = 1.33f32;
        for theta in [0.0f32, 0.3, 0.8, 1.4] {
            let wo = caustic_math::Vec3::new(theta.sin(), 0.0, theta.cos());
            let (wi, etap) = refract(wo, eta).unwrap();
            assert_eq!(etap, eta);
            assert!(wi.z < 0.0);
            let sin_t = (wi.x * wi.x + wi.y * wi.y).sqrt();
            assert!((theta.sin() - eta * sin_t).abs() < 1e-5);
            // Reversibility: refracting back gives the original direction.
            let (back, _) = refract(wi, eta).unwrap();
            assert!((back - wo).length() < 1e-5);
        }
    }

    #[test]
    fn conductor_with_zero_absorption_is_a_dielectric() {
        for c in [1.0f32, 0.7, 0.2, 0.01] {
            assert!((conductor(c, 1.5, 0.0) - dielectric(c, 1.5)).abs() < 1e-5, "cos {c}");
        }
    }

    #[test]
    fn conductor_normal_incidence_and_grazing() {
        // At normal incidence F = ((n - 1)^2 + k^2) / ((n + 1)^2 + k^2); at
        // grazing incidence every interface reflects everything.
        let (n, k) = (0.2f32, 3.9f32);
        let f0 = ((n - 1.0).powi(2) + k * k) / ((n + 1.0).powi(2) + k * k);
        assert!((conductor(1.0, n, k) - f0).abs() < 1e-5);
        assert!(conductor(1e-4, n, k) > 0.99);
    }

    #[test]
    fn tint_inversion_reproduces_normal_reflectance() {
        use caustic_math::Rgb;
        let r = Rgb::new(0.95, 0.64, 0.54);
        for g in [Rgb::splat(0.0), r, Rgb::splat(0.9)] {
            let (eta, k) = conductor_from_tint(r, g);
            let f = conductor_rgb(1.0, eta, k);
            assert!((f - r).map(f32::abs).max_component() < 1e-3, "edge tint {g:?}: {f:?} vs {r:?}");
        }
    }

    #[test]
    fn refraction_about_a_tilted_normal_obeys_snell() {
        let n = caustic_math::Vec3::new(0.3, -0.2, 0.9).normalize();
        let wo = caustic_math::Vec3::new(-0.4, 0.1, 0.8).normalize();
        let (wi, etap) = refract_about(wo, n, 1.5).unwrap();
        assert_eq!(etap, 1.5);
        let (sin_o, sin_i) = (wo.cross(n).length(), wi.cross(n).length());
        assert!((sin_o - 1.5 * sin_i).abs() < 1e-5);
        assert!(wi.dot(n) < 0.0);
        let (back, back_etap) = refract_about(wi, n, 1.5).unwrap();
        assert!((back - wo).length() < 1e-5 && (back_etap - 1.0 / 1.5).abs() < 1e-6);
    }
}
