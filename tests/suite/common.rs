//! Helpers more than one test module uses.

use serde_json::Value;
use slurry::coupling::{Control, Frame};
use slurry::run::{Progress, Watch};

/// The `/particles` and `/solver/stats` messages of the recording `bytes` as (topic, log time,
/// JSON), without the fields that hold wall time: what two runs of one scene must share.
pub fn physics_messages(bytes: &[u8]) -> Vec<(String, u64, Value)> {
    mcap::MessageStream::new(bytes)
        .expect("stream")
        .map(|m| m.expect("message"))
        .filter(|m| m.channel.topic == "/particles" || m.channel.topic == "/solver/stats")
        .map(|m| {
            let mut doc: Value = serde_json::from_slice(&m.data).expect("json");
            if let Some(o) = doc.as_object_mut() {
                for k in ["wall_time_s", "step_wall_time_ms", "mlups", "stage_ms"] {
                    o.remove(k);
                }
            }
            (m.channel.topic.clone(), m.log_time, doc)
        })
        .collect()
}

/// Stops a run at its first frame at or after a step (a user's Ctrl-C, a cancelled job).
pub struct StopAt(pub u64);

impl Watch for StopAt {
    fn frame(&mut self, frame: &Frame<'_>, _: &Progress) -> Control {
        if frame.step >= self.0 { Control::Stop } else { Control::Continue }
    }
}
