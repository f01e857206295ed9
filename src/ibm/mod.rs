//! The immersed boundary method (IBM) pieces that do not depend on the coupling loop: delta
//! kernels ([`delta`]), markers on disk surfaces ([`markers`]), and the two transfers between
//! markers and the lattice ([`transfer`]). Geometry arrives as plain slices; nothing here sees
//! the DEM types.

pub mod delta;
pub mod forcing;
pub mod markers;
mod precondition;
pub mod transfer;

pub use delta::DeltaKernel;
pub use forcing::{
    BodyConvergence, ForcingConfig, ForcingResult, MarkerState, Mobility, Relaxation, solve,
    solve_coupled,
};
pub use markers::Markers;
pub use transfer::{Grid, interpolate, spread};
