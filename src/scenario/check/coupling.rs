//! The coupling of the disks to the fluid: the IBM settings (tolerance, iterations, markers,
//! retraction) and, per disk, the marker spacing its ring gets and the internal-fluid
//! treatment's stability at its density ratio; IMB's weighting.

use serde_json::json;

use crate::coupling::{Coupling, FixedBoundary, IbmConfig, InternalMass, ParticleUpdate};
use crate::dem::Disk;
use crate::ibm::{DeltaKernel, ForcingConfig, Relaxation};
use crate::imb::Weighting;
use crate::lbm::{SolidCollision, WallInterpolation};
use crate::scenario::issue::Collector;
use crate::scenario::schema::{
    CouplingMethodSpec, CouplingSpec, FixedBoundarySpec, InternalMassSpec, KernelSpec,
    ParticleUpdateSpec, RelaxationSpec, SolidCollisionSpec, WeightingSpec,
};

/// IBM settings before the markers of each disk are counted.
pub(super) struct IbmSettings {
    /// Markers per disk, if the scenario fixes them.
    markers: Option<usize>,
    forcing: ForcingConfig,
    internal: InternalMass,
    update: ParticleUpdate,
    /// Lattice spacings inside the surface (0 to ½).
    retraction: f64,
}

/// Checks the IBM settings, when the coupling is IBM (`None` for IMB).
pub(super) fn ibm_settings(c: &mut Collector, cp: &CouplingSpec) -> Option<IbmSettings> {
    if cp.method != CouplingMethodSpec::Ibm {
        return None;
    }
    if !(cp.tolerance.is_finite() && cp.tolerance > 0.0) {
        c.error(
            "/coupling/tolerance",
            "must be positive",
            json!(cp.tolerance),
            "> 0 (lattice velocity)",
        );
    }
    if cp.max_iterations == 0 {
        c.error("/coupling/max_iterations", "must be at least 1", json!(0), "≥ 1");
    }
    if let Some(n) = cp.markers
        && n < 3
    {
        c.error("/coupling/markers", "a disk needs at least 3 markers", json!(n), "≥ 3");
    }
    if !(0.0..=0.5).contains(&cp.retraction) {
        c.error(
            "/coupling/retraction",
            "out of range",
            json!(cp.retraction),
            "0 ≤ retraction ≤ 0.5 (lattice spacings)",
        );
    }
    // The implicit update is a term of the conjugate-gradient system; the fixed-point
    // relaxations would need a step size of their own for it.
    let update = match (cp.particle_update, cp.relaxation) {
        (Some(ParticleUpdateSpec::Explicit), _) => ParticleUpdate::Explicit,
        (
            None | Some(ParticleUpdateSpec::Implicit),
            RelaxationSpec::Cg | RelaxationSpec::PlainCg,
        ) => ParticleUpdate::Implicit,
        (None, _) => ParticleUpdate::Explicit,
        (Some(ParticleUpdateSpec::Implicit), r) => {
            c.error(
                "/coupling/particle_update",
                format!(
                    "the implicit update needs relaxation = \"cg\" or \"plain_cg\" (here \"{}\")",
                    match r {
                        RelaxationSpec::Jacobi => "jacobi",
                        _ => "none",
                    }
                ),
                json!("implicit"),
                "\"explicit\" with relaxation \"jacobi\" or \"none\"; \"implicit\" or \"explicit\" with \"cg\" or \"plain_cg\"",
            );
            ParticleUpdate::Explicit
        }
    };
    Some(IbmSettings {
        update,
        markers: cp.markers,
        forcing: ForcingConfig {
            kernel: match cp.kernel {
                KernelSpec::Hat2 => DeltaKernel::Hat2,
                KernelSpec::Roma3 => DeltaKernel::Roma3,
                KernelSpec::Peskin4 => DeltaKernel::Peskin4,
                KernelSpec::Cosine4 => DeltaKernel::Cosine4,
            },
            tolerance: cp.tolerance,
            max_iterations: cp.max_iterations,
            relaxation: match cp.relaxation {
                RelaxationSpec::Cg => Relaxation::ConjugateGradient,
                RelaxationSpec::PlainCg => Relaxation::PlainConjugateGradient,
                RelaxationSpec::Jacobi => Relaxation::Jacobi,
                RelaxationSpec::None => Relaxation::None,
            },
        },
        internal: match cp.internal_mass {
            InternalMassSpec::Grid => InternalMass::Grid,
            InternalMassSpec::Rigid => InternalMass::Rigid,
        },
        retraction: cp.retraction.clamp(0.0, 0.5),
    })
}

/// Counts the markers of `disk` on a lattice of spacing `h` [m] (the scenario's, or the
/// default of about one a spacing along the retracted ring) and checks their spacing, and the
/// internal-fluid treatment at the disk's density against the fluid's `fluid_density`.
pub(super) fn disk_markers(
    c: &mut Collector,
    ibm: &IbmSettings,
    disk: &Disk,
    h: f64,
    fluid_density: f64,
) -> usize {
    let r = disk.radius;
    let rm = r / h - ibm.retraction; // marker ring radius, cells
    let n = ibm.markers.unwrap_or_else(|| crate::ibm::markers::default_count(2.0 * rm));
    let spacing = 2.0 * std::f64::consts::PI * rm / n as f64;
    if spacing < 0.25 {
        c.error(
            "/coupling/markers",
            format!("markers {spacing:.3} h apart: the forcing system is singular"),
            json!(n),
            &format!(
                "≤ {} markers on this disk (spacing ≥ h/4)",
                (4.0 * std::f64::consts::PI * r / h).floor()
            ),
        );
    } else if spacing > 2.0 {
        c.warn(
            "/coupling/markers",
            format!("markers {spacing:.2} h apart: fluid leaks between them (aim at ≈ h)"),
            json!(n),
        );
    } else if spacing < 0.5 {
        c.warn(
            "/coupling/markers",
            format!("markers {spacing:.2} h apart: dense markers slow the forcing iteration"),
            json!(n),
        );
    }
    if ibm.internal == InternalMass::Rigid && disk.density / fluid_density < 1.2 {
        c.warn(
            "/coupling/internal_mass",
            format!(
                "the rigid-body approximation is unstable at ρ_s/ρ_f = {:.3} < 1.2",
                disk.density / fluid_density
            ),
            json!("rigid"),
        );
    }
    n
}

/// Checks that walls of interpolated bounce-back (`coupling.fixed_boundary`) have what they
/// need: the IMB coupling and every disk fixed.
pub(super) fn fixed_boundary(c: &mut Collector, cp: &CouplingSpec, disks: &[Disk]) {
    let name = match cp.fixed_boundary {
        FixedBoundarySpec::PartiallySaturated => return,
        FixedBoundarySpec::Interpolated => "interpolated",
        FixedBoundarySpec::InterpolatedQuadratic => "interpolated_quadratic",
    };
    if cp.method != CouplingMethodSpec::Imb {
        c.error(
            "/coupling/fixed_boundary",
            "walls of interpolated bounce-back belong to the IMB coupling",
            json!(name),
            "\"partially_saturated\" with coupling.method = \"ibm\"; \"interpolated\" or \"interpolated_quadratic\" with \"imb\"",
        );
    } else if let Some(k) = disks.iter().position(|d| !d.fixed) {
        c.error(
            "/coupling/fixed_boundary",
            format!("disk {k} moves: walls of interpolated bounce-back hold fixed disks only"),
            json!(name),
            "\"interpolated\" or \"interpolated_quadratic\" when every disk is fixed; \"partially_saturated\" otherwise",
        );
    }
}

/// The coupling: IBM with `markers` per disk (from [`disk_markers`]), or IMB with the
/// scenario's weighting.
pub(super) fn coupling(
    cp: &CouplingSpec,
    ibm: Option<IbmSettings>,
    markers: Vec<usize>,
) -> Coupling {
    match ibm {
        Some(s) => Coupling::Ibm(IbmConfig {
            markers,
            forcing: s.forcing,
            internal: s.internal,
            update: s.update,
            retraction: s.retraction,
        }),
        None => Coupling::Imb {
            weighting: match cp.weighting {
                WeightingSpec::NobleTorczynski => Weighting::NobleTorczynski,
                WeightingSpec::Linear => Weighting::Linear,
            },
            solid: match cp.solid_collision {
                SolidCollisionSpec::NobleTorczynski => SolidCollision::NobleTorczynski,
                SolidCollisionSpec::Superposition => SolidCollision::Superposition,
            },
            fixed: match cp.fixed_boundary {
                FixedBoundarySpec::PartiallySaturated => FixedBoundary::PartiallySaturated,
                FixedBoundarySpec::Interpolated => {
                    FixedBoundary::Interpolated(WallInterpolation::Linear)
                }
                FixedBoundarySpec::InterpolatedQuadratic => {
                    FixedBoundary::Interpolated(WallInterpolation::Quadratic)
                }
            },
        },
    }
}
