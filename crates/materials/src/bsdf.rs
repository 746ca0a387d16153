use crate::{Conductor, Dielectric, Diffuse, Mirror, RoughDielectric};
use caustic_math::{Rgb, Vec2, Vec3};

/// Which quantity a path carries. Camera paths carry radiance, photons carry
/// importance's adjoint (flux); the two differ at refraction, where radiance
/// is scaled by `1 / eta^2` and flux is not.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransportMode {
    Radiance,
    Importance,
}

/// A sampled direction with `weight = f |cos wi| / pdf`, the factor by which
/// the path throughput is multiplied. For a delta lobe `pdf` is the discrete
/// probability of the lobe that was chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BsdfSample {
    pub wi: Vec3,
    pub weight: Rgb,
    pub pdf: f32,
    pub delta: bool,
}

/// Every scattering model the renderer knows, in a local frame whose +z is
/// the shading normal pointing to the front (outside) of the surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bsdf {
    Diffuse(Diffuse),
    Mirror(Mirror),
    Dielectric(Dielectric),
    Conductor(Conductor),
    RoughDielectric(RoughDielectric),
}

const _: () = assert!(std::mem::size_of::<Bsdf>() <= 64);

impl Bsdf {
    /// The BSDF value `f(wo, wi)`; zero for delta lobes, whose values are
    /// only reachable through [`Bsdf::sample`]. Refraction is evaluated in
    /// the radiance transport mode (with `1 / eta'^2`), the mode of the
    /// camera paths that evaluate BSDFs; photons only sample them.
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Rgb {
        match self {
            Bsdf::Diffuse(b) => b.eval(wo, wi),
            Bsdf::Conductor(b) => b.eval(wo, wi),
            Bsdf::RoughDielectric(b) => b.eval(wo, wi),
            Bsdf::Mirror(_) | Bsdf::Dielectric(_) => Rgb::BLACK,
        }
    }

    /// Solid-angle density with which [`Bsdf::sample`] produces `wi`.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        match self {
            Bsdf::Diffuse(b) => b.pdf(wo, wi),
            Bsdf::Conductor(b) => b.pdf(wo, wi),
            Bsdf::RoughDielectric(b) => b.pdf(wo, wi),
            Bsdf::Mirror(_) | Bsdf::Dielectric(_) => 0.0,
        }
    }

    /// Samples `wi` given `wo`, a number `u_lobe` for choosing between lobes
    /// and a pair `u` for the direction.
    #[inline]
    pub fn sample(&self, wo: Vec3, u_lobe: f32, u: Vec2, mode: TransportMode) -> Option<BsdfSample> {
        match self {
            Bsdf::Diffuse(b) => b.sample(wo, u),
            Bsdf::Mirror(b) => b.sample(wo),
            Bsdf::Dielectric(b) => b.sample(wo, u_lobe, mode),
            Bsdf::Conductor(b) => b.sample(wo, u),
            Bsdf::RoughDielectric(b) => b.sample(wo, u_lobe, u, mode),
        }
    }

    /// True when every lobe is a delta distribution (mirror, smooth glass):
    /// such surfaces never hold a measurement point or a photon.
    #[inline]
    pub fn is_delta(&self) -> bool {
        matches!(self, Bsdf::Mirror(_) | Bsdf::Dielectric(_))
    }

    /// True for the non-delta lobes that are not Lambertian (rough metal,
    /// frosted glass): camera paths continue through them by sampling, and
    /// photons bounce off them without being stored.
    #[inline]
    pub fn is_glossy(&self) -> bool {
        matches!(self, Bsdf::Conductor(_) | Bsdf::RoughDielectric(_))
    }
}
