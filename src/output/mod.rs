//! Everything a run writes for its users: the JSON run summary ([`summary`]).

pub mod summary;

pub use summary::RunSummary;
