use crate::microfacet::roughness_to_alpha;
use crate::{Bsdf, Conductor, Dielectric, Diffuse, Ggx, Mirror, RoughDielectric};
use caustic_math::Rgb;

/// Index of a material in the scene's material table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MaterialId(pub u32);

/// The scattering model of a material and its parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum MaterialKind {
    Diffuse {
        reflectance: Rgb,
    },
    Mirror {
        reflectance: Rgb,
    },
    /// Smooth glass. `ior` is the index at the d line (587.56 nm), and
    /// `cauchy_b` (in square micrometres) the Cauchy coefficient of its
    /// dispersion, `n(lambda) = ior + cauchy_b (1 / lambda^2 - 1 / lambda_d^2)`;
    /// zero for glass that does not disperse.
    Dielectric {
        ior: f32,
        tint: Rgb,
        cauchy_b: f32,
    },
    /// A rough metal with complex index `eta + i k` per channel and a
    /// perceptual roughness in `[0, 1]`.
    Conductor {
        eta: Rgb,
        k: Rgb,
        roughness: f32,
    },
    /// Frosted glass: a dielectric with a perceptual roughness in `(0, 1]`.
    /// Its `ior` and `cauchy_b` mean what they mean for `Dielectric`.
    RoughDielectric {
        ior: f32,
        tint: Rgb,
        roughness: f32,
        cauchy_b: f32,
    },
}

/// Beer-Lambert absorption of the media on the two sides of a surface: coefficients per unit of scene length, per
/// channel, behind the surface (inside a dielectric volume, which its faces enclose facing out) and in front of it
/// (air, which absorbs nothing, except on the interface between two volumes, `coincident.rs`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Absorption {
    pub back: Rgb,
    pub front: Rgb,
}

impl Absorption {
    /// Clear media on both sides.
    pub const NONE: Absorption = Absorption { back: Rgb::BLACK, front: Rgb::BLACK };

    /// The coefficient that glTF's `KHR_materials_volume` means: light that travels `distance` in the medium keeps
    /// the fraction `color` of itself, so sigma = -ln(color) / distance per channel (a channel of 0 absorbs as
    /// 1e-30 does, a finite coefficient; an infinite distance absorbs nothing).
    pub fn from_attenuation(color: Rgb, distance: f32) -> Rgb {
        if distance.is_infinite() && distance > 0.0 {
            return Rgb::BLACK;
        }
        let sigma = |c: f32| -(c.clamp(1e-30, 1.0)).ln() / distance;
        Rgb::new(sigma(color.r), sigma(color.g), sigma(color.b))
    }
}

/// What a surface is made of: how it scatters, what it emits from its front
/// face (radiance, W m^-2 sr^-1), whether its back face scatters too, and what
/// the media on its two sides absorb.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub kind: MaterialKind,
    pub emission: Rgb,
    pub two_sided: bool,
    pub absorption: Absorption,
}

impl Material {
    /// A two-sided, non-emissive material between clear media.
    pub fn new(kind: MaterialKind) -> Self {
        Self { kind, emission: Rgb::BLACK, two_sided: true, absorption: Absorption::NONE }
    }

    /// True when a medium on either side absorbs.
    #[inline]
    pub fn absorbs(&self) -> bool {
        !(self.absorption.back.is_black() && self.absorption.front.is_black())
    }

    /// The Beer-Lambert coefficients of the medium a ray crossed to reach this surface at its front face
    /// (`front`) or its back.
    #[inline]
    pub fn absorption_before(&self, front: bool) -> Rgb {
        if front {
            self.absorption.front
        } else {
            self.absorption.back
        }
    }

    /// The BSDF at a hit seen from the front (`front = true`) or the back.
    /// The back of a one-sided diffuse surface is black; mirrors reflect on
    /// both sides and dielectrics are interfaces, so sidedness does not apply.
    /// Glass is evaluated at the d line, where its `ior` is given.
    #[inline]
    pub fn bsdf(&self, front: bool) -> Bsdf {
        match self.kind {
            MaterialKind::Diffuse { reflectance } => {
                let reflectance = if front || self.two_sided { reflectance } else { Rgb::BLACK };
                Bsdf::Diffuse(Diffuse { reflectance })
            }
            MaterialKind::Mirror { reflectance } => Bsdf::Mirror(Mirror { reflectance }),
            MaterialKind::Dielectric { ior, tint, .. } => Bsdf::Dielectric(Dielectric { ior, tint }),
            MaterialKind::Conductor { eta, k, roughness } => {
                Bsdf::Conductor(Conductor { eta, k, distribution: Ggx::isotropic(roughness_to_alpha(roughness)) })
            }
            MaterialKind::RoughDielectric { ior, tint, roughness, .. } => Bsdf::RoughDielectric(RoughDielectric {
                ior,
                tint,
                distribution: Ggx::isotropic(roughness_to_alpha(roughness)),
            }),
        }
    }

    /// The BSDF at a hit for light of wavelength `lambda_nm`: the same as
    /// [`Material::bsdf`], except that glass refracts with its index at that
    /// wavelength.
    #[inline]
    pub fn bsdf_at(&self, front: bool, lambda_nm: f32) -> Bsdf {
        match self.kind {
            MaterialKind::Dielectric { ior, tint, cauchy_b } => {
                Bsdf::Dielectric(Dielectric { ior: cauchy_ior(ior, cauchy_b, lambda_nm), tint })
            }
            MaterialKind::RoughDielectric { ior, tint, roughness, cauchy_b } => {
                Bsdf::RoughDielectric(RoughDielectric {
                    ior: cauchy_ior(ior, cauchy_b, lambda_nm),
                    tint,
                    distribution: Ggx::isotropic(roughness_to_alpha(roughness)),
                })
            }
            _ => self.bsdf(front),
        }
    }

    /// True for glass whose index depends on the wavelength.
    pub fn is_dispersive(&self) -> bool {
        match self.kind {
            MaterialKind::Dielectric { cauchy_b, .. } | MaterialKind::RoughDielectric { cauchy_b, .. } => {
                cauchy_b != 0.0
            }
            _ => false,
        }
    }

    /// True for glass, smooth or rough: the interfaces at which a spectral
    /// path chooses its wavelength.
    #[inline]
    pub fn is_dielectric(&self) -> bool {
        matches!(self.kind, MaterialKind::Dielectric { .. } | MaterialKind::RoughDielectric { .. })
    }

    /// Emitted radiance towards a viewer on the given side.
    #[inline]
    pub fn emitted(&self, front: bool) -> Rgb {
        if front {
            self.emission
        } else {
            Rgb::BLACK
        }
    }

    /// True when the surface emits light.
    pub fn is_emissive(&self) -> bool {
        !self.emission.is_black()
    }

    /// True when every lobe is a delta (mirror, smooth dielectric).
    pub fn is_delta(&self) -> bool {
        matches!(self.kind, MaterialKind::Mirror { .. } | MaterialKind::Dielectric { .. })
    }

    /// True for glossy lobes: neither Lambertian nor delta (rough metal,
    /// frosted glass).
    pub fn is_glossy(&self) -> bool {
        matches!(self.kind, MaterialKind::Conductor { .. } | MaterialKind::RoughDielectric { .. })
    }

    /// The kind as a short name, for reports.
    pub fn kind_name(&self) -> &'static str {
        match self.kind {
            MaterialKind::Diffuse { .. } => "diffuse",
            MaterialKind::Mirror { .. } => "mirror",
            MaterialKind::Dielectric { .. } => "dielectric",
            MaterialKind::Conductor { .. } => "conductor",
            MaterialKind::RoughDielectric { .. } => "rough dielectric",
        }
    }
}

/// The Fraunhofer d line (helium, 587.56 nm), at which glass indices and
/// Abbe numbers are quoted.
pub const LAMBDA_D_NM: f32 = 587.56;
/// The Fraunhofer F line (hydrogen, 486.13 nm).
pub const LAMBDA_F_NM: f32 = 486.13;
/// The Fraunhofer C line (hydrogen, 656.27 nm).
pub const LAMBDA_C_NM: f32 = 656.27;

/// The index `n(lambda) = A + B / lambda^2` of a Cauchy glass with index
/// `n_d` at the d line and coefficient `b` in square micrometres, so that
/// `A = n_d - B / lambda_d^2`. The index never falls below 1, as in
/// `KHR_materials_dispersion`, since glass is denser than the air around it.
#[inline]
pub fn cauchy_ior(n_d: f32, b: f32, lambda_nm: f32) -> f32 {
    let l = lambda_nm * 1e-3;
    let ld = LAMBDA_D_NM * 1e-3;
    (n_d + b * (1.0 / (l * l) - 1.0 / (ld * ld))).max(1.0)
}

/// The Cauchy coefficient `B` (square micrometres) of a glass with index
/// `n_d` and Abbe number `V_d = (n_d - 1) / (n_F - n_C)`: the two-term
/// Cauchy law gives `n_F - n_C = B (1 / lambda_F^2 - 1 / lambda_C^2)`.
pub fn cauchy_b_from_abbe(n_d: f32, abbe: f32) -> f32 {
    let (f, c) = (LAMBDA_F_NM as f64 * 1e-3, LAMBDA_C_NM as f64 * 1e-3);
    ((n_d as f64 - 1.0) / (abbe as f64 * (1.0 / (f * f) - 1.0 / (c * c)))) as f32
}

/// The Abbe number of a Cauchy glass, the inverse of [`cauchy_b_from_abbe`];
/// infinite for a glass that does not disperse.
pub fn abbe_from_cauchy_b(n_d: f32, b: f32) -> f32 {
    let (f, c) = (LAMBDA_F_NM as f64 * 1e-3, LAMBDA_C_NM as f64 * 1e-3);
    ((n_d as f64 - 1.0) / (b as f64 * (1.0 / (f * f) - 1.0 / (c * c)))) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn abbe_number_round_trips_through_cauchy() {
        // BK7: n_d 1.5168, V_d 64.17, n_F - n_C = 0.00805.
        let b = cauchy_b_from_abbe(1.5168, 64.17);
        let (nf, nc) = (cauchy_ior(1.5168, b, LAMBDA_F_NM), cauchy_ior(1.5168, b, LAMBDA_C_NM));
        assert!(((1.5168 - 1.0) / (nf - nc) - 64.17).abs() < 0.05, "V_d {}", (1.5168 - 1.0) / (nf - nc));
        assert!((abbe_from_cauchy_b(1.5168, b) - 64.17).abs() < 1e-3);
        assert_eq!(cauchy_ior(1.5168, b, LAMBDA_D_NM), 1.5168);
        assert!(cauchy_ior(1.5168, b, 450.0) > cauchy_ior(1.5168, b, 650.0));
    }

    #[test]
    fn glass_without_dispersion_is_the_same_at_every_wavelength() {
        let m = Material::new(MaterialKind::Dielectric { ior: 1.5, tint: Rgb::WHITE, cauchy_b: 0.0 });
        assert!(!m.is_dispersive());
        for l in [360.0, 500.0, 830.0] {
            assert_eq!(m.bsdf_at(true, l), m.bsdf(true));
        }
        let d = Material::new(MaterialKind::Dielectric { ior: 1.5, tint: Rgb::WHITE, cauchy_b: 0.01 });
        assert!(d.is_dispersive());
        assert_eq!(d.bsdf_at(true, LAMBDA_D_NM), d.bsdf(true));
    }
}
