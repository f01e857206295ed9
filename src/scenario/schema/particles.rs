//! Wire types of the disks (`particles`), their coupling to the fluid (`coupling`) and their
//! contacts (`contact`).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A disk, or a generator of many.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema, PartialEq)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ParticleSpec {
    /// One disk.
    Disk {
        /// Centre [m].
        position: [f64; 2],
        /// Radius [m].
        radius: f64,
        /// Density [kg/m³].
        density: f64,
        /// Initial velocity [m/s] (default 0).
        #[serde(default)]
        velocity: [f64; 2],
        /// Initial angular velocity [rad/s], counter-clockwise (default 0).
        #[serde(default)]
        omega: f64,
        /// Held in place (default false).
        #[serde(default)]
        fixed: bool,
    },
    /// A rectangular array of equal disks: centres `origin + (i·pitch_x, j·pitch_y)`.
    Lattice {
        /// Centre of the first disk [m].
        origin: [f64; 2],
        /// Centre-to-centre spacing along x and y [m].
        pitch: [f64; 2],
        /// Disks along x and y.
        count: [u32; 2],
        /// Radius [m].
        radius: f64,
        /// Density [kg/m³].
        density: f64,
        /// Held in place (default true: a fixed bed).
        #[serde(default = "super::default_true")]
        fixed: bool,
    },
    /// `count` disks at random, non-overlapping places in a rectangle (random sequential
    /// addition, largest first), clear of the disks listed before this item; the same seed
    /// gives the same disks on every machine. A fill that cannot place every disk is refused
    /// with the area fraction it reached (equal disks jam near 0.547).
    Fill {
        /// The rectangle the disks lie in [m] (inside the domain on wall sides).
        region: RegionSpec,
        /// Number of disks (≥ 1).
        count: u32,
        /// Radius [m]: one value, `{"uniform": [min, max]}`, or `{"sizes": [[radius,
        /// fraction], …]}` (number fractions, summing to 1; the counts rounded so they add up).
        radius: RadiusSpec,
        /// Density [kg/m³].
        density: f64,
        /// Seed of the random numbers (default 0).
        #[serde(default)]
        seed: u64,
        /// Smallest clearance between two disks [m] (default 0: they may touch).
        #[serde(default)]
        gap: f64,
        /// Held in place (default false).
        #[serde(default)]
        fixed: bool,
    },
}

/// A rectangle [m].
#[derive(Clone, Copy, Debug, Deserialize, Serialize, JsonSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RegionSpec {
    /// Lower-left corner [m].
    pub min: [f64; 2],
    /// Upper-right corner [m].
    pub max: [f64; 2],
}

/// The radii of a fill.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema, PartialEq)]
#[serde(untagged, deny_unknown_fields)]
pub enum RadiusSpec {
    /// Every disk the same [m].
    Fixed(f64),
    /// Uniform between two radii [m].
    Uniform {
        /// `[min, max]` [m].
        uniform: [f64; 2],
    },
    /// Given radii [m] in given number fractions.
    Sizes {
        /// `[radius, fraction]` pairs.
        sizes: Vec<[f64; 2]>,
    },
}

/// Coupling method between disks and fluid.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, JsonSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum CouplingMethodSpec {
    /// Immersed moving boundary (Noble & Torczynski partially saturated cells).
    #[default]
    Imb,
    /// Implicit flexible-forcing immersed boundary (Dash et al. 2014).
    Ibm,
}

/// Weighting of the IMB solid term.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, JsonSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum WeightingSpec {
    /// `B = ε(τ − ½)/((1 − ε) + (τ − ½))`.
    #[default]
    NobleTorczynski,
    /// `B = ε`.
    Linear,
}

/// The IMB solid term `Ω^S` of a covered cell.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, JsonSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum SolidCollisionSpec {
    /// `[f_ī − f_ī^eq(ρ, u)] − [f_i − f_i^eq(ρ, u_s)]` (Noble & Torczynski 1998).
    #[default]
    NobleTorczynski,
    /// The fluid's collision with its equilibrium moved to the solid velocity (Holdych 2003).
    Superposition,
}

/// How IMB treats fixed disks.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, JsonSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum FixedBoundarySpec {
    /// Partially saturated cells, as moving disks (first order in the wall's position).
    #[default]
    PartiallySaturated,
    /// Interpolated bounce-back on the exact circle, linear along the links (Bouzidi et al.
    /// 2001; second order): every disk fixed, and the lattice runs the two-buffer sweep.
    Interpolated,
    /// As `interpolated`, quadratic along the links (Bouzidi et al. 2001, eqs. 6a–6b).
    InterpolatedQuadratic,
}

/// Coupling settings.
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CouplingSpec {
    /// Method (default `imb`).
    #[serde(default)]
    pub method: CouplingMethodSpec,
    /// IMB weighting (default `noble_torczynski`).
    #[serde(default)]
    pub weighting: WeightingSpec,
    /// IMB solid term (default `noble_torczynski`).
    #[serde(default)]
    pub solid_collision: SolidCollisionSpec,
    /// How IMB treats fixed disks (default `partially_saturated`; `interpolated` or
    /// `interpolated_quadratic`: walls of interpolated bounce-back, every disk fixed; the lift
    /// on a fixed cylinder 1.5–2.6 times nearer the reference at a resolution,
    /// `docs/convergence/lift.md`).
    #[serde(default)]
    pub fixed_boundary: FixedBoundarySpec,
    /// IBM markers per disk (default ⌈π D/h⌉, spacing ≈ h).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub markers: Option<usize>,
    /// IBM delta kernel (default `peskin4`).
    #[serde(default)]
    pub kernel: KernelSpec,
    /// IBM slip tolerance, relative to the particle's velocity scale (default 1e-5).
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// IBM iteration limit (default 100).
    #[serde(default = "default_max_iterations")]
    pub max_iterations: u32,
    /// How the fluid inside an IBM particle enters its force (default `grid`).
    #[serde(default)]
    pub internal_mass: InternalMassSpec,
    /// How the IBM iteration corrects the slip (default `cg`; `jacobi`; `none` is the seed
    /// paper's).
    #[serde(default)]
    pub relaxation: RelaxationSpec,
    /// When an IBM particle's velocity answers its markers' force: `implicit`, inside the
    /// forcing solve (light and neutrally buoyant disks stay stable: tested from ρ_s/ρ_f = 0.1;
    /// needs `relaxation = "cg"`), or `explicit`, a step late (the seed paper's; such disks run
    /// away). Default `implicit` with `cg`, `explicit` with `jacobi` and `none`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub particle_update: Option<ParticleUpdateSpec>,
    /// IBM markers placed this many lattice spacings inside the disk's surface, so the diffuse
    /// interface's hydrodynamic radius comes closer to the true one (Breugem 2012 suggests
    /// 0.3 for multi-direct forcing); 0 to 0.5, default 0.3, chosen by measurement
    /// (`docs/convergence.md`: it halves the permeability error of square arrays at every
    /// resolution and keeps the settling disk within 1.4 % of Wan & Turek from D/h = 12.5 on).
    #[serde(default = "default_retraction")]
    pub retraction: f64,
}

/// When an IBM particle's velocity answers its markers' force.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, JsonSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ParticleUpdateSpec {
    /// Inside the forcing solve.
    Implicit,
    /// After it, a step late.
    Explicit,
}

/// Scaling of the IBM corrections.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, JsonSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RelaxationSpec {
    /// Conjugate gradients on the interpolation–spreading system, preconditioned by each
    /// body's own block solved exactly: the same fixed point, a body alone in one sweep.
    #[default]
    Cg,
    /// Conjugate gradients without that preconditioner (for comparison: the same fixed point
    /// in more sweeps).
    PlainCg,
    /// Each marker's correction divided by its row sum of the transfer operator.
    Jacobi,
    /// Unscaled (the seed paper's algorithm; diverges for sparse markers).
    None,
}

impl Default for CouplingSpec {
    fn default() -> Self {
        CouplingSpec {
            method: CouplingMethodSpec::default(),
            weighting: WeightingSpec::default(),
            solid_collision: SolidCollisionSpec::default(),
            fixed_boundary: FixedBoundarySpec::default(),
            markers: None,
            kernel: KernelSpec::default(),
            tolerance: default_tolerance(),
            max_iterations: default_max_iterations(),
            internal_mass: InternalMassSpec::default(),
            relaxation: RelaxationSpec::default(),
            particle_update: None,
            retraction: default_retraction(),
        }
    }
}

fn default_retraction() -> f64 {
    0.3
}
fn default_tolerance() -> f64 {
    1e-5
}
fn default_max_iterations() -> u32 {
    100
}

/// IBM delta kernel.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, JsonSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum KernelSpec {
    /// 2-point hat.
    Hat2,
    /// 3-point Roma.
    Roma3,
    /// 4-point Peskin.
    #[default]
    Peskin4,
    /// 4-point cosine.
    Cosine4,
}

/// Internal-fluid treatment of IBM particles.
#[derive(Clone, Copy, Debug, Default, Deserialize, Serialize, JsonSchema, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum InternalMassSpec {
    /// `∫ u dV` on the grid, weighted by the solid fraction.
    #[default]
    Grid,
    /// `∫ u dV ≈ V_p U_p` (unstable below ρ_s/ρ_f ≈ 1.2).
    Rigid,
}

/// Contact law settings (linear spring–dashpot with Coulomb friction).
#[derive(Clone, Debug, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// Normal stiffness per unit depth [Pa]; by default the heaviest disk hitting a wall at
    /// 0.1 m/s overlaps by 1 % of the smallest diameter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness: Option<f64>,
    /// Restitution coefficient (default 0.5).
    #[serde(default = "default_restitution")]
    pub restitution: f64,
    /// Coulomb friction coefficient (default 0.3).
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// DEM sub-steps per fluid step; by default enough for 50 steps per contact.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub substeps: Option<u32>,
    /// Global damping coefficient α [1/s] (force −α m v; default 0).
    #[serde(default)]
    pub global_damping: f64,
}

impl Default for ContactSpec {
    fn default() -> Self {
        ContactSpec {
            stiffness: None,
            restitution: default_restitution(),
            friction: default_friction(),
            substeps: None,
            global_damping: 0.0,
        }
    }
}

fn default_restitution() -> f64 {
    0.5
}
fn default_friction() -> f64 {
    0.3
}
