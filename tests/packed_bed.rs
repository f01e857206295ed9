//! Flow through the seed's fixed bed (§3.1) at half resolution (D/h = 8.5), against Ergun.
//!
//! Ergun (1952), as in physics references §5.1: `Δp/L = 150 μ (1−n)² v/(n³ D²) + 1.75 ρ (1−n)
//! v²/(n³ D)`, with `D = 2 · 0.85 mm`, porosity `n = 0.4325`. The body force `G` acts on the
//! fluid only, so the equivalent pressure gradient over the bed is `n G`. The seed found IBM
//! and IMB on Ergun's curve below 0.01 m/s; at the seed's resolution (D/h = 17) Slurry's IMB
//! with `B = ε` is 1.5 % below it; at D/h = 8.5, 13 % above (tolerance 20 %).

use slurry::coupling::{NullObserver, RunStatus};
use slurry::scenario::{self, ValidationLimits};

fn ergun_velocity(dp_dl: f64, mu: f64, rho: f64, n: f64, d: f64) -> f64 {
    let a = 150.0 * mu * (1.0 - n).powi(2) / (n.powi(3) * d * d);
    let b = 1.75 * rho * (1.0 - n) / (n.powi(3) * d);
    (-a + (a * a + 4.0 * b * dp_dl).sqrt()) / (2.0 * b)
}

#[test]
fn packed_bed_superficial_velocity_follows_ergun() {
    let mut v =
        scenario::parse_value(scenario::bundled("packed-bed").expect("bundled")).expect("json");
    for s in ["domain.spacing=0.0002", "time.duration=0.5"] {
        scenario::apply_override(&mut v, s).expect("override");
    }
    let valid = scenario::from_value(v, &ValidationLimits::default()).expect("valid");
    assert_eq!(valid.particles.as_ref().expect("disks").disks.len(), 200);
    let mut sim = valid.build().expect("build");
    let report = sim.run(&mut NullObserver);
    assert_eq!(report.status, RunStatus::Completed);
    let vs = valid.units.velocity_to_si(report.final_stats.mean_velocity[0]);
    let n = 1.0 - 200.0 * std::f64::consts::PI * 0.00085f64.powi(2) / (0.02 * 0.04);
    assert!((n - 0.4325).abs() < 1e-3);
    let want = ergun_velocity(n * 100.0, 1e-3, 1000.0, n, 0.0017);
    assert!((vs / want - 1.0).abs() < 0.2, "superficial velocity {vs:e} m/s vs Ergun {want:e}");
    // The fixed bed pays for no DEM: the stage never ran.
    assert_eq!(report.timings.get(slurry::coupling::Stage::Dem).as_nanos(), 0);
    assert!(report.particles.expect("particles").moving.is_empty());
}
