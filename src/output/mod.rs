//! Everything a run writes for its users: the MCAP recording ([`recorder`]) with its message
//! types ([`messages`], [`scene`]) and sampled fields ([`fields`]), and the JSON run summary
//! ([`summary`]).

pub mod fields;
pub mod messages;
pub mod recorder;
pub mod scene;
pub mod summary;

pub use recorder::{LogEntry, OutputError, Recorder, RecorderInfo};
pub use summary::RunSummary;
