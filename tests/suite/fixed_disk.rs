//! A fixed disk in a periodic box driven by a body force: the fluid drags it downstream, and
//! at steady state the drag balances the force put into the box (momentum balance). The body
//! force stands for a pressure gradient, which acts on the disk's area as on the fluid's: IMB
//! applies it to the fluid's share of each cell and passes the disk's share to the disk; IBM
//! forces the fluid inside the disk and holds it with the markers. Either way the drag is G
//! times the whole box. Steady after 0.2 s (≈ 20 viscous times of the gap at ν = 1e-4 m²/s);
//! tolerance 1e-6.

use slurry::coupling::{NullObserver, RunStatus};
use slurry::scenario::{self, ValidationLimits};

fn drag(method: &str, sets: &[&str]) -> (f64, f64) {
    let report = fixed_disk_run(method, sets);
    let f = report.particles.expect("particles").total_hydro_force;
    (f.x, f.y)
}

/// One fixed disk (r = 0.6 mm, D/h = 12) in a 4 mm periodic box driven by G = 100 N/m³ for
/// 0.2 s, coupled by `method`, with `sets` applied last.
fn fixed_disk_run(method: &str, sets: &[&str]) -> slurry::coupling::RunReport {
    let mut v =
        scenario::parse_value(scenario::bundled("packed-bed").expect("bundled")).expect("json");
    for s in [
        "domain.width=0.004",
        "domain.height=0.004",
        "time.duration=0.2",
        "time.tau=1.5",
        "fluid.viscosity=1e-4",
        "coupling.markers=20",
        "particles=[{\"type\":\"disk\",\"position\":[0.002,0.002],\"radius\":0.0006,\"density\":3000,\"fixed\":true}]",
        &format!("coupling.method=\"{method}\""),
    ]
    .into_iter()
    .chain(sets.iter().copied())
    {
        scenario::apply_override(&mut v, s).expect("override");
    }
    let valid = scenario::from_value(v, &ValidationLimits::default()).expect("valid");
    let mut sim = valid.build().expect("build");
    let report = sim.run(&mut NullObserver);
    assert_eq!(report.status, RunStatus::Completed);
    report
}

#[test]
fn a_fixed_disk_is_dragged_downstream_and_balances_the_driving_force() {
    let g = 100.0; // N/m³, packed-bed.json
    let box_area = 0.004 * 0.004;
    let disk_area = std::f64::consts::PI * 0.0006f64.powi(2);
    assert!(disk_area > 0.07 * box_area, "the disk's share is not negligible");
    // Both IMB weightings: the collision gives a covered cell's fluid `1 − B` of the force and
    // the disk the other `B`, whatever `B` is. IBM's balance holds to its solve's tolerance:
    // each step's solve starts from the forcing of two steps back and stops once the slip is
    // below the tolerance, so at the default 1e-5 the drag is within 7e-6 of G·A (measured);
    // the test asks for 1e-8, and 1e-6 of the balance.
    for (method, sets) in [
        ("imb", &[][..]),
        ("imb", &["coupling.weighting=linear"]),
        ("ibm", &["coupling.tolerance=1e-8"]),
    ] {
        let (fx, fy) = drag(method, sets);
        let want = g * box_area;
        assert!(fx > 0.0, "{method}: drag {fx} points upstream");
        assert!(fy.abs() < 1e-3 * fx, "{method}: lift {fy}");
        assert!((fx / want - 1.0).abs() < 1e-6, "{method}: drag {fx:e} N/m vs G·A = {want:e}");
    }
}

#[test]
fn a_fixed_bed_sums_its_forces_only_on_observed_steps_and_they_are_the_same() {
    // A fixed bed's hydrodynamic force is read by observers only, so it is reduced on the steps
    // they see; on those steps it must equal, bit for bit, the force of a run observed every
    // step (and the flow must not notice either way).
    use slurry::coupling::{Control, FnObserver, Frame};
    let run = |every: u64| {
        let mut sim = two_disk_bed(&[&format!("output.every={every}")]).build().expect("build");
        let mut seen = Vec::new();
        let mut obs = FnObserver(|f: &Frame<'_>| -> Result<Control, std::convert::Infallible> {
            let pp = f.particles.expect("particles");
            seen.push((f.step, pp.hydro_force().to_vec()));
            Ok(Control::Continue)
        });
        let report = sim.run(&mut obs);
        assert_eq!(report.status, RunStatus::Completed);
        (seen, sim.fluid().velocity_field())
    };
    let (every, u1) = run(1);
    let (sparse, u7) = run(7);
    assert!(sparse.len() > 10 && every.len() > 7 * (sparse.len() - 2));
    for (step, f) in sparse.iter().filter(|(s, _)| *s > 0) {
        let (_, g) = every.iter().find(|(s, _)| s == step).expect("the same step");
        assert_eq!(f, g, "step {step}");
        assert!(f.iter().all(|v| v.x > 0.0), "dragged downstream at step {step}");
    }
    assert_eq!(u1, u7);
}

/// Two fixed disks in a 4 mm periodic box driven by a body force, for 0.01 s, with `sets`
/// applied last.
fn two_disk_bed(sets: &[&str]) -> slurry::scenario::Validated {
    let mut v =
        scenario::parse_value(scenario::bundled("packed-bed").expect("bundled")).expect("json");
    for s in [
        "domain.width=0.004",
        "domain.height=0.004",
        "time.duration=0.01",
        "time.tau=1.5",
        "fluid.viscosity=1e-4",
        "monitor.every=1000000",
        "particles=[{\"type\":\"disk\",\"position\":[0.001,0.002],\"radius\":0.0006,\"density\":3000,\"fixed\":true},{\"type\":\"disk\",\"position\":[0.003,0.001],\"radius\":0.0005,\"density\":3000,\"fixed\":true}]",
    ]
    .into_iter()
    .chain(sets.iter().copied())
    {
        scenario::apply_override(&mut v, s).expect("override");
    }
    scenario::from_value(v, &ValidationLimits::default()).expect("valid")
}

#[test]
fn the_kernel_bench_times_is_the_fluid_stage_of_the_run() {
    // `slurry bench --scenario` times `step_kernel`: it must compute what a run's fluid stage
    // computes (the same flow bit for bit), and refuse scenes whose coupling runs every step.
    let valid = two_disk_bed(&["output.every=7"]);
    let mut run = valid.build().expect("build");
    let report = run.run(&mut NullObserver);
    assert_eq!(report.status, RunStatus::Completed);
    let mut kernel = valid.build().expect("build");
    for _ in 0..report.steps {
        kernel.step_kernel().expect("a fixed IMB bed has a kernel");
    }
    assert_eq!(kernel.fluid().steps(), report.steps);
    let (u_run, u_kernel) = (run.fluid().velocity_field(), kernel.fluid().velocity_field());
    assert!(u_run.iter().any(|u| u[0] > 0.0), "the flow moved");
    assert_eq!(u_run, u_kernel);
    // A pure fluid steps the plain kernel.
    let mut fluid = two_disk_bed(&["particles=[]"]).build().expect("build");
    fluid.step_kernel().expect("a pure fluid has a kernel");
    assert_eq!(fluid.fluid().steps(), 1);
    // IBM iterates its forcing each step; a moving disk is coupled each step: no kernel, and
    // nothing stepped.
    for sets in
        [&["coupling.method=\"ibm\"", "coupling.markers=20"][..], &["particles.0.fixed=false"]]
    {
        let mut sim = two_disk_bed(sets).build().expect("build");
        let why = sim.step_kernel().expect_err("no kernel of its own");
        assert!(why.contains("IBM") || why.contains("move"), "{why}");
        assert_eq!(sim.fluid().steps(), 0);
    }
}

/// A fixed IBM disk meets the default tolerance on every step while the flow develops, and its
/// drag then is the one of the iteration run to a far tighter tolerance, to within the
/// tolerance's share of it. Plain conjugate gradients, whose sweeps grow as the tolerance
/// tightens (the preconditioned default solves a lone disk in one sweep whatever the
/// tolerance). (The stopping rule's regression test, a step with nothing left to correct, is
/// `ibm::forcing::tests::a_fixed_ring_in_the_flow_its_last_step_stopped_is_done_at_once`.)
#[test]
fn a_fixed_ibm_disk_meets_its_tolerance_every_step_with_the_converged_drag() {
    let sets = ["coupling.markers=36", "time.duration=0.01", "coupling.relaxation=\"plain_cg\""];
    let default = fixed_disk_run("ibm", &sets);
    let tight = fixed_disk_run("ibm", &[sets[0], sets[1], sets[2], "coupling.tolerance=1e-12"]);
    let (d, t) = (default.particles.expect("particles"), tight.particles.expect("particles"));
    let (di, ti) = (d.ibm.expect("ibm"), t.ibm.expect("ibm"));
    assert_eq!(di.unconverged_steps, 0, "{di:?}");
    assert!(ti.iterations_mean > di.iterations_mean, "{di:?} {ti:?}");
    let (fd, ft) = (d.total_hydro_force, t.total_hydro_force);
    // Still accelerating: not yet the balance G·A, so the drag depends on the forcing.
    assert!(ft.x < 0.9 * 100.0 * 0.004 * 0.004, "{ft:?}");
    assert!(((fd.x - ft.x) / ft.x).abs() < 1e-4, "drag {} vs {}", fd.x, ft.x);
}

/// The summary lists each fixed disk's hydrodynamic force (the drag a validation reads), and
/// the trace holds fixed disks when asked, with the same force.
#[test]
fn fixed_disks_are_in_the_summary_and_in_the_trace_on_request() {
    use slurry::output::Traced;
    use slurry::run::Pipeline;
    let valid = two_disk_bed(&["output.every=100"]);
    let dir = std::env::temp_dir().join(format!("slurry-fixed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let (all, moving) = (dir.join("all.csv"), dir.join("moving.csv"));
    let out = Pipeline::new(&valid).trace(all.clone(), Traced::All).run(&mut ()).expect("run");
    Pipeline::new(&valid).trace(moving.clone(), Traced::Moving).run(&mut ()).expect("run");
    assert_eq!(out.report.status, RunStatus::Completed);
    let summary = serde_json::to_value(&out.summary).expect("json");
    let fixed = summary["particles"]["fixed"].as_array().expect("fixed disks listed");
    assert_eq!(fixed.len(), 2);
    let rows = std::fs::read_to_string(&all).expect("trace");
    let last: Vec<&str> = rows.lines().rev().take(2).collect();
    for (row, f) in last.iter().rev().zip(fixed) {
        let cols: Vec<f64> = row.split(',').map(|c| c.parse().expect("number")).collect();
        assert_eq!(cols[1], f["id"].as_f64().expect("id"));
        let fx = f["hydro_force"][0].as_f64().expect("fx");
        assert!(fx > 0.0 && ((cols[7] - fx) / fx).abs() < 1e-8, "{row} vs {f}");
    }
    // Header plus two disks per reported frame (0, 100, 200, 300 of 300 steps).
    assert_eq!(valid.derived.steps, 300);
    assert_eq!(rows.lines().count(), 1 + 2 * 4);
    let moving = std::fs::read_to_string(&moving).expect("trace");
    assert_eq!(moving.lines().count(), 1, "no moving disk, only the header");
    std::fs::remove_dir_all(&dir).expect("clean up");
}
