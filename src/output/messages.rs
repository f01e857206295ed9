//! The JSON messages of the recording's own channels (`/particles`, `/solver/stats`) and their
//! JSON Schemas (`slurry.Particles`, `slurry.SolverStats`), which state each field's unit.

use schemars::JsonSchema;
use serde::Serialize;
use serde_json::Value;

/// A time as the viewers read it: seconds and nanoseconds since the start of the simulation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, JsonSchema)]
pub struct Time {
    /// Whole seconds of simulated time [s].
    pub sec: u32,
    /// Nanoseconds beyond `sec` [ns].
    pub nsec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after t = 0.
    pub fn from_nanos(ns: u64) -> Self {
        Time { sec: (ns / 1_000_000_000) as u32, nsec: (ns % 1_000_000_000) as u32 }
    }
}

/// A 2-vector `{x, y}`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, JsonSchema)]
pub struct Xy {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
}

impl From<crate::math::Vec2> for Xy {
    fn from(v: crate::math::Vec2) -> Self {
        Xy { x: v.x, y: v.y }
    }
}

/// `/particles`: every disk after a step (SI units, per unit depth for forces).
#[derive(Clone, Debug, Serialize, JsonSchema)]
#[schemars(title = "slurry.Particles")]
pub struct ParticlesMsg {
    /// Simulated time of the step (equals the message's log time).
    pub timestamp: Time,
    /// Fluid steps completed.
    pub step: u64,
    /// Simulated time [s].
    pub sim_time_s: f64,
    /// The disks, in id order.
    pub particles: Vec<ParticleMsg>,
}

/// One disk in `/particles`.
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct ParticleMsg {
    /// Particle id (its index in the scenario's list, generators expanded).
    pub id: u32,
    /// Held in place.
    pub fixed: bool,
    /// Radius [m].
    pub radius: f64,
    /// Centre [m] (unless `output.particle_fields` leaves it out, as each field below).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position: Option<Xy>,
    /// Velocity [m/s].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Xy>,
    /// Rotation angle, counter-clockwise [rad].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub angle: Option<f64>,
    /// Angular velocity, counter-clockwise [rad/s].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub angular_velocity: Option<f64>,
    /// Hydrodynamic force [N/m] (per unit depth).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hydro_force: Option<Xy>,
    /// Hydrodynamic torque about the centre [N·m/m].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hydro_torque: Option<f64>,
    /// Contact force from walls and other disks at the last DEM sub-step [N/m].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub contact_force: Option<Xy>,
    /// IBM forcing iterations used this step (IBM coupling only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ibm_iterations: Option<u32>,
    /// Largest marker slip after the last iteration, lattice velocity (IBM coupling only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ibm_residual: Option<f64>,
    /// Whether the slip reached the tolerance (IBM coupling only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ibm_converged: Option<bool>,
}

/// Mean wall time per step of each stage since the previous `/solver/stats` message [ms].
#[derive(Clone, Debug, Default, Serialize, JsonSchema)]
pub struct StageMs {
    /// Particle geometry mapped onto the lattice, and the IBM forcing iteration [ms].
    pub map_solids: f64,
    /// Fused stream–collide sweep [ms].
    pub fluid: f64,
    /// Hydrodynamic force and torque per particle [ms].
    pub hydro_forces: f64,
    /// DEM sub-steps [ms].
    pub dem: f64,
    /// Divergence monitor and field statistics [ms].
    pub monitor: f64,
    /// Recording and progress [ms].
    pub observe: f64,
}

/// `/solver/stats`: the solver's health and cost after a step.
#[derive(Clone, Debug, Serialize, JsonSchema)]
#[schemars(title = "slurry.SolverStats")]
pub struct SolverStatsMsg {
    /// Simulated time of the step (equals the message's log time).
    pub timestamp: Time,
    /// Fluid steps completed.
    pub step: u64,
    /// Simulated time [s].
    pub sim_time_s: f64,
    /// Time step [s].
    pub dt_s: f64,
    /// Wall time since the run started [s].
    pub wall_time_s: f64,
    /// Mean wall time of one step since the previous message [ms].
    pub step_wall_time_ms: f64,
    /// Million lattice-cell updates per second since the previous message.
    pub mlups: f64,
    /// Mean wall time per step and stage since the previous message.
    pub stage_ms: StageMs,
    /// Largest Mach number `|u|/c_s` (on steps the monitor scans the lattice).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_mach: Option<f64>,
    /// Largest fluid speed [m/s] (monitor steps).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_velocity: Option<f64>,
    /// Total fluid mass per unit depth [kg/m] (monitor steps).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass: Option<f64>,
    /// Relative mass change since the start, `(M − M₀)/M₀` (monitor steps).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass_drift: Option<f64>,
    /// Fluid kinetic energy per unit depth [J/m] (monitor steps).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kinetic_energy: Option<f64>,
    /// Smallest and largest density relative to the reference, ρ/ρ₀ (monitor steps).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub density_range: Option<[f64; 2]>,
    /// IBM forcing iterations this step, summed over the disks (IBM coupling only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ibm_iterations: Option<u32>,
    /// Most IBM iterations any disk needed this step (IBM coupling only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ibm_iterations_max: Option<u32>,
    /// Largest final marker slip this step, lattice velocity (IBM coupling only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ibm_residual: Option<f64>,
    /// Disks whose IBM iteration stopped at the limit this step (IBM coupling only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ibm_unconverged: Option<u32>,
}

/// The JSON Schema of a message type, named by its `title` (`slurry.…`), as MCAP schema data.
///
/// Written in the subset the viewers' JSON-schema readers accept: subschemas inline (no
/// `$ref`), and each `type` a single name. Optional fields are left out of a message rather
/// than sent as `null`, so dropping `null` from their types loses nothing.
pub fn schema_of<T: JsonSchema>() -> Value {
    let settings = schemars::generate::SchemaSettings::draft2020_12().with(|s| {
        s.inline_subschemas = true;
    });
    let schema = settings.into_generator().into_root_schema_for::<T>();
    let mut v = serde_json::to_value(schema).unwrap_or(Value::Null);
    single_types(&mut v);
    v
}

/// The unit of every field of a message schema whose description states one in brackets
/// (`Velocity [m/s].`), by its path in the viewers' message-path syntax (`particles[:].velocity`
/// for a field of an array's items; a vector's unit is that of its components).
pub fn units_of(schema: &Value) -> Vec<(String, String)> {
    fn unit_in(description: &str) -> Option<&str> {
        let open = description.rfind('[')?;
        let close = open + description[open..].find(']')?;
        let unit = description[open + 1..close].trim();
        (!unit.is_empty()).then_some(unit)
    }
    fn walk(v: &Value, path: &str, out: &mut Vec<(String, String)>) {
        if let Some(props) = v["properties"].as_object() {
            for (name, p) in props {
                let here = if path.is_empty() { name.clone() } else { format!("{path}.{name}") };
                if let Some(unit) = p["description"].as_str().and_then(unit_in) {
                    out.push((here.clone(), unit.to_string()));
                }
                walk(p, &here, out);
            }
        }
        if v["type"] == "array" {
            walk(&v["items"], &format!("{path}[:]"), out);
        }
    }
    let mut out = Vec::new();
    walk(schema, "", &mut out);
    out
}

/// Replaces `"type": [T, "null"]` by `"type": T`, everywhere in `v`.
fn single_types(v: &mut Value) {
    match v {
        Value::Object(map) => {
            if let Some(Value::Array(types)) = map.get("type") {
                let rest: Vec<Value> =
                    types.iter().filter(|t| t.as_str() != Some("null")).cloned().collect();
                if rest.len() == 1 {
                    map.insert("type".into(), rest[0].clone());
                }
            }
            map.values_mut().for_each(single_types);
        }
        Value::Array(items) => items.iter_mut().for_each(single_types),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_unit_a_schema_states_is_found_by_its_path() {
        let units: std::collections::BTreeMap<String, String> =
            units_of(&schema_of::<ParticlesMsg>()).into_iter().collect();
        assert_eq!(units["particles[:].position"], "m");
        assert_eq!(units["particles[:].velocity"], "m/s");
        assert_eq!(units["particles[:].hydro_force"], "N/m");
        assert_eq!(units["particles[:].hydro_torque"], "N·m/m");
        assert_eq!(units["particles[:].angular_velocity"], "rad/s");
        assert_eq!(units["sim_time_s"], "s");
        // A field whose description names no unit has none (a count, a flag, a ratio).
        for bare in ["step", "particles[:].id", "particles[:].ibm_iterations", "particles[:].fixed"]
        {
            assert!(!units.contains_key(bare), "{bare}");
        }
        let stats: std::collections::BTreeMap<String, String> =
            units_of(&schema_of::<SolverStatsMsg>()).into_iter().collect();
        assert_eq!(stats["stage_ms.fluid"], "ms");
        assert_eq!(stats["max_velocity"], "m/s");
        assert_eq!(stats["kinetic_energy"], "J/m");
        assert!(!stats.contains_key("mass_drift") && !stats.contains_key("max_mach"));
    }

    #[test]
    fn schemas_carry_the_slurry_names_and_units() {
        let p = schema_of::<ParticlesMsg>();
        assert_eq!(p["title"], "slurry.Particles");
        let s = schema_of::<SolverStatsMsg>();
        assert_eq!(s["title"], "slurry.SolverStats");
        let text = serde_json::to_string(&s).expect("json");
        assert!(text.contains("[m/s]") && text.contains("[ms]"), "{text}");
        // The subset viewers read: no references, one type name per schema.
        for v in [&p, &s] {
            let t = serde_json::to_string(v).expect("json");
            assert!(!t.contains("$ref") && !t.contains("\"null\""), "{t}");
        }
        assert_eq!(
            p["properties"]["particles"]["items"]["properties"]["velocity"]["type"],
            "object"
        );
        assert_eq!(s["properties"]["max_mach"]["type"], "number");
    }

    #[test]
    fn time_splits_nanoseconds() {
        assert_eq!(Time::from_nanos(1_600_000_001), Time { sec: 1, nsec: 600_000_001 });
    }
}
