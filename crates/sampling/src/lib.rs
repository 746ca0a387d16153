//! Random numbers keyed by path, warps from the unit square to the shapes the
//! renderer samples, discrete distributions, and the wavelengths of
//! spectral transport with their colour conversions.
//!
//! Every path (a camera sample or a photon) draws its numbers from a generator
//! seeded by `(seed, pass, path index)`. Any path can therefore be regenerated
//! alone, and the image never depends on which thread traced which path.

mod distribution;
mod rng;
pub mod spectrum;
#[doc(hidden)]
pub mod testing;
pub mod warp;

pub use distribution::Distribution1D;
pub use rng::{PathRng, Sampler};
