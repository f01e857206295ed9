//! Filling a rectangle with non-overlapping disks by random sequential addition (RSA: Widom
//! 1966, J. Chem. Phys. 44:3888; Feder 1980, J. Theor. Biol. 87:237): each disk, largest
//! first, is tried at uniformly random centres until one clears every disk placed before it
//! (and every obstacle) by the requested gap. Equal disks jam near an area fraction of 0.547
//! (Hinrichsen, Feder & Jøssang 1986); a fill asking for more than the attempts can place is
//! refused with the fraction it reached.
//!
//! The random numbers are SplitMix64 (Steele, Lea & Flood 2014), and every coordinate is a
//! product and sum of IEEE doubles, so the same seed gives the same disks on every machine.

use crate::dem::neighbors::separation;
use crate::math::Vec2;

/// SplitMix64: a 64-bit generator with a one-word state (Steele, Lea & Flood 2014, OOPSLA).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator started from `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform number in `[0, 1)` (53 random bits).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Where the disks go: the rectangle their centres' disks must lie in [m], and the domain's
/// periodic lengths (a periodic axis lets a disk cross the rectangle's side there when the
/// rectangle spans the whole period).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Region {
    /// Lower-left corner [m].
    pub min: Vec2,
    /// Upper-right corner [m].
    pub max: Vec2,
    /// Periodic lengths along x and y [m], where the domain is periodic.
    pub periodic: [Option<f64>; 2],
}

/// A fill that could not place every disk.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Jammed {
    /// Disks placed before one found no room.
    pub placed: usize,
    /// Disks asked for.
    pub requested: usize,
    /// Area fraction of the region the placed disks cover.
    pub fraction: f64,
    /// Area fraction all the disks would cover.
    pub requested_fraction: f64,
}

/// Attempts per disk before a fill is declared jammed (default of [`fill`]: 10 000).
pub const ATTEMPTS: u32 = 10_000;

/// Centres for disks of `radii` [m] in `region`, each clear of the others and of `obstacles`
/// (centre and radius [m]) by `gap` [m], by random sequential addition from `seed`. The disks
/// are placed largest first (a stable sort, so equal radii keep their order); the centres come
/// back in the order of `radii`. At most `attempts` tries a disk.
pub fn fill(
    region: &Region,
    radii: &[f64],
    obstacles: &[(Vec2, f64)],
    gap: f64,
    seed: u64,
    attempts: u32,
) -> Result<Vec<Vec2>, Jammed> {
    let mut rng = SplitMix64::new(seed);
    let mut order: Vec<usize> = (0..radii.len()).collect();
    order.sort_by(|&a, &b| radii[b].total_cmp(&radii[a]));
    let r_max = radii.iter().chain(obstacles.iter().map(|o| &o.1)).copied().fold(0.0, f64::max);
    let mut grid = Bins::new(region, 2.0 * r_max + gap);
    for &(c, r) in obstacles {
        grid.insert(c, r);
    }
    let size = region.max - region.min;
    let area = size.x * size.y;
    let disk_area = |r: f64| std::f64::consts::PI * r * r;
    let mut out = vec![Vec2::ZERO; radii.len()];
    let mut covered = 0.0;
    for (placed, &k) in order.iter().enumerate() {
        let r = radii[k];
        // Whole-period axes wrap; others keep the disk inside the rectangle.
        let span = |axis: usize, lo: f64, len: f64| match region.periodic[axis] {
            Some(l) if (len - l).abs() <= 1e-12 * l => (lo, len),
            _ => (lo + r, len - 2.0 * r),
        };
        let (x0, wx) = span(0, region.min.x, size.x);
        let (y0, wy) = span(1, region.min.y, size.y);
        let mut found = None;
        if wx >= 0.0 && wy >= 0.0 {
            for _ in 0..attempts {
                let c = Vec2::new(x0 + wx * rng.uniform(), y0 + wy * rng.uniform());
                if grid.clear(c, r, gap, region.periodic) {
                    found = Some(c);
                    break;
                }
            }
        }
        let Some(c) = found else {
            let total: f64 = radii.iter().map(|&r| disk_area(r)).sum();
            return Err(Jammed {
                placed,
                requested: radii.len(),
                fraction: covered / area,
                requested_fraction: total / area,
            });
        };
        grid.insert(c, r);
        covered += disk_area(r);
        out[k] = c;
    }
    Ok(out)
}

/// A uniform grid of the disks placed so far, for the overlap test.
struct Bins {
    origin: Vec2,
    cell: f64,
    nx: i64,
    ny: i64,
    bins: Vec<Vec<(Vec2, f64)>>,
}

impl Bins {
    fn new(region: &Region, cell: f64) -> Self {
        let size = region.max - region.min;
        let cell = cell.max(1e-300);
        let n = |len: f64| ((len / cell).ceil() as i64).clamp(1, 4096);
        let (nx, ny) = (n(size.x), n(size.y));
        Bins { origin: region.min, cell, nx, ny, bins: vec![Vec::new(); (nx * ny) as usize] }
    }

    fn bin(&self, c: Vec2) -> (i64, i64) {
        let b = |v: f64, n: i64| ((v / self.cell).floor() as i64).clamp(0, n - 1);
        (b(c.x - self.origin.x, self.nx), b(c.y - self.origin.y, self.ny))
    }

    fn insert(&mut self, c: Vec2, r: f64) {
        let (i, j) = self.bin(c);
        self.bins[(j * self.nx + i) as usize].push((c, r));
    }

    /// Whether a disk of radius `r` at `c` clears every disk by `gap`. A bin is at least the
    /// largest diameter plus the gap, so only the 3 × 3 around `c` can hold a neighbour, and
    /// on a periodic axis the bins at the far side are the near ones.
    fn clear(&self, c: Vec2, r: f64, gap: f64, periodic: [Option<f64>; 2]) -> bool {
        let (ci, cj) = self.bin(c);
        let wrap = |v: i64, n: i64, p: Option<f64>| match p {
            Some(_) => Some(v.rem_euclid(n)),
            None => (0..n).contains(&v).then_some(v),
        };
        let mut seen: [(i64, i64); 9] = [(-1, -1); 9];
        let mut count = 0;
        for dj in -1..=1 {
            for di in -1..=1 {
                let (Some(i), Some(j)) =
                    (wrap(ci + di, self.nx, periodic[0]), wrap(cj + dj, self.ny, periodic[1]))
                else {
                    continue;
                };
                if seen[..count].contains(&(i, j)) {
                    continue;
                }
                seen[count] = (i, j);
                count += 1;
                for &(q, rq) in &self.bins[(j * self.nx + i) as usize] {
                    if separation(c, q, periodic).norm() < r + rq + gap {
                        return false;
                    }
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn region(w: f64, h: f64) -> Region {
        Region { min: Vec2::new(0.0, 0.0), max: Vec2::new(w, h), periodic: [None, None] }
    }

    #[test]
    fn splitmix_gives_the_published_sequence() {
        // The reference implementation's first outputs from seed 1234567 (Vigna's splitmix64.c).
        let mut g = SplitMix64::new(1234567);
        let want = [6457827717110365317u64, 3203168211198807973, 9817491932198370423];
        for w in want {
            assert_eq!(g.next_u64(), w);
        }
    }

    #[test]
    fn a_fill_places_every_disk_apart_inside_and_repeats_for_a_seed() {
        let reg = region(0.04, 0.02);
        let mut g = SplitMix64::new(9);
        let radii: Vec<f64> = (0..300).map(|_| 4e-4 + 2e-4 * g.uniform()).collect();
        let obstacle = (Vec2::new(0.02, 0.01), 3e-3);
        let gap = 5e-5;
        let a = fill(&reg, &radii, &[obstacle], gap, 7, ATTEMPTS).expect("fits");
        let b = fill(&reg, &radii, &[obstacle], gap, 7, ATTEMPTS).expect("fits");
        assert_eq!(a, b);
        let c = fill(&reg, &radii, &[obstacle], gap, 8, ATTEMPTS).expect("fits");
        assert_ne!(a, c);
        for (i, (&p, &r)) in a.iter().zip(&radii).enumerate() {
            assert!(p.x - r >= 0.0 && p.x + r <= 0.04 && p.y - r >= 0.0 && p.y + r <= 0.02);
            assert!((p - obstacle.0).norm() >= r + obstacle.1 + gap);
            for (&q, &rq) in a[..i].iter().zip(&radii) {
                assert!((p - q).norm() >= r + rq + gap, "disks {i} overlap");
            }
        }
    }

    #[test]
    fn periodic_fills_wrap_and_keep_their_gaps_across_the_seam() {
        let reg = Region { periodic: [Some(0.01), None], ..region(0.01, 0.01) };
        let radii = vec![5e-4; 40];
        let a = fill(&reg, &radii, &[], 0.0, 3, ATTEMPTS).expect("fits");
        assert!(a.iter().any(|p| p.x < 5e-4 || p.x > 0.01 - 5e-4), "nothing crosses the seam");
        for i in 0..a.len() {
            for j in 0..i {
                let d = separation(a[i], a[j], reg.periodic).norm();
                assert!(d >= 1e-3 * (1.0 - 1e-12), "{i} and {j} overlap across the seam");
            }
        }
    }

    #[test]
    fn an_overfull_region_is_refused_with_the_fraction_it_reached() {
        // Equal disks jam near 0.547 of the area; asking for 0.7 must fail, near the jam.
        let reg = region(0.01, 0.01);
        let r = 2.5e-4;
        let n = (0.7 * 1e-4 / (std::f64::consts::PI * r * r)) as usize;
        let e = fill(&reg, &vec![r; n], &[], 0.0, 1, 2000).expect_err("cannot fit");
        assert!(e.placed < n && e.placed > n / 2);
        assert!(e.fraction > 0.4 && e.fraction < 0.56, "reached {}", e.fraction);
        assert!((e.requested_fraction - 0.7).abs() < 0.01);
    }
}
