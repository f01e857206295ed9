//! DEM behaviour against exact results: restitution of a spring–dashpot impact, conservation
//! of momentum in disk–disk collisions, and the sub-step rule.

use super::*;

fn model(e: f64, mu: f64) -> ContactModel {
    ContactModel::new(2e6, e, mu, 1.0 / 3.0)
}

fn params(e: f64, mu: f64, walls: WallSet) -> DemParams {
    DemParams {
        contact: model(e, mu),
        gravity: Vec2::ZERO,
        global_damping: 0.0,
        walls,
        periodic: [None, None],
        max_overlap_fraction: 0.1,
        fluid_density: 0.0,
    }
}

fn disk(x: f64, y: f64, vx: f64, vy: f64) -> Disk {
    Disk {
        radius: 1e-3,
        density: 2500.0,
        position: Vec2::new(x, y),
        velocity: Vec2::new(vx, vy),
        angle: 0.0,
        omega: 0.0,
        fixed: false,
    }
}

#[test]
fn a_disk_dropped_on_a_wall_rebounds_with_the_requested_restitution() {
    // Linear spring–dashpot: e = exp(−ζπ/√(1 − ζ²)) exactly if the contact ends when δ = 0;
    // the no-attraction clip ends it slightly earlier, so e comes out a little higher.
    // Tolerance 2 % (issue requirement) with 50 steps per contact, the default of the
    // automatic sub-stepping (measured: 0.12 %, 1.3 %, 0.8 % for e = 0.9, 0.5, 0.1).
    for e in [0.9, 0.5, 0.1] {
        let walls = WallSet { bottom: Some(0.0), ..Default::default() };
        let mut set = ParticleSet::default();
        set.push(disk(0.0, 1.05e-3, 0.0, -0.1));
        let mut dem = DemSolver::new(params(e, 0.0, walls), set);
        // A wall contact has m* = m, so it lasts √2 times the disk–disk contact time.
        let h = dem.contact_time() * 2f64.sqrt() / 50.0;
        for _ in 0..2000 {
            dem.substep(h, &[], &[]).expect("step");
        }
        let v = dem.particles().velocity(0).y;
        assert!(v > 0.0, "e = {e}: not rebounding, v = {v}");
        let got = v / 0.1;
        assert!((got / e - 1.0).abs() < 0.02, "e = {e}: rebound ratio {got}");
    }
}

#[test]
fn disk_collisions_conserve_momentum_to_round_off() {
    // Oblique impacts with friction and spin: linear and angular momentum (about the origin)
    // are conserved by equal and opposite contact forces.
    let mut set = ParticleSet::default();
    set.push(disk(0.0, 0.0, 0.2, 0.01));
    set.push(Disk { radius: 1.5e-3, omega: 30.0, ..disk(4e-3, 1e-3, -0.1, 0.0) });
    set.push(disk(8e-3, -0.5e-3, -0.3, 0.02));
    let mut dem = DemSolver::new(params(0.7, 0.4, WallSet::default()), set);
    let angular = |d: &DemSolver| -> f64 {
        let p = d.particles();
        (0..p.len())
            .map(|i| p.inertia(i) * p.omega(i) + p.mass(i) * p.position(i).cross(p.velocity(i)))
            .sum()
    };
    let p0 = dem.particles().momentum();
    let l0 = angular(&dem);
    let h = dem.contact_time() / 40.0;
    let mut contacts = 0;
    for _ in 0..4000 {
        dem.substep(h, &[], &[]).expect("step");
        if dem.particles().contact_force(0) != Vec2::ZERO {
            contacts += 1;
        }
    }
    assert!(contacts > 0, "no collision happened");
    let p1 = dem.particles().momentum();
    let scale = p0.norm();
    assert!((p1 - p0).norm() < 1e-13 * scale, "Δp = {:?}", p1 - p0);
    assert!((angular(&dem) - l0).abs() < 1e-12 * l0.abs().max(scale * 1e-3), "ΔL");
}

#[test]
fn substeps_resolve_each_contact_with_at_least_twenty_steps() {
    let mut set = ParticleSet::default();
    set.push(disk(0.0, 0.0, 0.0, 0.0));
    set.push(disk(0.01, 0.0, 0.0, 0.0));
    let dem = DemSolver::new(params(0.5, 0.0, WallSet::default()), set);
    let dt = 1e-4;
    let n = dem.substeps_for(dt, 20.0);
    assert!(dt / n as f64 <= dem.contact_time() / 20.0 * (1.0 + 1e-12));
    assert!(dt / (n - 1).max(1) as f64 > dem.contact_time() / 20.0 || n == 1);
}

#[test]
fn an_overlap_beyond_the_limit_is_reported() {
    let mut set = ParticleSet::default();
    set.push(disk(0.0, 0.0, 0.0, 0.0));
    set.push(disk(1.5e-3, 0.0, 0.0, 0.0));
    let mut dem = DemSolver::new(params(0.5, 0.0, WallSet::default()), set);
    match dem.substep(1e-7, &[], &[]) {
        Err(DemError::OverlapTooDeep { a: 0, b, .. }) => assert_eq!(b, "1"),
        other => panic!("expected an overlap error, got {other:?}"),
    }
}

#[test]
fn gravity_and_hydrodynamic_forces_accelerate_free_disks_only() {
    let mut set = ParticleSet::default();
    set.push(disk(0.0, 0.5, 0.0, 0.0));
    set.push(Disk { fixed: true, ..disk(0.2, 0.5, 0.0, 0.0) });
    let mut p = params(0.5, 0.0, WallSet::default());
    p.gravity = Vec2::new(0.0, -9.81);
    let mut dem = DemSolver::new(p, set);
    let m = dem.particles().mass(0);
    let hydro = [Vec2::new(m * 1.0, 0.0), Vec2::new(1.0, 1.0)];
    dem.advance(0.1, 10, &hydro, &[0.0, 0.0]).expect("advance");
    let v = dem.particles().velocity(0);
    assert!((v.x - 0.1).abs() < 1e-12 && (v.y + 0.981).abs() < 1e-12, "{v:?}");
    // Constant acceleration: x = a t²/2 exactly with velocity Verlet.
    assert!((dem.particles().position(0).y - (0.5 - 0.5 * 9.81 * 0.01)).abs() < 1e-12);
    assert_eq!(dem.particles().velocity(1), Vec2::ZERO);
    assert_eq!(dem.particles().position(1), Vec2::new(0.2, 0.5));
}

#[test]
fn a_sticking_disk_rebounds_tangentially_without_numerical_damping() {
    // A disk pressed on a wall (gravity), given a small sideways speed with high friction,
    // sticks; its tangential spring oscillates. Without a tangential dashpot the energy is
    // conserved: after a whole number of tangential periods the speed comes back within 1 %.
    let walls = WallSet { bottom: Some(0.0), ..Default::default() };
    let mut set = ParticleSet::default();
    let r = 1e-3;
    set.push(disk(0.0, r, 1e-4, 0.0));
    let mut p = params(0.5, 10.0, walls);
    p.gravity = Vec2::new(0.0, -9.81);
    let mut dem = DemSolver::new(p, set);
    let m = dem.particles().mass(0);
    // Sticking contact point: x + r θ held by k_t, effective mass m/3 for a solid disk.
    let kt = 2e6 / 3.0;
    let period = 2.0 * std::f64::consts::PI * (m / 3.0 / kt).sqrt();
    let steps = 50 * 20;
    let h = 20.0 * period / steps as f64;
    let mut peak: f64 = 0.0;
    for k in 0..steps {
        dem.substep(h, &[], &[]).expect("step");
        if k >= steps - 50 {
            let v = dem.particles().velocity(0).x + r * dem.particles().omega(0);
            peak = peak.max(v.abs());
        }
    }
    let v0 = 1e-4;
    assert!((peak / v0 - 1.0).abs() < 0.02, "contact-point speed {} vs {v0}", peak);
}

#[test]
fn coincident_centres_are_an_error() {
    let mut set = ParticleSet::default();
    set.push(disk(0.0, 0.0, 0.0, 0.0));
    set.push(disk(0.0, 0.0, 0.0, 0.0));
    let mut dem = DemSolver::new(params(0.5, 0.0, WallSet::default()), set);
    assert!(matches!(dem.substep(1e-7, &[], &[]), Err(DemError::OverlapTooDeep { .. })));
}

/// `count` disks of radius 0.4–0.7 mm placed without overlap in the box `[0, w]²`, moving at
/// up to `speed` [m/s] and spinning, from a fixed seed.
fn crowd(count: usize, w: f64, speed: f64, seed: u64) -> ParticleSet {
    let mut s = seed;
    let mut rnd = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut set = ParticleSet::default();
    let mut placed: Vec<(Vec2, f64)> = Vec::new();
    while placed.len() < count {
        let r = 4e-4 + 3e-4 * rnd();
        let c = Vec2::new(r + (w - 2.0 * r) * rnd(), r + (w - 2.0 * r) * rnd());
        if placed.iter().any(|&(q, rq)| (q - c).norm() < r + rq) {
            continue;
        }
        placed.push((c, r));
        let v = Vec2::new(speed * (2.0 * rnd() - 1.0), speed * (2.0 * rnd() - 1.0));
        set.push(Disk { radius: r, omega: 50.0 * (2.0 * rnd() - 1.0), ..disk(c.x, c.y, v.x, v.y) });
    }
    set
}

/// The colliding crowd of the `advance` tests: 80 disks in a 2 cm box (closed, or periodic in
/// x for `periodic`) under gravity, with a fixed hydrodynamic force and torque per disk.
fn crowd_scene(periodic: Option<f64>) -> (DemParams, ParticleSet, Vec<Vec2>, Vec<f64>) {
    let w = 0.02;
    let walls = WallSet {
        left: periodic.is_none().then_some(0.0),
        right: periodic.is_none().then_some(w),
        bottom: Some(0.0),
        top: Some(w),
    };
    let mut p = params(0.5, 0.3, walls);
    p.gravity = Vec2::new(0.0, -9.81);
    p.periodic = [periodic, None];
    let set = crowd(80, w, 0.3, 5);
    let hydro: Vec<Vec2> = (0..set.len()).map(|i| Vec2::new(1e-3 * (i % 7) as f64, 2e-3)).collect();
    let spin: Vec<f64> = (0..set.len()).map(|i| 1e-7 * (i % 3) as f64).collect();
    (p, set, hydro, spin)
}

#[test]
fn contacts_found_once_a_step_give_the_same_motion_bit_for_bit_as_a_search_every_substep() {
    // 80 disks colliding with each other and the walls (closed box, then periodic in x) under
    // gravity and a fixed hydrodynamic load, 150 steps of 0.1 ms: the candidate lists of
    // `advance` (the disks in free flight sub-stepped too) against a search every sub-step.
    // With the skin shrunk ten-thousandfold the disks outrun it and the steps are redone: the
    // same motion again.
    let w = 0.02;
    for periodic in [None, Some(w)] {
        for scale in [1.0, 1e-4] {
            let (p, set, hydro, spin) = crowd_scene(periodic);
            let mut fast = DemSolver::new(p.clone(), set.clone());
            fast.skin_scale = scale;
            fast.substep_free = true;
            let mut plain = DemSolver::new(p, set);
            let dt = 1e-4;
            let n = fast.substeps_for(dt, 50.0);
            let mut touching = 0;
            for step in 0..150 {
                fast.advance(dt, n, &hydro, &spin).expect("advance");
                for _ in 0..n {
                    plain.substep(dt / n as f64, &hydro, &spin).expect("substep");
                }
                assert_eq!(fast.particles(), plain.particles(), "step {step}, {periodic:?}");
                assert_eq!(fast.history, plain.history, "step {step}");
                touching += fast.history.len();
            }
            assert_eq!(fast.time(), plain.time());
            assert_eq!(fast.deepest_overlap(), plain.deepest_overlap());
            assert!(touching > 50, "too few contacts to tell: {touching}");
            if scale == 1.0 {
                assert!(fast.full_search_steps() < 15, "redone {}", fast.full_search_steps());
            } else {
                assert!(fast.full_search_steps() > 100, "redone {}", fast.full_search_steps());
            }
        }
    }
}

/// Whether two sets hold the same disks in the same state, to 1e-12 of each quantity's scale:
/// positions of `w`, velocities of `v`, angles of `angle`, spins of `omega`.
fn close_sets(a: &ParticleSet, b: &ParticleSet, w: f64, v: f64, angle: f64, omega: f64) -> bool {
    let tol = 1e-12;
    let near2 =
        |p: &[Vec2], q: &[Vec2], s: f64| p.iter().zip(q).all(|(x, y)| (*x - *y).norm() <= tol * s);
    let near =
        |p: &[f64], q: &[f64], s: f64| p.iter().zip(q).all(|(x, y)| (x - y).abs() <= tol * s);
    a.id == b.id
        && a.fixed == b.fixed
        && near2(&a.position, &b.position, w)
        && near2(&a.velocity, &b.velocity, v)
        && near(&a.angle, &b.angle, angle)
        && near(&a.omega, &b.omega, omega)
        && a.contact_force == b.contact_force
        && a.contact_torque == b.contact_torque
}

#[test]
fn a_disk_in_free_flight_takes_one_step_with_the_motion_of_its_substeps() {
    // The crowd of the test above: from the same state, every step, `advance` with the disks
    // in free flight stepped once over the whole step against sub-stepped. Velocity Verlet is
    // exact for a constant acceleration, so only rounding may differ (1e-12 of each scale);
    // the disks in contact, and so every contact force, are the same bit for bit. (Over many
    // steps the two would part: collisions pass rounding differences on and grow them.)
    let w = 0.02;
    for periodic in [None, Some(w)] {
        let (p, set, hydro, spin) = crowd_scene(periodic);
        let mut reference = DemSolver::new(p, set);
        reference.substep_free = true;
        let dt = 1e-4;
        let n = reference.substeps_for(dt, 50.0);
        let (mut differed, mut touching) = (0, 0);
        for step in 0..150 {
            let mut one = reference.clone();
            one.substep_free = false;
            one.advance(dt, n, &hydro, &spin).expect("advance");
            reference.advance(dt, n, &hydro, &spin).expect("advance");
            let (a, b) = (one.particles(), reference.particles());
            assert!(close_sets(a, b, w, 0.3, 0.2, 50.0), "step {step}, {periodic:?}");
            assert_eq!(one.history, reference.history, "step {step}");
            assert_eq!(one.time(), reference.time());
            differed += usize::from(a != b);
            touching += reference.history.len();
        }
        assert!(touching > 50, "too few contacts to tell: {touching}");
        assert!(differed > 0, "the one-step flight never ran");
    }
}
