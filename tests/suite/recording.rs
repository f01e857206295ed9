//! The MCAP recording, read back with the `mcap` crate's reader: every channel with its schema,
//! one message per logged step, log time = publish time = the message's own timestamp =
//! simulated time, the metadata and the attachment, and a valid file for runs that diverge or
//! are stopped.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde_json::Value;
use slurry::coupling::{Control, Frame, Observer, RunStatus};
use slurry::output::{OutputError, Recorder, RecorderInfo};
use slurry::scenario::{self, Validated, ValidationLimits};

fn scene(name: &str, sets: &[&str]) -> Validated {
    let mut v = scenario::parse_value(scenario::bundled(name).expect("bundled")).expect("json");
    for s in sets {
        scenario::apply_override(&mut v, s).expect("override");
    }
    scenario::from_value(v, &ValidationLimits::default()).expect("valid")
}

/// The settling disk with IMB on a coarse lattice (h = 0.4 mm), 30 steps reported every 7,
/// with `sets` applied last.
fn coarse_settling(sets: &[&str]) -> Validated {
    let base = [
        "domain.spacing=0.0004",
        "time.duration=0.048",
        "coupling.method=\"imb\"",
        "output.every=7",
    ];
    let all: Vec<&str> = base.iter().chain(sets).copied().collect();
    scene("settling-disk", &all)
}

fn out_path(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("slurry-recording-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    dir.join(format!("{tag}.mcap"))
}

/// Stops the run after `after` frames (as a cancellation would).
struct StopAfter {
    rec: Recorder,
    after: usize,
    seen: usize,
}

impl Observer for StopAfter {
    type Error = OutputError;
    fn observe(&mut self, f: &Frame<'_>) -> Result<Control, OutputError> {
        self.rec.observe(f)?;
        self.seen += 1;
        Ok(if self.seen >= self.after { Control::Stop } else { Control::Continue })
    }
}

struct Read {
    bytes: Vec<u8>,
    topics: BTreeMap<String, (String, String)>,
    messages: BTreeMap<String, Vec<(u64, u64, Vec<u8>)>>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    attachments: Vec<String>,
}

fn read(path: &std::path::Path) -> Read {
    let bytes = std::fs::read(path).expect("read mcap");
    let summary = mcap::Summary::read(&bytes).expect("summary").expect("has summary");
    assert!(!summary.chunk_indexes.is_empty(), "chunk indexes");
    let stats = summary.stats.clone().expect("statistics");
    let topics = summary
        .channels
        .values()
        .map(|c| {
            let schema = c.schema.as_ref().map_or(String::new(), |s| s.name.clone());
            (c.topic.clone(), (c.message_encoding.clone(), schema))
        })
        .collect();
    let mut messages: BTreeMap<String, Vec<(u64, u64, Vec<u8>)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).expect("stream") {
        let m = m.expect("message");
        messages.entry(m.channel.topic.clone()).or_default().push((
            m.log_time,
            m.publish_time,
            m.data.into_owned(),
        ));
    }
    let total: usize = messages.values().map(Vec::len).sum();
    assert_eq!(total as u64, stats.message_count);
    let metadata = summary
        .metadata_indexes
        .iter()
        .map(|i| {
            let m = mcap::read::metadata(&bytes, i).expect("metadata");
            (m.name, m.metadata)
        })
        .collect();
    let attachments = summary
        .attachment_indexes
        .iter()
        .map(|i| mcap::read::attachment(&bytes, i).expect("attachment").name)
        .collect();
    Read { bytes, topics, messages, metadata, attachments }
}

fn json_ns(data: &[u8]) -> (u64, Value) {
    let v: Value = serde_json::from_slice(data).expect("json message");
    let ns = v["timestamp"]["sec"].as_u64().expect("sec") * 1_000_000_000
        + v["timestamp"]["nsec"].as_u64().expect("nsec");
    (ns, v)
}

#[test]
fn a_settling_disk_recording_has_every_channel_and_step() {
    // IBM at h = 0.2 mm (D/h = 12.5), 40 steps, every step logged, fields every 10.
    let v = scene(
        "settling-disk",
        &[
            "domain.spacing=0.0002",
            "time.duration=0.016",
            "coupling.method=\"ibm\"",
            "output.every=1",
            "output.fields_every=10",
            "output.force_arrows=true",
            "output.fields=[\"speed\",\"vorticity\",\"solid_fraction\"]",
        ],
    );
    let steps = v.derived.steps;
    assert_eq!(steps, 40);
    let path = out_path("settling");
    let mut rec = Recorder::create(&path, &v, &RecorderInfo::default()).expect("create");
    let mut sim = v.build().expect("build");
    let report = sim.run(&mut rec);
    assert_eq!(report.status, RunStatus::Completed);
    let done = rec.finish(&report).expect("finish");
    assert_eq!(done, path);
    assert!(!path.with_extension("mcap.partial").exists());
    let r = read(&path);

    let expect = [
        ("/particles", "json", "slurry.Particles"),
        ("/solver/stats", "json", "slurry.SolverStats"),
        ("/scene/particles", "protobuf", "foxglove.SceneUpdate"),
        ("/scene/domain", "protobuf", "foxglove.SceneUpdate"),
        ("/fluid/grid", "protobuf", "foxglove.Grid"),
        ("/log", "protobuf", "foxglove.Log"),
    ];
    for (topic, enc, schema) in expect {
        assert_eq!(r.topics.get(topic), Some(&(enc.to_string(), schema.to_string())), "{topic}");
    }
    let count = |t: &str| r.messages.get(t).map_or(0, Vec::len) as u64;
    // The initial state and every step.
    assert_eq!(count("/particles"), steps + 1);
    assert_eq!(count("/solver/stats"), steps + 1);
    assert_eq!(count("/scene/particles"), steps + 1);
    assert_eq!(count("/scene/domain"), 1);
    assert_eq!(count("/fluid/grid"), steps / 10 + 1);

    let dt_ns = 1e9 * v.derived.dt;
    for topic in ["/particles", "/solver/stats"] {
        let mut prev = None;
        for (log, publish, data) in &r.messages[topic] {
            let (ns, msg) = json_ns(data);
            assert_eq!((*log, *publish), (ns, ns), "{topic}");
            let step = msg["step"].as_u64().expect("step");
            assert_eq!(ns, (step as f64 * dt_ns).round() as u64, "{topic}: simulated time");
            assert!(prev.is_none_or(|p| p < ns), "{topic}: times increase");
            prev = Some(ns);
        }
    }
    // The initial state has no IBM iteration to report.
    let (_, first) = json_ns(&r.messages["/particles"][0].2);
    assert!(first["particles"][0].get("ibm_iterations").is_none(), "{first}");
    // The disk falls: its velocity in the last message is downward, with IBM statistics.
    let (_, last) = json_ns(&r.messages["/particles"].last().expect("last").2);
    let p0 = &last["particles"][0];
    assert!(p0["velocity"]["y"].as_f64().expect("vy") < 0.0, "{p0}");
    assert!(p0["ibm_iterations"].as_u64().expect("iterations") >= 1);
    assert!(p0["hydro_force"]["y"].as_f64().expect("fy") > 0.0, "drag opposes the fall");
    let (_, stats) = json_ns(&r.messages["/solver/stats"][0].2);
    assert!(stats["max_mach"].is_number() && stats["mass"].as_f64().expect("mass") > 0.0);

    // Protobuf messages decode as the Foxglove types, stamped with their log time.
    use foxglove::Decode;
    for (log, _, data) in &r.messages["/fluid/grid"] {
        let g = foxglove::messages::Grid::decode(data.as_slice()).expect("grid");
        let ts = g.timestamp.expect("stamp");
        assert_eq!(u64::from(ts.sec()) * 1_000_000_000 + u64::from(ts.nsec()), *log);
        assert_eq!(g.fields.len(), 3);
        assert_eq!(g.cell_stride, 12);
        assert_eq!(g.data.len() as u32 % g.row_stride, 0);
        assert_eq!(g.column_count as usize, v.derived.nx);
    }
    let scene =
        foxglove::messages::SceneUpdate::decode(r.messages["/scene/particles"][5].2.as_slice())
            .expect("scene");
    assert_eq!(scene.entities.len(), 1);
    assert_eq!(scene.entities[0].id, "particle/0");
    assert_eq!(scene.entities[0].arrows.len(), 1);

    let meta = &r.metadata["scenario"];
    assert_eq!(meta["nx"], v.derived.nx.to_string());
    assert_eq!(meta["coupling"], "ibm");
    assert_eq!(meta["particles"], "1");
    // Every field with a unit has it in `units`, by the path a viewer's Plot takes.
    let units = &r.metadata["units"];
    assert_eq!(units["/particles.particles[:].velocity"], "m/s");
    assert_eq!(units["/particles.particles[:].hydro_force"], "N/m");
    assert_eq!(units["/solver/stats.stage_ms.fluid"], "ms");
    assert_eq!(units["/fluid/grid.speed"], "m/s");
    assert!(units["time"].contains("1970-01-01"), "{}", units["time"]);
    assert_eq!(r.metadata["result"]["status"], "completed");
    assert_eq!(r.metadata["result"]["steps"], steps.to_string());
    assert_eq!(r.attachments, vec!["scenario.json".to_string()]);
    assert!(!r.bytes.is_empty());
    std::fs::remove_file(&path).expect("clean up");
}

#[test]
fn a_diverged_run_still_finishes_a_readable_file_that_says_why() {
    let v = scene(
        "poiseuille-channel",
        &[
            "time.tau=0.5001",
            "time.duration=2e-4",
            "fluid.collision=\"bgk\"",
            "fluid.body_force=[1e11,0]",
            "fluid.expected_peak_velocity=1e-4",
            "monitor.every=10",
            "output.every=5",
        ],
    );
    let path = out_path("diverged");
    let mut rec = Recorder::create(&path, &v, &RecorderInfo::default()).expect("create");
    let report = v.build().expect("build").run(&mut rec);
    let RunStatus::Diverged(_) = &report.status else { panic!("{:?}", report.status) };
    rec.finish(&report).expect("finish");
    let r = read(&path);
    assert_eq!(r.metadata["result"]["status"], "diverged");
    assert!(
        r.metadata["result"]["reason"].contains("mach")
            || r.metadata["result"]["reason"].contains("density")
    );
    assert!(!r.topics.contains_key("/particles"), "no particles, no particle channel");
    // The stats up to the last healthy step, none of them NaN, and the error in /log.
    let stats = &r.messages["/solver/stats"];
    assert!(stats.len() >= 2);
    for (_, _, d) in stats {
        // A non-finite number would be written as null.
        assert!(!String::from_utf8_lossy(d).contains("null"));
    }
    use foxglove::Decode;
    let logs: Vec<_> = r.messages["/log"]
        .iter()
        .map(|(_, _, d)| foxglove::messages::Log::decode(d.as_slice()).expect("log"))
        .collect();
    let err = logs.iter().find(|l| l.level == 4).expect("an error in /log");
    assert_eq!(err.name, "lbm");
    assert!(err.message.contains("step"), "{}", err.message);
    // The log tells the story: the scene at the start, how and how fast it ended at the end.
    let (first, last) = (logs.first().expect("first"), logs.last().expect("last"));
    assert_eq!((first.level, first.name.as_str()), (2, "run"), "info");
    let n = v.derived.nx.to_string();
    assert!(
        first.message.starts_with("start: ") && first.message.contains(&n),
        "{}",
        first.message
    );
    assert!(first.message.contains("cell updates"), "{}", first.message);
    assert_eq!((last.level, last.name.as_str()), (2, "run"));
    assert!(
        last.message.starts_with(&format!("end: diverged after {} of", report.steps))
            && last.message.contains("MLUPS"),
        "{}",
        last.message
    );
    std::fs::remove_file(&path).expect("clean up");
}

#[test]
fn a_stopped_run_is_valid_up_to_its_last_step_and_unasked_channels_are_absent() {
    let v = scene(
        "settling-disk",
        &[
            "domain.spacing=0.0004",
            "time.duration=0.032",
            "coupling.method=\"imb\"",
            "output.every=2",
            "output.fields=[]",
            "output.scene=false",
        ],
    );
    let path = out_path("stopped");
    let rec = Recorder::create(&path, &v, &RecorderInfo::default()).expect("create");
    let mut obs = StopAfter { rec, after: 6, seen: 0 };
    let report = v.build().expect("build").run(&mut obs);
    assert_eq!(report.status, RunStatus::Stopped);
    assert_eq!(report.steps, 10);
    obs.rec.finish(&report).expect("finish");
    let r = read(&path);
    assert_eq!(r.metadata["result"]["status"], "stopped");
    for absent in ["/fluid/grid", "/scene/particles", "/scene/domain"] {
        assert!(!r.topics.contains_key(absent), "{absent}");
    }
    assert_eq!(r.messages["/particles"].len(), 6);
    let (ns, _) = json_ns(&r.messages["/particles"].last().expect("last").2);
    assert_eq!(ns, (10.0 * v.derived.dt * 1e9).round() as u64);
    std::fs::remove_file(&path).expect("clean up");
}

#[test]
fn a_scene_records_the_disks_and_fields_it_names_and_no_others() {
    // Two moving disks side by side; the second recorded, with its position and velocity only.
    let two = "particles=[{\"type\":\"disk\",\"position\":[0.006,0.04],\"radius\":0.00125,\"density\":1010},{\"type\":\"disk\",\"position\":[0.014,0.04],\"radius\":0.00125,\"density\":1010}]";
    let v = coarse_settling(&[
        two,
        "output.particle_ids=[1]",
        "output.particle_fields=[\"velocity\",\"position\"]",
        "output.fields=[]",
    ]);
    let path = out_path("chosen");
    let rec = Recorder::create(&path, &v, &RecorderInfo::default()).expect("create");
    let mut obs = StopAfter { rec, after: 3, seen: 0 };
    let report = v.build().expect("build").run(&mut obs);
    obs.rec.finish(&report).expect("finish");
    let r = read(&path);
    assert_eq!(r.messages["/particles"].len(), 3);
    for (_, _, data) in &r.messages["/particles"] {
        let (_, m) = json_ns(data);
        let disks = m["particles"].as_array().expect("particles");
        assert_eq!(disks.len(), 1, "{m}");
        let d = disks[0].as_object().expect("disk");
        assert_eq!(d["id"], 1);
        let mut keys: Vec<&str> = d.keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(keys, ["fixed", "id", "position", "radius", "velocity"]);
        assert!((d["position"]["x"].as_f64().expect("x") - 0.014).abs() < 1e-3);
    }
    use foxglove::Decode;
    for (_, _, data) in &r.messages["/scene/particles"] {
        let u = foxglove::messages::SceneUpdate::decode(data.as_slice()).expect("scene");
        let ids: Vec<&str> = u.entities.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids, ["particle/1"]);
    }
    std::fs::remove_file(&path).expect("clean up");
}

#[test]
fn monitor_steps_between_reported_ones_add_statistics_only() {
    let v = coarse_settling(&["monitor.every=5", "output.fields=[]"]);
    assert_eq!(v.derived.steps, 30);
    let path = out_path("monitor");
    let mut rec = Recorder::create(&path, &v, &RecorderInfo::default()).expect("create");
    let report = v.build().expect("build").run(&mut rec);
    rec.finish(&report).expect("finish");
    let r = read(&path);
    let steps = |t: &str| -> Vec<u64> {
        r.messages[t].iter().map(|(_, _, d)| json_ns(d).1["step"].as_u64().expect("step")).collect()
    };
    assert_eq!(steps("/particles"), vec![0, 7, 14, 21, 28, 30]);
    assert_eq!(steps("/solver/stats"), vec![0, 5, 7, 10, 14, 15, 20, 21, 25, 28, 30]);
    // Field statistics exactly on the monitor steps (and at the start and end).
    for (_, _, d) in &r.messages["/solver/stats"] {
        let (_, m) = json_ns(d);
        let step = m["step"].as_u64().expect("step");
        let monitored = step % 5 == 0 || step == 30;
        assert_eq!(m.get("max_mach").is_some(), monitored, "step {step}");
    }
    std::fs::remove_file(&path).expect("clean up");
}

#[test]
fn the_final_state_is_in_the_fluid_grid_whatever_the_interval() {
    // 30 steps with fields every 7: the grids at 0, 7, 14, 21, 28 and the last step, 30.
    let v = coarse_settling(&["output.fields_every=7", "output.fields=[\"speed\"]"]);
    assert_eq!(v.derived.steps, 30);
    let path = out_path("final-grid");
    let mut rec = Recorder::create(&path, &v, &RecorderInfo::default()).expect("create");
    let report = v.build().expect("build").run(&mut rec);
    assert_eq!(report.status, RunStatus::Completed);
    rec.finish(&report).expect("finish");
    let r = read(&path);
    let dt_ns = 1e9 * v.derived.dt;
    let want: Vec<u64> =
        [0u64, 7, 14, 21, 28, 30].iter().map(|&s| (s as f64 * dt_ns).round() as u64).collect();
    let got: Vec<u64> = r.messages["/fluid/grid"].iter().map(|(log, _, _)| *log).collect();
    assert_eq!(got, want);
    std::fs::remove_file(&path).expect("clean up");
}

/// Follows a Lichtblick message path (`/topic.a.b`, `.list[:]{id==K}.c`) in one decoded
/// message; the numbers it reaches.
fn follow(v: &Value, path: &str) -> Vec<f64> {
    let mut here = vec![v.clone()];
    for part in path.split('.') {
        let (name, filter) = match part.split_once("[:]") {
            Some((n, f)) => (n, Some(f)),
            None => (part, None),
        };
        here = here.iter().map(|h| h[name].clone()).collect();
        if let Some(f) = filter {
            let (key, want) = f
                .trim_start_matches('{')
                .trim_end_matches('}')
                .split_once("==")
                .expect("a filter key==value");
            let want: i64 = want.parse().expect("an integer filter");
            here = here
                .iter()
                .flat_map(|h| h.as_array().cloned().unwrap_or_default())
                .filter(|e| e[key].as_i64() == Some(want))
                .collect();
        }
    }
    here.iter().filter_map(Value::as_f64).collect()
}

#[test]
fn the_layout_beside_a_recording_shows_what_it_recorded() {
    let v = scene(
        "settling-disk",
        &[
            "domain.spacing=0.0004",
            "time.duration=0.048",
            "coupling.method=\"ibm\"",
            "output.every=5",
            "output.fields_every=10",
            "output.fields=[\"speed\",\"vorticity\"]",
        ],
    );
    let path = out_path("layout");
    let mut rec = Recorder::create(&path, &v, &RecorderInfo::default()).expect("create");
    let mut sim = v.build().expect("build");
    let report = sim.run(&mut rec);
    assert_eq!(report.status, RunStatus::Completed);
    rec.finish(&report).expect("finish");
    let layout_path = slurry::output::recorder::layout_path(&path);
    assert!(layout_path.to_string_lossy().ends_with("layout.layout.json"));
    let layout: Value =
        serde_json::from_slice(&std::fs::read(&layout_path).expect("layout written"))
            .expect("json");
    let r = read(&path);
    let config = layout["configById"].as_object().expect("panels");
    // The 3D panel's topics are recorded channels; the grid's colours span the recorded speed.
    let three_d = &config["3D!scene"];
    for topic in three_d["topics"].as_object().expect("topics").keys() {
        assert!(r.topics.contains_key(topic), "{topic} is not in the recording");
    }
    let mut peak = 0f32;
    for (_, _, data) in &r.messages["/fluid/grid"] {
        use foxglove::Decode;
        let g = foxglove::messages::Grid::decode(data.as_slice()).expect("grid");
        assert_eq!(g.fields[0].name, "speed");
        let stride = g.cell_stride as usize;
        for cell in g.data.chunks_exact(stride) {
            peak = peak.max(f32::from_le_bytes([cell[0], cell[1], cell[2], cell[3]]));
        }
    }
    let grid = &three_d["topics"]["/fluid/grid"];
    assert_eq!(grid["colorField"], "speed");
    assert!(peak > 0.0);
    assert_eq!(grid["maxValue"].as_f64(), Some(f64::from(peak)), "0 to the run's peak speed");
    assert_eq!(grid["minValue"].as_f64(), Some(0.0));
    // The camera sees the whole 2 cm × 6 cm box.
    let cam = &three_d["cameraState"];
    assert!(cam["distance"].as_f64().expect("distance") >= 0.06);
    // Every plotted path reaches a number in the recorded messages of its topic.
    let mut plotted = 0;
    for (id, panel) in config {
        let Some(paths) = panel["paths"].as_array() else { continue };
        for p in paths {
            let value = p["value"].as_str().expect("path");
            let (topic, rest) = value[1..].split_once('.').expect("topic.field");
            let topic = format!("/{topic}");
            let msgs = r.messages.get(&topic).unwrap_or_else(|| panic!("{id}: no {topic}"));
            // (Some statistics are on monitor steps only: at least one message has it, and
            // none has more than one value.)
            let reached: Vec<Vec<f64>> =
                msgs.iter().map(|m| follow(&json_ns(&m.2).1, rest)).collect();
            assert!(reached.iter().all(|g| g.len() <= 1), "{id}: {value}: {reached:?}");
            assert!(reached.iter().any(|g| g.len() == 1), "{id}: {value} reaches no number");
            plotted += 1;
        }
    }
    assert_eq!(plotted, 2 + 2 + 2 + 2 + 1 + 1, "velocity, position, force, IBM, residual, mass");
    assert_eq!(config["RosOut!log"]["topicToRender"], "/log");
    assert!(r.topics.contains_key("/log"));
}
