//! The Fresnel equations for smooth dielectric interfaces.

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
}
