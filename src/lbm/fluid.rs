//! [`Fluid`]: a lattice in the storage precision a scenario chose, behind one interface.
//!
//! The kernels are generic over the storage float; the coupling, the observers and the
//! recorder are not, and read the fluid only through `f64` values. `Fluid` is the closed set of
//! monomorphised solvers with the methods they use: a step or a field dispatches once, a
//! per-cell read-out once per cell (a predictable branch beside the nine loads it makes).

use crate::lbm::{
    FieldStats, FluidParams, LbmError, LbmSolver, MonitorLimits, Representation, Solids, Streaming,
    Violation,
};

/// The storage float of the populations (scenario key `fluid.precision`, default `f64`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Precision {
    /// 64-bit IEEE floats, raw populations.
    #[default]
    F64,
    /// 32-bit IEEE floats in the shifted form ([`Representation::Shifted`]): half the memory
    /// and memory traffic of the populations; collisions, boundary rules and the partially
    /// saturated update in 32-bit arithmetic, the read-outs (density, velocity) in 64-bit from
    /// the widened populations.
    F32,
}

impl Precision {
    /// The name as users select it (`f64`, `f32`).
    pub fn name(self) -> &'static str {
        match self {
            Precision::F64 => "f64",
            Precision::F32 => "f32",
        }
    }

    /// Bytes per stored population.
    pub fn bytes(self) -> usize {
        match self {
            Precision::F64 => 8,
            Precision::F32 => 4,
        }
    }
}

/// A D2Q9 solver in one of the [`Precision`]s.
#[derive(Clone, Debug)]
pub enum Fluid {
    /// 64-bit storage.
    F64(LbmSolver<f64>),
    /// 32-bit storage.
    F32(LbmSolver<f32>),
}

macro_rules! each {
    ($self:expr, $s:ident => $e:expr) => {
        match $self {
            Fluid::F64($s) => $e,
            Fluid::F32($s) => $e,
        }
    };
}

impl Fluid {
    /// A solver as [`LbmSolver::new`] in `precision` (and its default representation).
    pub fn new(
        params: FluidParams,
        precision: Precision,
        initial: impl Fn(usize, usize) -> (f64, f64, f64),
    ) -> Result<Self, LbmError> {
        Ok(match precision {
            Precision::F64 => Fluid::F64(LbmSolver::new(params, initial)?),
            Precision::F32 => Fluid::F32(LbmSolver::new(params, initial)?),
        })
    }

    /// A solver as [`LbmSolver::with_streaming`] in `precision` (walls by interpolated
    /// bounce-back need [`Streaming::Pull`]).
    pub fn with_streaming(
        params: FluidParams,
        precision: Precision,
        streaming: Streaming,
        initial: impl Fn(usize, usize) -> (f64, f64, f64),
    ) -> Result<Self, LbmError> {
        Ok(match precision {
            Precision::F64 => Fluid::F64(LbmSolver::with_streaming(params, streaming, initial)?),
            Precision::F32 => Fluid::F32(LbmSolver::with_streaming(params, streaming, initial)?),
        })
    }

    /// The storage precision.
    pub fn precision(&self) -> Precision {
        match self {
            Fluid::F64(_) => Precision::F64,
            Fluid::F32(_) => Precision::F32,
        }
    }

    /// How the populations are stored.
    pub fn representation(&self) -> Representation {
        each!(self, s => s.representation())
    }

    /// The parameters the solver was built with.
    pub fn params(&self) -> &FluidParams {
        each!(self, s => s.params())
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        each!(self, s => s.steps())
    }

    /// The streaming pattern in use.
    pub fn streaming(&self) -> Streaming {
        each!(self, s => s.streaming())
    }

    /// Memory held by the lattice [bytes].
    pub fn memory_bytes(&self) -> usize {
        each!(self, s => s.memory_bytes())
    }

    /// [`LbmSolver::visit_state`].
    pub fn visit_state(&mut self, v: &mut dyn crate::state::Visit) {
        each!(self, s => s.visit_state(v))
    }

    /// [`LbmSolver::step`].
    pub fn step(&mut self) {
        each!(self, s => s.step())
    }

    /// [`LbmSolver::step_solids`].
    pub fn step_solids(&mut self, solids: Solids<'_>, exchange: Option<&mut Vec<[f64; 2]>>) {
        each!(self, s => s.step_solids(solids, exchange))
    }

    /// [`LbmSolver::set_solid_collision`].
    pub fn set_solid_collision(&mut self, op: crate::lbm::SolidCollision) {
        each!(self, s => s.set_solid_collision(op))
    }

    /// [`LbmSolver::set_walls`].
    pub fn set_walls(
        &mut self,
        links: &[crate::lbm::WallLink],
        body: &[(usize, usize)],
        order: crate::lbm::WallInterpolation,
    ) -> Result<(), LbmError> {
        each!(self, s => s.set_walls(links, body, order))
    }

    /// [`LbmSolver::wall_exchange`].
    pub fn wall_exchange(&self, out: &mut Vec<[f64; 2]>) {
        each!(self, s => s.wall_exchange(out))
    }

    /// [`LbmSolver::streamed_moments`].
    pub fn streamed_moments(&self, x: usize, y: usize) -> (f64, f64, f64) {
        each!(self, s => s.streamed_moments(x, y))
    }

    /// [`LbmSolver::macroscopic`].
    pub fn macroscopic(&self, x: usize, y: usize) -> (f64, f64, f64) {
        each!(self, s => s.macroscopic(x, y))
    }

    /// [`LbmSolver::relax_to_equilibrium`].
    pub fn relax_to_equilibrium(&mut self, cells: &[(usize, usize)]) {
        each!(self, s => s.relax_to_equilibrium(cells))
    }

    /// The coupling force density on cell `(x, y)` (lattice units, 0 without a field).
    pub fn field_force(&self, x: usize, y: usize) -> (f64, f64) {
        each!(self, s => s.force_field().map_or((0.0, 0.0), |f| f.get(x, y)))
    }

    /// Sets the coupling force on each cell of `clear` to zero, then adds each `(cell, force)`
    /// of `add` (creating the field on first use; lattice units): a coupling's forcing of one
    /// step replacing its last.
    pub fn replace_field_forces(
        &mut self,
        clear: &[(usize, usize)],
        add: &[((usize, usize), [f64; 2])],
    ) {
        each!(self, s => {
            let ff = s.force_field_mut();
            for &(x, y) in clear {
                ff.zero(x, y);
            }
            for &((x, y), [fx, fy]) in add {
                ff.add(x, y, fx, fy);
            }
        })
    }

    /// [`LbmSolver::scan`].
    pub fn scan(&self, limits: &MonitorLimits) -> (FieldStats, Option<Violation>) {
        each!(self, s => s.scan(limits))
    }

    /// [`LbmSolver::check`].
    pub fn check(&self, limits: &MonitorLimits) -> Result<FieldStats, LbmError> {
        each!(self, s => s.check(limits))
    }

    /// [`LbmSolver::velocity_field`].
    pub fn velocity_field(&self) -> Vec<[f64; 2]> {
        each!(self, s => s.velocity_field())
    }
}

impl From<LbmSolver<f64>> for Fluid {
    fn from(s: LbmSolver<f64>) -> Self {
        Fluid::F64(s)
    }
}

impl From<LbmSolver<f32>> for Fluid {
    fn from(s: LbmSolver<f32>) -> Self {
        Fluid::F32(s)
    }
}
