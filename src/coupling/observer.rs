//! The [`Observer`] through which a run reports each step, and can stop or fail it (the
//! continue / stop / error semantics of ripgrep's `Sink`).

use crate::coupling::stage::StageTimings;
use crate::lbm::{FieldStats, Fluid};
use crate::state::State;
use crate::units::UnitSystem;

/// What the observer wants the run to do next.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Control {
    /// Keep going.
    Continue,
    /// Stop cleanly after this step (cancellation); the run ends with status `stopped`.
    Stop,
}

/// A read-only view of the simulation after a step.
pub struct Frame<'a> {
    /// Steps completed.
    pub step: u64,
    /// Simulated time [s].
    pub sim_time: f64,
    /// Time step [s].
    pub dt: f64,
    /// Unit scales.
    pub units: &'a UnitSystem,
    /// The fluid, for observers that read fields.
    pub fluid: &'a Fluid,
    /// The particles and their hydrodynamic forces, when the scene has any.
    pub particles: Option<&'a crate::coupling::ParticlePhase>,
    /// Field statistics, present on monitor steps.
    pub stats: Option<&'a FieldStats>,
    /// The fluid's mass at step 0 (lattice units; the reference of the mass drift).
    pub initial_mass: f64,
    /// Accumulated wall time per stage so far.
    pub timings: &'a StageTimings,
}

/// Receives frames from a run.
pub trait Observer {
    /// The observer's own failure (e.g. an I/O error in a recorder).
    type Error: std::error::Error + Send + Sync + 'static;

    /// Called with the initial state (step 0, on a fresh run), after every `every`-th step,
    /// after every monitor step (with [`Frame::stats`]) and after the last one.
    fn observe(&mut self, frame: &Frame<'_>) -> Result<Control, Self::Error>;

    /// Whether the observer wants the run's state after step `step` (a checkpoint), asked
    /// after every step, once its frame (if any) was observed. Default: never.
    fn wants_state(&mut self, _step: u64) -> bool {
        false
    }

    /// The run's state after step `step`, when [`Observer::wants_state`] asked for it
    /// ([`crate::coupling::Simulation::save_state`]), and the wall time the copy took [s];
    /// the default drops it.
    fn state(&mut self, _step: u64, _state: State, _copy_s: f64) -> Result<Control, Self::Error> {
        Ok(Control::Continue)
    }
}

/// An observer that watches nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct NullObserver;

impl Observer for NullObserver {
    type Error = std::convert::Infallible;
    fn observe(&mut self, _frame: &Frame<'_>) -> Result<Control, Self::Error> {
        Ok(Control::Continue)
    }
}

/// Adapts a closure into an observer.
pub struct FnObserver<F>(pub F);

impl<F, E> Observer for FnObserver<F>
where
    F: FnMut(&Frame<'_>) -> Result<Control, E>,
    E: std::error::Error + Send + Sync + 'static,
{
    type Error = E;
    fn observe(&mut self, frame: &Frame<'_>) -> Result<Control, E> {
        (self.0)(frame)
    }
}

/// An observer's failure, as a run ends with it ([`crate::coupling::RunStatus::Failed`]): the
/// observer's own error, kept whole so that a caller can downcast it (to a recording's I/O
/// error, say). Displays as `observer failed: <error>`; two failures are equal when they read
/// the same.
#[derive(Clone, Debug)]
pub struct ObserverFailure(std::sync::Arc<dyn std::error::Error + Send + Sync + 'static>);

impl ObserverFailure {
    /// Wraps an observer's error.
    pub fn new(e: impl std::error::Error + Send + Sync + 'static) -> Self {
        ObserverFailure(std::sync::Arc::new(e))
    }

    /// The observer's error.
    pub fn error(&self) -> &(dyn std::error::Error + Send + Sync + 'static) {
        &*self.0
    }
}

impl std::fmt::Display for ObserverFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "observer failed: {}", self.0)
    }
}

impl PartialEq for ObserverFailure {
    fn eq(&self, other: &Self) -> bool {
        self.to_string() == other.to_string()
    }
}
