//! Scattering: the `Bsdf` enum evaluated in a local shading frame (normal
//! on +z), one file per variant, the Fresnel equations, and the `Material`
//! that a surface carries (its BSDF parameters and its emission).
//!
//! Directions `wo` and `wi` point away from the surface. A `Bsdf` is `Copy`
//! and returned by value, so the hot loops never allocate or dispatch
//! through a vtable.

mod bsdf;
mod conductor;
mod dielectric;
mod diffuse;
pub mod fresnel;
mod material;
pub mod microfacet;
mod mirror;
mod rough_dielectric;
#[doc(hidden)]
pub mod testing;

pub use bsdf::{Bsdf, BsdfSample, TransportMode};
pub use conductor::Conductor;
pub use dielectric::Dielectric;
pub use diffuse::Diffuse;
pub use material::{
    abbe_from_cauchy_b, cauchy_b_from_abbe, cauchy_ior, Absorption, Material, MaterialId, MaterialKind, LAMBDA_C_NM,
    LAMBDA_D_NM, LAMBDA_F_NM,
};
pub use microfacet::{roughness_to_alpha, Ggx, MIN_ALPHA};
pub use mirror::Mirror;
pub use rough_dielectric::RoughDielectric;

/// `cos theta` of a local direction.
#[inline]
pub fn cos_theta(w: caustic_math::Vec3) -> f32 {
    w.z
}

/// True when two local directions lie in the same hemisphere.
#[inline]
pub fn same_hemisphere(a: caustic_math::Vec3, b: caustic_math::Vec3) -> bool {
    a.z * b.z > 0.0
}
