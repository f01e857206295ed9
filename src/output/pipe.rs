//! The recording's MCAP writer on a thread of its own: the run hands each encoded message over
//! a bounded queue and goes on, while the writer thread compresses the chunks and writes the
//! file. A full queue makes the run wait (the recording never drops a message); closing a
//! chunk ([`Pipe::flush`]) waits until everything queued before it is in the file, so the
//! file's length after it is a complete prefix, as a checkpoint needs.

use std::fs::File;
use std::io::BufWriter;
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

use mcap::McapError;
use mcap::records::MessageHeader;

/// The writer of a recording.
pub(crate) type McapWriter = mcap::Writer<BufWriter<File>>;

/// Messages the queue holds before the run waits for the writer (each at most one frame's
/// message of one channel).
const QUEUE: usize = 32;

enum Job {
    Message(MessageHeader, Vec<u8>),
    /// Close the open chunk, then answer.
    Flush(SyncSender<Result<(), McapError>>),
}

/// The writer thread and the queue to it.
pub(crate) struct Pipe {
    tx: Option<SyncSender<Job>>,
    thread: Option<JoinHandle<(McapWriter, Option<McapError>)>>,
}

fn stopped() -> McapError {
    McapError::Io(std::io::Error::other("the recording's writer thread stopped"))
}

impl Pipe {
    /// Starts the thread that writes into `writer`.
    pub(crate) fn new(writer: McapWriter) -> std::io::Result<Pipe> {
        let (tx, rx) = sync_channel::<Job>(QUEUE);
        let thread = std::thread::Builder::new()
            .name("slurry-recording".into())
            .spawn(move || write_all(writer, rx))?;
        Ok(Pipe { tx: Some(tx), thread: Some(thread) })
    }

    /// Queues one message. A write that failed is reported by the next [`Pipe::flush`] or by
    /// [`Pipe::into_writer`].
    pub(crate) fn write(&self, header: MessageHeader, data: Vec<u8>) -> Result<(), McapError> {
        let tx = self.tx.as_ref().ok_or_else(stopped)?;
        tx.send(Job::Message(header, data)).map_err(|_| stopped())
    }

    /// Closes the open chunk once every message queued before has been written.
    pub(crate) fn flush(&self) -> Result<(), McapError> {
        let tx = self.tx.as_ref().ok_or_else(stopped)?;
        let (reply, answer) = sync_channel(1);
        tx.send(Job::Flush(reply)).map_err(|_| stopped())?;
        answer.recv().map_err(|_| stopped())?
    }

    /// Waits for every queued message to be written and takes the writer back.
    pub(crate) fn into_writer(mut self) -> Result<McapWriter, McapError> {
        self.tx = None;
        let thread = self.thread.take().ok_or_else(stopped)?;
        match thread.join() {
            Ok((writer, None)) => Ok(writer),
            Ok((_, Some(e))) => Err(e),
            Err(_) => Err(stopped()),
        }
    }
}

/// The writer thread: every job in order; after a failed write, the later messages are
/// dropped and the failure is the answer to the next flush and to the end.
fn write_all(mut writer: McapWriter, rx: Receiver<Job>) -> (McapWriter, Option<McapError>) {
    let mut failed: Option<McapError> = None;
    let mut broken = false;
    for job in rx {
        match job {
            Job::Message(header, data) if !broken => {
                if let Err(e) = writer.write_to_known_channel(&header, &data) {
                    failed = Some(e);
                    broken = true;
                }
            }
            Job::Message(..) => {}
            Job::Flush(reply) => {
                let r = match failed.take() {
                    Some(e) => Err(e),
                    None if broken => Err(stopped()),
                    None => writer.flush(),
                };
                if r.is_err() {
                    broken = true;
                }
                // The caller may have gone (its run failed): nothing to tell then.
                let _ = reply.send(r);
            }
        }
    }
    let failed = failed.or_else(|| broken.then(stopped));
    (writer, failed)
}
