//! Recordings that survive their writer: a recording cut anywhere (as a killed process leaves
//! its `.partial` file) is repaired into a file the `mcap` crate's indexed reader opens, holding
//! exactly the messages of the complete chunks before the cut, in order, with `result`
//! metadata that says the run was interrupted. A run with checkpoints closes a chunk at each,
//! so the recording up to a checkpoint's step survives the process.

use crate::common::{StopAt, physics_messages};
use slurry::output::{RecorderInfo, recover};
use slurry::run::Pipeline;
use slurry::scenario::{self, CheckpointPlan, ValidationLimits};

/// (topic, log time, payload) of every message of `bytes`, read through the summary's index.
fn messages(bytes: &[u8]) -> Vec<(String, u64, Vec<u8>)> {
    mcap::Summary::read(bytes).expect("summary").expect("has a summary");
    mcap::MessageStream::new(bytes)
        .expect("stream")
        .map(|m| {
            let m = m.expect("message");
            (m.channel.topic.clone(), m.log_time, m.data.into_owned())
        })
        .collect()
}

fn result_status(bytes: &[u8]) -> String {
    let summary = mcap::Summary::read(bytes).expect("summary").expect("has a summary");
    let index =
        summary.metadata_indexes.iter().find(|m| m.name == "result").expect("result metadata");
    let m = mcap::read::metadata(bytes, index).expect("metadata");
    m.metadata["status"].clone()
}

#[test]
fn a_recording_cut_anywhere_is_repaired_to_the_messages_before_the_cut() {
    let dir = std::env::temp_dir().join(format!("slurry-recover-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let mut value =
        scenario::parse_value(scenario::bundled("settling-disk").expect("bundled")).expect("json");
    for s in ["domain.spacing=0.0004", "time.duration=0.06", "output.every=2"] {
        scenario::apply_override(&mut value, s).expect("override");
    }
    let v = scenario::from_value(value, &ValidationLimits::default()).expect("valid");
    let path = dir.join("run.mcap");
    // A checkpoint every 8 steps closes a chunk there.
    let plan = CheckpointPlan { every: Some(8), interval_s: None };
    Pipeline::new(&v)
        .record(path.clone(), RecorderInfo::default())
        .checkpoint(dir.join("run.checkpoint"), plan)
        .run(&mut ())
        .expect("run");
    let full = std::fs::read(&path).expect("recording");
    let all = messages(&full);
    let chunks = mcap::Summary::read(&full).expect("summary").expect("summary").chunk_indexes.len();
    assert!(chunks >= 5, "{chunks} chunks");
    let (mut last_kept, mut partly) = (0, 0);
    for k in 1..=24 {
        let cut = full.len() * k / 25;
        let partial = dir.join("cut.mcap.partial");
        std::fs::write(&partial, &full[..cut]).expect("write");
        let out = dir.join("cut.mcap");
        let r = recover(&partial, &out).expect("recover");
        let bytes = std::fs::read(&out).expect("repaired");
        let kept = messages(&bytes);
        assert_eq!(kept.len() as u64, r.messages);
        assert!(kept.len() >= last_kept, "a longer cut keeps no fewer messages");
        assert_eq!(
            kept[..],
            all[..kept.len()],
            "cut at {cut}: the messages before the cut, in order"
        );
        if r.was_complete {
            // Cut in the summary section, after the data: every message, the run's own result.
            assert_eq!((kept.len(), result_status(&bytes).as_str()), (all.len(), "completed"));
        } else {
            assert_eq!(result_status(&bytes), "interrupted");
            partly += usize::from(!kept.is_empty() && kept.len() < all.len());
        }
        last_kept = kept.len();
    }
    assert!(partly >= 15, "{partly} of 24 cuts kept part of the {} messages", all.len());
    // A complete recording is rewritten as it was, with its own result.
    let r = recover(&path, &dir.join("again.mcap")).expect("recover");
    let again = std::fs::read(dir.join("again.mcap")).expect("read");
    assert!(r.was_complete);
    assert_eq!(messages(&again), all);
    assert_eq!(result_status(&again), "completed");
    std::fs::remove_dir_all(&dir).expect("clean");
}

#[test]
fn a_resumed_run_continues_its_recording_with_every_step_once() {
    let dir = std::env::temp_dir().join(format!("slurry-continue-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let mut value =
        scenario::parse_value(scenario::bundled("settling-disk").expect("bundled")).expect("json");
    for s in ["domain.spacing=0.0004", "time.duration=0.06", "output.every=4"] {
        scenario::apply_override(&mut value, s).expect("override");
    }
    let v = scenario::from_value(value, &ValidationLimits::default()).expect("valid");
    let straight = dir.join("straight.mcap");
    Pipeline::new(&v).record(straight.clone(), RecorderInfo::default()).run(&mut ()).expect("run");
    // Stopped at step 32 with checkpoints every 12: the stop writes one at 32, after the
    // recording ended there.
    let (path, ck) = (dir.join("run.mcap"), dir.join("run.checkpoint"));
    let plan = CheckpointPlan { every: Some(12), interval_s: None };
    let stopped = Pipeline::new(&v)
        .record(path.clone(), RecorderInfo::default())
        .checkpoint(ck.clone(), plan)
        .run(&mut StopAt(30))
        .expect("run");
    assert_eq!(stopped.report.steps, 32);
    let c = slurry::output::Checkpoint::read(&ck).expect("checkpoint");
    assert_eq!(c.step, 32);
    // The same stopped recording as a killed run leaves it: `.partial`, its tail cut off.
    let stopped_bytes = std::fs::read(&path).expect("read");
    let cut = dir.join("killed.mcap");
    std::fs::write(dir.join("killed.mcap.partial"), &stopped_bytes[..stopped_bytes.len() - 100])
        .expect("write");
    let reference = physics_messages(&std::fs::read(&straight).expect("recording"));
    assert!(reference.len() > 20);
    for target in [&path, &cut] {
        let resumed = Pipeline::new(&v)
            .record(target.clone(), RecorderInfo::default())
            .resume(ck.clone(), c.clone())
            .run(&mut ())
            .expect("resume");
        assert!(resumed.recording.expect("recorded").is_ok());
        let mut partial = target.as_os_str().to_owned();
        partial.push(".partial");
        assert!(!std::path::Path::new(&partial).exists());
        let continued = physics_messages(&std::fs::read(target).expect("recording"));
        assert_eq!(reference.len(), continued.len(), "every reported step once");
        for (x, y) in reference.iter().zip(&continued) {
            assert_eq!(x, y);
        }
        assert_eq!(result_status(&std::fs::read(target).expect("read")), "completed");
    }
    std::fs::remove_dir_all(&dir).expect("clean");
}
