//! Caustic's numeric foundation: the glam types every layer shares, rays,
//! orthonormal frames, RGB triples and robust ray-origin offsets.
//!
//! Everything here is `Copy`, allocation-free and panic-free so that the hot
//! loops of every other crate can use it without thinking.

mod frame;
mod offset;
mod ray;
mod rgb;

pub use frame::Frame;
pub use glam::{self, vec2, vec3, Mat3, Mat4, Quat, UVec2, Vec2, Vec3, Vec3A, Vec4};
pub use offset::{gamma, next_float_down, next_float_up, offset_ray_origin, spawn_ray, spawn_ray_to};
pub use ray::Ray;
pub use rgb::Rgb;

/// pi as f32.
pub const PI: f32 = std::f32::consts::PI;
/// 1 / pi.
pub const INV_PI: f32 = std::f32::consts::FRAC_1_PI;
/// 1 / (2 pi).
pub const INV_2PI: f32 = 0.5 * std::f32::consts::FRAC_1_PI;
/// 1 / (4 pi).
pub const INV_4PI: f32 = 0.25 * std::f32::consts::FRAC_1_PI;

/// Square of a number; reads better than `x * x` inside long formulas.
#[inline]
pub fn sqr(x: f32) -> f32 {
    x * x
}

/// `sqrt(max(x, 0))`: square roots of quantities that are non-negative in
/// exact arithmetic but may round slightly below zero.
#[inline]
pub fn safe_sqrt(x: f32) -> f32 {
    x.max(0.0).sqrt()
}

/// Reflects `wo` about the normal `n` (both pointing away from the surface).
#[inline]
pub fn reflect(wo: Vec3, n: Vec3) -> Vec3 {
    -wo + 2.0 * wo.dot(n) * n
}

/// True when every component of the vector is finite.
#[inline]
pub fn is_finite3(v: Vec3) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}
