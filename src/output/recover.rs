//! Repairing a recording whose writer stopped (a killed process, a lost machine): the
//! `.partial` file is read record by record, its complete chunks kept whole, and everything
//! from the first record that does not parse (the chunk being written, whose length field is
//! still the placeholder) dropped; the kept records are written into a new file with fresh
//! indexes and summary, and a `result` metadata record saying the run was interrupted (as the
//! MCAP tools' `recover` does, plus that record). The recorder closes a chunk at least every
//! [`crate::output::recorder::CHUNK_INTERVAL`] of wall time, so a repair loses at most that
//! much of the recording.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::Record;

use crate::output::OutputError;
use crate::output::recorder::rfc3339;

/// What a repair kept.
#[derive(Clone, Debug, PartialEq)]
pub struct Recovered {
    /// The repaired file.
    pub path: PathBuf,
    /// Messages kept.
    pub messages: u64,
    /// Log time of the last message kept [ns of simulated time] (`None`: none kept).
    pub last_log_time: Option<u64>,
    /// Whether the input was already a complete recording (with its own `result`).
    pub was_complete: bool,
}

/// Repairs the recording `input` into `out` (written as `out` plus `.tmp`, synced, renamed).
pub fn recover(input: &Path, out: &Path) -> Result<Recovered, OutputError> {
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |source| OutputError::Io { path: p, source }
    };
    let bytes = std::fs::read(input).map_err(io(input))?;
    let mut tmp = out.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let mc = |source| OutputError::Mcap { path: tmp.clone(), source };
    let mut writer = crate::output::recorder::write_options()
        .create(BufWriter::new(File::create(&tmp).map_err(io(&tmp))?))
        .map_err(mc)?;
    let copied = copy_complete(&bytes, &mut writer, None).map_err(mc)?;
    let kept = Recovered {
        path: out.to_path_buf(),
        messages: copied.messages,
        last_log_time: copied.last_log_time,
        was_complete: copied.complete,
    };
    let has_result = copied.has_result;
    if !has_result {
        let mut m = BTreeMap::new();
        m.insert("status".into(), "interrupted".into());
        m.insert(
            "reason".into(),
            format!(
                "the run stopped writing this recording; {} messages recovered from {}",
                kept.messages,
                input.display()
            ),
        );
        if let Some(t) = kept.last_log_time {
            m.insert("sim_time_s".into(), format!("{:e}", t as f64 * 1e-9));
        }
        m.insert("recovered_at".into(), rfc3339(std::time::SystemTime::now()));
        let result = mcap::records::Metadata { name: "result".into(), metadata: m };
        writer.write_metadata(&result).map_err(mc)?;
    }
    writer.finish().map_err(mc)?;
    let file = writer.into_inner().into_inner().map_err(|e| io(&tmp)(e.into_error()))?;
    file.sync_all().map_err(io(&tmp))?;
    drop(file);
    std::fs::rename(&tmp, out).map_err(io(out))?;
    Ok(kept)
}

/// What [`copy_complete`] copied.
#[derive(Clone, Debug, Default)]
pub(crate) struct Copied {
    /// Messages copied.
    pub(crate) messages: u64,
    /// Latest log time among them [ns].
    pub(crate) last_log_time: Option<u64>,
    /// Highest sequence number per channel.
    pub(crate) sequence: BTreeMap<u16, u32>,
    /// Whether the input reached its data end (a whole recording).
    pub(crate) complete: bool,
    /// Whether a `result` metadata record was copied.
    pub(crate) has_result: bool,
}

/// Copies the records of the recording `bytes` into `w`, reading it record by record and its
/// chunks whole, up to the first record or chunk that does not parse (or the data end). With
/// `until = Some(t)`, only the messages logged at or before `t` [ns] and no `result` metadata
/// (a recording to continue from `t`).
pub(crate) fn copy_complete<W: std::io::Write + std::io::Seek>(
    bytes: &[u8],
    w: &mut mcap::Writer<W>,
    until: Option<u64>,
) -> Result<Copied, mcap::McapError> {
    let mut c = Copied::default();
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let Ok(mut reader) = mcap::read::LinearReader::new_with_options(bytes, options) else {
        return Ok(c);
    };
    while let Some(Ok(record)) = reader.next() {
        match record {
            Record::DataEnd(_) => {
                c.complete = true;
                break;
            }
            Record::Chunk { header, data } => {
                // A chunk is kept whole or not at all.
                let inner: Result<Vec<Record<'_>>, _> =
                    match mcap::read::ChunkReader::new(header, &data) {
                        Ok(r) => r.collect(),
                        Err(e) => Err(e),
                    };
                let Ok(inner) = inner else { break };
                for r in inner {
                    copy(w, r, &mut c, until)?;
                }
            }
            other => copy(w, other, &mut c, until)?,
        }
    }
    Ok(c)
}

/// Writes one record of the input into `w` (records the writer makes itself are skipped).
fn copy<W: std::io::Write + std::io::Seek>(
    w: &mut mcap::Writer<W>,
    record: Record<'_>,
    c: &mut Copied,
    until: Option<u64>,
) -> Result<(), mcap::McapError> {
    match record {
        Record::Schema { header, data } => {
            w.add_schema_with_id(header.id, &header.name, &header.encoding, &data)?;
        }
        Record::Channel(ch) => {
            w.add_channel_with_id(
                ch.id,
                ch.schema_id,
                &ch.topic,
                &ch.message_encoding,
                &ch.metadata,
            )?;
        }
        Record::Message { header, data } => {
            if until.is_some_and(|t| header.log_time > t) {
                return Ok(());
            }
            w.write_to_known_channel(&header, &data)?;
            c.messages += 1;
            c.last_log_time =
                Some(c.last_log_time.map_or(header.log_time, |t| t.max(header.log_time)));
            let s = c.sequence.entry(header.channel_id).or_insert(0);
            *s = (*s).max(header.sequence);
        }
        Record::Metadata(m) => {
            if m.name == "result" {
                if until.is_some() {
                    return Ok(());
                }
                c.has_result = true;
            }
            w.write_metadata(&m)?;
        }
        Record::Attachment { header, data, .. } => {
            w.attach(&mcap::Attachment {
                log_time: header.log_time,
                create_time: header.create_time,
                name: header.name,
                media_type: header.media_type,
                data: Cow::Borrowed(&data),
            })?;
        }
        // Indexes, statistics, the header and footer: the writer makes its own.
        _ => {}
    }
    Ok(())
}
