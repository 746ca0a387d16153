//! The integration tests of this package, as modules of one executable:
//! each file directly under `tests/` would otherwise be linked on its own.

mod absorption;
mod agreement;
mod analytic;
mod backends;
mod blender;
mod budget;
mod checkpoint;
mod convergence;
mod determinism;
mod dielectrics;
mod dispersion;
mod edge;
mod environment;
mod error_bound;
mod geometry_robustness;
mod gltf_external;
mod radius_extremes;
mod scale;
mod scenes;
mod textures;
