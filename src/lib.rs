//! Slurry: particles in fluid, by coupled discrete elements and lattice Boltzmann (D2Q9).
//!
//! # Layout
//! Modules depend inward only:
//! - [`math`], [`units`], [`state`]: numeric primitives, SI ↔ lattice conversion, and a run's
//!   state as named arrays (what a checkpoint holds);
//! - [`lbm`]: the fluid solver (no particles); [`dem`]: the disks (no fluid);
//! - [`ibm`], [`imb`]: the two fluid–particle coupling methods' building blocks, taking
//!   particle geometry as plain slices;
//! - [`coupling`]: the time loop, its stages and the [`coupling::Observer`] that sees each step;
//! - [`scenario`]: the JSON scenario, its validation into typed values, and building a run;
//! - [`output`]: the MCAP recording, the run summary and the particle trace (it reads the
//!   validated scenario; [`scenario`] never sees it);
//! - [`run`]: one run of a scenario as every entrance runs it (load, build, record, watch,
//!   summarise); [`bench`]: the kernel benchmarks;
//! - [`sweep`]: runs a scenario over a product of settings and measures cost against error;
//! - [`service`]: the HTTP job service and its client (the only module with tokio and axum).
//!
//! The solver core does no I/O; everything it reports goes through the observer.

pub mod bench;
pub mod coupling;
pub mod dem;
pub mod ibm;
pub mod imb;
pub mod lbm;
pub mod math;
pub mod output;
pub mod run;
pub mod scenario;
pub mod service;
pub mod state;
pub mod sweep;
pub mod units;
