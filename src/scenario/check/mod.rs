//! Validation: wire types → the typed, lattice-unit [`Validated`] model. Each concern has its
//! file; [`validate`] calls them in order and gathers every issue they find, each with its
//! JSON pointer, the offending value and the allowed range.
//!
//! 1. [`domain`]: the spacing, the extent in whole cells, the side conditions;
//! 2. [`fluid`]: density, viscosity, body force;
//! 3. [`time`]: `dt` or `τ`, and the steps of the duration;
//! 4. [`fluid`]: the collision model; [`domain`]: the sides; [`fluid`]: the peak speed and the
//!    starting state;
//! 5. [`limits`]: the monitor and the checkpoints;
//! 6. [`output`]: the recording;
//! 7. [`particles`] (with [`coupling`]): the disks, their coupling and contacts;
//! 8. [`limits`]: the Mach number and the memory, once the lattice is known.

mod coupling;
mod domain;
mod fluid;
mod limits;
mod output;
mod particles;
mod time;

use serde_json::json;

use super::issue::{Collector, Issue};
use super::model::{Derived, Validated, ValidationLimits};
use super::schema::{ScenarioFile, VERSION};
use crate::lbm::FluidParams;
use crate::units::{UnitSystem, cell_reynolds};

/// Longest scenario `name` [characters] (200).
pub const MAX_NAME_CHARS: usize = 200;
/// Longest scenario `description` [characters] (4000).
pub const MAX_DESCRIPTION_CHARS: usize = 4000;

/// Validates a parsed scenario. Returns the typed scenario (with its warnings), or every issue
/// found (errors and warnings) when at least one is an error.
pub fn validate(file: ScenarioFile, limits: &ValidationLimits) -> Result<Validated, Vec<Issue>> {
    let mut c = Collector::default();
    if file.version != VERSION {
        c.error("/version", "unsupported scenario version", json!(file.version), "1");
    }
    for (pointer, text, max) in [
        ("/name", &file.name, MAX_NAME_CHARS),
        ("/description", &file.description, MAX_DESCRIPTION_CHARS),
    ] {
        if let Some(t) = text
            && t.chars().count() > max
        {
            c.error(
                pointer,
                "too long",
                json!(format!("{} characters", t.chars().count())),
                &format!("at most {max} characters"),
            );
        }
    }
    let lattice = domain::lattice(&mut c, &file.domain);
    let props = fluid::properties(&mut c, &file.fluid);
    let timing = time::check(&mut c, &file, lattice.spacing_ok && props.viscosity_ok, limits);
    let collision = fluid::collision(&mut c, &file.fluid);
    let boundary_peak = domain::boundaries(&mut c, &file.domain.boundaries);
    let flow = fluid::flow(&mut c, &file, props, boundary_peak);
    let monitor = limits::monitor(&mut c, &file.monitor);
    let checkpoint = limits::checkpoint(&mut c, &file.checkpoint);
    let output = output::plan(
        &mut c,
        &file.output,
        lattice.nx.zip(lattice.ny),
        timing.steps,
        particles::disk_count(&file.particles),
        limits.max_recording_bytes,
    );
    let particles = particles::check(&mut c, &file, lattice.spacing_ok, limits);
    let precision = fluid::precision(file.fluid.precision);

    // Mach, Reynolds and memory: only once the lattice is known.
    let (Some(nx), Some(ny), Some(step), true) =
        (lattice.nx, lattice.ny, timing.step, props.density_ok)
    else {
        return Err(c.issues);
    };
    let (fl, d) = (&file.fluid, &file.domain);
    let units = UnitSystem { h: d.spacing, dt: step.dt, rho0: fl.density };
    let source = limits::MachSource {
        given: flow.given,
        step_pointer: step.pointer,
        step_value: if step.pointer == "/time/dt" { step.dt } else { step.tau.get() },
    };
    let mach = limits::mach(&mut c, &units, flow.peak_velocity, file.monitor.mach_max, &source);
    let lattice_bytes =
        limits::memory(&mut c, &file, precision, (nx, ny), limits.max_lattice_bytes);
    if c.has_errors() {
        return Err(c.issues);
    }
    let nu_l = units.viscosity_to_lattice(fl.viscosity);
    let accel = [
        units.force_density_to_lattice(fl.body_force[0]),
        units.force_density_to_lattice(fl.body_force[1]),
    ];
    let peak = flow.peak_velocity;
    let derived = Derived {
        nx,
        ny,
        h: d.spacing,
        dt: step.dt,
        tau: step.tau.get(),
        nu_lattice: nu_l,
        peak_velocity: peak,
        peak_velocity_given: flow.given,
        mach_max: mach,
        cell_reynolds: cell_reynolds(peak, d.spacing, fl.viscosity),
        domain_reynolds: peak * d.width.min(d.height) / fl.viscosity,
        steps: timing.steps,
        collision: collision.name().into(),
        precision: precision.name().into(),
        body_force_lattice: accel,
        lattice_bytes,
    };
    let initial = fluid::initial_state(fl, &flow, &units, accel, nu_l, (nx, ny));
    let fluid = FluidParams {
        nx,
        ny,
        tau: step.tau.get(),
        collision,
        boundaries: domain::to_lattice(&d.boundaries, &units, nx, ny),
        body_force: accel,
    };
    Ok(Validated {
        precision,
        observe_every: output.every,
        output,
        file,
        units,
        fluid,
        initial,
        monitor,
        checkpoint,
        derived,
        warnings: c.issues,
        particles,
    })
}
