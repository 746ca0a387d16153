//! The integration tests of this package, as modules of one executable:
//! each file directly under `tests/` would otherwise be linked on its own.

mod alloc_meter;
mod common;
mod fuzz;
mod gltf_loader;
mod gltf_roundtrip;
mod gltf_textures;
mod obj_loader;
mod sweep;
mod toml_loader;
