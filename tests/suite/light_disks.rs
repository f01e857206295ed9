//! Light and neutrally buoyant disks with the immersed boundary: a free disk released at rest,
//! spinning, in a uniform stream filling a periodic box.
//!
//! Reference (exact): with no walls and no body force the only steady state is a rigid
//! translation of everything, and the particle's momentum plus the fluid's outside it is
//! conserved, so the disk ends at `U_f = ρ_f (A − V) U / (m + ρ_f (A − V))` (box area `A`, disk
//! area `V`, mass `m`, stream `U`) and without spin (a rigid rotation does not fit a periodic
//! box). The coupling exchanges momentum exactly (the fluid's changes by the mean of two
//! consecutive marker forces, the particle's by the same mean), so the figure holds at any
//! resolution and is no convergence test: at D/h = 6 and 12 it is met to 2e-6–6e-6 and the
//! spin decays to 5e-6 of its start (measured). The test allows 1e-4 of `U_f`, for the
//! transient left after ten of the box's slowest viscous decay times and the disk's area as the
//! cells' solid fractions sum it, and a spin below 1e-4 of the initial one. Densities 0.1, 0.5
//! and 1 × the fluid's, where the seed paper's explicit particle update runs away within 15
//! steps (at D/h = 6; at D/h = 12 it holds at ρ_s/ρ_f = 1 and runs away below).

use slurry::coupling::{NullObserver, ParticleError, RunStatus};
use slurry::scenario::{self, ValidationLimits};

/// Box side [m], stream [m/s], disk radius [m], initial spin [rad/s].
const L: f64 = 0.0048;
const U: f64 = 0.001;
const R: f64 = 0.0006;
const OMEGA: f64 = 1.6;

/// The scene, run for 6 s: with ν = 1e-6 m²/s in the 4.8 mm box the slowest viscous mode
/// decays as exp(−ν (2π/L)² t), 0.58 s, so 6 s is ten of those.
fn scene(density: f64, update: &str, spacing: f64) -> String {
    format!(
        r#"{{
  "version": 1,
  "name": "free-disk-in-a-stream",
  "domain": {{
    "width": {L}, "height": {L}, "spacing": {spacing},
    "boundaries": {{
      "left": {{ "type": "periodic" }}, "right": {{ "type": "periodic" }},
      "bottom": {{ "type": "periodic" }}, "top": {{ "type": "periodic" }}
    }}
  }},
  "fluid": {{
    "density": 1000.0, "viscosity": 1e-6, "collision": "trt",
    "initial": {{ "type": "uniform", "velocity": [{U}, 0.0] }}
  }},
  "time": {{ "tau": 0.8, "duration": 6.0 }},
  "particles": [
    {{ "type": "disk", "position": [0.00243, 0.00237], "radius": {R}, "density": {density},
       "omega": {OMEGA} }}
  ],
  "coupling": {{ "method": "ibm", "particle_update": "{update}" }},
  "gravity": [0.0, 0.0],
  "output": {{ "every": 1000 }},
  "monitor": {{ "every": 100 }}
}}"#
    )
}

fn run(density: f64, update: &str, spacing: f64) -> slurry::coupling::RunReport {
    let v = scenario::parse_value(&scene(density, update, spacing)).expect("json");
    let valid = scenario::from_value(v, &ValidationLimits::default()).expect("valid");
    let mut sim = valid.build().expect("build");
    sim.run(&mut NullObserver)
}

#[test]
fn a_free_disk_of_any_density_ends_at_the_stream_speed_momentum_allows() {
    let (a, v) = (L * L, std::f64::consts::PI * R * R);
    for (ratio, spacing) in [0.1, 0.5, 1.0].into_iter().flat_map(|r| [(r, 0.0002), (r, 0.0001)]) {
        let report = run(1000.0 * ratio, "implicit", spacing);
        assert_eq!(report.status, RunStatus::Completed, "ρ_s/ρ_f = {ratio}, h = {spacing}");
        let p = report.particles.expect("particles");
        let disk = p.moving[0];
        let fluid_out = 1000.0 * (a - v);
        let exact = fluid_out * U / (1000.0 * ratio * v + fluid_out);
        let err = disk.velocity.x / exact - 1.0;
        eprintln!(
            "ρ_s/ρ_f = {ratio}, h = {spacing}: U_f = {:.6e} m/s (exact {exact:.6e}, {err:+.2e}), v_y = {:.1e}, ω = {:.2e}, {:.1} sweeps a step",
            disk.velocity.x,
            disk.velocity.y,
            disk.omega,
            p.ibm.expect("ibm").iterations_mean
        );
        let at = format!("ρ_s/ρ_f = {ratio}, h = {spacing}");
        assert!(err.abs() < 1e-4, "{at}: U_f {} vs {exact}", disk.velocity.x);
        assert!(disk.velocity.y.abs() < 1e-4 * exact, "{at}: v_y {}", disk.velocity.y);
        assert!(disk.omega.abs() < 1e-4 * OMEGA, "{at}: ω {}", disk.omega);
    }
}

#[test]
fn the_explicit_update_runs_away_with_a_neutrally_buoyant_disk() {
    // The same scene at D/h = 6 with the seed paper's explicit update: the disk's answer to
    // the fluid lags a step and overshoots, and the run stops as a runaway, naming the cure
    // (measured: at step 1, 4 and 14 for ρ_s/ρ_f = 0.1, 0.5, 1).
    for ratio in [0.1, 0.5, 1.0] {
        let report = run(1000.0 * ratio, "explicit", 0.0002);
        match &report.status {
            RunStatus::ParticlesFailed(e @ ParticleError::Runaway { particle: 0, .. }) => {
                let text = e.to_string();
                assert!(text.contains("particle_update"), "{text}");
            }
            other => panic!("ρ_s/ρ_f = {ratio}: expected a runaway, got {other:?}"),
        }
        assert!(report.steps < 100, "ρ_s/ρ_f = {ratio}: ran {} steps", report.steps);
    }
}

/// The seed's migration channel at half the lattice (h = 0.2 mm, D/h = 15) and half the drive
/// (187.5 Pa/m: peak speed u_max = G H²/(8μ) = 2.34 m/s, so the cell Reynolds number stays
/// the seed's 470), 4 cm long, BGK at τ = 0.50001, 0.0125 s (93 750 steps); the disk released
/// at rest on the centre line.
fn channel(density: f64, method: &str) -> String {
    format!(
        r#"{{
  "version": 1,
  "name": "migration-at-half-the-lattice",
  "domain": {{
    "width": 0.04, "height": 0.01, "spacing": 0.0002,
    "boundaries": {{
      "left": {{ "type": "periodic" }}, "right": {{ "type": "periodic" }},
      "bottom": {{ "type": "wall" }}, "top": {{ "type": "wall" }}
    }}
  }},
  "fluid": {{
    "density": 1000.0, "viscosity": 1e-6, "collision": "bgk", "body_force": [187.5, 0.0],
    "initial": {{ "type": "poiseuille" }}
  }},
  "time": {{ "tau": 0.50001, "duration": 0.0125 }},
  "particles": [
    {{ "type": "disk", "position": [0.02, 0.005], "radius": 0.0015, "density": {density} }}
  ],
  "coupling": {{ "method": "{method}" }},
  "gravity": [0.0, 0.0],
  "output": {{ "every": 93750 }},
  "monitor": {{ "every": 1000 }}
}}"#
    )
}

fn ride(density: f64, method: &str) -> slurry::coupling::ParticleState {
    let v = scenario::parse_value(&channel(density, method)).expect("json");
    let valid = scenario::from_value(v, &ValidationLimits::default()).expect("valid");
    let report = valid.build().expect("build").run(&mut NullObserver);
    let at = format!("{method}, ρ_s = {density}");
    assert_eq!(report.status, RunStatus::Completed, "{at}");
    assert_eq!(report.steps, 93_750, "{at}");
    report.particles.expect("particles").moving[0]
}

#[test]
fn an_ibm_disk_rides_a_bgk_channel_near_tau_one_half_without_alternating() {
    // Before the fluid inside the marker ring was relaxed to equilibrium each step, this IBM
    // disk's spin, sideways speed and force alternated in sign from step to step with a
    // growing amplitude (BGK at τ − ½ = 1e-5 damps the lattice's non-equilibrium moments by
    // 4e-5 a step), and the run stopped as a runaway at step 58 803 (ρ_s/ρ_f = 1) and 9924
    // (0.5), measured; the seed's full case at step 550 854.
    //
    // Reference: IMB on the same lattice at ρ_s/ρ_f = 1 (the seed's comparison; IMB itself
    // does not run the light disk: its explicit exchange runs away at step 12). Measured: IBM
    // travels 2.4 % farther (2.177 against 2.127 cm; the seed's full case 1.3 % of its
    // travel); allowed 5 %.
    // Both disks stay on the centre line (symmetry: offset below 1e-3 D, spin below 1 rad/s;
    // measured about 1e-6 D and 0.01 rad/s), and neither outruns the flow's peak speed.
    let u_max = 187.5 * 0.01 * 0.01 / (8.0 * 1e-3);
    let imb = ride(1000.0, "imb");
    let travelled = |d: &slurry::coupling::ParticleState| (d.position.x - 0.02).rem_euclid(0.04);
    for density in [1000.0, 500.0] {
        let d = ride(density, "ibm");
        eprintln!(
            "ρ_s = {density}: x {:.5} m, travelled {:.5} m (IMB {:.5}), v {:?}, ω {:.3e}",
            d.position.x,
            travelled(&d),
            travelled(&imb),
            d.velocity,
            d.omega
        );
        let at = format!("ρ_s = {density}");
        assert!((d.position.y - 0.005).abs() < 3e-6, "{at}: off the centre line {:?}", d.position);
        assert!(d.omega.abs() < 1.0 && d.velocity.y.abs() < 1e-3, "{at}: {d:?}");
        assert!(d.velocity.x > 0.5 * u_max && d.velocity.x < u_max, "{at}: {d:?}");
        if density == 1000.0 {
            let gap = travelled(&d) / travelled(&imb) - 1.0;
            assert!(gap.abs() < 0.05, "{at}: {gap:+.3} against IMB");
        }
    }
}
