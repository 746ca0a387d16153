//! The chi-square harness shared by the warp tests here and the BSDF tests
//! of `caustic-materials`: a histogram of sampled directions over a
//! (cos theta, phi) grid of the sphere, the expected counts from the
//! density integrated over each cell, and the test itself.

use caustic_math::{Vec3, PI};

/// Cells in cos theta and in phi.
#[derive(Clone, Copy, Debug)]
pub struct SphereGrid {
    pub n_theta: usize,
    pub n_phi: usize,
}

impl SphereGrid {
    /// The cell of a unit direction.
    pub fn cell(&self, d: Vec3) -> usize {
        let t = (((d.z + 1.0) * 0.5 * self.n_theta as f32) as usize).min(self.n_theta - 1);
        let phi = d.y.atan2(d.x).rem_euclid(2.0 * PI);
        let p = ((phi / (2.0 * PI) * self.n_phi as f32) as usize).min(self.n_phi - 1);
        t * self.n_phi + p
    }

    /// Expected counts of `n` samples per cell: the density integrated over
    /// each cell by the midpoint rule on `sub x sub` sub-cells (the grid is
    /// uniform in cos theta and phi, so every sub-cell has the same solid angle).
    pub fn expected(&self, pdf: impl Fn(Vec3) -> f32, n: usize, sub: usize) -> Vec<f64> {
        let (nt, np) = (self.n_theta, self.n_phi);
        let area = (2.0 / nt as f32) * (2.0 * PI / np as f32) / (sub * sub) as f32;
        let mut out = vec![0.0f64; nt * np];
        for t in 0..nt {
            for p in 0..np {
                let mut e = 0.0f64;
                for i in 0..sub {
                    for j in 0..sub {
                        let z = -1.0 + 2.0 * (t as f32 + (i as f32 + 0.5) / sub as f32) / nt as f32;
                        let phi = 2.0 * PI * (p as f32 + (j as f32 + 0.5) / sub as f32) / np as f32;
                        let r = (1.0 - z * z).max(0.0).sqrt();
                        e += (pdf(Vec3::new(r * phi.cos(), r * phi.sin(), z)) * area) as f64;
                    }
                }
                out[t * np + p] = e * n as f64;
            }
        }
        out
    }

    /// Expected counts like [`SphereGrid::expected`], but every cell is
    /// integrated by adaptive midpoint refinement in `(s, phi)` with
    /// `s = sqrt(1 - |cos theta|)`, which spreads the nodes evenly in angle
    /// near the poles: a piece is split in four until its four midpoints
    /// agree with its own to within a relative 1e-3 or an absolute 1e-8 of
    /// probability, down to 2^-8 of a cell (16 x 16 pieces refined 4 times). Narrow lobes (glossy BSDFs near
    /// the poles) fall between the fixed midpoints of
    /// [`SphereGrid::expected`]; this finds them.
    pub fn expected_adaptive(&self, pdf: impl Fn(Vec3) -> f32, n: usize) -> Vec<f64> {
        let (nt, np) = (self.n_theta, self.n_phi);
        let dz = 2.0 / nt as f64;
        let dphi = 2.0 * std::f64::consts::PI / np as f64;
        let mut out = vec![0.0f64; nt * np];
        for t in 0..nt {
            let (z0, z1) = (-1.0 + t as f64 * dz, -1.0 + (t + 1) as f64 * dz);
            // Above the equator z = 1 - s^2, below z = s^2 - 1; either way
            // |dz/ds| = 2 s. A cell straddling the equator is split there.
            let mut pieces = Vec::new();
            if z1 > 0.0 {
                pieces.push((1.0f64, (1.0 - z1).max(0.0).sqrt(), (1.0 - z0.max(0.0)).sqrt()));
            }
            if z0 < 0.0 {
                pieces.push((-1.0f64, (1.0 + z0).max(0.0).sqrt(), (1.0 + z1.min(0.0)).sqrt()));
            }
            for p in 0..np {
                let phi0 = p as f64 * dphi;
                let mut e = 0.0;
                for &(side, s0, s1) in &pieces {
                    let f = |s: f64, phi: f64| {
                        let z = side * (1.0 - s * s);
                        let r = (1.0 - z * z).max(0.0).sqrt();
                        pdf(Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32)) as f64 * 2.0 * s
                    };
                    const START: usize = 16;
                    let ds = (s1 - s0) / START as f64;
                    // Start from 16 x 16 pieces so that a lobe, or the edge
                    // of a support (a refraction cone), narrower than a cell
                    // is seen by at least one midpoint.
                    for i in 0..START {
                        for j in 0..START {
                            let (a, b) = (s0 + i as f64 * ds, phi0 + j as f64 * dphi / START as f64);
                            e += refine(&f, a, b, ds, dphi / START as f64, 4);
                        }
                    }
                }
                out[t * np + p] = e * n as f64;
            }
        }
        out
    }
}

/// The integral of `f` over the rectangle `[s, s + ds] x [phi, phi + dphi]`
/// by adaptive midpoint refinement (see [`SphereGrid::expected_adaptive`]).
fn refine(f: &impl Fn(f64, f64) -> f64, s: f64, phi: f64, ds: f64, dphi: f64, depth: u32) -> f64 {
    let area = ds * dphi;
    let coarse = f(s + 0.5 * ds, phi + 0.5 * dphi) * area;
    let (hs, hp) = (0.5 * ds, 0.5 * dphi);
    let quads = [(s, phi), (s + hs, phi), (s, phi + hp), (s + hs, phi + hp)];
    let fine: f64 = quads.iter().map(|&(a, b)| f(a + 0.5 * hs, b + 0.5 * hp) * area * 0.25).sum();
    if depth == 0 || (fine - coarse).abs() <= (1e-3 * fine.abs()).max(1e-8) {
        return fine;
    }
    quads.iter().map(|&(a, b)| refine(f, a, b, hs, hp, depth - 1)).sum()
}

/// Pearson's chi-square test of observed against expected counts. Cells
/// expecting fewer than 5 samples are pooled into one. The threshold is the
/// statistic's mean plus five standard deviations, `k + 5 sqrt(2k)` for `k`
/// degrees of freedom, which a correct sampler exceeds with probability
/// below 1e-5 at a fixed seed. Panics with `context` on failure.
pub fn assert_chi_square(observed: &[f64], expected: &[f64], context: &str) {
    let (mut chi2, mut cells, mut pooled_e, mut pooled_o) = (0.0, 0usize, 0.0, 0.0);
    for (o, e) in observed.iter().zip(expected) {
        if *e < 5.0 {
            pooled_e += e;
            pooled_o += o;
        } else {
            chi2 += (o - e).powi(2) / e;
            cells += 1;
        }
    }
    if pooled_e >= 5.0 {
        chi2 += (pooled_o - pooled_e).powi(2) / pooled_e;
        cells += 1;
    } else {
        assert!(
            pooled_o <= 5.0 + 5.0 * pooled_e.sqrt().max(1.0),
            "{context}: {pooled_o} samples where the density is ~0"
        );
    }
    let k = cells.saturating_sub(1).max(1) as f64;
    assert!(chi2 < k + 5.0 * (2.0 * k).sqrt(), "{context}: chi-square {chi2} over {cells} cells");
}
