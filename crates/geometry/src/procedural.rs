//! Procedural meshes in canonical position; the scene places them with a
//! transform. Closed meshes face outward; open ones face +z.
//!
//! | shape | canonical form |
//! |---|---|
//! | `sphere` | radius 1 at the origin, smooth normals |
//! | `cuboid` | the cube `[-1, 1]^3`, flat faces |
//! | `quad` | the square `[-1, 1]^2` in the plane z = 0, facing +z |
//! | `disk` | radius 1 in the plane z = 0, facing +z |
//! | `cylinder` | radius 1 around the z axis from z = -1 to 1, optionally capped |
//! | `torus` | around the z axis, major radius `major`, tube radius `minor` |
//!
//! `segments` is the number of divisions around the longest circle; the
//! other directions are divided in proportion.

use crate::Mesh;
use caustic_math::{Vec2, Vec3, PI};

/// A UV sphere with `segments` divisions around the equator (at least 3).
pub fn sphere(segments: u32) -> Mesh {
    let sectors = segments.max(3);
    let rings = (sectors / 2).max(2);
    let mut m = Mesh::default();
    for r in 0..=rings {
        let theta = PI * r as f32 / rings as f32;
        for s in 0..=sectors {
            let phi = 2.0 * PI * s as f32 / sectors as f32;
            let p = Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
            m.positions.push(p);
            m.normals.push(p);
            m.uvs.push(Vec2::new(s as f32 / sectors as f32, r as f32 / rings as f32));
        }
    }
    let row = sectors + 1;
    for r in 0..rings {
        for s in 0..sectors {
            let a = r * row + s;
            let b = a + row;
            // Quads split in two; the pole rows keep one triangle each so
            // that no zero-area triangle is emitted.
            if r != 0 {
                m.indices.push([a, b, a + 1]);
            }
            if r != rings - 1 {
                m.indices.push([a + 1, b, b + 1]);
            }
        }
    }
    m
}

/// The cube `[-1, 1]^3` with flat faces.
pub fn cuboid() -> Mesh {
    let mut m = Mesh::default();
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let mut n = Vec3::ZERO;
            n[axis] = sign;
            let u = Vec3::from_array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]][axis]);
            let v = n.cross(u);
            let base = m.positions.len() as u32;
            for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                m.positions.push(n + a * u + b * v);
                m.normals.push(n);
                m.uvs.push(Vec2::new(0.5 * (a + 1.0), 0.5 * (b + 1.0)));
            }
            m.indices.push([base, base + 1, base + 2]);
            m.indices.push([base, base + 2, base + 3]);
        }
    }
    m
}

/// The square `[-1, 1]^2` at z = 0 facing +z. Its texture coordinates put
/// an image upright on it seen from the front with +y up: (0, 0), the
/// image's top-left corner as in glTF, at (-1, 1).
pub fn quad() -> Mesh {
    Mesh {
        positions: vec![
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(-1.0, 1.0, 0.0),
        ],
        normals: vec![Vec3::Z; 4],
        uvs: vec![Vec2::new(0.0, 1.0), Vec2::new(1.0, 1.0), Vec2::new(1.0, 0.0), Vec2::new(0.0, 0.0)],
        indices: vec![[0, 1, 2], [0, 2, 3]],
        ..Default::default()
    }
}

/// The unit disk at z = 0 facing +z, as a fan of `segments` triangles.
pub fn disk(segments: u32) -> Mesh {
    let n = segments.max(3);
    let mut m = Mesh::default();
    m.positions.push(Vec3::ZERO);
    m.normals.push(Vec3::Z);
    m.uvs.push(Vec2::splat(0.5));
    for i in 0..n {
        let phi = 2.0 * PI * i as f32 / n as f32;
        let p = Vec3::new(phi.cos(), phi.sin(), 0.0);
        m.positions.push(p);
        m.normals.push(Vec3::Z);
        m.uvs.push(Vec2::new(0.5 + 0.5 * p.x, 0.5 + 0.5 * p.y));
    }
    for i in 0..n {
        m.indices.push([0, 1 + i, 1 + (i + 1) % n]);
    }
    m
}

/// A cylinder of radius 1 around z from -1 to 1 with smooth sides and,
/// when `caps` is set, flat disks closing both ends.
pub fn cylinder(segments: u32, caps: bool) -> Mesh {
    let n = segments.max(3);
    let mut m = Mesh::default();
    for i in 0..=n {
        let phi = 2.0 * PI * i as f32 / n as f32;
        let (s, c) = phi.sin_cos();
        for z in [-1.0f32, 1.0] {
            m.positions.push(Vec3::new(c, s, z));
            m.normals.push(Vec3::new(c, s, 0.0));
            m.uvs.push(Vec2::new(i as f32 / n as f32, 0.5 * (z + 1.0)));
        }
    }
    for i in 0..n {
        let a = 2 * i;
        m.indices.push([a, a + 2, a + 3]);
        m.indices.push([a, a + 3, a + 1]);
    }
    if caps {
        let mut top = disk(n);
        top.transform(&caustic_math::Mat4::from_translation(Vec3::Z));
        let mut bottom = disk(n);
        bottom.flip();
        bottom.transform(&caustic_math::Mat4::from_translation(-Vec3::Z));
        m.append(&top);
        m.append(&bottom);
    }
    m
}

/// A torus around the z axis with smooth normals.
pub fn torus(major: f32, minor: f32, segments: u32) -> Mesh {
    let nu = segments.max(3);
    let nv = ((segments as f32 * (minor / major).clamp(0.05, 1.0)).ceil() as u32).max(3);
    let mut m = Mesh::default();
    for i in 0..=nu {
        let u = 2.0 * PI * i as f32 / nu as f32;
        let (su, cu) = u.sin_cos();
        for j in 0..=nv {
            let v = 2.0 * PI * j as f32 / nv as f32;
            let (sv, cv) = v.sin_cos();
            let n = Vec3::new(cv * cu, cv * su, sv);
            m.positions.push(Vec3::new((major + minor * cv) * cu, (major + minor * cv) * su, minor * sv));
            m.normals.push(n);
            m.uvs.push(Vec2::new(i as f32 / nu as f32, j as f32 / nv as f32));
        }
    }
    let row = nv + 1;
    for i in 0..nu {
        for j in 0..nv {
            let a = i * row + j;
            let b = a + row;
            m.indices.push([a, b, b + 1]);
            m.indices.push([a, b + 1, a + 1]);
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Signed volume by the divergence theorem: positive when faces point out.
    fn volume(m: &Mesh) -> f64 {
        (0..m.triangle_count())
            .map(|i| {
                let [a, b, c] = m.triangle(i);
                a.dot(b.cross(c)) as f64 / 6.0
            })
            .sum()
    }

    #[test]
    fn closed_meshes_face_outward_with_the_right_volume() {
        let pi = std::f64::consts::PI;
        let cases = [
            ("sphere", sphere(128), 4.0 / 3.0 * pi),
            ("cuboid", cuboid(), 8.0),
            ("cylinder", cylinder(128, true), 2.0 * pi),
            ("torus", torus(1.0, 0.25, 256), 2.0 * pi * pi * 1.0 * 0.0625),
        ];
        for (name, m, exact) in cases {
            let v = volume(&m);
            assert!((v - exact).abs() < 0.01 * exact, "{name}: volume {v}, exact {exact}");
            let mut copy = m.clone();
            assert_eq!(copy.remove_degenerate(), 0, "{name} has degenerate triangles");
        }
    }

    #[test]
    fn smooth_normals_agree_with_winding() {
        for m in [sphere(16), cylinder(16, false), torus(1.0, 0.3, 16), quad(), disk(8)] {
            for i in 0..m.triangle_count() {
                let [a, b, c] = m.triangle(i);
                let ng = (b - a).cross(c - a);
                let ns = m.normals[m.indices[i][0] as usize];
                assert!(ng.dot(ns) > 0.0);
            }
        }
    }

    #[test]
    fn open_shapes_face_plus_z_with_the_right_area() {
        assert!((quad().area() - 4.0).abs() < 1e-6);
        assert!((disk(512).area() - std::f64::consts::PI).abs() < 1e-3);
    }
}
