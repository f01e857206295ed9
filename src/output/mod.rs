//! Everything a run writes for its users: the MCAP recording ([`recorder`]) with its message
//! types ([`messages`], [`scene`]) and sampled fields ([`fields`]), the JSON run summary
//! ([`summary`]) and the CSV particle trace ([`trace`]).

pub mod fields;
pub mod messages;
pub mod recorder;
pub mod scene;
pub mod summary;
pub mod trace;
pub mod warnings;

pub use recorder::{LogEntry, OutputError, Recorder, RecorderInfo};
pub use summary::RunSummary;
pub use trace::{TraceWriter, Traced};
pub use warnings::{RunWarning, RunWarnings};
