//! Triangle meshes, analytic spheres and the acceleration structure that
//! finds the closest hit along a ray.
//!
//! This layer returns primitive ids and hit distances only: it knows nothing
//! of materials or lights. The scene maps a primitive id to what is there.

mod accel;
#[cfg(feature = "embree")]
mod embree;
mod mesh;
pub mod procedural;
mod sphere;
mod triangle;

pub use accel::{Accel, AccelBackend, Hit, HitFilter, KeepAll};
pub use mesh::Mesh;
pub use sphere::Sphere;
pub use triangle::{intersect_triangle, intersect_triangle_edges, intersect_triangle_ray, TriangleHit};
