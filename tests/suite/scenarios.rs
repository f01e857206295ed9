//! Scenario files: every bundled scenario validates and runs; invalid scenarios are rejected
//! with the JSON pointer of each offending field; the published schema matches the types;
//! a diverging run stops with its diagnosis and never reports NaN.

use std::process::Command;

use serde_json::{Value, json};
use slurry::coupling::{NullObserver, RunStatus};
use slurry::lbm::Quantity;
use slurry::output::RunSummary;
use slurry::scenario::{self, ScenarioError, Severity, ValidationLimits};

fn bundled(name: &str) -> Value {
    scenario::parse_value(scenario::bundled(name).expect("bundled")).expect("json")
}

fn with(mut v: Value, sets: &[&str]) -> Value {
    for s in sets {
        scenario::apply_override(&mut v, s).expect("override");
    }
    v
}

fn error_pointers(v: Value) -> Vec<String> {
    match scenario::from_value(v, &ValidationLimits::default()) {
        Ok(_) => vec![],
        Err(e) => e
            .issues()
            .into_iter()
            .filter(|i| i.severity == Severity::Error)
            .map(|i| i.pointer)
            .collect(),
    }
}

#[test]
fn every_bundled_scenario_matches_its_file_validates_and_runs() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let mut files = 0;
    for entry in std::fs::read_dir(&dir).expect("scenarios/") {
        let path = entry.expect("entry").path();
        if path.extension().and_then(|e| e.to_str()) != Some("json") {
            continue;
        }
        files += 1;
        let name = path.file_stem().and_then(|s| s.to_str()).expect("name");
        let text = std::fs::read_to_string(&path).expect("read");
        assert_eq!(scenario::bundled(name), Some(text.as_str()), "{name} is not bundled");
        let v = scenario::parse_value(&text).expect("json");
        let valid = scenario::from_value(v.clone(), &ValidationLimits::default())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(valid.derived.steps > 0);
        // A few steps of the real scene.
        let dt = valid.derived.dt;
        let short = with(v, &[&format!("time.duration={}", 20.0 * dt)]);
        let valid = scenario::from_value(short, &ValidationLimits::default()).expect("valid");
        let mut sim = valid.build().expect("build");
        let report = sim.run(&mut NullObserver);
        assert_eq!(report.status, RunStatus::Completed, "{name}");
        assert_eq!(report.steps, 20);
        assert!(report.final_stats.max_speed.is_finite());
    }
    assert_eq!(files, scenario::BUNDLED.len());
}

#[test]
fn invalid_scenarios_name_the_offending_fields() {
    let base = bundled("poiseuille-channel");
    let cases: &[(&[&str], &[&str])] = &[
        (&["time.tau=0.5"], &["/time/tau"]),
        (&["time.dt=-1"], &["/time/dt"]),
        (&["domain.boundaries.left={\"type\":\"wall\"}"], &["/domain/boundaries/right"]),
        (&["fluid.body_force=[1e6,0]"], &["/time/tau"]),
        (&["domain.spacing=1e-8"], &["/domain/spacing"]),
        (&["domain.width=0.00051"], &["/domain/width"]),
        (&["fluid.viscosity=0"], &["/fluid/viscosity"]),
        (&["version=2"], &["/version"]),
        (&["fluid.collision=mrt", "fluid.mrt_rates={\"s_q\":2.5}"], &["/fluid/mrt_rates/s_q"]),
        (
            &["domain.boundaries.top={\"type\":\"wall\",\"velocity\":[0,0.1]}"],
            &["/domain/boundaries/top/velocity/1"],
        ),
        (&["monitor.every=0"], &["/monitor/every"]),
        (
            &["fluid.initial={\"type\":\"poiseuille\"}", "fluid.body_force=[0,0]"],
            &["/fluid/initial"],
        ),
    ];
    for (sets, want) in cases {
        let got = error_pointers(with(base.clone(), sets));
        for w in *want {
            assert!(got.iter().any(|g| g == w), "{sets:?}: expected {w}, got {got:?}");
        }
    }
    // Several problems at once are all reported.
    let got =
        error_pointers(with(base.clone(), &["time.tau=0.4", "fluid.density=-1", "output.every=0"]));
    for w in ["/time/tau", "/fluid/density", "/output/every"] {
        assert!(got.iter().any(|g| g == w), "expected {w} in {got:?}");
    }
    // Both dt and tau.
    let mut v = base.clone();
    v["time"]["dt"] = json!(1e-5);
    assert_eq!(error_pointers(v), vec!["/time".to_string()]);
}

#[test]
fn recording_plan_defaults_and_a_field_message_too_large_for_a_viewer() {
    // Default: speed only, on at most 256 × 256 cells, about 100 messages per run.
    let v = scenario::from_value(bundled("settling-disk"), &ValidationLimits::default())
        .expect("valid");
    let o = &v.output;
    assert_eq!(o.fields, vec![scenario::FieldKind::Speed]);
    // 200 × 600 cells are more than 256 × 256: every second cell, 100 × 300.
    assert_eq!(o.fields_stride, 2);
    assert_eq!(o.grid_shape(v.derived.nx, v.derived.ny), (100, 300));
    assert_eq!(o.fields_every, v.derived.steps / 100);
    // Seven fields on 400 × 1200 cells are 13.4 MB a message: refused, with the stride that fits.
    let all = "output.fields=[\"speed\",\"ux\",\"uy\",\"density\",\"pressure\",\"vorticity\",\"solid_fraction\"]";
    let big = with(bundled("settling-disk"), &["domain.spacing=0.00005", all]);
    let Err(e) = scenario::from_value(big.clone(), &ValidationLimits::default()) else {
        panic!("accepted a 13 MB field message");
    };
    let issue =
        e.issues().into_iter().find(|i| i.pointer == "/output/fields_stride").expect("stride");
    assert_eq!(issue.allowed.as_deref(), Some("≥ 2"), "{issue}");
    assert!(issue.message.contains("4 MiB"), "{issue}");
    // The stride it names is accepted.
    let fits = with(big, &["output.fields_stride=2"]);
    assert!(scenario::from_value(fits, &ValidationLimits::default()).is_ok());
    // A field interval that is not a multiple of the frame interval, and a repeated field.
    let got = error_pointers(with(
        bundled("settling-disk"),
        &["output.every=4", "output.fields_every=10", "output.fields=[\"ux\",\"ux\"]"],
    ));
    assert!(got.contains(&"/output/fields_every".to_string()), "{got:?}");
    assert!(got.contains(&"/output/fields/1".to_string()), "{got:?}");
    // A recording too large for the disk budget: refused with intervals that fit.
    let limits = ValidationLimits { max_recording_bytes: 1 << 30, ..Default::default() };
    let every_step =
        with(bundled("settling-disk"), &["output.fields_every=1", "output.fields_stride=1"]);
    let Err(e) = scenario::from_value(every_step, &limits) else { panic!("accepted 4.8 GB") };
    let issue = e.issues().into_iter().find(|i| i.pointer == "/output").expect("/output");
    assert!(issue.message.contains("fields every 5"), "{issue}");
    let fits = with(bundled("settling-disk"), &["output.fields_every=5", "output.fields_stride=1"]);
    assert!(scenario::from_value(fits, &limits).is_ok());
}

#[test]
fn recorded_disks_and_fields_are_checked_by_id_and_name() {
    // The settling disk has one disk, id 0: id 3 is none of its disks; id 0 twice; a field twice.
    let v = with(
        bundled("settling-disk"),
        &["output.particle_ids=[0,3,0]", "output.particle_fields=[\"velocity\",\"velocity\"]"],
    );
    let Err(e) = scenario::from_value(v, &ValidationLimits::default()) else {
        panic!("accepted a disk that does not exist")
    };
    let issues = e.issues();
    let at = |p: &str| issues.iter().find(|i| i.pointer == p).unwrap_or_else(|| panic!("{p}"));
    assert_eq!(at("/output/particle_ids/1").allowed.as_deref(), Some("0 to 0"));
    assert_eq!(at("/output/particle_ids/1").value, Some(json!(3)));
    assert!(at("/output/particle_ids/2").message.contains("twice"));
    assert!(at("/output/particle_fields/1").message.contains("twice"));
    // What is recorded shrinks the recording's estimate: one field of two disks of 250.
    let limits = ValidationLimits::default();
    let all = with(bundled("sedimentation"), &["output.fields=[]"]);
    let all = scenario::from_value(all, &limits).expect("valid");
    let some = with(
        bundled("sedimentation"),
        &["output.fields=[]", "output.particle_ids=[7,3]", "output.particle_fields=[\"position\"]"],
    );
    let some = scenario::from_value(some, &limits).expect("valid");
    assert_eq!(some.output.particle_ids.as_deref(), Some(&[3, 7][..]));
    assert_eq!((some.output.particle_fields.count(), all.output.particle_fields.count()), (1, 8));
    let bytes = |v: &scenario::Validated| {
        scenario::recording_bytes(&v.output, v.derived.nx, v.derived.ny, v.derived.steps, 250)
    };
    assert!(bytes(&some) < bytes(&all) / 10, "{} {}", bytes(&some), bytes(&all));
}

#[test]
fn unknown_and_mistyped_fields_are_parse_errors_with_pointers() {
    let base = bundled("poiseuille-channel");
    let mut v = base.clone();
    v["fluid"]["viscosty"] = json!(1e-6);
    match scenario::from_value(v, &ValidationLimits::default()) {
        Err(ScenarioError::Parse { pointer, message }) => {
            assert!(pointer.starts_with("/fluid"), "{pointer}");
            assert!(message.contains("viscosty"), "{message}");
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
    let v = with(base.clone(), &["domain.boundaries.top={\"type\":\"sticky\"}"]);
    match scenario::from_value(v, &ValidationLimits::default()) {
        Err(ScenarioError::Parse { pointer, .. }) => {
            assert!(pointer.starts_with("/domain/boundaries/top"), "{pointer}")
        }
        other => panic!("expected a parse error, got {other:?}"),
    }
    let v = with(base, &["domain.height=\"tall\""]);
    match scenario::from_value(v, &ValidationLimits::default()) {
        Err(ScenarioError::Parse { pointer, .. }) => assert_eq!(pointer, "/domain/height"),
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn accuracy_limits_warn_without_rejecting() {
    // τ close to ½ and a Mach number above 0.1 are warnings.
    let v = with(bundled("poiseuille-channel"), &["time.tau=0.505"]);
    let valid = scenario::from_value(v, &ValidationLimits::default()).expect("valid");
    assert!(
        valid
            .warnings
            .iter()
            .any(|w| w.pointer == "/time/tau" && w.message.contains("close to 1/2"))
    );
    let v = with(bundled("poiseuille-channel"), &["fluid.body_force=[300,0]"]);
    let valid = scenario::from_value(v, &ValidationLimits::default()).expect("valid");
    assert!(
        valid.derived.mach_max > 0.1 && valid.derived.mach_max < 0.4,
        "{}",
        valid.derived.mach_max
    );
    assert!(
        valid
            .warnings
            .iter()
            .any(|w| w.pointer == "/time/tau" && w.message.contains("accuracy limit"))
    );
}

#[test]
fn published_schema_matches_the_types() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("api/scenario.schema.json");
    let text = std::fs::read_to_string(path).expect("api/scenario.schema.json");
    let published: Value = serde_json::from_str(&text).expect("json");
    assert_eq!(
        published,
        scenario::json_schema(),
        "regenerate with `slurry schema > api/scenario.schema.json`"
    );
}

#[test]
fn a_diverging_run_stops_with_its_diagnosis_and_no_nan() {
    // τ = 0.5001 with a body force far too high; the user claims a low peak speed, so
    // validation lets it through and the monitor must catch it.
    let v = with(
        bundled("poiseuille-channel"),
        &[
            "time.tau=0.5001",
            "time.duration=2e-4",
            "fluid.collision=bgk",
            "fluid.body_force=[1e11,0]",
            "fluid.expected_peak_velocity=1e-4",
            "monitor.every=10",
        ],
    );
    let valid = scenario::from_value(v, &ValidationLimits::default()).expect("valid");
    let mut sim = valid.build().expect("build");
    let report = sim.run(&mut NullObserver);
    let RunStatus::Diverged(slurry::lbm::LbmError::Diverged { step, violation, hint }) =
        &report.status
    else {
        panic!("expected divergence, got {:?}", report.status);
    };
    assert!(*step > 0 && *step < valid.derived.steps);
    assert!(violation.x < valid.derived.nx && violation.y < valid.derived.ny);
    assert!(matches!(violation.quantity, Quantity::Mach | Quantity::Density | Quantity::NonFinite));
    assert!(hint.contains("TRT") && hint.contains("τ"), "{hint}");
    let summary = serde_json::to_string(&RunSummary::new(&valid, &report)).expect("json");
    assert!(
        !summary.contains("NaN") && !summary.contains("null,") && summary.contains("\"diverged\""),
        "{summary}"
    );
    assert!(report.final_stats.max_speed.is_finite());
}

fn slurry() -> Command {
    Command::new(env!("CARGO_BIN_EXE_slurry"))
}

#[test]
fn cli_bench_times_a_scenario_kernel_or_says_why_not() {
    let out = slurry()
        .args(["bench", "--scenario", "packed-bed", "--steps", "4", "--repeat", "1", "--json"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let b: Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(b["scenario"], json!("packed-bed"));
    assert_eq!((b["nx"].clone(), b["ny"].clone()), (json!(200), json!(400)));
    assert_eq!(b["fixed_disks"], json!(200));
    assert_eq!((b["collision"].clone(), b["precision"].clone()), (json!("trt"), json!("f64")));
    assert!(b["mlups_best"].as_f64().expect("rate") > 0.0);
    // A settling disk is coupled every step: its whole step is timed, per stage.
    let out = slurry()
        .args(["bench", "--scenario", "settling-disk", "--steps", "20", "--repeat", "3", "--json"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let b: Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!((b["coupled_step"].clone(), b["disks"].clone()), (json!(true), json!(1)));
    assert!(b["why"].as_str().expect("why").contains("move"), "{b}");
    assert_eq!(b["steps"], json!(60));
    let stage = |k: &str| b["stage_ms_median"][k].as_f64().expect("stage");
    let total = b["ms_per_step_median"].as_f64().expect("ms");
    assert!(stage("fluid") > 0.0 && stage("dem") > 0.0 && stage("map_solids") > 0.0, "{b}");
    let staged: f64 = ["map_solids", "fluid", "hydro_forces", "dem", "monitor", "observe"]
        .iter()
        .map(|k| stage(k))
        .sum();
    assert!(staged <= total * 1.01 && staged > 0.5 * total, "stages {staged} of {total} ms");
    // The lattice options belong to the plain bench.
    let out =
        slurry().args(["bench", "--scenario", "packed-bed", "--nx", "10"]).output().expect("run");
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn cli_validate_and_run_exit_codes() {
    let dir = std::env::temp_dir().join(format!("slurry-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let bad = dir.join("bad.json");
    std::fs::write(
        &bad,
        serde_json::to_string(&with(bundled("poiseuille-channel"), &["time.tau=0.3"]))
            .expect("json"),
    )
    .expect("write");
    let out = slurry().args(["validate", "--json"]).arg(&bad).output().expect("run");
    assert_eq!(out.status.code(), Some(2));
    let body: Value = serde_json::from_slice(&out.stdout).expect("json");
    assert_eq!(body["valid"], json!(false));
    assert!(body["issues"].as_array().expect("issues").iter().any(|i| i["pointer"] == "/time/tau"));

    let out = slurry().args(["run", "--quiet"]).arg(&bad).output().expect("run");
    assert_eq!(out.status.code(), Some(2));

    let summary = dir.join("summary.json");
    let out = slurry()
        .args(["run", "poiseuille-channel", "--quiet", "--set", "time.duration=0.01", "--summary"])
        .arg(&summary)
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("json");
    assert_eq!(s["status"], json!("completed"));
    assert_eq!(s["steps"], json!(160));
    for key in ["sim_time", "wall_time", "mlups"] {
        assert!(s[key].is_number(), "{key}");
    }
    for key in ["nx", "ny", "h", "dt", "tau", "mach_max"] {
        assert!(s["lattice"][key].is_number(), "lattice.{key}");
    }
    for key in ["mean_velocity", "max_speed", "mass_drift"] {
        assert!(!s["fluid"][key].is_null(), "fluid.{key}");
    }

    let out = slurry()
        .args(["run", "poiseuille-channel", "--quiet", "--summary"])
        .arg(&summary)
        .args([
            "--set",
            "time.tau=0.5001",
            "--set",
            "time.duration=2e-4",
            "--set",
            "fluid.collision=bgk",
        ])
        .args(["--set", "fluid.body_force=[1e11,0]"])
        .args(["--set", "fluid.expected_peak_velocity=1e-4", "--set", "monitor.every=10"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(1));
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("json");
    assert_eq!(s["status"], json!("diverged"));
    assert!(s["reason"].as_str().expect("reason").contains("diverged at step"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_memory_estimate_covers_what_the_fluid_holds() {
    // The validation estimate (the service's admission check) must not be below what the
    // fluid really holds after its first steps, and not far above it (15 %): in place or with
    // two buffers, f64 or f32, IMB's solid map and IBM's force field.
    for (name, sets) in [
        ("packed-bed", vec!["time.duration=0.001"]),
        ("packed-bed", vec!["time.duration=0.001", "fluid.precision=\"f32\""]),
        ("settling-disk", vec!["time.duration=0.001", "coupling.method=\"imb\""]),
        ("settling-disk", vec!["time.duration=0.001", "coupling.method=\"ibm\""]),
        ("inlet-outlet-channel", vec!["time.duration=0.01"]),
        ("poiseuille-channel", vec!["time.duration=0.01", "fluid.precision=\"f32\""]),
    ] {
        let valid = scenario::from_value(with(bundled(name), &sets), &ValidationLimits::default())
            .expect("valid");
        let estimate = valid.derived.lattice_bytes as f64;
        let mut sim = valid.build().expect("build");
        let report = sim.run(&mut NullObserver);
        assert_eq!(report.status, slurry::coupling::RunStatus::Completed);
        let held = sim.fluid().memory_bytes() as f64;
        assert!(
            estimate >= held && estimate <= 1.15 * held,
            "{name} {sets:?}: estimated {estimate} B, held {held} B"
        );
    }
}

#[test]
fn the_implicit_particle_update_needs_conjugate_gradients() {
    // By default IBM's particles answer inside the forcing solve with `cg`, a step late with
    // the fixed-point relaxations; asking for the implicit update with one of those is refused
    // by name, with what is allowed.
    let ibm = |sets: &[&str]| {
        let mut all = vec!["coupling.method=\"ibm\""];
        all.extend_from_slice(sets);
        with(bundled("settling-disk"), &all)
    };
    let update = |sets: &[&str]| {
        let v = scenario::from_value(ibm(sets), &ValidationLimits::default()).expect("valid");
        v.coupling().and_then(|c| c.ibm()).map(|c| c.update)
    };
    use slurry::coupling::ParticleUpdate::{Explicit, Implicit};
    assert_eq!(update(&[]), Some(Implicit));
    assert_eq!(update(&["coupling.relaxation=\"jacobi\""]), Some(Explicit));
    assert_eq!(update(&["coupling.particle_update=\"explicit\""]), Some(Explicit));
    let Err(e) = scenario::from_value(
        ibm(&["coupling.relaxation=\"none\"", "coupling.particle_update=\"implicit\""]),
        &ValidationLimits::default(),
    ) else {
        panic!("accepted the implicit update without cg");
    };
    let issue =
        e.issues().into_iter().find(|i| i.pointer == "/coupling/particle_update").expect("issue");
    assert!(issue.message.contains("cg") && issue.message.contains("none"), "{issue}");
    assert!(issue.allowed.as_deref().is_some_and(|a| a.contains("explicit")), "{issue}");
}

#[test]
fn walls_of_interpolated_bounce_back_are_refused_for_moving_disks_and_for_ibm() {
    // The fixed cylinder takes them, linear or quadratic; a moving disk or the IBM coupling is
    // refused at the key, with what is allowed.
    for o in ["interpolated", "interpolated_quadratic"] {
        let set = format!("coupling.fixed_boundary=\"{o}\"");
        let v = with(bundled("cylinder-channel"), &[&set]);
        let valid = scenario::from_value(v, &ValidationLimits::default()).expect("fixed disk");
        assert!(valid.coupling().is_some_and(|c| c.interpolated_walls()), "{o}");
        for extra in ["particles.0.fixed=false", "coupling.method=\"ibm\""] {
            let v = with(bundled("cylinder-channel"), &[&set, extra]);
            let Err(e) = scenario::from_value(v, &ValidationLimits::default()) else {
                panic!("{o} accepted with {extra}");
            };
            let issue = e
                .issues()
                .into_iter()
                .find(|i| i.pointer == "/coupling/fixed_boundary")
                .unwrap_or_else(|| panic!("{o} {extra}: {e}"));
            assert!(issue.allowed.as_deref().is_some_and(|a| a.contains("partially_saturated")));
        }
    }
    let v = bundled("cylinder-channel");
    let valid = scenario::from_value(v, &ValidationLimits::default()).expect("default");
    assert!(valid.coupling().is_some_and(|c| !c.interpolated_walls()));
}

#[test]
fn a_fill_places_its_disks_the_same_for_a_seed_and_refuses_what_cannot_fit() {
    // The bundled sedimentation scene: 250 disks, uniform radii 0.5–0.75 mm, 0.05 mm apart,
    // inside the region, the same for the same seed, others for another.
    let disks = |v: Value| {
        let valid = scenario::from_value(v, &ValidationLimits::default()).expect("valid");
        valid.particles.expect("disks").disks
    };
    let a = disks(bundled("sedimentation"));
    assert_eq!(a.len(), 250);
    assert_eq!(a, disks(bundled("sedimentation")));
    let b = disks(with(bundled("sedimentation"), &["particles.0.seed=2"]));
    assert_ne!(a, b);
    for (i, d) in a.iter().enumerate() {
        assert!((5e-4..=7.5e-4).contains(&d.radius));
        assert!(d.position.y - d.radius >= 0.03 && d.position.y + d.radius <= 0.059);
        assert!(d.position.x - d.radius >= 0.0 && d.position.x + d.radius <= 0.04);
        for e in &a[..i] {
            assert!((d.position - e.position).norm() >= d.radius + e.radius + 5e-5 * (1.0 - 1e-12));
        }
    }
    // Given sizes in number fractions: the counts add up.
    let sized = disks(with(
        bundled("sedimentation"),
        &[r#"particles.0.radius={"sizes": [[0.0005, 0.5], [0.0006, 0.3], [0.0007, 0.2]]}"#],
    ));
    let count = |r: f64| sized.iter().filter(|d| d.radius == r).count();
    assert_eq!((count(5e-4), count(6e-4), count(7e-4)), (125, 75, 50));
    // Three times the disks cannot fit: refused at the count, with the fraction reached.
    let over = with(bundled("sedimentation"), &["particles.0.count=1500"]);
    let e = scenario::from_value(over, &ValidationLimits::default()).expect_err("overfull");
    let issue = e.issues().into_iter().find(|i| i.pointer == "/particles/0/count").expect("count");
    assert!(issue.message.contains("of 1500 disks found room"), "{}", issue.message);
    assert!(issue.message.contains("cover 0."), "{}", issue.message);
    // A region outside the box, and radii out of order, name their fields.
    let outside = with(bundled("sedimentation"), &["particles.0.region.max=[0.05, 0.059]"]);
    assert_eq!(error_pointers(outside), vec!["/particles/0/region"]);
    let reversed =
        with(bundled("sedimentation"), &[r#"particles.0.radius={"uniform": [0.0007, 0.0005]}"#]);
    assert_eq!(error_pointers(reversed), vec!["/particles/0/radius/uniform"]);
}

#[test]
fn cli_output_into_a_closed_pipe_ends_quietly() {
    use std::process::Stdio;
    for args in [&["validate", "settling-disk"][..], &["schema"][..]] {
        let mut child = slurry()
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn");
        // The reader goes away before the command writes (as `| head -0` does).
        drop(child.stdout.take());
        let out = child.wait_with_output().expect("wait");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

#[test]
fn a_vanishing_spacing_with_imb_disks_is_refused_by_its_field() {
    // A spacing of 5e-324 m saturates the lattice's sides at the largest size: the memory
    // estimate of IMB's solid map (its per-row part too) saturates with them, and the spacing
    // is refused by name (the service answered 500 to it once).
    let sets = ["coupling.method=\"imb\"", "domain.spacing=5e-324"];
    let e =
        scenario::from_value(with(bundled("settling-disk"), &sets), &ValidationLimits::default())
            .expect_err("refused");
    assert!(e.issues().iter().any(|i| i.pointer == "/domain/spacing"), "{:?}", e.issues());
}
