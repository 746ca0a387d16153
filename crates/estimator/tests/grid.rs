//! The point grid of vertex merging finds, from any centre, exactly the points that the acceptance rule counts,
//! each once, in the same order every time.

use crate::common::SplitMix64 as Rng;
use caustic_estimator::{accepts, Photon, PointGrid};
use caustic_math::Vec3;

fn points(n: usize, seed: u64) -> Vec<Photon> {
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let p = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32() * 0.1) * 2.0 - Vec3::ONE;
            let n = if rng.next_f32() < 0.8 { Vec3::Z } else { -Vec3::Z };
            Photon { p, n, flux: [1.0; 3] }
        })
        .collect()
}

#[test]
fn queries_find_what_brute_force_finds() {
    let pts = points(5000, 1);
    let mut rng = Rng::new(2);
    for radius in [0.01f32, 0.05, 0.3, 3.0] {
        let grid = PointGrid::build(&pts, radius);
        let r2 = f64::from(radius) * f64::from(radius);
        for _ in 0..200 {
            let c = rng.in_box(-1.2, 1.2);
            let mut found = Vec::new();
            grid.query(&pts, c, Vec3::Z, |i| found.push(i));
            let mut again = Vec::new();
            grid.query(&pts, c, Vec3::Z, |i| again.push(i));
            assert_eq!(found, again, "the order is fixed");
            found.sort_unstable();
            let before = found.len();
            found.dedup();
            assert_eq!(before, found.len(), "a point was visited twice");
            let brute: Vec<usize> = (0..pts.len()).filter(|&i| accepts(c, Vec3::Z, r2, &pts[i])).collect();
            assert_eq!(found, brute, "radius {radius}, centre {c:?}");
        }
    }
}

#[test]
fn degenerate_inputs_find_nothing() {
    let pts = points(10, 3);
    assert_eq!(count(&PointGrid::build(&pts, 0.0), &pts, Vec3::ZERO), 0);
    assert_eq!(count(&PointGrid::build(&pts, f32::NAN), &pts, Vec3::ZERO), 0);
    assert_eq!(count(&PointGrid::build(&[], 1.0), &[], Vec3::ZERO), 0);
    let mut bad = pts.clone();
    bad[0].p = Vec3::splat(f32::NAN);
    let grid = PointGrid::build(&bad, 10.0);
    assert_eq!(count(&grid, &bad, Vec3::ZERO), bad.iter().skip(1).filter(|p| p.n == Vec3::Z).count());
    assert_eq!(count(&grid, &bad, Vec3::splat(f32::NAN)), 0);
}

fn count(grid: &PointGrid, pts: &[Photon], c: Vec3) -> usize {
    let mut n = 0;
    grid.query(pts, c, Vec3::Z, |_| n += 1);
    n
}
