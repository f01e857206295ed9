//! How the disks are coupled to the fluid: the validated choice ([`Coupling`], scenario key
//! `coupling.method`) and the state each method carries between steps ([`Method`]), built from
//! the choice and the lattice it runs on.

use crate::coupling::ibm_phase::{IbmCoupling, InternalMass, ParticleUpdate};
use crate::ibm::ForcingConfig;
use crate::imb::{ImbCoupling, Weighting};
use crate::lbm::{CollisionModel, FluidParams, SolidCollision, WallInterpolation};
use crate::math::Vec2;

/// The coupling of a scene's disks to its fluid, as validated (scenario key `coupling.method`,
/// default `ibm`).
#[derive(Clone, Debug, PartialEq)]
pub enum Coupling {
    /// Immersed moving boundary: partially saturated cells (Noble & Torczynski 1998, seed
    /// §2.4), with the weighting `B(ε, τ)` of the solid term.
    Imb {
        /// Weighting of the solid collision (default Noble–Torczynski, their eq. 9).
        weighting: Weighting,
        /// The solid term of the covered cells (default Noble–Torczynski, their eq. 8).
        solid: SolidCollision,
        /// How fixed disks meet the fluid (default partially saturated cells, as moving ones).
        fixed: FixedBoundary,
    },
    /// Immersed boundary with the implicit flexible forcing (Dash et al. 2014, seed §2.3).
    Ibm(IbmConfig),
}

impl Coupling {
    /// The method's name as users select it (`imb`, `ibm`).
    pub fn name(&self) -> &'static str {
        match self {
            Coupling::Imb { .. } => "imb",
            Coupling::Ibm(_) => "ibm",
        }
    }

    /// Whether fixed disks are walls of interpolated bounce-back.
    pub fn interpolated_walls(&self) -> bool {
        self.wall_interpolation().is_some()
    }

    /// The interpolation of the fixed disks' walls, when they are walls.
    pub fn wall_interpolation(&self) -> Option<WallInterpolation> {
        match self {
            Coupling::Imb { fixed: FixedBoundary::Interpolated(order), .. } => Some(*order),
            _ => None,
        }
    }

    /// The IBM settings, when the coupling is IBM.
    pub fn ibm(&self) -> Option<&IbmConfig> {
        match self {
            Coupling::Ibm(c) => Some(c),
            Coupling::Imb { .. } => None,
        }
    }
}

/// How an IMB coupling treats fixed disks (scenario key `coupling.fixed_boundary`, default
/// `partially_saturated`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FixedBoundary {
    /// Partially saturated cells, as moving disks (Noble & Torczynski 1998): first order in
    /// the wall's position.
    #[default]
    PartiallySaturated,
    /// Interpolated bounce-back on the exact circle (Bouzidi, Firdaouss & Lallemand 2001,
    /// [`crate::lbm::walls`]), linear or quadratic along the links: second order in the wall's
    /// position; every disk must be fixed, and the lattice runs the two-buffer pull sweep.
    Interpolated(WallInterpolation),
}

/// Validated IBM settings.
#[derive(Clone, Debug, PartialEq)]
pub struct IbmConfig {
    /// Markers on each disk, in the order of the disks (`coupling.markers`, or by default
    /// about one a lattice spacing along the marker ring: [`crate::ibm::markers::default_count`]).
    pub markers: Vec<usize>,
    /// The forcing iteration.
    pub forcing: ForcingConfig,
    /// Internal-fluid treatment (default `grid`).
    pub internal: InternalMass,
    /// When the particles' velocities answer the markers' force (default implicit with the
    /// conjugate-gradient relaxation, explicit with the others).
    pub update: ParticleUpdate,
    /// Markers this many lattice spacings inside the surface (0 to ½, default 0.3).
    pub retraction: f64,
}

/// The state a coupling method carries between steps.
#[derive(Clone, Debug)]
pub(crate) enum Method {
    /// Immersed moving boundary (partially saturated cells).
    Imb(ImbCoupling),
    /// Immersed boundary, implicit flexible forcing.
    Ibm(Box<IbmCoupling>),
}

impl Method {
    /// The state of `coupling` for disks of radii `radius` [lattice spacings] on the lattice of
    /// `fluid`.
    pub(crate) fn new(coupling: &Coupling, radius: &[f64], fluid: &FluidParams) -> Method {
        let b = &fluid.boundaries;
        let periodic = [b.left.is_periodic(), b.bottom.is_periodic()];
        match coupling {
            Coupling::Imb { weighting, .. } => {
                Method::Imb(ImbCoupling::new(*weighting, fluid.tau, fluid.nx, fluid.ny, periodic))
            }
            Coupling::Ibm(ibm) => {
                // The marker rings, retracted inside the surfaces.
                let rings: Vec<f64> = radius.iter().map(|r| r - ibm.retraction).collect();
                let grid = crate::ibm::Grid { nx: fluid.nx, ny: fluid.ny, periodic };
                Method::Ibm(Box::new(IbmCoupling::new(
                    ibm.forcing,
                    ibm.internal,
                    ibm.update,
                    &rings,
                    &ibm.markers,
                    grid,
                )))
            }
        }
    }
}

/// What would cure a runaway disk of density ratio `ratio` under `coupling`, on a fluid of
/// collision model `collision` and relaxation time `tau`.
///
/// With the implicit update, the runaway that remains is IBM at τ − ½ ≲ 1e-3 with BGK (TRT's
/// `Λ` then makes its odd rate tiny), where the lattice's non-equilibrium moments flip sign
/// every step almost undamped (`|1 − 1/τ|` ≈ 1): a disk's spin and sideways speed can take up
/// that alternation and grow with it. The channel-migration scenario (τ = 0.50001) ran away
/// so at step 550 854 until the fluid inside the marker rings was set to equilibrium each step
/// (`ibm_phase`); with MRT, which damps those moments, it completed before as after.
pub(crate) fn runaway_hint(
    coupling: &Coupling,
    ratio: f64,
    collision: CollisionModel,
    tau: f64,
) -> String {
    match coupling {
        Coupling::Ibm(c) if ratio < 1.5 && c.update == ParticleUpdate::Explicit => format!(
            "with ρ_s/ρ_f = {ratio:.2} the immersed boundary's internal-fluid term nearly cancels the disk's inertia and the explicit particle update is unstable; use coupling.particle_update = \"implicit\" (with relaxation = \"cg\"), or coupling.method = \"imb\""
        ),
        Coupling::Ibm(_) if tau - 0.5 < NEAR_HALF && !matches!(collision, CollisionModel::Mrt(_)) => {
            format!(
                "with fluid.collision = \"{}\" at τ − ½ = {:.1e} the lattice barely damps its non-hydrodynamic modes, and an immersed boundary disk's spin and sideways speed can alternate from step to step with an amplitude that grows over many thousand steps; use fluid.collision = \"mrt\", or coupling.method = \"imb\"",
                collision.name(),
                tau - 0.5
            )
        }
        Coupling::Ibm(_) => "shorten the time step (τ closer to ½ or a finer lattice), or use coupling.method = \"imb\"".into(),
        Coupling::Imb { .. } => "shorten the time step, or refine the lattice".into(),
    }
}

/// How a disk of radius `radius` [m] moved over its last step, `before` and `now` each its
/// velocity [m/s] and spin [rad/s], when its spin or a velocity component changed sign over
/// that step while carrying at least a tenth of its surface speed `|V| + |ω| r` now: a motion
/// that alternates from step to step (a period-two oscillation), which output written every
/// even number of steps samples in one phase only and shows as a smooth curve. `None`
/// otherwise.
pub(crate) fn alternation(before: (Vec2, f64), now: (Vec2, f64), radius: f64) -> Option<String> {
    let surface = now.0.norm() + now.1.abs() * radius;
    let flips = |a: f64, b: f64, scale: f64| a * b < 0.0 && b.abs() * scale >= 0.1 * surface;
    let mut parts = Vec::new();
    if flips(before.1, now.1, radius) {
        parts.push(format!("its spin went from {:.3e} to {:.3e} rad/s", before.1, now.1));
    }
    for (name, a, b) in [("x", before.0.x, now.0.x), ("y", before.0.y, now.0.y)] {
        if flips(a, b, 1.0) {
            parts.push(format!("its {name} velocity went from {a:.3e} to {b:.3e} m/s"));
        }
    }
    (!parts.is_empty()).then(|| {
        format!(
            "in its last step {}: its motion alternates from step to step (a period-two oscillation, which output written every even number of steps samples in one phase only)",
            parts.join(", ")
        )
    })
}

/// Below this `τ − ½` a runaway IBM disk on a BGK or TRT fluid is pointed to MRT.
const NEAR_HALF: f64 = 1e-3;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ibm::{DeltaKernel, Relaxation};
    use crate::lbm::MrtRates;

    fn ibm(update: ParticleUpdate) -> Coupling {
        Coupling::Ibm(IbmConfig {
            markers: vec![94],
            forcing: ForcingConfig {
                kernel: DeltaKernel::Peskin4,
                tolerance: 1e-5,
                max_iterations: 100,
                relaxation: Relaxation::ConjugateGradient,
            },
            internal: InternalMass::Grid,
            update,
            retraction: 0.3,
        })
    }

    #[test]
    fn an_alternating_runaway_is_told_from_a_steady_one() {
        let r = 1.5e-3;
        // The last step of the migration disk on BGK (step 550 853 to 550 854).
        let m = alternation((Vec2::new(4.7, 0.1198), -104.9), (Vec2::new(4.7, 0.9607), 1500.0), r)
            .expect("the spin changed sign");
        assert!(
            m.contains("spin went from -1.049e2 to 1.500e3") && m.contains("period-two"),
            "{m}"
        );
        assert!(!m.contains("y velocity") && !m.contains("x velocity"), "{m}");
        // Both the spin and the sideways speed flip (three steps before).
        let both = alternation((Vec2::new(4.5, 0.377), 592.7), (Vec2::new(4.5, -0.553), -348.4), r);
        assert!(both.is_some_and(|m| m.contains("spin") && m.contains("y velocity")));
        // A disk that speeds up steadily does not alternate, nor one whose spin crosses zero
        // while its speed is elsewhere.
        assert_eq!(alternation((Vec2::new(1.0, 2.0), 3.0), (Vec2::new(1.5, 2.5), 4.0), r), None);
        assert_eq!(alternation((Vec2::new(1.0, 2.0), 3.0), (Vec2::new(1.0, 2.0), -3.0), r), None);
    }

    #[test]
    fn a_runaway_is_pointed_to_the_cure_of_its_own_cause() {
        let (bgk, trt) = (CollisionModel::Bgk, CollisionModel::Trt { magic: 3.0 / 16.0 });
        let mrt = CollisionModel::Mrt(MrtRates::default());
        let implicit = ibm(ParticleUpdate::Implicit);
        // A light disk with the explicit update: the update, whatever the fluid.
        let light = runaway_hint(&ibm(ParticleUpdate::Explicit), 1.0, bgk, 0.50001);
        assert!(light.contains("particle_update = \"implicit\""), "{light}");
        // The implicit update on BGK or TRT at τ − ½ = 1e-5 (the channel-migration scenario):
        // MRT, which completes that run, naming the model and τ − ½.
        for model in [bgk, trt] {
            let near = runaway_hint(&implicit, 1.0, model, 0.50001);
            assert!(near.contains("fluid.collision = \"mrt\""), "{near}");
            assert!(near.contains(model.name()) && near.contains("1.0e-5"), "{near}");
        }
        // Already MRT, or τ away from ½: the time step, as before.
        for (model, tau) in [(mrt, 0.50001), (bgk, 0.6)] {
            let far = runaway_hint(&implicit, 1.0, model, tau);
            assert!(far.contains("shorten the time step") && !far.contains("mrt"), "{far}");
        }
        let imb = Coupling::Imb {
            weighting: Weighting::NobleTorczynski,
            solid: SolidCollision::NobleTorczynski,
            fixed: FixedBoundary::PartiallySaturated,
        };
        assert!(!runaway_hint(&imb, 1.0, bgk, 0.50001).contains("mrt"));
    }
}
