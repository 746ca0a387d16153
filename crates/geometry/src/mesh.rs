use caustic_math::{Mat3, Mat4, Vec2, Vec3, Vec4};

/// An indexed triangle mesh. Faces wind counter-clockwise seen from their
/// front side, so the geometric normal `(p1 - p0) x (p2 - p0)` points out of
/// the front. `normals`, `uvs` (texture coordinates, set 0), `uvs1` (set 1)
/// and `tangents` are each either empty or one per position. A tangent is
/// glTF's: a unit vector along increasing u in `xyz` and in `w` the sign
/// (+1 or -1) of the bitangent `w (n x t)`, which points along increasing v.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub uvs: Vec<Vec2>,
    pub uvs1: Vec<Vec2>,
    pub tangents: Vec<Vec4>,
    pub indices: Vec<[u32; 3]>,
}

impl Mesh {
    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.indices.len()
    }

    /// The three corners of triangle `i`.
    #[inline]
    pub fn triangle(&self, i: usize) -> [Vec3; 3] {
        let [a, b, c] = self.indices[i];
        [self.positions[a as usize], self.positions[b as usize], self.positions[c as usize]]
    }

    /// Area of triangle `i`.
    pub fn triangle_area(&self, i: usize) -> f32 {
        let [a, b, c] = self.triangle(i);
        0.5 * (b - a).cross(c - a).length()
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        (0..self.indices.len()).map(|i| self.triangle_area(i) as f64).sum()
    }

    /// Applies an affine transform: positions by `m`, normals by its inverse
    /// transpose. A mirroring transform (negative determinant) reverses the
    /// winding so that front faces stay on the same side of the surface.
    pub fn transform(&mut self, m: &Mat4) {
        for p in &mut self.positions {
            *p = m.transform_point3(*p);
        }
        let linear = Mat3::from_mat4(*m);
        let normal_matrix = linear.inverse().transpose();
        for n in &mut self.normals {
            *n = (normal_matrix * *n).normalize_or_zero();
        }
        // A tangent is a direction on the surface and moves with it; a
        // mirror reverses the handedness of (t, b, n), which the sign keeps.
        let mirrored = linear.determinant() < 0.0;
        for t in &mut self.tangents {
            let w = if mirrored { -t.w } else { t.w };
            *t = (linear * t.truncate()).normalize_or_zero().extend(w);
        }
        if mirrored {
            for t in &mut self.indices {
                t.swap(1, 2);
            }
        }
    }

    /// Reverses every face, turning front into back.
    pub fn flip(&mut self) {
        for t in &mut self.indices {
            t.swap(1, 2);
        }
        for n in &mut self.normals {
            *n = -*n;
        }
        // The bitangent w (n x t) keeps pointing along v with n reversed.
        for t in &mut self.tangents {
            t.w = -t.w;
        }
    }

    /// Removes triangles with an out-of-range index, a non-finite corner or
    /// zero area, and returns how many were removed. Degenerate triangles are
    /// harmless to the intersector but poison area sampling and normals.
    pub fn remove_degenerate(&mut self) -> usize {
        let n = self.positions.len() as u32;
        let before = self.indices.len();
        let positions = &self.positions;
        self.indices.retain(|t| {
            if t.iter().any(|&i| i >= n) {
                return false;
            }
            let [a, b, c] = t.map(|i| positions[i as usize]);
            let cross = (b - a).cross(c - a);
            a.is_finite() && b.is_finite() && c.is_finite() && cross.length_squared() > 0.0 && cross.is_finite()
        });
        if !self.normals.is_empty() && self.normals.len() != self.positions.len() {
            self.normals.clear();
        }
        if !self.uvs.is_empty() && self.uvs.len() != self.positions.len() {
            self.uvs.clear();
        }
        if !self.uvs1.is_empty() && self.uvs1.len() != self.positions.len() {
            self.uvs1.clear();
        }
        if !self.tangents.is_empty() && self.tangents.len() != self.positions.len() {
            self.tangents.clear();
        }
        before - self.indices.len()
    }

    /// Appends another mesh.
    /// Appends another mesh. A per-vertex attribute survives only when
    /// both meshes have it (or this one is empty).
    pub fn append(&mut self, other: &Mesh) {
        let base = self.positions.len() as u32;
        let empty = self.positions.is_empty();
        fn extend<T: Copy>(mine: &mut Vec<T>, theirs: &[T], empty: bool) {
            if (empty || !mine.is_empty()) && !theirs.is_empty() {
                mine.extend_from_slice(theirs);
            } else {
                mine.clear();
            }
        }
        self.positions.extend_from_slice(&other.positions);
        extend(&mut self.normals, &other.normals, empty);
        extend(&mut self.uvs, &other.uvs, empty);
        extend(&mut self.uvs1, &other.uvs1, empty);
        extend(&mut self.tangents, &other.tangents, empty);
        self.indices.extend(other.indices.iter().map(|t| t.map(|i| i + base)));
    }

    /// Axis-aligned bounds `(min, max)`; `None` for an empty mesh.
    pub fn bounds(&self) -> Option<(Vec3, Vec3)> {
        let first = *self.positions.first()?;
        Some(self.positions.iter().fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p))))
    }
}
