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
    Dielectric {
        ior: f32,
        tint: Rgb,
    },
    /// A rough metal with complex index `eta + i k` per channel and a
    /// perceptual roughness in `[0, 1]`.
    Conductor {
        eta: Rgb,
        k: Rgb,
        roughness: f32,
    },
    /// Frosted glass: a dielectric with a perceptual roughness in `(0, 1]`.
    RoughDielectric {
        ior: f32,
        tint: Rgb,
        roughness: f32,
    },
}

/// What a surface is made of: how it scatters, what it emits from its front
/// face (radiance, W m^-2 sr^-1), and whether its back face scatters too.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub kind: MaterialKind,
    pub emission: Rgb,
    pub two_sided: bool,
}

impl Material {
    /// A two-sided, non-emissive material.
    pub fn new(kind: MaterialKind) -> Self {
        Self { kind, emission: Rgb::BLACK, two_sided: true }
    }

    /// The BSDF at a hit seen from the front (`front = true`) or the back.
    /// The back of a one-sided diffuse surface is black; mirrors reflect on
    /// both sides and dielectrics are interfaces, so sidedness does not apply.
    #[inline]
    pub fn bsdf(&self, front: bool) -> Bsdf {
        match self.kind {
            MaterialKind::Diffuse { reflectance } => {
                let reflectance = if front || self.two_sided { reflectance } else { Rgb::BLACK };
                Bsdf::Diffuse(Diffuse { reflectance })
            }
            MaterialKind::Mirror { reflectance } => Bsdf::Mirror(Mirror { reflectance }),
            MaterialKind::Dielectric { ior, tint } => Bsdf::Dielectric(Dielectric { ior, tint }),
            MaterialKind::Conductor { eta, k, roughness } => {
                Bsdf::Conductor(Conductor { eta, k, distribution: Ggx::isotropic(roughness_to_alpha(roughness)) })
            }
            MaterialKind::RoughDielectric { ior, tint, roughness } => Bsdf::RoughDielectric(RoughDielectric {
                ior,
                tint,
                distribution: Ggx::isotropic(roughness_to_alpha(roughness)),
            }),
        }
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
