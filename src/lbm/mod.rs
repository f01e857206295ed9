//! The D2Q9 lattice Boltzmann fluid solver.
//!
//! [`LbmSolver`] owns the populations (one [`Distributions`] buffer streamed in place, or two
//! swapped every step where a pressure outlet needs the pull pattern), the optional per-cell
//! force field that a coupling writes into, and the boundary rules. Each [`LbmSolver::step`] is
//! one fused stream–collide sweep with Guo forcing. The stored state
//! is post-collision, so the macroscopic fields at the current time are
//! `ρ = ρ_b + Σ f*_i`, `u = (Σ f*_i c_i − F/2)/ρ`, where `ρ_b` is 0 for raw storage and 1 for
//! the shifted form ([`Representation`]), which stores `f_i − w_i`.
//!
//! Units: everything here is in lattice units (`h = Δt = 1`, reference density 1); see
//! [`crate::units`] for the conversion.

pub mod boundary;
pub mod collision;
pub mod distributions;
mod fluid;
mod inplace;
mod kernel;
pub mod lattice;
pub mod monitor;
pub mod psm;
pub mod walls;

use thiserror::Error;

pub use boundary::{Boundaries, Boundary, Side};
pub use collision::{CollisionModel, MrtRates, Tau};
pub use distributions::Distributions;
pub use fluid::{Fluid, Precision};
pub use monitor::{FieldStats, MonitorLimits, Quantity, Violation};
pub use psm::{
    SOLID_MAP_BYTES_PER_CELL, SOLID_MAP_BYTES_PER_COVERED_CELL, SOLID_MAP_BYTES_PER_ROW, SolidCell,
    SolidCollision,
};
pub use walls::{WallError, WallInterpolation, WallLink};

pub(crate) use kernel::split_rows;

use crate::math::Real;
use boundary::Edges;
#[cfg(test)]
use collision::Collide;
use collision::{Operator, equilibrium_stored, with_operator};
use kernel::{FieldForce, NoForce, UniformForce, stream_collide};
use lattice::Q;

/// Mach number above which the lattice is taken to be unstable (`|u|/c_s`, default 0.4).
pub const MACH_STABILITY_LIMIT: f64 = 0.4;
/// Mach number above which compressibility errors exceed about 1 % (`|u|/c_s`, 0.1).
pub const MACH_ACCURACY_LIMIT: f64 = 0.1;

/// Validated fluid parameters (lattice units).
#[derive(Clone, Debug, PartialEq)]
pub struct FluidParams {
    /// Cells along x (≥ 1).
    pub nx: usize,
    /// Cells along y (≥ 1).
    pub ny: usize,
    /// Relaxation time `τ` (> ½).
    pub tau: f64,
    /// Collision model.
    pub collision: CollisionModel,
    /// Side conditions (periodic sides paired).
    pub boundaries: Boundaries,
    /// Uniform body force density (lattice units, default 0).
    pub body_force: [f64; 2],
}

/// Errors of the fluid solver.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum LbmError {
    /// The parameters cannot describe a lattice.
    #[error("invalid fluid parameters: {0}")]
    InvalidParams(String),
    /// The monitor found the run diverging.
    #[error(
        "diverged at step {step}: {} at cell ({}, {}) = {:.6e} (limit {:.3e}); {hint}",
        .violation.quantity.name(), .violation.x, .violation.y, .violation.value, .violation.limit
    )]
    Diverged {
        /// Step at which the check failed.
        step: u64,
        /// Where and what.
        violation: Violation,
        /// What would help.
        hint: String,
    },
}

/// How the populations are held in memory.
///
/// The shifted form stores `f_i − w_i` (the rest state `ρ = 1, u = 0` subtracted): the stored
/// values are the small deviations that carry the flow, so a 32-bit float keeps about seven
/// significant digits of them instead of seven digits of numbers near `w_i`, where the flow
/// of a low-Mach run lives in the last two or three (Skordos 1993, Phys. Rev. E 48:4823;
/// Lehmann et al. 2022, Phys. Rev. E 106:015308, §II.C). Collision, boundary rules and the
/// partially saturated update are written in terms of the stored sum `s = ρ − ρ_b`, so both
/// forms run through the same kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Representation {
    /// `f_i` themselves (`ρ_b = 0`).
    Raw,
    /// `f_i − w_i` (`ρ_b = 1`).
    Shifted,
}

impl Representation {
    /// The rest density `ρ_b` subtracted from the stored populations (0 or 1).
    #[inline(always)]
    pub fn base<T: Real>(self) -> T {
        match self {
            Representation::Raw => T::ZERO,
            Representation::Shifted => T::ONE,
        }
    }

    /// The default for a storage float: shifted for floats shorter than 64 bits.
    pub fn default_for<T: Real>() -> Self {
        if T::BYTES < 8 { Representation::Shifted } else { Representation::Raw }
    }
}

/// How populations move between cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Streaming {
    /// Two buffers, fused pull stream–collide (any boundary).
    Pull,
    /// One buffer, the AA pattern (half the memory and traffic; not with pressure outlets).
    InPlace,
}

impl Streaming {
    /// Name as in benchmarks (`pull`, `in_place`).
    pub fn name(self) -> &'static str {
        match self {
            Streaming::Pull => "pull",
            Streaming::InPlace => "in_place",
        }
    }
}

/// The solid cells handed to [`LbmSolver::step_solids`].
#[derive(Clone, Copy, Debug)]
pub enum Solids<'a> {
    /// These cells, each at most once.
    Cells(&'a [SolidCell]),
    /// The cells of the previous call, unchanged (none before the first).
    Unchanged,
}

/// Per-cell force density written by couplings (lattice units), added to the body force.
#[derive(Clone, Debug)]
pub struct ForceField<T> {
    nx: usize,
    fx: Vec<T>,
    fy: Vec<T>,
}

impl<T: Real> ForceField<T> {
    fn new(nx: usize, ny: usize) -> Self {
        ForceField { nx, fx: vec![T::ZERO; nx * ny], fy: vec![T::ZERO; nx * ny] }
    }

    /// Sets every cell's force to zero.
    pub fn clear(&mut self) {
        self.fx.fill(T::ZERO);
        self.fy.fill(T::ZERO);
    }

    /// Adds `(fx, fy)` to cell `(x, y)`.
    #[inline]
    pub fn add(&mut self, x: usize, y: usize, fx: f64, fy: f64) {
        let k = y * self.nx + x;
        self.fx[k] += T::from_f64(fx);
        self.fy[k] += T::from_f64(fy);
    }

    /// Sets cell `(x, y)`'s force to zero.
    #[inline]
    pub fn zero(&mut self, x: usize, y: usize) {
        let k = y * self.nx + x;
        self.fx[k] = T::ZERO;
        self.fy[k] = T::ZERO;
    }

    /// Force on cell `(x, y)`.
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> (f64, f64) {
        let k = y * self.nx + x;
        (self.fx[k].to_f64(), self.fy[k].to_f64())
    }
}

/// The D2Q9 solver; `T` is the storage float.
#[derive(Clone, Debug)]
pub struct LbmSolver<T: Real = f64> {
    params: FluidParams,
    f: Distributions<T>,
    scratch: Distributions<T>,
    edges: Edges<T>,
    op: Operator<T>,
    force_field: Option<ForceField<T>>,
    /// The covered cells of the last [`LbmSolver::step_with_solids`], kept for its buffers.
    solids: Option<psm::SolidMap>,
    /// The solid term of partially saturated cells (default Noble–Torczynski).
    solid_collision: SolidCollision,
    /// Fixed walls by interpolated bounce-back ([`LbmSolver::set_walls`]), if any.
    walls: Option<walls::Walls>,
    steps: u64,
    streaming: Streaming,
    repr: Representation,
}

impl<T: Real> LbmSolver<T> {
    /// A solver whose cells start at equilibrium with `initial(x, y) = (ρ, u_x, u_y)` (lattice
    /// units, at cell centres). The stored populations are `f^eq(ρ, u − F/(2ρ)) − w_i ρ_b`
    /// with the body force `F` (computed in `f64`, then rounded), so that the reported velocity
    /// at step 0 is exactly `u`.
    pub fn new(
        params: FluidParams,
        initial: impl Fn(usize, usize) -> (f64, f64, f64),
    ) -> Result<Self, LbmError> {
        let outlets = [
            &params.boundaries.left,
            &params.boundaries.right,
            &params.boundaries.bottom,
            &params.boundaries.top,
        ]
        .iter()
        .any(|b| matches!(b, Boundary::PressureOutlet { .. }));
        let streaming = if outlets { Streaming::Pull } else { Streaming::InPlace };
        Self::with_streaming(params, streaming, initial)
    }

    /// As [`LbmSolver::with_representation`] with the storage float's default form
    /// ([`Representation::default_for`]: shifted for `f32`, raw for `f64`).
    pub fn with_streaming(
        params: FluidParams,
        streaming: Streaming,
        initial: impl Fn(usize, usize) -> (f64, f64, f64),
    ) -> Result<Self, LbmError> {
        Self::with_representation(params, streaming, Representation::default_for::<T>(), initial)
    }

    /// As [`LbmSolver::new`] with a chosen streaming pattern ([`Streaming::InPlace`] is the
    /// default where the boundaries allow it) and storage form.
    pub fn with_representation(
        params: FluidParams,
        streaming: Streaming,
        repr: Representation,
        initial: impl Fn(usize, usize) -> (f64, f64, f64),
    ) -> Result<Self, LbmError> {
        let (nx, ny) = (params.nx, params.ny);
        if nx == 0 || ny == 0 {
            return Err(LbmError::InvalidParams(format!("lattice {nx}×{ny} has no cells")));
        }
        let Some(tau) = Tau::new(params.tau) else {
            return Err(LbmError::InvalidParams(format!("τ = {} must exceed 1/2", params.tau)));
        };
        let b = &params.boundaries;
        if b.left.is_periodic() != b.right.is_periodic()
            || b.bottom.is_periodic() != b.top.is_periodic()
        {
            return Err(LbmError::InvalidParams("periodic sides must come in pairs".into()));
        }
        let op = Operator::new(params.collision, tau.get(), repr);
        let base = repr.base::<f64>();
        let mut f = Distributions::zeros(nx, ny);
        for y in 0..ny {
            for x in 0..nx {
                let (rho, ux, uy) = initial(x, y);
                let [bx, by] = params.body_force;
                // `ρ − ρ_b` in f64 before rounding to the storage float.
                let feq =
                    equilibrium_stored(rho - base, rho, ux - 0.5 * bx / rho, uy - 0.5 * by / rho);
                for (i, v) in feq.iter().enumerate() {
                    f.set(x, y, i, T::from_f64(*v));
                }
            }
        }
        let edges = Edges::new(nx, ny, &params.boundaries, repr);
        let (f, scratch) = match streaming {
            Streaming::Pull => (f, Distributions::zeros(nx, ny)),
            Streaming::InPlace => {
                if edges.has_anti_bounce() {
                    return Err(LbmError::InvalidParams(
                        "in-place streaming cannot apply pressure outlets".into(),
                    ));
                }
                (inplace::streamed(&f, &edges), Distributions::zeros(0, 0))
            }
        };
        Ok(LbmSolver {
            edges,
            scratch,
            f,
            op,
            params,
            force_field: None,
            solids: None,
            solid_collision: SolidCollision::default(),
            walls: None,
            steps: 0,
            streaming,
            repr,
        })
    }

    /// How the populations are stored.
    pub fn representation(&self) -> Representation {
        self.repr
    }

    /// The parameters the solver was built with.
    pub fn params(&self) -> &FluidParams {
        &self.params
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The post-collision populations at the current step as stored (see
    /// [`LbmSolver::representation`]), in the row-blocked layout.
    pub fn distributions(&self) -> Distributions<T> {
        match self.streaming {
            Streaming::Pull => self.f.clone(),
            Streaming::InPlace => {
                let (nx, ny) = (self.params.nx, self.params.ny);
                let mut d = Distributions::zeros(nx, ny);
                for y in 0..ny {
                    for x in 0..nx {
                        for (i, v) in self.post_collision(x, y).iter().enumerate() {
                            d.set(x, y, i, *v);
                        }
                    }
                }
                d
            }
        }
    }

    /// The per-cell force field, created (zeroed) on first use.
    pub fn force_field_mut(&mut self) -> &mut ForceField<T> {
        let (nx, ny) = (self.params.nx, self.params.ny);
        self.force_field.get_or_insert_with(|| ForceField::new(nx, ny))
    }

    /// The per-cell force field, if one is in use.
    pub fn force_field(&self) -> Option<&ForceField<T>> {
        self.force_field.as_ref()
    }

    /// Saves or restores what the solver carries between steps ([`crate::state`]): the stored
    /// populations as they are (storage float, representation and, for in-place streaming,
    /// the step parity the step counter gives), the step counter, and the coupling force
    /// field if one is in use. The covered cells are not saved: a coupling hands them over
    /// again on its next step.
    pub fn visit_state(&mut self, v: &mut dyn crate::state::Visit) {
        T::visit(v, "fluid.populations", self.f.as_mut_slice());
        v.u64("fluid.steps", &mut self.steps);
        let mut field = self.force_field.is_some();
        v.flag("fluid.force_field", &mut field);
        if field {
            let ff = self.force_field_mut();
            T::visit(v, "fluid.force_x", &mut ff.fx);
            T::visit(v, "fluid.force_y", &mut ff.fy);
        } else if v.restoring() {
            self.force_field = None;
        }
        if v.restoring() {
            self.solids = None;
        }
    }

    /// Memory held by the lattice [bytes].
    pub fn memory_bytes(&self) -> usize {
        let ff = self.force_field.as_ref().map_or(0, |f| 2 * f.fx.len() * T::BYTES);
        let solids = self.solids.as_ref().map_or(0, psm::SolidMap::bytes);
        let walls = self.walls.as_ref().map_or(0, walls::Walls::bytes);
        self.f.bytes() + self.scratch.bytes() + ff + solids + walls
    }

    /// Advances one time step: pull streaming, boundary conditions and collision in one sweep.
    pub fn step(&mut self) {
        self.sweep(None);
    }

    /// One sweep, with the partially saturated collision fused in where `solids` has a solid.
    fn sweep(&mut self, solids: Option<&psm::SolidMap>) {
        let [bx, by] = self.params.body_force;
        let body = (T::from_f64(bx), T::from_f64(by));
        let uniform = bx != 0.0 || by != 0.0;
        let even = self.steps.is_multiple_of(2);
        let base = self.repr.base::<f64>();
        let op = self.solid_collision;
        macro_rules! sweep {
            ($op:expr, $force:expr) => {
                match self.streaming {
                    Streaming::Pull => {
                        stream_collide(&self.f, &mut self.scratch, &self.edges, $op, $force);
                        std::mem::swap(&mut self.f, &mut self.scratch);
                    }
                    Streaming::InPlace if even => inplace::even_step(&mut self.f, $op, $force),
                    Streaming::InPlace => inplace::odd_step(&mut self.f, &self.edges, $op, $force),
                }
            };
        }
        macro_rules! with_solids {
            ($op:expr, $force:expr) => {
                match solids {
                    Some(map) => sweep!($op, &psm::Psm { inner: $force, map, base, op }),
                    None => sweep!($op, $force),
                }
            };
        }
        macro_rules! with_force {
            ($op:expr) => {
                match &self.force_field {
                    Some(ff) => with_solids!($op, &FieldForce { fx: &ff.fx, fy: &ff.fy, body }),
                    None if uniform => with_solids!($op, &UniformForce(body.0, body.1)),
                    None => with_solids!($op, &NoForce),
                }
            };
        }
        if let Some(w) = &self.walls {
            w.apply(self.f.as_mut_slice());
        }
        with_operator!(&self.op, op => with_force!(op));
        if let Some(w) = &self.walls {
            w.reset(self.f.as_mut_slice());
        }
        self.steps += 1;
    }

    /// Fixed walls for the coming steps, by interpolated bounce-back ([`walls`], Bouzidi et al.
    /// 2001): the cut `links` and the `body` cells they lead into (each once; lattice units),
    /// interpolated to `order`. Body cells hold the fluid at rest between steps. Only the
    /// two-buffer pull sweep takes walls ([`Streaming::Pull`]); replaces any earlier walls.
    /// Checkpoints do not hold them: a coupling hands them over again, as it does covered cells.
    pub fn set_walls(
        &mut self,
        links: &[WallLink],
        body: &[(usize, usize)],
        order: WallInterpolation,
    ) -> Result<(), LbmError> {
        if self.streaming != Streaming::Pull {
            return Err(LbmError::InvalidParams(
                "walls by interpolated bounce-back need the two-buffer pull streaming".into(),
            ));
        }
        let b = &self.params.boundaries;
        let periodic = [b.left.is_periodic(), b.bottom.is_periodic()];
        let base = self.repr.base::<f64>();
        let [bx, by] = self.params.body_force;
        // At rest: the read-out's velocity (j − F/2)/ρ is zero under the uniform force.
        let rest = equilibrium_stored(1.0 - base, 1.0, -0.5 * bx, -0.5 * by);
        let w = walls::Walls::new(&self.f, periodic, links, body, order, rest, base)
            .map_err(|e| LbmError::InvalidParams(e.to_string()))?;
        w.reset(self.f.as_mut_slice());
        self.walls = Some(w);
        Ok(())
    }

    /// The force on the walls across each of their links in the step just taken (lattice
    /// units, in the order the links were given to [`LbmSolver::set_walls`]); empty without
    /// walls.
    pub fn wall_exchange(&self, out: &mut Vec<[f64; 2]>) {
        match &self.walls {
            // The step just taken pulled from `scratch` (the buffers were swapped after it).
            Some(w) => w.exchange(self.scratch.as_slice(), out),
            None => out.clear(),
        }
    }

    /// Chooses the solid term of partially saturated cells for the coming steps.
    pub fn set_solid_collision(&mut self, op: SolidCollision) {
        self.solid_collision = op;
    }

    /// One step in which the cells `solids` (each at most once) collide as partially saturated
    /// cells ([`psm::collide_psm`], Noble & Torczynski 1998 eqs. 8–9); `exchange[k]` receives
    /// the force on the solid from cell `k` (lattice units). The solid collision is fused into
    /// the stream–collide sweep: one pass over the lattice, whatever the number of covered
    /// cells.
    pub fn step_with_solids(&mut self, solids: &[SolidCell], exchange: &mut Vec<[f64; 2]>) {
        self.step_solids(Solids::Cells(solids), Some(exchange));
    }

    /// [`LbmSolver::step_with_solids`] for a coupling that knows more: [`Solids::Unchanged`]
    /// reuses the last call's cells without looking at them (a fixed bed), and `exchange =
    /// None` skips the force on the solid (nobody reads it this step). With `Some`, it gets
    /// the force from each cell in the order they were last given.
    pub fn step_solids(&mut self, solids: Solids<'_>, exchange: Option<&mut Vec<[f64; 2]>>) {
        let (nx, ny) = (self.params.nx, self.params.ny);
        let mut map = self.solids.take().unwrap_or_else(|| psm::SolidMap::new(nx, ny));
        if let Solids::Cells(cells) = solids {
            map.set(cells);
        }
        map.record_exchange = exchange.is_some();
        self.sweep(Some(&map));
        if let Some(exchange) = exchange {
            map.exchanges(exchange);
        }
        self.solids = Some(map);
    }

    /// [`LbmSolver::step_with_solids`] the unfused way: the plain sweep, then every covered
    /// cell recomputed from its pre-collision populations (the fused kernels' reference).
    #[cfg(test)]
    fn step_with_solids_reference(&mut self, solids: &[SolidCell], exchange: &mut Vec<[f64; 2]>) {
        use rayon::prelude::*;
        let pre: Vec<[T; Q]> = solids.par_iter().map(|c| self.pre_collision(c.x, c.y)).collect();
        let even = self.steps.is_multiple_of(2);
        self.step();
        // Each covered cell's update is independent: compute in parallel, write in order.
        let updated: Vec<([T; Q], [f64; 2])> = solids
            .par_iter()
            .zip(&pre)
            .map(|(cell, f)| {
                let force = self.force_at(cell.x, cell.y);
                let mut fluid = *f;
                let tf = (T::from_f64(force.0), T::from_f64(force.1));
                let forced = force != (0.0, 0.0);
                with_operator!(&self.op, op => op.collide(&mut fluid, forced.then_some(tf)));
                psm::collide_psm(f, &fluid, force, cell, self.repr.base(), self.solid_collision)
            })
            .collect();
        exchange.clear();
        for (cell, (out, fs)) in solids.iter().zip(updated) {
            for (i, v) in out.iter().enumerate() {
                self.write_output(cell.x, cell.y, i, *v, even);
            }
            exchange.push(fs);
        }
    }

    /// Density and momentum `(ρ, j_x, j_y)` of the populations that the coming step will
    /// collide at cell `(x, y)` (streamed, boundary rules applied; lattice units). The
    /// velocity the collision will use is `(j + F/2)/ρ` with the force `F` on the cell then.
    pub fn streamed_moments(&self, x: usize, y: usize) -> (f64, f64, f64) {
        let f = self.pre_collision(x, y).map(Real::to_f64);
        let (sum, jx, jy) = collision::moments(&f);
        (self.repr.base::<f64>() + sum, jx, jy)
    }

    /// Sets the pre-collision populations of each cell in `cells` (column, row) to the
    /// equilibrium of its own density and momentum, `f_i = f_i^eq(ρ, j/ρ)` with `ρ = Σ f_i`
    /// and `j = Σ f_i c_i` of the streamed populations: ρ and j are kept (to rounding), every
    /// other moment is relaxed at once, as a BGK step with τ = 1 would. The coming step then
    /// collides them as usual. For the fluid an immersed boundary encloses, which stands for
    /// the solid: it then follows the body's rigid motion by its own viscosity `ν = 1/6`
    /// (lattice units) instead of the fluid's, and keeps none of the modes that BGK near τ = ½
    /// leaves flipping sign every step. A cell with a pressure-outlet link is left as it is;
    /// cells may repeat. With in-place streaming the cells are relaxed in parallel, each once
    /// ([`inplace::relax_cells`]). Lattice units.
    pub fn relax_to_equilibrium(&mut self, cells: &[(usize, usize)]) {
        match self.streaming {
            Streaming::InPlace => {
                let (nx, ny) = (self.params.nx, self.params.ny);
                // Each cell once (the first time it is listed), so that no two threads share
                // a slot.
                let mut seen = vec![false; nx * ny];
                let distinct: Vec<(usize, usize)> = cells
                    .iter()
                    .copied()
                    .filter(|&(x, y)| {
                        x < nx && y < ny && !std::mem::replace(&mut seen[y * nx + x], true)
                    })
                    .collect();
                let (base, even) = (self.repr.base::<T>(), self.steps.is_multiple_of(2));
                inplace::relax_cells(&mut self.f, &self.edges, &distinct, base, even);
            }
            Streaming::Pull => self.relax_cell_by_cell(cells),
        }
    }

    /// [`LbmSolver::relax_to_equilibrium`] one cell after the other, for either streaming (the
    /// pull kernel's path, and the in-place path's reference in the tests).
    fn relax_cell_by_cell(&mut self, cells: &[(usize, usize)]) {
        let base = self.repr.base::<T>();
        let even = self.steps.is_multiple_of(2);
        for &(x, y) in cells {
            if (0..Q).any(|i| matches!(self.edges.link(x, y, i), boundary::Link::AntiBounce(..))) {
                continue;
            }
            let f = self.pre_collision(x, y);
            let (sum, jx, jy) = collision::moments(&f);
            let rho = base + sum;
            let eq = collision::equilibrium_stored(sum, rho, jx / rho, jy / rho);
            for (i, &v) in eq.iter().enumerate() {
                // The slot `pre_collision` read population `i` from.
                match (self.streaming, self.edges.link(x, y, i)) {
                    (Streaming::InPlace, _) if even => self.f.set(x, y, i, v),
                    (Streaming::InPlace, boundary::Link::Cell(sx, sy)) => {
                        self.f.set(sx, sy, lattice::OPPOSITE[i], v)
                    }
                    (Streaming::InPlace, boundary::Link::Bounce(t)) => self.f.set(x, y, i, v - t),
                    (Streaming::Pull, boundary::Link::Cell(sx, sy)) => self.f.set(sx, sy, i, v),
                    (Streaming::Pull, boundary::Link::Bounce(t)) => {
                        self.f.set(x, y, lattice::OPPOSITE[i], v - t)
                    }
                    (_, boundary::Link::AntiBounce(..)) => {}
                }
            }
        }
    }

    /// Pre-collision populations `f_i(x, y)` of the coming step (streamed, boundary rules
    /// applied).
    fn pre_collision(&self, x: usize, y: usize) -> [T; Q] {
        match self.streaming {
            Streaming::Pull => {
                let get = |gx: usize, gy: usize, i: usize| self.f.get(gx, gy, i);
                let (fx, fy) = self.force_at(x, y);
                let force = (T::from_f64(fx), T::from_f64(fy));
                let mut own = None;
                std::array::from_fn(|i| self.edges.pull(&get, x, y, i, force, &mut own))
            }
            Streaming::InPlace if self.steps.is_multiple_of(2) => self.f.cell(x, y),
            Streaming::InPlace => std::array::from_fn(|i| match self.edges.link(x, y, i) {
                boundary::Link::Cell(sx, sy) => self.f.get(sx, sy, lattice::OPPOSITE[i]),
                boundary::Link::Bounce(t) => self.f.get(x, y, i) + t,
                boundary::Link::AntiBounce(..) => unreachable!(
                    "in-place streaming has no pressure outlets (refused at construction)"
                ),
            }),
        }
    }

    /// Overwrites the post-collision population `i` of cell `(x, y)` written by the step just
    /// taken (`even`: whether it was an even step of the in-place pattern).
    #[cfg(test)]
    fn write_output(&mut self, x: usize, y: usize, i: usize, v: T, even: bool) {
        let o = lattice::OPPOSITE[i];
        match self.streaming {
            Streaming::Pull => self.f.set(x, y, i, v),
            Streaming::InPlace if even => self.f.set(x, y, o, v),
            Streaming::InPlace => match self.edges.link(x, y, o) {
                boundary::Link::Cell(dx, dy) => self.f.set(dx, dy, i, v),
                boundary::Link::Bounce(t) => self.f.set(x, y, o, v + t),
                boundary::Link::AntiBounce(..) => unreachable!(
                    "in-place streaming has no pressure outlets (refused at construction)"
                ),
            },
        }
    }

    /// The streaming pattern in use.
    pub fn streaming(&self) -> Streaming {
        self.streaming
    }

    /// Post-collision populations `f*_i(x, y)` at the current step, whatever the streaming.
    #[inline]
    pub fn post_collision(&self, x: usize, y: usize) -> [T; Q] {
        match self.streaming {
            Streaming::Pull => self.f.cell(x, y),
            Streaming::InPlace => {
                inplace::post_collision(&self.f, &self.edges, x, y, self.steps % 2 == 1)
            }
        }
    }

    /// Total force density on cell `(x, y)`: body force plus field (lattice units). The
    /// macroscopic read-out subtracts half of it, so a coupling must change the field only
    /// right before [`LbmSolver::step`], never between a step and the read-out.
    #[inline]
    pub fn force_at(&self, x: usize, y: usize) -> (f64, f64) {
        let [bx, by] = self.params.body_force;
        match &self.force_field {
            Some(ff) => {
                let (fx, fy) = ff.get(x, y);
                (fx + bx, fy + by)
            }
            None => (bx, by),
        }
    }

    /// Density and velocity `(ρ, u_x, u_y)` of cell `(x, y)` at the current step.
    pub fn macroscopic(&self, x: usize, y: usize) -> (f64, f64, f64) {
        let f = self.post_collision(x, y).map(Real::to_f64);
        let (sum, jx, jy) = collision::moments(&f);
        let rho = self.repr.base::<f64>() + sum;
        let (fx, fy) = self.force_at(x, y);
        (rho, (jx - 0.5 * fx) / rho, (jy - 0.5 * fy) / rho)
    }

    /// Field statistics and the first cell outside `limits`, if any.
    pub fn scan(&self, limits: &MonitorLimits) -> (FieldStats, Option<Violation>) {
        let nx = self.params.nx;
        let velocity = |x: usize, y: usize, rho: f64, jx: f64, jy: f64| {
            let (fx, fy) = self.force_at(x, y);
            ((jx - 0.5 * fx) / rho, (jy - 0.5 * fy) / rho)
        };
        let cell = |x: usize, y: usize| self.post_collision(x, y);
        monitor::scan(&cell, self.repr.base(), nx, self.params.ny, &velocity, limits)
    }

    /// Field statistics, or [`LbmError::Diverged`] with a hint if a cell is outside `limits`.
    pub fn check(&self, limits: &MonitorLimits) -> Result<FieldStats, LbmError> {
        let (stats, violation) = self.scan(limits);
        match violation {
            None => Ok(stats),
            Some(v) => Err(LbmError::Diverged {
                step: self.steps,
                hint: divergence_hint(&self.params, &v),
                violation: v,
            }),
        }
    }

    /// Velocity field `(u_x, u_y)` row-major (lattice units), for output and tests.
    pub fn velocity_field(&self) -> Vec<[f64; 2]> {
        let (nx, ny) = (self.params.nx, self.params.ny);
        let mut out = Vec::with_capacity(nx * ny);
        for y in 0..ny {
            for x in 0..nx {
                let (_, ux, uy) = self.macroscopic(x, y);
                out.push([ux, uy]);
            }
        }
        out
    }
}

/// What would cure a divergence, given the model and the failing quantity.
fn divergence_hint(p: &FluidParams, v: &Violation) -> String {
    let near_half = Tau::new(p.tau).is_some_and(Tau::is_near_half);
    let mut hints = Vec::new();
    match v.quantity {
        Quantity::Mach => hints.push(format!(
            "the local velocity reached Ma = {:.3}: reduce the time step (Δt ∝ Ma) or the driving",
            v.value
        )),
        Quantity::Density => hints.push(
            "density left the admissible band: the flow is too compressible for this Δt; reduce \
             the time step or the pressure drop"
                .to_string(),
        ),
        Quantity::NonFinite => hints.push("values became non-finite".to_string()),
    }
    if near_half {
        hints.push(format!(
            "τ = {} is close to 1/2: raise τ (τ − ½ = 3νΔt/h²) or lower the Reynolds number per cell",
            p.tau
        ));
    }
    if p.collision.is_bgk() {
        hints.push("TRT (Λ = 1/4) or MRT are markedly more stable than BGK near τ = 1/2".into());
    }
    hints.join("; ")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cells of a disk that overlaps the bottom wall and the periodic left edge, with weights
    /// between 0 and 1 and a rigid-body velocity that changes with `step`, and a fully covered
    /// strip (`B = 1`) along row 7 long enough to fill whole vector blocks.
    fn solid_cells(nx: usize, ny: usize, step: u64) -> Vec<SolidCell> {
        moving_or_resting_cells(nx, ny, step, true)
    }

    /// A fully covered strip along row 7 and a partly covered disk near (1.5, 2), moving and
    /// spinning (`moving`) or all at rest (a fixed bed).
    fn moving_or_resting_cells(nx: usize, ny: usize, step: u64, moving: bool) -> Vec<SolidCell> {
        let speed = if moving { 1.0 } else { 0.0 };
        let mut out: Vec<SolidCell> = (1..18.min(nx))
            .map(|x| SolidCell {
                x,
                y: 7,
                weight: 1.0,
                velocity: [0.01 * speed, -1e-4 * step as f64 * speed],
            })
            .collect();
        for y in 0..ny {
            for x in 0..nx {
                let (dx, dy) = (x as f64 - 1.5, y as f64 - 2.0);
                let r2 = dx * dx + dy * dy;
                if r2 < 16.0 {
                    let w = 1.0 - r2 / 16.0;
                    let spin = 1e-3 * (1.0 + step as f64);
                    out.push(SolidCell {
                        x,
                        y,
                        weight: w,
                        velocity: [(0.01 - spin * dy) * speed, spin * dx * speed],
                    });
                }
            }
        }
        // Two cells near the right side of row 3, far from the disk's: a row whose solids
        // lie apart.
        for x in [nx - 4, nx - 3] {
            out.push(SolidCell { x, y: 3, weight: 0.5, velocity: [0.01 * speed, 0.0] });
        }
        out
    }

    /// Periodic along x, a resting bottom wall and a top wall sliding at 0.03.
    fn sliding_lid_channel() -> Boundaries {
        Boundaries {
            left: Boundary::Periodic,
            right: Boundary::Periodic,
            bottom: Boundary::Wall { velocity: [0.0, 0.0] },
            top: Boundary::Wall { velocity: [0.03, 0.0] },
        }
    }

    fn three_models() -> [CollisionModel; 3] {
        [
            CollisionModel::Bgk,
            CollisionModel::Trt { magic: 0.25 },
            CollisionModel::Mrt(MrtRates::default()),
        ]
    }

    #[test]
    fn the_shifted_form_is_the_raw_one_up_to_rounding() {
        // Storing f − w changes only where the rest state is added back: every model, both
        // streaming patterns, bounce-back, a velocity inlet, a pressure outlet, a force field
        // and partially saturated cells must give the same flow to rounding.
        let (nx, ny) = (23, 9);
        let channel = sliding_lid_channel();
        let open = Boundaries {
            left: Boundary::VelocityInlet { profile: vec![[0.02, 0.0]; ny] },
            right: Boundary::PressureOutlet { density: 1.001 },
            bottom: Boundary::Wall { velocity: [0.0, 0.0] },
            top: Boundary::Wall { velocity: [0.0, 0.0] },
        };
        let cases = [
            (channel.clone(), Streaming::InPlace),
            (channel, Streaming::Pull),
            (open, Streaming::Pull),
        ];
        let models = three_models();
        for collision in models {
            for (boundaries, streaming) in &cases {
                let params = FluidParams {
                    nx,
                    ny,
                    tau: 0.7,
                    collision,
                    boundaries: boundaries.clone(),
                    body_force: [1e-6, 0.0],
                };
                let init = |x: usize, y: usize| {
                    (1.0 + 1e-3 * ((x * 7 + y * 3) % 5) as f64, 0.01 * (y as f64 / 9.0), -0.002)
                };
                let make = |repr| {
                    let mut s = LbmSolver::<f64>::with_representation(
                        params.clone(),
                        *streaming,
                        repr,
                        init,
                    )
                    .expect("solver");
                    for y in 0..ny {
                        for x in 0..nx {
                            s.force_field_mut().add(x, y, 1e-5 * (x % 3) as f64, -1e-5);
                        }
                    }
                    s
                };
                let mut raw = make(Representation::Raw);
                let mut shifted = make(Representation::Shifted);
                let (mut e1, mut e2) = (Vec::new(), Vec::new());
                for step in 0..20 {
                    let cells = solid_cells(nx, ny, step);
                    raw.step_with_solids(&cells, &mut e1);
                    shifted.step_with_solids(&cells, &mut e2);
                    for (a, b) in e1.iter().zip(&e2) {
                        assert!((a[0] - b[0]).abs() < 1e-14 && (a[1] - b[1]).abs() < 1e-14);
                    }
                }
                let what = format!("{collision:?} {streaming:?} {:?}", boundaries.right);
                let mut moved = 0.0f64;
                for y in 0..ny {
                    for x in 0..nx {
                        let (r1, ux1, uy1) = raw.macroscopic(x, y);
                        let (r2, ux2, uy2) = shifted.macroscopic(x, y);
                        assert!((r1 - r2).abs() < 1e-13, "{what}: ρ at ({x}, {y})");
                        assert!((ux1 - ux2).abs() < 1e-13 && (uy1 - uy2).abs() < 1e-13, "{what}");
                        moved = moved.max(ux1.abs());
                        let (f, g) = (raw.post_collision(x, y), shifted.post_collision(x, y));
                        for i in 0..Q {
                            assert!((f[i] - lattice::W[i] - g[i]).abs() < 1e-14, "{what}");
                        }
                    }
                }
                assert!(moved > 1e-3, "{what}: the flow moved");
                assert_eq!(shifted.representation(), Representation::Shifted);
            }
        }
    }

    #[test]
    fn the_fused_solid_collision_equals_the_unfused_one_bit_for_bit() {
        // Moving solids take the general lane update, resting ones (a fixed bed) the one
        // without solid velocity, and fully covered resting blocks the one without the fluid's
        // share; f32 stores shifted populations, where a slip between `s` and `ρ` shows.
        // Both solid terms (the superposition one reads the fluid collision in covered blocks
        // too).
        for op in [SolidCollision::NobleTorczynski, SolidCollision::Superposition] {
            for moving in [true, false] {
                fused_equals_unfused::<f64>(moving, op);
                fused_equals_unfused::<f32>(moving, op);
            }
        }
    }

    fn fused_equals_unfused<T: Real>(moving: bool, op: SolidCollision) {
        // 23 and 24 columns: interior rows of 21 = 8 + 8 + 4 + 1 and 22 = 8 + 8 + 4 + 2 cells
        // (every block size of the row tails), the in-place even step's scalar tail of 7.
        for nx in [23, 24] {
            fused_equals_unfused_on::<T>(moving, nx, op);
        }
    }

    fn fused_equals_unfused_on<T: Real>(moving: bool, nx: usize, op: SolidCollision) {
        let ny = 9;
        let channel = sliding_lid_channel();
        let models = three_models();
        for collision in models {
            for streaming in [Streaming::Pull, Streaming::InPlace] {
                for field in [false, true] {
                    let what =
                        format!("{} {collision:?} {streaming:?} moving {moving} {op:?}", T::NAME);
                    let params = FluidParams {
                        nx,
                        ny,
                        tau: 0.7,
                        collision,
                        boundaries: channel.clone(),
                        body_force: [1e-6, 0.0],
                    };
                    let init = |x: usize, y: usize| {
                        (1.0 + 1e-3 * ((x * 7 + y * 3) % 5) as f64, 0.01 * (y as f64 / 9.0), -0.002)
                    };
                    let mut fused =
                        LbmSolver::<T>::with_streaming(params, streaming, init).expect("solver");
                    if field {
                        for y in 0..ny {
                            for x in 0..nx {
                                fused.force_field_mut().add(x, y, 1e-5 * (x % 3) as f64, -1e-5);
                            }
                        }
                    }
                    fused.set_solid_collision(op);
                    let mut plain = fused.clone();
                    let (mut e1, mut e2) = (Vec::new(), Vec::new());
                    for step in 0..5 {
                        let cells = moving_or_resting_cells(nx, ny, step, moving);
                        fused.step_with_solids(&cells, &mut e1);
                        plain.step_with_solids_reference(&cells, &mut e2);
                        assert_eq!(e1, e2, "{what} step {step}");
                        assert!(e1.iter().any(|f| f[0] != 0.0), "{what}");
                    }
                    assert_eq!(fused.distributions(), plain.distributions(), "{what}");
                    // A plain step after the solids have gone leaves no trace of them.
                    fused.step_with_solids(&[], &mut e1);
                    plain.step();
                    assert_eq!(fused.distributions(), plain.distributions(), "{what}");
                }
            }
        }
    }

    #[test]
    fn relaxing_to_equilibrium_keeps_the_moments_and_only_the_cells_named() {
        // Both streaming patterns on both parities of the in-place pattern, a wall row (its
        // bounce-back links) and the periodic edge, f64 raw and f32 shifted.
        relax_on::<f64>(1e-14);
        relax_on::<f32>(2e-6);
    }

    /// A sliding-lid channel at τ = 0.50001 (BGK), started off equilibrium with a density
    /// pattern and a shear, after `steps` steps.
    fn sheared_channel<T: Real>(
        nx: usize,
        ny: usize,
        streaming: Streaming,
        steps: usize,
    ) -> LbmSolver<T> {
        let params = FluidParams {
            nx,
            ny,
            tau: 0.50001,
            collision: CollisionModel::Bgk,
            boundaries: sliding_lid_channel(),
            body_force: [1e-6, 0.0],
        };
        let init = |x: usize, y: usize| {
            (1.0 + 1e-3 * ((x * 7 + y * 3) % 5) as f64, 0.01 * (y as f64 / ny as f64), -0.002)
        };
        let mut a = LbmSolver::<T>::with_streaming(params, streaming, init).expect("solver");
        for _ in 0..steps {
            a.step();
        }
        a
    }

    fn relax_on<T: Real>(tol: f64) {
        let (nx, ny) = (12, 7);
        let cells = [(0, 0), (5, 3), (11, 6), (6, 3), (5, 3)];
        for streaming in [Streaming::Pull, Streaming::InPlace] {
            for steps in [3, 4] {
                let mut a = sheared_channel::<T>(nx, ny, streaming, steps);
                let before = a.clone();
                a.relax_to_equilibrium(&cells);
                let what = format!("{} {streaming:?} after {steps} steps", T::NAME);
                for y in 0..ny {
                    for x in 0..nx {
                        let (m0, m1) = (before.streamed_moments(x, y), a.streamed_moments(x, y));
                        let f = a.pre_collision(x, y).map(Real::to_f64);
                        if !cells.contains(&(x, y)) {
                            assert_eq!(before.pre_collision(x, y), a.pre_collision(x, y), "{what}");
                            continue;
                        }
                        for (p, q) in [(m0.0, m1.0), (m0.1, m1.1), (m0.2, m1.2)] {
                            assert!(
                                (p - q).abs() <= tol,
                                "{what} ({x}, {y}): {m0:?} against {m1:?}"
                            );
                        }
                        let (rho, jx, jy) = m1;
                        let eq = collision::equilibrium(rho, jx / rho, jy / rho);
                        let base = a.repr.base::<f64>();
                        for i in 0..Q {
                            let want = eq[i] - base * lattice::W[i];
                            assert!((f[i] - want).abs() <= tol, "{what} ({x}, {y}) f_{i}");
                        }
                        // BGK's non-equilibrium was there to be removed.
                        let old = before.pre_collision(x, y).map(Real::to_f64);
                        assert!(old.iter().zip(&f).any(|(o, n)| (o - n).abs() > 1e-7), "{what}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_parallel_in_place_relaxation_is_the_cell_by_cell_one_bit_for_bit() {
        // Two cells in three of a sliding-lid channel (walls top and bottom, periodic sides), a
        // few thousand so that several threads share them, listed with repeats: the parallel
        // in-place path equals the cell-by-cell one, in f64 and f32, after odd and even steps.
        fn on<T: Real>() {
            let (nx, ny) = (90, 40);
            let mut cells: Vec<(usize, usize)> =
                (0..nx * ny).filter(|k| k % 3 != 1).map(|k| (k % nx, k / nx)).collect();
            cells.extend_from_slice(&cells[..50].to_vec());
            for steps in [3, 4] {
                let mut a = sheared_channel::<T>(nx, ny, Streaming::InPlace, steps);
                let before = a.clone();
                let mut b = a.clone();
                a.relax_to_equilibrium(&cells);
                b.relax_cell_by_cell(&cells[..cells.len() - 50]);
                let what = format!("{} after {steps} steps", T::NAME);
                assert!(a.f.as_slice() == b.f.as_slice(), "{what}");
                // The relaxation did change the populations (BGK's non-equilibrium removed).
                assert!(a.f.as_slice() != before.f.as_slice(), "{what}");
            }
        }
        on::<f64>();
        on::<f32>();
    }
}
