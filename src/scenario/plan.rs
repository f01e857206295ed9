//! What a run records, as planned at validation (`output` in the scenario): the channels
//! switched on, their intervals, the fields of `/fluid/grid` and its stride, and the size a
//! recording will take. The recorder ([`crate::output::recorder`]) follows this plan.

use serde::Serialize;

/// A fluid field of the recording (float32 per cell, SI units; scenario key `output.fields`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FieldKind {
    /// `|u|` [m/s].
    Speed,
    /// `u_x` [m/s].
    Ux,
    /// `u_y` [m/s].
    Uy,
    /// Density [kg/m³].
    Density,
    /// `(ρ − ρ₀) c_s²` [Pa].
    Pressure,
    /// `∂u_y/∂x − ∂u_x/∂y` [1/s].
    Vorticity,
    /// Solid area fraction ε ∈ [0, 1].
    SolidFraction,
}

impl FieldKind {
    /// The field's name in `/fluid/grid`.
    pub fn name(self) -> &'static str {
        match self {
            FieldKind::Speed => "speed",
            FieldKind::Ux => "ux",
            FieldKind::Uy => "uy",
            FieldKind::Density => "density",
            FieldKind::Pressure => "pressure",
            FieldKind::Vorticity => "vorticity",
            FieldKind::SolidFraction => "solid_fraction",
        }
    }

    /// The field's SI unit (`1` for a fraction), as the recording's `units` metadata names it.
    pub fn unit(self) -> &'static str {
        match self {
            FieldKind::Speed | FieldKind::Ux | FieldKind::Uy => "m/s",
            FieldKind::Density => "kg/m³",
            FieldKind::Pressure => "Pa",
            FieldKind::Vorticity => "1/s",
            FieldKind::SolidFraction => "1",
        }
    }
}

/// Largest `/fluid/grid` message accepted [bytes] (4 MiB: viewers read chunks of that size).
pub const MAX_FIELD_MESSAGE_BYTES: u64 = 4 << 20;

/// Default largest `/fluid/grid` extent, in cells, when no field is asked for (256 × 256).
pub const DEFAULT_FIELD_CELLS: u64 = 256 * 256;

/// The per-disk fields of `/particles` recorded besides id, fixed and radius (all by default).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct ParticleFields {
    /// `position`.
    pub position: bool,
    /// `velocity`.
    pub velocity: bool,
    /// `angle`.
    pub angle: bool,
    /// `angular_velocity`.
    pub angular_velocity: bool,
    /// `hydro_force`.
    pub hydro_force: bool,
    /// `hydro_torque`.
    pub hydro_torque: bool,
    /// `contact_force`.
    pub contact_force: bool,
    /// `ibm_iterations`, `ibm_residual`, `ibm_converged` (with IBM coupling).
    pub ibm: bool,
}

impl ParticleFields {
    /// Every field.
    pub const ALL: ParticleFields = ParticleFields {
        position: true,
        velocity: true,
        angle: true,
        angular_velocity: true,
        hydro_force: true,
        hydro_torque: true,
        contact_force: true,
        ibm: true,
    };

    /// No field.
    pub const NONE: ParticleFields = ParticleFields {
        position: false,
        velocity: false,
        angle: false,
        angular_velocity: false,
        hydro_force: false,
        hydro_torque: false,
        contact_force: false,
        ibm: false,
    };

    /// How many are recorded.
    pub fn count(self) -> u64 {
        [
            self.position,
            self.velocity,
            self.angle,
            self.angular_velocity,
            self.hydro_force,
            self.hydro_torque,
            self.contact_force,
            self.ibm,
        ]
        .into_iter()
        .map(u64::from)
        .sum()
    }
}

/// What a run records, validated.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OutputPlan {
    /// Steps between `/particles`, `/solver/stats` and `/scene/particles` messages (≥ 1).
    pub every: u64,
    /// `/particles` on.
    pub particles: bool,
    /// `/solver/stats` on.
    pub stats: bool,
    /// `/scene/*` on.
    pub scene: bool,
    /// Force arrows in `/scene/particles`.
    pub force_arrows: bool,
    /// Fields of `/fluid/grid` (empty: no grid).
    pub fields: Vec<FieldKind>,
    /// Steps between `/fluid/grid` messages (a multiple of `every`).
    pub fields_every: u64,
    /// Cell stride of `/fluid/grid` (≥ 1).
    pub fields_stride: u32,
    /// The per-disk fields of `/particles`.
    pub particle_fields: ParticleFields,
    /// The ids of the disks recorded in `/particles` and `/scene/particles`, each once
    /// (`None`: all).
    pub particle_ids: Option<Vec<u32>>,
}

impl OutputPlan {
    /// Columns and rows of the `/fluid/grid` of an `nx × ny` lattice.
    pub fn grid_shape(&self, nx: usize, ny: usize) -> (usize, usize) {
        let s = self.fields_stride.max(1) as usize;
        (nx.div_ceil(s), ny.div_ceil(s))
    }
}

/// Moving disks above which `/scene/particles` draws them all in one entity, each in a few
/// hundred bytes, instead of one entity of outlined loops per disk (100).
pub const SCENE_ONE_ENTITY_ABOVE: usize = 100;

/// Uncompressed size of a recording [bytes]: per reported frame about 350 bytes of statistics,
/// per recorded disk 60 bytes in `/particles` and 50 more a field (410 with the seven of an
/// IMB scene: 379 measured) and in `/scene/particles` 3.2 kB (one entity a disk) or, above
/// [`SCENE_ONE_ENTITY_ABOVE`] disks, 410 bytes (one entity for all); the grids in full.
pub fn recording_bytes(plan: &OutputPlan, nx: usize, ny: usize, steps: u64, disks: u64) -> u64 {
    let frames = steps / plan.every + 1;
    let disks = plan.particle_ids.as_ref().map_or(disks, |ids| ids.len() as u64);
    let per_disk = 60 + 50 * plan.particle_fields.count();
    let per_drawn = if disks > SCENE_ONE_ENTITY_ABOVE as u64 { 410 } else { 3200 };
    let per_frame = (if plan.stats { 350u64 } else { 0 })
        .saturating_add(if plan.particles { disks.saturating_mul(per_disk) } else { 0 })
        .saturating_add(if plan.scene { disks.saturating_mul(per_drawn) } else { 0 });
    let (cols, rows) = plan.grid_shape(nx, ny);
    // Every `fields_every` steps from 0, and the last step when it is not one of those.
    let last = u64::from(!steps.is_multiple_of(plan.fields_every));
    let grids = if plan.fields.is_empty() { 0 } else { steps / plan.fields_every + 1 + last };
    let grid_bytes =
        (cols as u64).saturating_mul(rows as u64).saturating_mul(4 * plan.fields.len() as u64);
    frames.saturating_mul(per_frame).saturating_add(grids.saturating_mul(grid_bytes))
}
