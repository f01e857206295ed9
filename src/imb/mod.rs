//! The immersed moving boundary (IMB, Noble & Torczynski 1998, Int. J. Mod. Phys. C 9:1189)
//! building blocks: exact solid fractions of cells covered by disks ([`solid_fraction`]) and
//! the weighting of the solid collision term.

pub mod solid_fraction;

pub use solid_fraction::{cell_fraction, for_each_covered_cell};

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
    /// Per lattice cell, its index in `cells` when the last mapping covered it, else
    /// `usize::MAX` (8 bytes a cell, made on the first mapping): cells two disks share are
    /// found in one look-up, and clearing costs one write per covered cell.
    slot: Vec<usize>,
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
            slot: Vec::new(),
        }
    }

    /// The covered cells of the last mapping.
    pub fn cells(&self) -> &[SolidCell] {
        &self.cells
    }

    /// Maps the disks onto the lattice: exact solid fraction `ε` of each covered cell, weight
    /// `B(ε, τ)`, and the rigid-body velocity `V + ω × (x − X)` at the cell centre. A cell
    /// covered by two disks (at a contact) goes to the one covering more of it (the first of
    /// them on a tie). The disks' cells are computed in parallel and merged in disk order, so
    /// the map does not depend on the thread count.
    pub fn map(&mut self, disks: &DiskGeometry<'_>) {
        use rayon::prelude::*;
        let nx = self.nx;
        if self.slot.len() != nx * self.ny {
            self.slot = vec![usize::MAX; nx * self.ny];
        }
        for c in &self.cells {
            self.slot[c.y * nx + c.x] = usize::MAX;
        }
        self.cells.clear();
        self.owner.clear();
        let this = &*self;
        let per_disk: Vec<Vec<SolidCell>> = (0..disks.centre.len())
            .into_par_iter()
            .with_min_len(8)
            .map(|k| this.disk_cells(disks, k))
            .collect();
        for (k, cells) in per_disk.into_iter().enumerate() {
            for cell in cells {
                let at = cell.y * nx + cell.x;
                match self.slot[at] {
                    usize::MAX => {
                        self.slot[at] = self.cells.len();
                        self.cells.push(cell);
                        self.owner.push(k);
                    }
                    idx if self.cells[idx].weight >= cell.weight => {}
                    idx => {
                        self.cells[idx] = cell;
                        self.owner[idx] = k;
                    }
                }
            }
        }
    }

    /// The cells disk `k` covers, row by row.
    fn disk_cells(&self, disks: &DiskGeometry<'_>, k: usize) -> Vec<SolidCell> {
        let c = disks.centre[k];
        let r = disks.radius[k];
        let (v, w) = (disks.velocity[k], disks.omega[k]);
        let mut out = Vec::with_capacity((std::f64::consts::PI * (r + 1.5) * (r + 1.5)) as usize);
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
        out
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
        force.fill(Vec2::ZERO);
        torque.fill(0.0);
        for ((cell, &k), fs) in self.cells.iter().zip(&self.owner).zip(exchange) {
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
            force[k] = force[k] + f;
            torque[k] += r.cross(f);
        }
    }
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
        // Near τ = ½ the Noble–Torczynski weight of a half-covered cell nearly vanishes.
        assert!(Weighting::NobleTorczynski.weight(0.5, 0.50001) < 1e-4);
    }
}
