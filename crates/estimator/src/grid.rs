//! A hashed uniform grid over a set of points for radius queries from arbitrary centres, built by a counting sort
//! into flat arrays (SmallVCM's `HashGrid`): no atomics, and the same result every run.
//!
//! The gather of [`crate::Gatherer`] answers "which photons does each of these points collect" for all points at
//! once; vertex merging asks the converse, one query at a time, at camera vertices found while their paths are
//! traced, so it has this grid of its own. Queries visit the points in a fixed order (by cell, then by index), so
//! sums over them are the same at any thread count.

use crate::{accepts, Photon};
use caustic_math::Vec3;

/// A grid over `len` points with cells of side 2 r, so that a query of radius r visits at most 2 x 2 x 2 cells.
#[derive(Clone, Debug, Default)]
pub struct PointGrid {
    lo: Vec3,
    inv_cell: f32,
    /// `start[h]..start[h + 1]` are the positions in `order` of the points whose cell hashes to `h`.
    start: Vec<u32>,
    order: Vec<u32>,
    radius2: f64,
}

impl PointGrid {
    /// Builds the grid over `points` (their positions) for queries of radius `radius`. Non-finite points are left
    /// out, as is everything when the radius is not positive and finite.
    ///
    /// # Panics
    ///
    /// Panics with more than `u32::MAX` points.
    pub fn build(points: &[Photon], radius: f32) -> Self {
        assert!(u32::try_from(points.len()).is_ok(), "too many points for a grid");
        let finite: Vec<u32> = (0..points.len() as u32).filter(|&i| points[i as usize].p.is_finite()).collect();
        if finite.is_empty() || !(radius > 0.0 && radius.is_finite()) {
            return Self { start: vec![0, 0], radius2: 0.0, ..Default::default() };
        }
        let lo = finite.iter().fold(Vec3::splat(f32::INFINITY), |m, &i| m.min(points[i as usize].p));
        let inv_cell = 1.0 / (2.0 * radius);
        let cells = finite.len().next_power_of_two();
        let mut grid = Self {
            lo,
            inv_cell,
            start: vec![0; cells + 1],
            order: vec![0; finite.len()],
            radius2: f64::from(radius) * f64::from(radius),
        };
        let hashes: Vec<u32> = finite.iter().map(|&i| grid.hash(grid.cell(points[i as usize].p))).collect();
        for &h in &hashes {
            grid.start[h as usize + 1] += 1;
        }
        for h in 0..cells {
            grid.start[h + 1] += grid.start[h];
        }
        let mut next = grid.start.clone();
        for (&i, &h) in finite.iter().zip(&hashes) {
            grid.order[next[h as usize] as usize] = i;
            next[h as usize] += 1;
        }
        grid
    }

    #[inline]
    fn cell(&self, p: Vec3) -> [i64; 3] {
        let c = (p - self.lo) * self.inv_cell;
        [c.x.floor() as i64, c.y.floor() as i64, c.z.floor() as i64]
    }

    #[inline]
    fn hash(&self, c: [i64; 3]) -> u32 {
        let h = (c[0].wrapping_mul(73_856_093)) ^ (c[1].wrapping_mul(19_349_663)) ^ (c[2].wrapping_mul(83_492_791));
        (h as u64 & (self.start.len() as u64 - 2)) as u32
    }

    /// Calls `visit` with the index of every point that [`accepts`] counts for a query at `c` with normal `n`, in a
    /// fixed order. A cell whose hash another cell shares is visited once.
    pub fn query(&self, points: &[Photon], c: Vec3, n: Vec3, mut visit: impl FnMut(usize)) {
        if self.order.is_empty() || !c.is_finite() {
            return;
        }
        // The 2 x 2 x 2 cells around c: the cell of c - r and the next one along each axis.
        let r = 0.5 / self.inv_cell;
        let base = self.cell(c - Vec3::splat(r));
        let mut seen = [u32::MAX; 8];
        let mut k = 0;
        for dz in 0..2 {
            for dy in 0..2 {
                for dx in 0..2 {
                    let h = self.hash([base[0] + dx, base[1] + dy, base[2] + dz]);
                    if seen[..k].contains(&h) {
                        continue;
                    }
                    seen[k] = h;
                    k += 1;
                    for &i in &self.order[self.start[h as usize] as usize..self.start[h as usize + 1] as usize] {
                        if accepts(c, n, self.radius2, &points[i as usize]) {
                            visit(i as usize);
                        }
                    }
                }
            }
        }
    }
}
