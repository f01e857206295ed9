//! The time step: `dt` or `τ` (exactly one), the relaxation time it gives (checked once, as a
//! [`Tau`]), and the number of steps the duration takes.

use serde_json::{Value, json};

use crate::lbm::Tau;
use crate::scenario::issue::Collector;
use crate::scenario::model::ValidationLimits;
use crate::scenario::schema::ScenarioFile;
use crate::units::UnitSystem;

/// A valid time step and the relaxation time it gives.
#[derive(Clone, Copy, Debug)]
pub(super) struct TimeStep {
    /// Time step [s].
    pub(super) dt: f64,
    /// Relaxation time.
    pub(super) tau: Tau,
    /// The key the user gave (`/time/dt` or `/time/tau`), where issues about τ point.
    pub(super) pointer: &'static str,
}

/// The time step, when it could be checked, and the steps of the run (0 when they could not
/// be counted).
pub(super) struct Timing {
    pub(super) step: Option<TimeStep>,
    pub(super) steps: u64,
}

/// Checks `/time`; `scales_ok`: whether the spacing and the viscosity are valid (τ needs
/// both).
pub(super) fn check(
    c: &mut Collector,
    file: &ScenarioFile,
    scales_ok: bool,
    limits: &ValidationLimits,
) -> Timing {
    let (t, h, nu) = (&file.time, file.domain.spacing, file.fluid.viscosity);
    let mut step = None;
    match (t.dt, t.tau) {
        (Some(_), Some(_)) => c.error(
            "/time",
            "give either dt or tau, not both",
            json!({"dt": t.dt, "tau": t.tau}),
            "exactly one of /time/dt, /time/tau",
        ),
        (None, None) => {
            c.error("/time", "give dt or tau", Value::Null, "exactly one of /time/dt, /time/tau")
        }
        (Some(dt), None) => {
            if c.positive("/time/dt", dt, "the time step") && scales_ok {
                let tau = UnitSystem::tau_from_dt(h, nu, dt);
                match Tau::new(tau) {
                    Some(tau) => step = Some(TimeStep { dt, tau, pointer: "/time/dt" }),
                    None => c.error(
                        "/time/dt",
                        "the resulting τ must exceed 1/2",
                        json!(tau),
                        "τ > 0.5",
                    ),
                }
            }
        }
        (None, Some(tau)) => match Tau::new(tau).filter(|_| tau.is_finite()) {
            None => c.error(
                "/time/tau",
                "τ must exceed 1/2 (ν = (τ − ½)/3 in lattice units)",
                json!(tau),
                "> 0.5",
            ),
            Some(valid) => {
                if scales_ok {
                    let dt = UnitSystem::dt_from_tau(h, nu, tau);
                    step = Some(TimeStep { dt, tau: valid, pointer: "/time/tau" });
                }
            }
        },
    }
    if let Some(TimeStep { tau, pointer, .. }) = step {
        let v = tau.get();
        if tau.is_near_half() {
            c.warn(
                pointer,
                format!(
                    "τ = {v} is close to 1/2: BGK is marginally stable here, prefer TRT or MRT"
                ),
                json!(v),
            );
        } else if tau.is_large() {
            c.warn(
                pointer,
                format!(
                    "τ = {v} is large: wall positions and time accuracy degrade (aim at τ ≤ 1.5)"
                ),
                json!(v),
            );
        }
    }
    let duration_ok = c.positive("/time/duration", t.duration, "the duration");
    let mut steps = 0;
    if let (Some(TimeStep { dt, .. }), true) = (step, duration_ok) {
        let s = (t.duration / dt).round();
        if s < 1.0 {
            c.error(
                "/time/duration",
                "shorter than one time step",
                json!(t.duration),
                &format!("≥ Δt = {dt:e} s"),
            );
        } else if s > limits.max_steps as f64 {
            c.error(
                "/time/duration",
                format!("needs {s:.0} steps"),
                json!(t.duration),
                &format!("≤ {} steps ({:e} s)", limits.max_steps, limits.max_steps as f64 * dt),
            );
        } else {
            steps = s as u64;
        }
    }
    Timing { step, steps }
}
