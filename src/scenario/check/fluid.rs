//! The fluid: its properties, collision model and storage float, the peak speed the flow will
//! reach (given or estimated from the walls, inlets, body force and starting state), and the
//! starting state itself.

use serde_json::{Value, json};

use super::domain::{open_along, walls_across};
use crate::lbm::{CollisionModel, MrtRates, Precision};
use crate::scenario::issue::Collector;
use crate::scenario::model::InitialState;
use crate::scenario::schema::{CollisionSpec, FluidSpec, InitialSpec, PrecisionSpec, ScenarioFile};
use crate::units::UnitSystem;

/// Which of the fluid's properties are valid.
#[derive(Clone, Copy)]
pub(super) struct Properties {
    /// The density is positive and finite.
    pub(super) density_ok: bool,
    /// The viscosity is positive and finite.
    pub(super) viscosity_ok: bool,
}

/// Checks the density, the viscosity and the body force.
pub(super) fn properties(c: &mut Collector, fl: &FluidSpec) -> Properties {
    let density_ok = c.positive("/fluid/density", fl.density, "the density");
    let viscosity_ok = c.positive("/fluid/viscosity", fl.viscosity, "the kinematic viscosity");
    c.finite_vec("/fluid/body_force", fl.body_force);
    Properties { density_ok, viscosity_ok }
}

/// The collision model and its parameters (TRT's `Λ`, MRT's rates); parameters of another
/// model are ignored with a warning.
pub(super) fn collision(c: &mut Collector, fl: &FluidSpec) -> CollisionModel {
    let collision = match fl.collision {
        CollisionSpec::Bgk => CollisionModel::Bgk,
        CollisionSpec::Trt => {
            let magic = fl.trt_magic.unwrap_or(3.0 / 16.0);
            if !(magic.is_finite() && magic > 0.0) {
                c.error(
                    "/fluid/trt_magic",
                    "Λ must be positive",
                    json!(magic),
                    "> 0 (3/16 walls, 1/4 stability)",
                );
            }
            CollisionModel::Trt { magic }
        }
        CollisionSpec::Mrt => {
            let r = fl
                .mrt_rates
                .map(|r| MrtRates { s_e: r.s_e, s_eps: r.s_eps, s_q: r.s_q })
                .unwrap_or_default();
            for (name, v) in [("s_e", r.s_e), ("s_eps", r.s_eps), ("s_q", r.s_q)] {
                if !(v.is_finite() && v > 0.0 && v < 2.0) {
                    c.error(
                        &format!("/fluid/mrt_rates/{name}"),
                        "relaxation rate out of range",
                        json!(v),
                        "0 < s < 2",
                    );
                }
            }
            CollisionModel::Mrt(r)
        }
    };
    if fl.trt_magic.is_some() && fl.collision != CollisionSpec::Trt {
        c.warn("/fluid/trt_magic", "ignored: the collision model is not trt", json!(fl.trt_magic));
    }
    if fl.mrt_rates.is_some() && fl.collision != CollisionSpec::Mrt {
        c.warn("/fluid/mrt_rates", "ignored: the collision model is not mrt", Value::Null);
    }
    collision
}

/// The solver's storage float for the wire form's.
pub(super) fn precision(p: PrecisionSpec) -> Precision {
    match p {
        PrecisionSpec::F64 => Precision::F64,
        PrecisionSpec::F32 => Precision::F32,
    }
}

/// What the flow is expected to do.
pub(super) struct Flow {
    /// Peak speed for the Mach and Reynolds estimates [m/s].
    pub(super) peak_velocity: f64,
    /// Whether the peak speed was given (`/fluid/expected_peak_velocity`) or estimated.
    pub(super) given: bool,
    /// The axis of a Poiseuille start (0 = x), when one was asked for and fits.
    pub(super) poiseuille_axis: Option<usize>,
}

/// Checks the starting state and estimates the peak speed: the largest of the walls' and
/// inlets' `boundary_peak`, a uniform start, the Poiseuille peak `g H²/(8ν)` of a body force
/// across walls (or `g T` along a closed direction), and a shear layer's speed; unless given.
pub(super) fn flow(
    c: &mut Collector,
    file: &ScenarioFile,
    props: Properties,
    boundary_peak: f64,
) -> Flow {
    let (fl, d, b) = (&file.fluid, &file.domain, &file.domain.boundaries);
    let mut peak = boundary_peak;
    if let InitialSpec::Uniform { velocity } = fl.initial
        && c.finite_vec("/fluid/initial/velocity", velocity)
    {
        peak = peak.max(velocity[0].hypot(velocity[1]));
    }
    if props.density_ok && props.viscosity_ok {
        for axis in 0..2 {
            let g = fl.body_force[axis] / fl.density;
            if g == 0.0 || !g.is_finite() {
                continue;
            }
            let span = if axis == 0 { d.height } else { d.width };
            if walls_across(b, axis) {
                peak = peak.max(g.abs() * span * span / (8.0 * fl.viscosity));
            } else if !open_along(b, axis) {
                peak = peak.max(g.abs() * file.time.duration.max(0.0));
            }
        }
    }
    if let InitialSpec::ShearLayer { velocity, thickness, perturbation } = fl.initial {
        let ptr = "/fluid/initial";
        if !velocity.is_finite() {
            c.error(
                &format!("{ptr}/velocity"),
                "the shear-layer speed must be finite",
                json!(velocity),
                "a finite speed in m/s",
            );
        } else {
            peak = peak.max(velocity.abs() * (1.0 + perturbation * perturbation).sqrt());
        }
        if !(thickness > 0.0 && thickness <= 0.5) {
            c.error(
                &format!("{ptr}/thickness"),
                "the shear-layer thickness is a fraction of the height",
                json!(thickness),
                "0 < thickness ≤ 0.5",
            );
        }
        if !(0.0..=1.0).contains(&perturbation) {
            c.error(
                &format!("{ptr}/perturbation"),
                "the perturbation is a fraction of the speed",
                json!(perturbation),
                "0 to 1",
            );
        }
        let all_periodic = [&b.left, &b.right, &b.bottom, &b.top]
            .iter()
            .all(|s| matches!(s, crate::scenario::schema::BoundarySpec::Periodic {}));
        if !all_periodic {
            c.error(
                ptr,
                "a shear layer needs periodic sides all round",
                json!("shear_layer"),
                "every side periodic",
            );
        }
    }
    let given = fl.expected_peak_velocity;
    if let Some(v) = given {
        c.positive("/fluid/expected_peak_velocity", v, "the expected peak velocity");
    }
    let peak_velocity = given.unwrap_or(peak);

    let mut poiseuille_axis = None;
    if fl.initial == (InitialSpec::Poiseuille {}) {
        let axis = if fl.body_force[0] != 0.0 && fl.body_force[1] == 0.0 {
            Some(0)
        } else if fl.body_force[1] != 0.0 && fl.body_force[0] == 0.0 {
            Some(1)
        } else {
            None
        };
        match axis {
            Some(a) if walls_across(b, a) && !open_along(b, a) => poiseuille_axis = Some(a),
            _ => c.error(
                "/fluid/initial",
                "a Poiseuille start needs a body force along one axis, walls across it and periodic sides along it",
                json!("poiseuille"),
                "body_force along x with walls at bottom and top and periodic left/right (or the transpose)",
            ),
        }
    }
    Flow { peak_velocity, given: given.is_some(), poiseuille_axis }
}

/// The starting state in lattice units on an `nx × ny` lattice, with the lattice body force
/// `accel` and viscosity `nu_l`.
pub(super) fn initial_state(
    fl: &FluidSpec,
    flow: &Flow,
    units: &UnitSystem,
    accel: [f64; 2],
    nu_l: f64,
    (nx, ny): (usize, usize),
) -> InitialState {
    let vel = |v: [f64; 2]| [units.velocity_to_lattice(v[0]), units.velocity_to_lattice(v[1])];
    match (&fl.initial, flow.poiseuille_axis) {
        (InitialSpec::Uniform { velocity }, _) => InitialState::Uniform(vel(*velocity)),
        (InitialSpec::Poiseuille {}, Some(axis)) => InitialState::Poiseuille {
            axis,
            accel: accel[axis],
            nu: nu_l,
            width: if axis == 0 { ny } else { nx },
        },
        (InitialSpec::ShearLayer { velocity, thickness, perturbation }, _) => {
            InitialState::ShearLayer {
                speed: units.velocity_to_lattice(*velocity),
                thickness: *thickness,
                perturbation: *perturbation,
                nx,
                ny,
            }
        }
        _ => InitialState::Rest,
    }
}
