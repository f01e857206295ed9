//! Everything a run writes for its users: the MCAP recording ([`recorder`]) with its message
//! types ([`messages`], [`scene`]) and sampled fields ([`fields`]), the JSON run summary
//! ([`summary`]), the CSV particle trace ([`trace`]), the checkpoint files a run resumes
//! from ([`checkpoint`]) and the repair of a recording whose writer died ([`recover`]).

pub mod checkpoint;
pub mod fields;
pub mod layout;
pub mod messages;
mod pipe;
pub mod recorder;
pub mod recover;
pub mod scene;
pub mod summary;
pub mod trace;
pub mod warnings;

pub use checkpoint::{Checkpoint, CheckpointError};
pub use recorder::{LogEntry, OutputError, Recorder, RecorderInfo};
pub use recover::{Recovered, recover};
pub use summary::RunSummary;
pub use trace::{TraceWriter, Traced};
pub use warnings::{RunWarning, RunWarnings};
