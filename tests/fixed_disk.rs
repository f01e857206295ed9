//! A fixed disk in a periodic box driven by a body force: the fluid drags it downstream, and
//! at steady state the drag balances the force put into the fluid (momentum balance). With
//! IMB the body force acts on the fluid weighted by 1 − B, so the drag is G times the fluid
//! area; with IBM the fluid inside the disk is forced too, so the drag is G times the whole
//! box. Steady after 0.2 s (≈ 20 viscous times of the gap at ν = 1e-4 m²/s); measured to 1e-8
//! for both, tolerance 1e-6.

use slurry::coupling::{NullObserver, RunStatus};
use slurry::scenario::{self, ValidationLimits};

fn drag(method: &str) -> (f64, f64) {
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
    ] {
        scenario::apply_override(&mut v, s).expect("override");
    }
    let valid = scenario::from_value(v, &ValidationLimits::default()).expect("valid");
    let mut sim = valid.build().expect("build");
    let report = sim.run(&mut NullObserver);
    assert_eq!(report.status, RunStatus::Completed);
    let f = report.particles.expect("particles").total_hydro_force;
    (f.x, f.y)
}

#[test]
fn a_fixed_disk_is_dragged_downstream_and_balances_the_driving_force() {
    let g = 100.0; // N/m³, packed-bed.json
    let box_area = 0.004 * 0.004;
    let disk_area = std::f64::consts::PI * 0.0006f64.powi(2);
    for (method, area) in [("imb", box_area - disk_area), ("ibm", box_area)] {
        let (fx, fy) = drag(method);
        let want = g * area;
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
