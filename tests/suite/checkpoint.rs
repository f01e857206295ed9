//! Checkpoints: a run stopped after a checkpoint and resumed from it ends in the same state,
//! bit for bit, as the run that went straight through: every population, every particle
//! field, the contact springs, the IBM forcing's memory and the summary's figures; on another
//! thread count too. Both couplings, both storage precisions. A checkpoint that does not
//! belong to the scenario is refused with the reason.
//!
//! The scene: a closed 3 mm box of a viscous liquid at 60 × 60 cells, two heavy disks in
//! contact with each other and the lower one with the floor from the first step (so the
//! tangential springs of disk–disk and wall contacts carry across the checkpoint), moving and
//! spinning, under gravity.

use std::process::Command;

use crate::common::StopAt;
use serde_json::{Value, json};
use slurry::coupling::{Control, Frame, NullObserver, Observer, RunReport, RunStatus};
use slurry::output::CheckpointError;
use slurry::run::{Pipeline, RunError};
use slurry::scenario::{self, Validated, ValidationLimits};
use slurry::state::{State, StateError, Values};

/// 200 steps of 2.5e-5 s.
fn scene(method: &str, precision: &str) -> Value {
    json!({
      "version": 1,
      "name": "two-disks-in-contact",
      "domain": {
        "width": 0.003, "height": 0.003, "spacing": 5e-5,
        "boundaries": {
          "left": { "type": "wall" }, "right": { "type": "wall" },
          "bottom": { "type": "wall" }, "top": { "type": "wall" }
        }
      },
      "fluid": { "density": 1000.0, "viscosity": 1e-5, "collision": "trt",
                 "precision": precision, "expected_peak_velocity": 0.05 },
      "time": { "tau": 0.8, "duration": 0.005 },
      "particles": [
        { "type": "disk", "position": [0.0015, 0.0003], "radius": 0.0003, "density": 2500.0,
          "velocity": [0.01, 0.0], "omega": 5.0 },
        { "type": "disk", "position": [0.00162, 0.000897], "radius": 0.0003, "density": 2500.0,
          "velocity": [-0.02, 0.0], "omega": -5.0 }
      ],
      "coupling": { "method": method },
      "output": { "every": 40 },
      "monitor": { "every": 50 }
    })
}

fn valid(value: Value) -> Validated {
    scenario::from_value(value, &ValidationLimits::default()).expect("valid")
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool")
}

/// Takes the state after step `at` and stops the run at `stop`, as a killed run would end
/// some steps after its last checkpoint.
struct StopAfter {
    at: u64,
    stop: u64,
    state: Option<State>,
}

impl Observer for StopAfter {
    type Error = std::convert::Infallible;
    fn observe(&mut self, frame: &Frame<'_>) -> Result<Control, Self::Error> {
        Ok(if frame.step >= self.stop { Control::Stop } else { Control::Continue })
    }
    fn wants_state(&mut self, step: u64) -> bool {
        step == self.at
    }
    fn state(&mut self, _step: u64, state: State, _copy_s: f64) -> Result<Control, Self::Error> {
        self.state = Some(state);
        Ok(Control::Continue)
    }
}

/// The state as bits, the stage wall times left out.
fn bits(s: &State) -> Vec<(String, Vec<u64>)> {
    s.entries
        .iter()
        .filter(|(n, _)| n != "timings.stage_ns")
        .map(|(n, v)| {
            let b = match v {
                Values::F64(x) => x.iter().map(|f| f.to_bits()).collect(),
                Values::F32(x) => x.iter().map(|f| u64::from(f.to_bits())).collect(),
                Values::U64(x) => x.clone(),
            };
            (n.clone(), b)
        })
        .collect()
}

fn entry<'a>(s: &'a State, name: &str) -> &'a Values {
    &s.entries.iter().find(|(n, _)| n == name).unwrap_or_else(|| panic!("no {name}")).1
}

/// The report's figures that do not depend on wall time.
fn figures(r: &RunReport) -> String {
    format!("{} {:?} {:?} {:?} {:?}", r.steps, r.final_stats, r.mass_drift, r.particles, r.sim_time)
}

fn straight_and_resumed(method: &str, precision: &str) {
    let v = valid(scene(method, precision));
    let total = v.derived.steps;
    assert_eq!(total, 200);
    // Straight through, on two threads.
    let mut a = v.build().expect("build");
    let ra = pool(2).install(|| a.run(&mut NullObserver));
    assert!(matches!(ra.status, RunStatus::Completed), "{:?}", ra.status);
    let end_a = a.save_state();
    // Checkpoint after step 100, stopped at 160, resumed in a new simulation on one thread.
    let mut b = v.build().expect("build");
    let mut stop = StopAfter { at: 100, stop: 160, state: None };
    let rb = pool(2).install(|| b.run(&mut stop));
    assert!(matches!(rb.status, RunStatus::Stopped) && rb.steps == 160, "{:?}", rb.status);
    let saved = stop.state.expect("a checkpoint at step 100");
    assert!(!entry(&saved, "dem.history_key").is_empty(), "contacts open at the checkpoint");
    let mut forgot = saved.clone();
    let mut c = v.build().expect("build");
    c.restore(saved).expect("restore");
    assert_eq!(c.fluid().steps(), 100);
    let rc = pool(1).install(|| c.run(&mut NullObserver));
    assert!(matches!(rc.status, RunStatus::Completed), "{:?}", rc.status);
    let end_c = c.save_state();
    let (ba, bc) = (bits(&end_a), bits(&end_c));
    assert_eq!(ba.len(), bc.len());
    for ((na, xa), (nc, xc)) in ba.iter().zip(&bc) {
        assert_eq!(na, nc);
        assert!(xa == xc, "{method}/{precision}: `{na}` differs after resuming");
    }
    assert_eq!(figures(&ra), figures(&rc), "{method}/{precision}: the report's figures");
    // The comparison can fail: the same resume with the contact springs forgotten ends
    // elsewhere.
    for (n, v) in forgot.entries.iter_mut() {
        if let (true, Values::F64(xi)) = (n == "dem.history_xi", v) {
            xi.iter_mut().for_each(|x| *x = 0.0);
        }
    }
    let mut d = v.build().expect("build");
    d.restore(forgot).expect("restore");
    pool(1).install(|| d.run(&mut NullObserver));
    assert!(bits(&d.save_state()) != ba, "{method}/{precision}: the springs made no difference");
    // The run did something: the disks moved and turned.
    let (Values::F64(x), Values::F64(angle), Some(p)) =
        (entry(&end_a, "dem.position"), entry(&end_a, "dem.angle"), &v.particles)
    else {
        panic!("positions and angles are f64");
    };
    let moved = (0..2)
        .map(|i| (x[2 * i] - p.disks[i].position.x).hypot(x[2 * i + 1] - p.disks[i].position.y))
        .fold(0.0, f64::max);
    let turned = (0..2).map(|i| (angle[i] - p.disks[i].angle).abs()).fold(0.0, f64::max);
    assert!(moved > 1e-7 && turned > 1e-4, "{method}: moved {moved} m, turned {turned} rad");
}

#[test]
fn a_resumed_run_ends_bit_for_bit_as_the_straight_one_imb_f64() {
    straight_and_resumed("imb", "f64");
}

#[test]
fn a_resumed_run_ends_bit_for_bit_as_the_straight_one_ibm_f64() {
    straight_and_resumed("ibm", "f64");
}

#[test]
fn a_resumed_run_ends_bit_for_bit_as_the_straight_one_imb_f32() {
    straight_and_resumed("imb", "f32");
}

#[test]
fn a_resumed_run_ends_bit_for_bit_as_the_straight_one_ibm_f32() {
    straight_and_resumed("ibm", "f32");
}

#[test]
fn a_checkpoint_of_another_scene_is_refused_with_the_reason() {
    let dir = std::env::temp_dir().join(format!("slurry-ck-refuse-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("run.checkpoint");
    let v = valid(scene("imb", "f64"));
    let plan = scenario::CheckpointPlan { every: Some(50), interval_s: None };
    let out = Pipeline::new(&v).checkpoint(path.clone(), plan).run(&mut ()).expect("run");
    let written = out.checkpoints.expect("checkpoints");
    assert_eq!((written.written, written.last_step), (3, 150));
    let ck = slurry::output::Checkpoint::read(&path).expect("read");
    assert_eq!(ck.step, 150);
    // Another viscosity: another scenario.
    let mut other = scene("imb", "f64");
    other["fluid"]["viscosity"] = json!(2e-5);
    let w = valid(other);
    match Pipeline::new(&w).resume(path.clone(), ck.clone()).run(&mut ()) {
        Err(RunError::Resume(CheckpointError::Scenario { found, expected, .. })) => {
            assert_ne!(found, expected)
        }
        other => panic!("expected a refusal, got {:?}", other.map(|o| o.report.status)),
    }
    // The same scenario with another checkpoint schedule is the same scene.
    let mut same = scene("imb", "f64");
    same["checkpoint"] = json!({ "every": 7 });
    let resumed = Pipeline::new(&valid(same)).resume(path.clone(), ck.clone()).run(&mut ());
    let resumed = resumed.expect("resume");
    assert_eq!((resumed.resumed_from, resumed.report.steps), (Some(150), 200));
    // A state saved by another coupling does not fit: named.
    let mut ibm = valid(scene("ibm", "f64")).build().expect("build");
    let e = ibm.restore(ck.state).expect_err("refused");
    assert!(matches!(&e, StateError::Missing(n) if n.starts_with("ibm.")), "{e}");
    std::fs::remove_dir_all(&dir).expect("clean");
}

#[test]
fn a_stopped_run_leaves_a_checkpoint_of_the_step_it_stopped_after() {
    let dir = std::env::temp_dir().join(format!("slurry-ck-stop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("run.checkpoint");
    let v = valid(scene("ibm", "f64"));
    // None would be due before the end: the stop writes the only one.
    let plan = scenario::CheckpointPlan { every: Some(1000), interval_s: None };
    let out = Pipeline::new(&v).checkpoint(path.clone(), plan).run(&mut StopAt(75));
    let out = out.expect("run");
    assert!(matches!(out.report.status, RunStatus::Stopped), "{:?}", out.report.status);
    let c = out.checkpoints.expect("checkpoints");
    assert_eq!((c.written, c.last_step, out.report.steps), (1, 80, 80));
    let ck = slurry::output::Checkpoint::read(&path).expect("read");
    let resumed = Pipeline::new(&v).resume(path.clone(), ck).run(&mut ()).expect("resume");
    assert!(matches!(resumed.report.status, RunStatus::Completed));
    let straight = Pipeline::new(&v).run(&mut ()).expect("run");
    assert_eq!(figures(&resumed.report), figures(&straight.report));
    std::fs::remove_dir_all(&dir).expect("clean");
}

fn slurry() -> Command {
    Command::new(env!("CARGO_BIN_EXE_slurry"))
}

/// The summary without what depends on wall time or on which steps this process saw
/// (run-time warnings count their steps; a resumed run sees only its own).
fn physics(path: &std::path::Path) -> Value {
    let mut s: Value =
        serde_json::from_slice(&std::fs::read(path).expect("summary")).expect("json");
    let m = s.as_object_mut().expect("object");
    for k in ["wall_time", "mlups", "stage_times", "warnings"] {
        m.remove(k);
    }
    s
}

#[test]
fn cli_resume_continues_a_run_from_its_checkpoint_to_the_same_summary() {
    let dir = std::env::temp_dir().join(format!("slurry-ck-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let scene_path = dir.join("two-disks.json");
    std::fs::write(&scene_path, scene("ibm", "f64").to_string()).expect("write");
    let ck = dir.join("two.checkpoint");
    let run = |args: &[&str]| {
        let out = slurry().args(args).current_dir(&dir).output().expect("run");
        (out.status.code(), String::from_utf8_lossy(&out.stderr).into_owned())
    };
    let scene_arg = scene_path.to_str().expect("utf-8");
    let ck_arg = ck.to_str().expect("utf-8");
    let (code, err) = run(&[
        "run",
        scene_arg,
        "--quiet",
        "--no-record",
        "--summary",
        "straight.json",
        "--checkpoint",
        ck_arg,
        "--checkpoint-every",
        "60",
        // Fast enough for the run-time Mach warning, raised before the checkpoint and after.
        "--set",
        r#"fluid.initial={"type":"uniform","velocity":[0.11,0.0]}"#,
    ]);
    assert_eq!(code, Some(0), "{err}");
    let straight: Value =
        serde_json::from_slice(&std::fs::read(dir.join("straight.json")).expect("s"))
            .expect("json");
    let mach = straight["warnings"]
        .as_array()
        .expect("warnings")
        .iter()
        .find(|w| w["kind"] == "mach")
        .unwrap_or_else(|| panic!("no run-time Mach warning: {}", straight["warnings"]))
        .clone();
    let first = mach["first_step"].as_u64().expect("first step");
    assert!(first < 180 && mach["count"].as_u64() >= Some(1), "before the checkpoint: {mach}");
    assert_eq!(slurry::output::Checkpoint::read(&ck).expect("read").step, 180);
    let (code, err) = run(&["resume", ck_arg, "--no-record", "--summary", "resumed.json"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(err.contains("resuming") && err.contains("from step 180 of 200"), "{err}");
    assert_eq!(physics(&dir.join("straight.json")), physics(&dir.join("resumed.json")));
    // `run --resume` with other settings is refused, naming the reason.
    let (code, err) = run(&[
        "run",
        scene_arg,
        "--quiet",
        "--no-record",
        "--resume",
        ck_arg,
        "--set",
        "fluid.viscosity=2e-5",
    ]);
    assert_eq!(code, Some(1));
    assert!(err.contains("belongs to another scenario"), "{err}");
    // A damaged file says so.
    let mut bytes = std::fs::read(&ck).expect("read");
    let n = bytes.len();
    bytes[n / 2] ^= 0x40;
    std::fs::write(&ck, &bytes).expect("write");
    let (code, err) = run(&["resume", ck_arg, "--no-record"]);
    assert_eq!(code, Some(1));
    assert!(err.contains("is damaged") && err.contains("checksum"), "{err}");
    std::fs::remove_dir_all(&dir).expect("clean");
}

/// A process killed while it writes a checkpoint leaves the previous one whole: the write goes
/// to `FILE.tmp`, and only a finished, synced file is renamed over `FILE`.
#[test]
fn a_kill_during_a_checkpoint_write_leaves_the_previous_checkpoint_valid() {
    let dir = std::env::temp_dir().join(format!("slurry-ck-kill-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let (ck, tmp) = (dir.join("big.checkpoint"), dir.join("big.checkpoint.tmp"));
    // 1024 × 1024 cells: a 75 MB checkpoint every 5 steps, written while the run goes on.
    let args = [
        "run",
        "shear-layer",
        "--quiet",
        "--no-record",
        "--set",
        "domain.width=1.024",
        "--set",
        "domain.height=1.024",
        "--set",
        "time.duration=20",
        "--checkpoint-every",
        "5",
        "--checkpoint",
    ];
    let mut caught = false;
    for _ in 0..10 {
        let _ = std::fs::remove_file(&ck);
        let _ = std::fs::remove_file(&tmp);
        let mut child = slurry().args(args).arg(&ck).spawn().expect("spawn");
        // Wait for a first checkpoint, then for a second one being written.
        let poll = |f: &dyn Fn() -> bool| {
            (0..3000).any(|_| {
                f() || {
                    std::thread::sleep(std::time::Duration::from_millis(2));
                    false
                }
            })
        };
        let ready = poll(&|| ck.exists()) && poll(&|| tmp.exists());
        child.kill().expect("SIGKILL");
        child.wait().expect("reaped");
        assert!(ready, "no checkpoint was written");
        if tmp.exists() {
            caught = true;
            break;
        }
    }
    assert!(caught, "never killed mid-write in ten tries");
    let c = slurry::output::Checkpoint::read(&ck).expect("the previous checkpoint reads whole");
    assert!(c.step > 0 && c.step.is_multiple_of(5), "{}", c.step);
    std::fs::remove_dir_all(&dir).expect("clean");
}
