//! Checkpoint files: a run's [`State`] with what it takes to trust and resume it.
//!
//! Layout (every integer little-endian):
//!
//! | bytes | content |
//! |---|---|
//! | 8 | magic `SLURRYCK` |
//! | 4 | format version ([`FORMAT_VERSION`]) |
//! | 8 | body length |
//! | 4 | CRC-32 (IEEE) of the body |
//! | rest | body: postcard encoding of the solver version, the scenario's hash and JSON text, the step, the named arrays, the watcher's extra text, and the run-time warnings so far |
//!
//! Floats are stored as their IEEE bits, so a restored run continues bit for bit. The file is
//! written to a temporary name beside the target, synced, and renamed over it (then the
//! directory is synced): a crash during a write leaves the previous checkpoint as it was.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::scenario::{ScenarioFile, Validated};
use crate::state::{State, StateError, Values};

/// The file's first eight bytes.
pub const MAGIC: &[u8; 8] = b"SLURRYCK";

/// The layout version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

const HEADER: usize = 8 + 4 + 8 + 4;

/// The solver that writes checkpoints: a checkpoint resumes only in the same version (the
/// arrays' meaning can change between versions).
pub fn solver_version() -> String {
    format!("slurry {}", env!("CARGO_PKG_VERSION"))
}

/// Why a checkpoint could not be written, read or used.
#[derive(Debug, Error)]
pub enum CheckpointError {
    /// Reading, writing, syncing or renaming failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not a checkpoint (no magic) or shorter than its header.
    #[error("{} is not a Slurry checkpoint", path.display())]
    NotACheckpoint {
        /// The file.
        path: PathBuf,
    },
    /// Another layout version.
    #[error("{} has checkpoint format {found}; this build reads format {supported}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// The file's version.
        found: u32,
        /// This build's.
        supported: u32,
    },
    /// Cut short, or its checksum does not match: the file is damaged.
    #[error("{} is damaged: {reason}", path.display())]
    Damaged {
        /// The file.
        path: PathBuf,
        /// What does not match.
        reason: String,
    },
    /// Written by another solver version.
    #[error("{} was written by {found}; this is {this}, which resumes only its own checkpoints", path.display())]
    Solver {
        /// The file.
        path: PathBuf,
        /// Who wrote it.
        found: String,
        /// This build.
        this: String,
    },
    /// Written by a run of another scenario.
    #[error(
        "{} belongs to another scenario (hash {found:016x}, this one {expected:016x}): resume it with `slurry resume`, which uses the scenario it holds",
        path.display()
    )]
    Scenario {
        /// The file.
        path: PathBuf,
        /// The checkpoint's scenario hash.
        found: u64,
        /// This scenario's.
        expected: u64,
    },
    /// The state could not be encoded.
    #[error("encoding the checkpoint: {message}")]
    Encode {
        /// What the encoder said.
        message: String,
    },
    /// Its arrays do not fit the run.
    #[error("{}: {source}", path.display())]
    State {
        /// The file.
        path: PathBuf,
        /// The mismatch.
        source: StateError,
    },
}

/// A run's saved state and where it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// The solver that wrote it ([`solver_version`]).
    pub solver: String,
    /// [`scenario_hash`] of the run's scenario.
    pub scenario_hash: u64,
    /// The run's scenario as JSON (overrides applied, defaults filled in): what `slurry
    /// resume` runs.
    pub scenario: String,
    /// Steps completed when it was saved.
    pub step: u64,
    /// The state.
    pub state: State,
    /// What the run's watcher keeps across a resume (its own encoding, often JSON; empty for
    /// none): a service job's measurements, say.
    pub extra: String,
    /// The run-time warnings seen so far ([`crate::output::RunWarnings::save`]; empty for
    /// none), so a resumed run's summary counts them over the whole run.
    pub warnings: String,
}

/// The body as read.
#[derive(Deserialize)]
struct Body {
    solver: String,
    scenario_hash: u64,
    scenario: String,
    step: u64,
    entries: Vec<(String, Wire)>,
    extra: String,
    warnings: String,
}

#[derive(Deserialize)]
enum Wire {
    F64(Vec<f64>),
    F32(Vec<f32>),
    U64(Vec<u64>),
}

/// The body as written, borrowing the state (the same encoding as [`Body`]).
#[derive(Serialize)]
struct BodyRef<'a> {
    solver: &'a str,
    scenario_hash: u64,
    scenario: &'a str,
    step: u64,
    entries: Vec<(&'a str, WireRef<'a>)>,
    extra: &'a str,
    warnings: &'a str,
}

#[derive(Serialize)]
enum WireRef<'a> {
    F64(&'a [f64]),
    F32(&'a [f32]),
    U64(&'a [u64]),
}

/// A writer that counts and checksums what passes through it.
struct Summing<W> {
    inner: W,
    crc: crc32fast::Hasher,
    len: u64,
}

impl<W: Write> Write for Summing<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.crc.update(&buf[..n]);
        self.len += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// The scenario's JSON as a checkpoint holds it: the accepted form with defaults filled in.
pub fn scenario_json(file: &ScenarioFile) -> String {
    serde_json::to_value(file).unwrap_or(serde_json::Value::Null).to_string()
}

/// FNV-1a (64-bit) of [`scenario_json`] without the `checkpoint` block (when to save does
/// not change what is saved): the same on every machine for the same scenario.
pub fn scenario_hash(file: &ScenarioFile) -> u64 {
    let mut value = serde_json::to_value(file).unwrap_or(serde_json::Value::Null);
    if let Some(map) = value.as_object_mut() {
        map.remove("checkpoint");
    }
    fnv1a(value.to_string().as_bytes())
}

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

impl Checkpoint {
    /// The state `state` of a run of `v` after `step` steps.
    pub fn new(v: &Validated, step: u64, state: State) -> Self {
        Checkpoint {
            solver: solver_version(),
            scenario_hash: scenario_hash(&v.file),
            scenario: scenario_json(&v.file),
            step,
            state,
            extra: String::new(),
            warnings: String::new(),
        }
    }

    fn body(&self) -> BodyRef<'_> {
        let entries = self
            .state
            .entries
            .iter()
            .map(|(n, v)| {
                let w = match v {
                    Values::F64(x) => WireRef::F64(x),
                    Values::F32(x) => WireRef::F32(x),
                    Values::U64(x) => WireRef::U64(x),
                };
                (n.as_str(), w)
            })
            .collect();
        BodyRef {
            solver: &self.solver,
            scenario_hash: self.scenario_hash,
            scenario: &self.scenario,
            step: self.step,
            entries,
            extra: &self.extra,
            warnings: &self.warnings,
        }
    }

    fn header(len: u64, crc: u32) -> [u8; HEADER] {
        let mut h = [0u8; HEADER];
        h[..8].copy_from_slice(MAGIC);
        h[8..12].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
        h[12..20].copy_from_slice(&len.to_le_bytes());
        h[20..24].copy_from_slice(&crc.to_le_bytes());
        h
    }

    /// The file's bytes (what [`Checkpoint::write`] streams to disk).
    pub fn encode(&self) -> Result<Vec<u8>, CheckpointError> {
        let body = postcard::to_allocvec(&self.body())
            .map_err(|e| CheckpointError::Encode { message: e.to_string() })?;
        let mut out = Vec::with_capacity(HEADER + body.len());
        out.extend_from_slice(&Self::header(body.len() as u64, crc32fast::hash(&body)));
        out.extend_from_slice(&body);
        Ok(out)
    }

    /// Reads the checkpoint in `bytes` (from `path`, for the errors).
    pub fn decode(bytes: &[u8], path: &Path) -> Result<Self, CheckpointError> {
        let p = || path.to_path_buf();
        if bytes.len() < HEADER || &bytes[..8] != MAGIC {
            return Err(CheckpointError::NotACheckpoint { path: p() });
        }
        let word =
            |a: usize| u32::from_le_bytes([bytes[a], bytes[a + 1], bytes[a + 2], bytes[a + 3]]);
        let found = word(8);
        if found != FORMAT_VERSION {
            return Err(CheckpointError::Format { path: p(), found, supported: FORMAT_VERSION });
        }
        let mut len = [0u8; 8];
        len.copy_from_slice(&bytes[12..20]);
        let len = u64::from_le_bytes(len);
        let body = &bytes[HEADER..];
        if body.len() as u64 != len {
            let reason = format!("{} body bytes, the header says {len}", body.len());
            return Err(CheckpointError::Damaged { path: p(), reason });
        }
        if crc32fast::hash(body) != word(20) {
            let reason = "its checksum does not match its contents".to_string();
            return Err(CheckpointError::Damaged { path: p(), reason });
        }
        let body: Body = postcard::from_bytes(body)
            .map_err(|e| CheckpointError::Damaged { path: p(), reason: e.to_string() })?;
        let this = solver_version();
        if body.solver != this {
            return Err(CheckpointError::Solver { path: p(), found: body.solver, this });
        }
        let entries = body
            .entries
            .into_iter()
            .map(|(n, w)| {
                let v = match w {
                    Wire::F64(x) => Values::F64(x),
                    Wire::F32(x) => Values::F32(x),
                    Wire::U64(x) => Values::U64(x),
                };
                (n, v)
            })
            .collect();
        Ok(Checkpoint {
            solver: body.solver,
            scenario_hash: body.scenario_hash,
            scenario: body.scenario,
            step: body.step,
            state: State { entries },
            extra: body.extra,
            warnings: body.warnings,
        })
    }

    /// Reads the checkpoint file `path`.
    pub fn read(path: &Path) -> Result<Self, CheckpointError> {
        let bytes = std::fs::read(path)
            .map_err(|source| CheckpointError::Io { path: path.to_path_buf(), source })?;
        Checkpoint::decode(&bytes, path)
    }

    /// Writes the checkpoint to `path` so that a crash at any moment leaves either the
    /// previous file or this one: a temporary file beside it, synced, renamed over it, and
    /// the directory synced. Returns the bytes written.
    pub fn write(&self, path: &Path) -> Result<u64, CheckpointError> {
        use std::io::{Seek, SeekFrom};
        let io = |source| CheckpointError::Io { path: path.to_path_buf(), source };
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        // The body streams through a checksum into the file after a blank header, which is
        // filled in once the body's length and checksum are known: no second copy in memory.
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(&[0u8; HEADER]).map_err(io)?;
        let out = Summing { inner: f, crc: crc32fast::Hasher::new(), len: 0 };
        let out = postcard::to_io(&self.body(), std::io::BufWriter::with_capacity(1 << 20, out))
            .map_err(|e| CheckpointError::Encode { message: e.to_string() })?;
        let Summing { inner: mut f, crc, len } =
            out.into_inner().map_err(|e| io(e.into_error()))?;
        f.seek(SeekFrom::Start(0)).map_err(io)?;
        f.write_all(&Self::header(len, crc.finalize())).map_err(io)?;
        f.sync_all().map_err(io)?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(io)?;
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        // Directories can be opened for syncing on Unix; elsewhere the rename stands alone.
        if let Ok(d) = std::fs::File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(HEADER as u64 + len)
    }

    /// Refuses a checkpoint of another scenario than `v` (read from `path`).
    pub fn check_scenario(&self, v: &Validated, path: &Path) -> Result<(), CheckpointError> {
        let expected = scenario_hash(&v.file);
        if self.scenario_hash != expected {
            return Err(CheckpointError::Scenario {
                path: path.to_path_buf(),
                found: self.scenario_hash,
                expected,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Checkpoint {
        Checkpoint {
            solver: solver_version(),
            scenario_hash: 42,
            scenario: "{}".into(),
            step: 7,
            extra: "{\"probe\": 1}".into(),
            warnings: "{}".into(),
            state: State {
                entries: vec![
                    ("a".into(), Values::F64(vec![1.0, -0.0, f64::MAX, f64::NAN])),
                    ("b".into(), Values::F32(vec![0.5, f32::MIN_POSITIVE])),
                    ("c".into(), Values::U64(vec![u64::MAX, 0, 300])),
                ],
            },
        }
    }

    #[test]
    fn a_checkpoint_reads_back_bit_for_bit() {
        let c = sample();
        let back = Checkpoint::decode(&c.encode().expect("ok"), Path::new("x")).expect("ok");
        assert_eq!((back.step, back.scenario_hash, &back.scenario), (7, 42, &c.scenario));
        assert_eq!((&back.extra, &back.warnings), (&c.extra, &c.warnings));
        let bits = |s: &State| -> Vec<Vec<u64>> {
            s.entries
                .iter()
                .map(|(_, v)| match v {
                    Values::F64(x) => x.iter().map(|f| f.to_bits()).collect(),
                    Values::F32(x) => x.iter().map(|f| u64::from(f.to_bits())).collect(),
                    Values::U64(x) => x.clone(),
                })
                .collect()
        };
        assert_eq!(bits(&back.state), bits(&c.state));
    }

    #[test]
    fn a_damaged_or_foreign_file_is_refused_with_its_reason() {
        let p = Path::new("x");
        let good = sample().encode().expect("ok");
        let mut flipped = good.clone();
        let last = flipped.len() - 1;
        flipped[last] ^= 1;
        assert!(matches!(
            Checkpoint::decode(&flipped, p),
            Err(CheckpointError::Damaged { reason, .. }) if reason.contains("checksum")
        ));
        assert!(matches!(
            Checkpoint::decode(&good[..good.len() - 3], p),
            Err(CheckpointError::Damaged { .. })
        ));
        assert!(matches!(
            Checkpoint::decode(b"PK\x03\x04 not a checkpoint at all", p),
            Err(CheckpointError::NotACheckpoint { .. })
        ));
        let mut future = good.clone();
        future[8] = 9;
        assert!(matches!(
            Checkpoint::decode(&future, p),
            Err(CheckpointError::Format { found: 9, supported: FORMAT_VERSION, .. })
        ));
        let mut other = sample();
        other.solver = "slurry 0.0.1".into();
        let e = Checkpoint::decode(&other.encode().expect("ok"), p).expect_err("refused");
        assert!(e.to_string().contains("slurry 0.0.1"), "{e}");
    }

    #[test]
    fn a_write_replaces_the_file_whole() {
        let dir = std::env::temp_dir().join(format!("slurry-ck-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("ok");
        let path = dir.join("run.checkpoint");
        let mut c = sample();
        c.write(&path).expect("ok");
        c.step = 8;
        let n = c.write(&path).expect("ok");
        assert_eq!(
            std::fs::read(&path).expect("ok"),
            c.encode().expect("ok"),
            "streamed as encoded"
        );
        assert_eq!(std::fs::metadata(&path).expect("ok").len(), n);
        assert_eq!(Checkpoint::read(&path).expect("ok").step, 8);
        assert!(!dir.join("run.checkpoint.tmp").exists());
        std::fs::remove_dir_all(&dir).expect("ok");
    }
}
