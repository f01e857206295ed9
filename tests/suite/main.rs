//! The integration tests, one binary: every module below links the library once, so the suite
//! compiles one test executable instead of one per file. `cargo test --test suite MODULE::`
//! runs one module.

mod access;
mod checkpoint;
mod cluster;
mod common;
mod extremes;
mod fixed_disk;
mod lbm_validation;
mod lift;
mod light_disks;
mod packed_bed;
mod precision;
mod recording;
mod recover;
mod scenarios;
mod service;
mod settling_disk;
mod square_array;
mod sweep;
