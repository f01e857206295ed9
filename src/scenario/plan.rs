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
}

impl OutputPlan {
    /// Columns and rows of the `/fluid/grid` of an `nx × ny` lattice.
    pub fn grid_shape(&self, nx: usize, ny: usize) -> (usize, usize) {
        let s = self.fields_stride.max(1) as usize;
        (nx.div_ceil(s), ny.div_ceil(s))
    }
}

/// Uncompressed size of a recording [bytes]: per reported frame about 350 bytes of statistics,
/// 460 per disk in `/particles` and 280 per disk in `/scene/particles`; the grids in full.
pub fn recording_bytes(plan: &OutputPlan, nx: usize, ny: usize, steps: u64, disks: u64) -> u64 {
    let frames = steps / plan.every + 1;
    let per_frame = (if plan.stats { 350u64 } else { 0 })
        .saturating_add(if plan.particles { disks.saturating_mul(460) } else { 0 })
        .saturating_add(if plan.scene { disks.saturating_mul(280) } else { 0 });
    let (cols, rows) = plan.grid_shape(nx, ny);
    // Every `fields_every` steps from 0, and the last step when it is not one of those.
    let last = u64::from(!steps.is_multiple_of(plan.fields_every));
    let grids = if plan.fields.is_empty() { 0 } else { steps / plan.fields_every + 1 + last };
    let grid_bytes =
        (cols as u64).saturating_mul(rows as u64).saturating_mul(4 * plan.fields.len() as u64);
    frames.saturating_mul(per_frame).saturating_add(grids.saturating_mul(grid_bytes))
}
