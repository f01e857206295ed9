//! Uniform cell list for disk–disk contact candidates (the disks binned by cell, see `Bins`;
//! Allen & Tildesley, *Computer Simulation of Liquids*, 1987, §5.3), with minimum-image
//! distances on periodic axes. The pairs come out sorted, so the contact order never depends on the thread
//! count.

use rayon::prelude::*;

use crate::math::Vec2;

/// A uniform grid of square cells, at least one largest diameter wide.
#[derive(Clone, Debug)]
pub struct CellList {
    cell: f64,
}

/// Separation `b − a` with the minimum image on periodic axes.
pub fn separation(a: Vec2, b: Vec2, periodic: [Option<f64>; 2]) -> Vec2 {
    let mut d = b - a;
    if let Some(l) = periodic[0] {
        d.x -= l * (d.x / l).round();
    }
    if let Some(l) = periodic[1] {
        d.y -= l * (d.y / l).round();
    }
    d
}

impl CellList {
    /// A grid with cells of side `cell` [m] (at least the largest diameter).
    pub fn new(cell: f64) -> Self {
        CellList { cell }
    }

    /// Every pair `(i, j)`, `i < j`, whose disks overlap or touch, sorted.
    pub fn pairs(
        &self,
        pos: &[Vec2],
        radius: &[f64],
        periodic: [Option<f64>; 2],
    ) -> Vec<(usize, usize)> {
        let n = pos.len();
        if n < 2 {
            return Vec::new();
        }
        // Cells per periodic axis; too few cells to tell neighbours apart → brute force.
        let bins: Vec<Option<i64>> =
            periodic.iter().map(|l| l.map(|l| (l / self.cell).floor() as i64)).collect();
        if bins.iter().any(|b| matches!(b, Some(k) if *k < 3)) {
            return brute_force(pos, radius, periodic);
        }
        // On a periodic axis the cells tile the period exactly (k cells of L/k ≥ `cell`).
        let size: Vec<f64> = (0..2)
            .map(|a| match (periodic[a], bins[a]) {
                (Some(l), Some(k)) => l / k as f64,
                _ => self.cell,
            })
            .collect();
        let wrap = |c: i64, axis: usize| match bins[axis] {
            Some(k) => c.rem_euclid(k),
            None => c,
        };
        let key = |p: Vec2| -> (i64, i64) {
            (wrap((p.x / size[0]).floor() as i64, 0), wrap((p.y / size[1]).floor() as i64, 1))
        };
        let keys: Vec<(i64, i64)> = pos.iter().map(|p| key(*p)).collect();
        let bins = Bins::new(&keys);
        let mut out: Vec<(usize, usize)> = (0..n)
            .into_par_iter()
            .with_min_len(64)
            .flat_map_iter(|i| {
                let (cx, cy) = keys[i];
                let mut visited: Vec<(i64, i64)> = Vec::with_capacity(9);
                let mut found = Vec::new();
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let c = (wrap(cx + dx, 0), wrap(cy + dy, 1));
                        if visited.contains(&c) {
                            continue;
                        }
                        visited.push(c);
                        for &j in bins.members(c) {
                            if j > i
                                && separation(pos[i], pos[j], periodic).norm()
                                    <= radius[i] + radius[j]
                            {
                                found.push((i, j));
                            }
                        }
                    }
                }
                found
            })
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }
}

/// The disks by grid cell, each cell's members in increasing index: a dense array over the
/// cells the disks span (a counting sort), or, where they are spread over many more cells than
/// there are disks, the disks sorted by cell and each cell's run found by bisection.
enum Bins {
    Dense { lo: (i64, i64), hi: (i64, i64), width: usize, start: Vec<u32>, order: Vec<usize> },
    Sorted { sorted: Vec<(i64, i64)>, order: Vec<usize> },
}

impl Bins {
    fn new(keys: &[(i64, i64)]) -> Self {
        let n = keys.len();
        let lo = keys.iter().fold((i64::MAX, i64::MAX), |a, k| (a.0.min(k.0), a.1.min(k.1)));
        let hi = keys.iter().fold((i64::MIN, i64::MIN), |a, k| (a.0.max(k.0), a.1.max(k.1)));
        let span = |a: i64, b: i64| u64::try_from(i128::from(b) - i128::from(a) + 1).ok();
        let cells = span(lo.0, hi.0).zip(span(lo.1, hi.1)).and_then(|(w, h)| w.checked_mul(h));
        match cells {
            Some(cells) if n > 0 && cells <= 8 * n as u64 + 4096 => {
                let width = (hi.0 - lo.0 + 1) as usize;
                let at = |k: (i64, i64)| (k.1 - lo.1) as usize * width + (k.0 - lo.0) as usize;
                let mut start = vec![0u32; cells as usize + 1];
                for &k in keys {
                    start[at(k) + 1] += 1;
                }
                for c in 0..cells as usize {
                    start[c + 1] += start[c];
                }
                let mut next = start.clone();
                let mut order = vec![0; n];
                for (i, &k) in keys.iter().enumerate() {
                    let c = at(k);
                    order[next[c] as usize] = i;
                    next[c] += 1;
                }
                Bins::Dense { lo, hi, width, start, order }
            }
            _ => {
                let mut order: Vec<usize> = (0..n).collect();
                order.sort_unstable_by_key(|&i| (keys[i], i));
                let sorted = order.iter().map(|&i| keys[i]).collect();
                Bins::Sorted { sorted, order }
            }
        }
    }

    /// The disks in cell `c`, in increasing index.
    fn members(&self, c: (i64, i64)) -> &[usize] {
        match self {
            Bins::Dense { lo, hi, width, start, order } => {
                if c.0 < lo.0 || c.0 > hi.0 || c.1 < lo.1 || c.1 > hi.1 {
                    return &[];
                }
                let at = (c.1 - lo.1) as usize * width + (c.0 - lo.0) as usize;
                &order[start[at] as usize..start[at + 1] as usize]
            }
            Bins::Sorted { sorted, order } => {
                let from = sorted.partition_point(|k| *k < c);
                let to = from + sorted[from..].partition_point(|k| *k <= c);
                &order[from..to]
            }
        }
    }
}

/// All overlapping or touching pairs by checking every pair (the oracle for the grid).
pub fn brute_force(
    pos: &[Vec2],
    radius: &[f64],
    periodic: [Option<f64>; 2],
) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for i in 0..pos.len() {
        for j in i + 1..pos.len() {
            if separation(pos[i], pos[j], periodic).norm() <= radius[i] + radius[j] {
                out.push((i, j));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_equals_brute_force() {
        // 400 disks of mixed sizes in a 1 × 0.6 box, periodic in x; wrapped binning with
        // floored coordinates, so cells along x wrap but y does not.
        let mut s = 7u64;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for periodic in [[None, None], [Some(1.0), None], [Some(1.0), Some(0.6)]] {
            let mut pos = Vec::new();
            let mut rad = Vec::new();
            for _ in 0..400 {
                pos.push(Vec2::new(rnd(), 0.6 * rnd()));
                rad.push(0.01 + 0.02 * rnd());
            }
            let grid = CellList::new(2.0 * 0.03).pairs(&pos, &rad, periodic);
            let brute = brute_force(&pos, &rad, periodic);
            assert!(!brute.is_empty());
            assert_eq!(grid, brute, "{periodic:?}");
        }
    }

    #[test]
    fn disks_spread_far_apart_are_binned_by_bisection_with_the_same_pairs() {
        // Two touching pairs a million cells apart, and a lone disk between: more cells than
        // the dense bins take, so the sorted bins answer, with brute force's pairs.
        let pos = vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(0.05, 0.0),
            Vec2::new(3.0e4, 1.0e4),
            Vec2::new(6.0e4, 2.0e4),
            Vec2::new(6.0e4, 2.0e4 + 0.05),
        ];
        let rad = vec![0.03; 5];
        let keys: Vec<(i64, i64)> = pos
            .iter()
            .map(|p| ((p.x / 0.06).floor() as i64, (p.y / 0.06).floor() as i64))
            .collect();
        assert!(matches!(Bins::new(&keys), Bins::Sorted { .. }));
        let grid = CellList::new(0.06).pairs(&pos, &rad, [None, None]);
        assert_eq!(grid, vec![(0, 1), (3, 4)]);
        assert_eq!(grid, brute_force(&pos, &rad, [None, None]));
    }
}
