//! The immersed moving boundary (IMB, Noble & Torczynski 1998, Int. J. Mod. Phys. C 9:1189)
//! building blocks: exact solid fractions of cells covered by disks ([`solid_fraction`]) and
//! the weighting of the solid collision term.

pub mod solid_fraction;
pub mod walls;

pub use solid_fraction::{cell_fraction, for_each_covered_cell};
pub use walls::DiskWalls;

use std::sync::atomic::{AtomicU32, Ordering};

use crate::lbm::SolidCell;
use crate::math::Vec2;

/// Disks as the coupling sees them, in lattice units (`h = Δt = 1`).
#[derive(Clone, Copy, Debug)]
pub struct DiskGeometry<'a> {
    /// Centres.
    pub centre: &'a [Vec2],
    /// Radii.
    pub radius: &'a [f64],
    /// Velocities.
    pub velocity: &'a [Vec2],
    /// Angular velocities (rad per step).
    pub omega: &'a [f64],
}

/// The map from disks to partially saturated cells, and the reduction of the cells' forces to
/// forces and torques on the disks.
#[derive(Clone, Debug)]
pub struct ImbCoupling {
    weighting: Weighting,
    tau: f64,
    nx: usize,
    ny: usize,
    periodic: [bool; 2],
    cells: Vec<SolidCell>,
    owner: Vec<usize>,
    /// Per lattice cell, the first disk (in disk order) covering it in the last mapping, else
    /// `u32::MAX` (4 bytes a cell, made on the first mapping): written band by band of rows,
    /// each band's disks in order, it tells each cell's first cover, and clearing costs one
    /// write per covered cell.
    first: FirstCover,
    /// Each disk's cells of the last mapping, before the merge: kept, so that mapping again
    /// allocates nothing (allocated anew each step, they cost a 1000-disk scene page faults
    /// and heap growth every step).
    per_disk: Vec<Vec<SolidCell>>,
    /// Per disk, the positions in its `per_disk` list of the cells an earlier disk covers too.
    later: Vec<Vec<u32>>,
    /// Disk `k`'s first covers are `cells[offset[k]..offset[k + 1]]`.
    offset: Vec<usize>,
    /// `(disk, index in cells)` of the cells a disk took from an earlier one (it covers more of
    /// them), sorted.
    taken: Vec<(usize, usize)>,
    /// Per disk, whether the last mapping marked its cells' first covers in `first`.
    marked: Vec<bool>,
}

/// One atomic a lattice cell (see [`ImbCoupling`]'s `first`), cloned by value.
#[derive(Debug, Default)]
struct FirstCover(Vec<AtomicU32>);

impl Clone for FirstCover {
    fn clone(&self) -> Self {
        FirstCover(self.0.iter().map(|a| AtomicU32::new(a.load(Ordering::Relaxed))).collect())
    }
}

impl ImbCoupling {
    /// A coupling on an `nx × ny` lattice with relaxation time `τ`.
    pub fn new(weighting: Weighting, tau: f64, nx: usize, ny: usize, periodic: [bool; 2]) -> Self {
        ImbCoupling {
            weighting,
            tau,
            nx,
            ny,
            periodic,
            cells: Vec::new(),
            owner: Vec::new(),
            first: FirstCover::default(),
            per_disk: Vec::new(),
            later: Vec::new(),
            offset: vec![0],
            taken: Vec::new(),
            marked: Vec::new(),
        }
    }

    /// The covered cells of the last mapping.
    pub fn cells(&self) -> &[SolidCell] {
        &self.cells
    }

    /// Maps the disks onto the lattice: exact solid fraction `ε` of each covered cell, weight
    /// `B(ε, τ)`, and the rigid-body velocity `V + ω × (x − X)` at the cell centre. A cell
    /// covered by two disks (at a contact) goes to the one covering more of it (the first of
    /// them on a tie), in the place of its first cover: the cells are the disks' in disk
    /// order, each once. The disks' cells are computed and placed in parallel (only the cells
    /// two disks share are settled one by one), so the map does not depend on the thread
    /// count.
    pub fn map(&mut self, disks: &DiskGeometry<'_>) {
        use rayon::prelude::*;
        let nx = self.nx;
        let n = disks.centre.len();
        if self.first.0.len() != nx * self.ny {
            self.first = FirstCover((0..nx * self.ny).map(|_| AtomicU32::new(u32::MAX)).collect());
        }
        let first = &self.first.0;
        // The last mapping's marks, from the cells of the disks it marked.
        self.per_disk.par_iter().zip(&self.marked).with_min_len(8).for_each(|(cells, &marked)| {
            if marked {
                for c in cells {
                    first[c.y * nx + c.x].store(u32::MAX, Ordering::Relaxed);
                }
            }
        });
        let involved = self.overlapping(disks);
        let grid = Grid {
            weighting: self.weighting,
            tau: self.tau,
            nx,
            ny: self.ny,
            periodic: self.periodic,
        };
        self.per_disk.resize_with(n, Vec::new);
        self.later.resize_with(n, Vec::new);
        // Each disk's cells.
        self.per_disk.par_iter_mut().with_min_len(8).enumerate().for_each(|(k, out)| {
            grid.disk_cells(disks, k, out);
        });
        // Each cell's first cover, and the cells of each disk an earlier one covers too: the
        // disks in order through each band of rows, every band's cells written by one worker
        // (plain loads and stores, not an atomic read-modify-write per covered cell on cache
        // lines the workers share).
        let per_disk = &self.per_disk;
        let rows_of = |k: usize| -> Option<std::ops::Range<usize>> {
            // A disk's rows, unless it wraps across a periodic side (then any band's).
            let (c, r) = (disks.centre[k], disks.radius[k]);
            let (j0, j1) = ((c.y - r).floor(), (c.y + r).ceil());
            (j0 >= 0.0 && j1 <= self.ny as f64).then(|| j0 as usize..j1 as usize)
        };
        // Bands of about equal cells (each disk's spread evenly over its rows): disks crowded
        // in one part of the box would leave the other bands' workers idle.
        let mut load = vec![0.0f64; self.ny];
        for k in 0..n {
            if let Some(rows) = rows_of(k) {
                let share = per_disk[k].len() as f64 / rows.len().max(1) as f64;
                load[rows].iter_mut().for_each(|l| *l += share);
            }
        }
        let tasks = rayon::current_num_threads().clamp(1, self.ny.max(1));
        let bands = crate::lbm::split_rows(self.ny, tasks, |y| load[y]);
        let shared: Vec<Vec<(u32, u32)>> = bands
            .par_iter()
            .map(|band| {
                let mut shared = Vec::new();
                for (k, cells) in per_disk.iter().enumerate() {
                    // A disk no other disk's box reaches shares no cell: it needs no marks.
                    if !involved[k] {
                        continue;
                    }
                    if rows_of(k)
                        .is_some_and(|rows| rows.end <= band.start || rows.start >= band.end)
                    {
                        continue;
                    }
                    for (j, c) in cells.iter().enumerate() {
                        if !band.contains(&c.y) {
                            continue;
                        }
                        let mark = &first[c.y * nx + c.x];
                        if mark.load(Ordering::Relaxed) == u32::MAX {
                            mark.store(k as u32, Ordering::Relaxed);
                        } else {
                            shared.push((k as u32, j as u32));
                        }
                    }
                }
                shared
            })
            .collect();
        self.marked = involved;
        for later in &mut self.later {
            later.clear();
        }
        let mut shared: Vec<(u32, u32)> = shared.into_iter().flatten().collect();
        shared.sort_unstable();
        for (k, j) in shared {
            self.later[k as usize].push(j);
        }
        self.offset.clear();
        self.offset.push(0);
        for (cells, later) in self.per_disk.iter().zip(&self.later) {
            let end = self.offset[self.offset.len() - 1] + cells.len() - later.len();
            self.offset.push(end);
        }
        let total = self.offset[n];
        // Every place is written below (each disk's part by its own cells): only places the
        // last mapping did not have need a value first (a fill of the whole list, serial, took
        // a fifth of a millisecond a step at 1000 disks).
        let blank = SolidCell { x: 0, y: 0, weight: 0.0, velocity: [0.0; 2] };
        self.cells.truncate(total);
        self.cells.resize(total, blank);
        self.owner.truncate(total);
        self.owner.resize(total, 0);
        // Each disk's first covers in its own part of the list.
        let mut parts = Vec::with_capacity(n);
        let (mut cells, mut owner) = (&mut self.cells[..], &mut self.owner[..]);
        for k in 0..n {
            let len = self.offset[k + 1] - self.offset[k];
            let (c, rest_c) = std::mem::take(&mut cells).split_at_mut(len);
            let (o, rest_o) = std::mem::take(&mut owner).split_at_mut(len);
            parts.push((c, o));
            (cells, owner) = (rest_c, rest_o);
        }
        parts.into_par_iter().with_min_len(8).enumerate().for_each(|(k, (out, owner))| {
            // Its cells but those an earlier disk covers (`later`, in increasing order).
            let mut later = self.later[k].iter().peekable();
            let own = self.per_disk[k].iter().enumerate().filter_map(|(j, c)| {
                if later.peek() == Some(&&(j as u32)) {
                    later.next();
                    None
                } else {
                    Some(c)
                }
            });
            for ((slot, who), c) in out.iter_mut().zip(owner.iter_mut()).zip(own) {
                *slot = *c;
                *who = k;
            }
        });
        // The shared cells, in disk order: a later disk covering more takes the cell.
        self.taken.clear();
        for k in 0..n {
            for &j in &self.later[k] {
                let cell = self.per_disk[k][j as usize];
                let at = cell.y * nx + cell.x;
                let k1 = first[at].load(Ordering::Relaxed) as usize;
                let part = self.offset[k1]..self.offset[k1 + 1];
                let Some(idx) =
                    part.clone().find(|&i| self.cells[i].x == cell.x && self.cells[i].y == cell.y)
                else {
                    continue;
                };
                if self.cells[idx].weight < cell.weight {
                    self.cells[idx] = cell;
                    self.owner[idx] = k;
                    self.taken.push((k, idx));
                }
            }
        }
        // A cell taken twice is its last taker's.
        self.taken.retain(|&(k, idx)| self.owner[idx] == k);
        self.taken.sort_unstable();
        self.taken.dedup();
    }

    /// Per disk, whether its box of cells (the `⌊c − r⌋ .. ⌈c + r⌉` of each axis that
    /// [`for_each_covered_cell`] visits) overlaps another disk's: only such disks can share a
    /// cell. Every disk where one crosses a periodic side (its cells wrap). Found by sorting the
    /// boxes by their first row and comparing each with the boxes that start before it ends.
    fn overlapping(&self, disks: &DiskGeometry<'_>) -> Vec<bool> {
        let n = disks.centre.len();
        let boxes: Vec<[i64; 4]> = (0..n)
            .map(|k| {
                let (c, r) = (disks.centre[k], disks.radius[k]);
                let (x0, x1) = ((c.x - r).floor() as i64, (c.x + r).ceil() as i64);
                [x0, x1, (c.y - r).floor() as i64, (c.y + r).ceil() as i64]
            })
            .collect();
        let (nx, ny) = (self.nx as i64, self.ny as i64);
        let wraps = boxes.iter().any(|b| {
            (self.periodic[0] && (b[0] < 0 || b[1] > nx))
                || (self.periodic[1] && (b[2] < 0 || b[3] > ny))
        });
        let mut involved = vec![wraps; n];
        if wraps {
            return involved;
        }
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_unstable_by_key(|&k| (boxes[k][2], k));
        for (a, &k) in order.iter().enumerate() {
            for &m in &order[a + 1..] {
                if boxes[m][2] >= boxes[k][3] {
                    break;
                }
                if boxes[m][0] < boxes[k][1] && boxes[k][0] < boxes[m][1] {
                    involved[k] = true;
                    involved[m] = true;
                }
            }
        }
        involved
    }

    /// Sums the per-cell forces on the solid (`exchange`, in the order of [`Self::cells`]) into a
    /// force and a torque about the centre per disk (lattice units), in cell order, each cell
    /// with its share of the uniform force density `body` (lattice units): `body` stands for a
    /// pressure gradient, `−∇p`, which acts on the solid as on the fluid (the Archimedes force
    /// of the gradient). The partially saturated collision applies `(1 − B)` of it to a covered
    /// cell's fluid (Noble & Torczynski 1998, eq. 8 with the Guo source in the fluid part), so
    /// the disk takes the other `B`: the box as a whole receives `body` in every cell, whatever
    /// the weighting (with `B = ε`, the gradient times the disk's area). The immersed boundary
    /// method, which forces the fluid inside the disk and holds it there with its markers,
    /// passes the same force to the disk through them.
    pub fn reduce(
        &self,
        exchange: &[[f64; 2]],
        centres: &[Vec2],
        body: Vec2,
        force: &mut [Vec2],
        torque: &mut [f64],
    ) {
        use rayon::prelude::*;
        // Each disk's sum in the cells' order: the cells it took from earlier disks (they sit
        // in those disks' parts, before its own), then its own part's (those no later disk took).
        force.par_iter_mut().zip(torque.par_iter_mut()).with_min_len(8).enumerate().for_each(
            |(k, (force, torque))| {
                *force = Vec2::ZERO;
                *torque = 0.0;
                if k + 1 >= self.offset.len() {
                    return;
                }
                let from = self.taken.partition_point(|&(o, _)| o < k);
                let to = self.taken.partition_point(|&(o, _)| o <= k);
                let taken = self.taken[from..to].iter().map(|&(_, idx)| idx);
                let own = (self.offset[k]..self.offset[k + 1]).filter(|&idx| self.owner[idx] == k);
                for idx in taken.chain(own) {
                    let (cell, fs) = (&self.cells[idx], exchange[idx]);
                    let c = centres[k];
                    let mut r = Vec2::new(cell.x as f64 + 0.5 - c.x, cell.y as f64 + 0.5 - c.y);
                    // Minimum image across periodic sides.
                    if self.periodic[0] {
                        r.x -= self.nx as f64 * (r.x / self.nx as f64).round();
                    }
                    if self.periodic[1] {
                        r.y -= self.ny as f64 * (r.y / self.ny as f64).round();
                    }
                    let f = Vec2::new(fs[0], fs[1]) + body.scale(cell.weight);
                    *force = *force + f;
                    *torque += r.cross(f);
                }
            },
        );
    }
}

/// What a disk's cells depend on besides the disk: the lattice and the weighting.
#[derive(Clone, Copy)]
struct Grid {
    weighting: Weighting,
    tau: f64,
    nx: usize,
    ny: usize,
    periodic: [bool; 2],
}

impl Grid {
    /// The cells disk `k` covers, row by row, into `out` (cleared first).
    fn disk_cells(&self, disks: &DiskGeometry<'_>, k: usize, out: &mut Vec<SolidCell>) {
        let c = disks.centre[k];
        let r = disks.radius[k];
        let (v, w) = (disks.velocity[k], disks.omega[k]);
        out.clear();
        for_each_covered_cell(c.x, c.y, r, |i, j, eps| {
            let Some(x) = wrap(i, self.nx, self.periodic[0]) else { return };
            let Some(y) = wrap(j, self.ny, self.periodic[1]) else { return };
            let (rx, ry) = (i as f64 + 0.5 - c.x, j as f64 + 0.5 - c.y);
            out.push(SolidCell {
                x,
                y,
                weight: self.weighting.weight(eps, self.tau),
                velocity: [v.x - w * ry, v.y + w * rx],
            });
        });
        // A disk as wide as a periodic box covers some cells from both sides.
        let wide = |periodic: bool, n: usize| periodic && 2.0 * r + 2.0 >= n as f64;
        if wide(self.periodic[0], self.nx) || wide(self.periodic[1], self.ny) {
            once_each(out, self.nx);
        }
    }
}

/// Keeps each cell of `out` once, in the place of its first occurrence, with the values of its
/// first occurrence of the largest weight (the rule [`ImbCoupling::map`] applies between
/// disks).
fn once_each(out: &mut Vec<SolidCell>, nx: usize) {
    let mut order: Vec<(usize, usize)> =
        out.iter().enumerate().map(|(j, c)| (c.y * nx + c.x, j)).collect();
    order.sort_unstable();
    let mut keep = vec![true; out.len()];
    for group in order.chunk_by(|a, b| a.0 == b.0) {
        let head = group[0].1;
        let mut best = out[head];
        for &(_, j) in &group[1..] {
            keep[j] = false;
            if out[j].weight > best.weight {
                best = out[j];
            }
        }
        out[head] = best;
    }
    let mut keep = keep.into_iter();
    out.retain(|_| keep.next().unwrap_or(true));
}

fn wrap(i: i64, n: usize, periodic: bool) -> Option<usize> {
    if periodic {
        Some(i.rem_euclid(n as i64) as usize)
    } else if (0..n as i64).contains(&i) {
        Some(i as usize)
    } else {
        None
    }
}

/// Weighting of the solid collision term by the solid fraction `ε`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Weighting {
    /// `B = ε (τ − ½) / ((1 − ε) + (τ − ½))` (Noble & Torczynski 1998, eq. 9); the default.
    NobleTorczynski,
    /// `B = ε` (the simpler linear weighting, used near τ = ½ where the first vanishes for
    /// partly covered cells).
    Linear,
}

impl Weighting {
    /// `B(ε, τ)` ∈ [0, 1].
    pub fn weight(self, eps: f64, tau: f64) -> f64 {
        match self {
            // A covered cell's `t / (0 + t)` is 1 exactly: without the division (most of a
            // disk's cells).
            Weighting::NobleTorczynski if eps == 1.0 => 1.0,
            Weighting::NobleTorczynski => {
                let t = tau - 0.5;
                eps * t / ((1.0 - eps) + t)
            }
            Weighting::Linear => eps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The merge and the reduction one cell at a time, in disk order (the rule of
    /// [`ImbCoupling::map`] as written first).
    fn serial_map_and_reduce(
        imb: &ImbCoupling,
        disks: &DiskGeometry<'_>,
        exchange: impl Fn(usize) -> [f64; 2],
        body: Vec2,
    ) -> (Vec<SolidCell>, Vec<[f64; 2]>, Vec<Vec2>, Vec<f64>) {
        let mut slot = std::collections::HashMap::new();
        let (mut cells, mut owner) = (Vec::<SolidCell>::new(), Vec::new());
        for k in 0..disks.centre.len() {
            let mut mine = Vec::new();
            for_each_covered_cell(
                disks.centre[k].x,
                disks.centre[k].y,
                disks.radius[k],
                |i, j, e| {
                    mine.push((i, j, e));
                },
            );
            // Every occurrence (a wide disk's cells twice), as the first merge saw them.
            let mut raw = Vec::new();
            for (i, j, eps) in mine {
                let (Some(x), Some(y)) =
                    (wrap(i, imb.nx, imb.periodic[0]), wrap(j, imb.ny, imb.periodic[1]))
                else {
                    continue;
                };
                let c = disks.centre[k];
                let (rx, ry) = (i as f64 + 0.5 - c.x, j as f64 + 0.5 - c.y);
                let (v, w) = (disks.velocity[k], disks.omega[k]);
                raw.push(SolidCell {
                    x,
                    y,
                    weight: imb.weighting.weight(eps, imb.tau),
                    velocity: [v.x - w * ry, v.y + w * rx],
                });
            }
            for cell in raw {
                match slot.get(&(cell.x, cell.y)) {
                    None => {
                        slot.insert((cell.x, cell.y), cells.len());
                        cells.push(cell);
                        owner.push(k);
                    }
                    Some(&idx) if cells[idx].weight >= cell.weight => {}
                    Some(&idx) => {
                        cells[idx] = cell;
                        owner[idx] = k;
                    }
                }
            }
        }
        let ex: Vec<[f64; 2]> = (0..cells.len()).map(&exchange).collect();
        let n = disks.centre.len();
        let (mut force, mut torque) = (vec![Vec2::ZERO; n], vec![0.0; n]);
        for ((cell, &k), fs) in cells.iter().zip(&owner).zip(&ex) {
            let c = disks.centre[k];
            let mut r = Vec2::new(cell.x as f64 + 0.5 - c.x, cell.y as f64 + 0.5 - c.y);
            if imb.periodic[0] {
                r.x -= imb.nx as f64 * (r.x / imb.nx as f64).round();
            }
            if imb.periodic[1] {
                r.y -= imb.ny as f64 * (r.y / imb.ny as f64).round();
            }
            let f = Vec2::new(fs[0], fs[1]) + body.scale(cell.weight);
            force[k] = force[k] + f;
            torque[k] += r.cross(f);
        }
        (cells, ex, force, torque)
    }

    #[test]
    fn the_parallel_map_and_reduction_equal_the_serial_ones_bit_for_bit() {
        // Disks in contact and overlapping (shared cells, one taken twice), a disk across the
        // periodic side, one wider than the periodic box's height, apart ones; mapped twice
        // (the second time over the first's marks).
        let (nx, ny) = (60, 14);
        let centre = [
            Vec2::new(8.3, 7.1),
            Vec2::new(14.1, 7.4),
            Vec2::new(11.2, 9.9),
            Vec2::new(58.7, 3.2),
            Vec2::new(30.5, 6.6),
            Vec2::new(45.0, 7.0),
        ];
        let radius = [3.2, 3.0, 2.6, 2.1, 7.3, 1.7];
        let velocity: Vec<Vec2> =
            (0..6).map(|k| Vec2::new(0.01 * k as f64, -0.003 * k as f64)).collect();
        let omega: Vec<f64> = (0..6).map(|k| 1e-3 * (k as f64 - 2.0)).collect();
        let body = Vec2::new(1e-6, -2e-6);
        let exchange = |i: usize| [1e-4 * ((i * 7) % 11) as f64 - 5e-4, 3e-5 * (i % 5) as f64];
        for weighting in [Weighting::NobleTorczynski, Weighting::Linear] {
            for periodic in [[true, true], [false, false]] {
                let mut imb = ImbCoupling::new(weighting, 0.7, nx, ny, periodic);
                for shift in [0.0, 0.37] {
                    let moved: Vec<Vec2> =
                        centre.iter().map(|c| Vec2::new(c.x + shift, c.y)).collect();
                    let disks = DiskGeometry {
                        centre: &moved,
                        radius: &radius,
                        velocity: &velocity,
                        omega: &omega,
                    };
                    imb.map(&disks);
                    let (cells, ex, force, torque) =
                        serial_map_and_reduce(&imb, &disks, exchange, body);
                    assert_eq!(imb.cells(), &cells[..], "{weighting:?} shift {shift}");
                    let mut seen = std::collections::HashSet::new();
                    assert!(cells.iter().all(|c| seen.insert((c.x, c.y))), "each cell once");
                    assert!(!imb.taken.is_empty(), "a shared cell changed hands");
                    let (mut f, mut t) = (vec![Vec2::ZERO; 7], vec![1.0; 7]);
                    imb.reduce(&ex, &moved, body, &mut f, &mut t);
                    assert_eq!(&f[..6], &force[..]);
                    assert_eq!(&t[..6], &torque[..]);
                    assert_eq!((f[6], t[6]), (Vec2::ZERO, 0.0), "a particle without cells");
                    // Without periodic sides only the disks whose boxes meet are marked: the
                    // three in contact, not the three apart.
                    let marked = if periodic[0] {
                        vec![true; 6]
                    } else {
                        vec![true, true, true, false, false, false]
                    };
                    assert_eq!(imb.marked, marked, "{periodic:?}");
                }
            }
        }
    }

    #[test]
    fn weights_span_fluid_to_solid_monotonically() {
        for w in [Weighting::NobleTorczynski, Weighting::Linear] {
            for tau in [0.50001, 0.6, 1.0, 2.0] {
                assert_eq!(w.weight(0.0, tau), 0.0);
                assert!((w.weight(1.0, tau) - 1.0).abs() < 1e-15);
                let mut prev = 0.0;
                for k in 1..=100 {
                    let b = w.weight(k as f64 / 100.0, tau);
                    assert!(b >= prev && b <= 1.0);
                    prev = b;
                }
            }
        }
        // A covered cell's weight without the division is the formula's to the bit.
        for tau in [0.50001, 0.5 + 1e-12, 0.6, 0.8, 1.0, 2.0, 37.3] {
            let t: f64 = tau - 0.5;
            assert_eq!(Weighting::NobleTorczynski.weight(1.0, tau), 1.0 * t / ((1.0 - 1.0) + t));
        }
        // Near τ = ½ the Noble–Torczynski weight of a half-covered cell nearly vanishes.
        assert!(Weighting::NobleTorczynski.weight(0.5, 0.50001) < 1e-4);
    }
}
