//! The disks: the particle list expanded (generators counted first, so none can exhaust
//! memory), each disk's size, density, resolution `D/h` and place, overlaps at the start, and
//! the contact law.

use serde_json::json;

use crate::dem::{ContactModel, Disk};
use crate::math::Vec2;
use crate::scenario::issue::Collector;
use crate::scenario::model::{ParticlesConfig, ValidationLimits};
use crate::scenario::schema::{ParticleSpec, ScenarioFile};

/// Disks the particle list expands to (generators counted, not expanded).
pub(super) fn disk_count(items: &[ParticleSpec]) -> u64 {
    items
        .iter()
        .map(|p| match p {
            ParticleSpec::Disk { .. } => 1,
            ParticleSpec::Lattice { count, .. } => u64::from(count[0]) * u64::from(count[1]),
        })
        .sum()
}

/// Expands the particle list, each disk tagged with the pointer of the item it came from.
fn expand_particles(items: &[ParticleSpec]) -> Vec<(String, Disk)> {
    let mut out = Vec::new();
    for (k, item) in items.iter().enumerate() {
        let ptr = format!("/particles/{k}");
        match item {
            ParticleSpec::Disk { position, radius, density, velocity, omega, fixed } => out.push((
                ptr,
                Disk {
                    radius: *radius,
                    density: *density,
                    position: Vec2::from(*position),
                    velocity: Vec2::from(*velocity),
                    angle: 0.0,
                    omega: *omega,
                    fixed: *fixed,
                },
            )),
            ParticleSpec::Lattice { origin, pitch, count, radius, density, fixed } => {
                for j in 0..count[1] {
                    for i in 0..count[0] {
                        out.push((
                            ptr.clone(),
                            Disk {
                                radius: *radius,
                                density: *density,
                                position: Vec2::new(
                                    origin[0] + i as f64 * pitch[0],
                                    origin[1] + j as f64 * pitch[1],
                                ),
                                velocity: Vec2::ZERO,
                                angle: 0.0,
                                omega: 0.0,
                                fixed: *fixed,
                            },
                        ));
                    }
                }
            }
        }
    }
    out
}

/// Checks the disks, their coupling and their contacts; the validated set when the scene has
/// disks and no error has been found so far. `spacing_ok`: whether the lattice spacing is
/// valid (the resolution checks need it).
pub(super) fn check(
    c: &mut Collector,
    file: &ScenarioFile,
    spacing_ok: bool,
    limits: &ValidationLimits,
) -> Option<ParticlesConfig> {
    if file.particles.is_empty() {
        return None;
    }
    let (d, fl, b) = (&file.domain, &file.fluid, &file.domain.boundaries);
    let h_ok = spacing_ok;
    let ibm = super::coupling::ibm_settings(c, &file.coupling);
    // Count before expanding, so a generator cannot exhaust memory.
    let count = disk_count(&file.particles);
    let disks = if count > limits.max_particles {
        c.error(
            "/particles",
            format!("{count} disks"),
            json!(count),
            &format!("≤ {} disks", limits.max_particles),
        );
        Vec::new()
    } else {
        expand_particles(&file.particles)
    };
    let [periodic_x, periodic_y] = super::domain::periodic(b);
    let mut ok = true;
    let mut markers = Vec::new();
    for (ptr, disk) in &disks {
        if !(disk.radius.is_finite() && disk.radius > 0.0) {
            c.error(&format!("{ptr}/radius"), "must be positive", json!(disk.radius), "> 0");
            ok = false;
            continue;
        }
        if !(disk.density.is_finite() && disk.density > 0.0) {
            c.error(&format!("{ptr}/density"), "must be positive", json!(disk.density), "> 0");
            ok = false;
        }
        let p = disk.position;
        let r = disk.radius;
        if let (Some(ibm), true) = (&ibm, h_ok) {
            markers.push(super::coupling::disk_markers(c, ibm, disk, d.spacing, fl.density));
        }
        if h_ok {
            let dh = 2.0 * r / d.spacing;
            if dh < 4.0 {
                c.error(
                    &format!("{ptr}/radius"),
                    format!("the disk spans D/h = {dh:.2} cells, too few to resolve"),
                    json!(r),
                    &format!("D/h ≥ 4: radius ≥ {:e} m", 2.0 * d.spacing),
                );
                ok = false;
            } else if dh < 10.0 {
                c.warn(
                        &format!("{ptr}/radius"),
                        format!("D/h = {dh:.2}: forces are known to be inaccurate below 10 cells per diameter"),
                        json!(r),
                    );
            }
        }
        let inside = |v: f64, len: f64, periodic: bool| periodic || (v - r >= 0.0 && v + r <= len);
        if !p.x.is_finite()
            || !p.y.is_finite()
            || !inside(p.x, d.width, periodic_x)
            || !inside(p.y, d.height, periodic_y)
        {
            c.error(
                &format!("{ptr}/position"),
                format!(
                    "disk at ({}, {}) with radius {r} overlaps a wall or lies outside the domain",
                    p.x, p.y
                ),
                json!([p.x, p.y]),
                &format!("r ≤ x ≤ {} − r and r ≤ y ≤ {} − r on wall sides", d.width, d.height),
            );
            ok = false;
        }
    }
    if ok {
        let pos: Vec<Vec2> = disks.iter().map(|(_, d)| d.position).collect();
        let rad: Vec<f64> = disks.iter().map(|(_, d)| d.radius).collect();
        let periodic = [periodic_x.then_some(d.width), periodic_y.then_some(d.height)];
        let cell = 2.0 * rad.iter().copied().fold(0.0, f64::max);
        for (i, j) in crate::dem::CellList::new(cell).pairs(&pos, &rad, periodic) {
            let gap = crate::dem::neighbors::separation(pos[i], pos[j], periodic).norm()
                - rad[i]
                - rad[j];
            if gap < -1e-9 * rad[i].min(rad[j]) {
                c.error(
                    &disks[j].0,
                    format!("disk {j} overlaps disk {i} by {:.3e} m at the start", -gap),
                    json!([pos[j].x, pos[j].y]),
                    "disks apart or touching",
                );
                break;
            }
        }
    }
    let cs = &file.contact;
    if !(cs.restitution > 0.0 && cs.restitution <= 1.0) {
        c.error("/contact/restitution", "out of range", json!(cs.restitution), "0 < e ≤ 1");
    }
    if !(cs.friction >= 0.0 && cs.friction.is_finite()) {
        c.error("/contact/friction", "out of range", json!(cs.friction), "≥ 0");
    }
    if let Some(k) = cs.stiffness {
        c.positive("/contact/stiffness", k, "the stiffness");
    }
    if cs.substeps == Some(0) {
        c.error("/contact/substeps", "must be at least 1", json!(0), "≥ 1");
    }
    if !(cs.global_damping >= 0.0 && cs.global_damping.is_finite()) {
        c.error("/contact/global_damping", "out of range", json!(cs.global_damping), "≥ 0");
    }
    c.finite_vec("/gravity", file.gravity);
    if ok && !c.has_errors() {
        let stiffness = cs.stiffness.unwrap_or_else(|| {
            let m_max = disks
                .iter()
                .map(|(_, d)| d.density * std::f64::consts::PI * d.radius * d.radius)
                .fold(0.0, f64::max);
            let d_min = disks.iter().map(|(_, d)| 2.0 * d.radius).fold(f64::INFINITY, f64::min);
            m_max * (0.1 / (0.01 * d_min)).powi(2)
        });
        return Some(ParticlesConfig {
            disks: disks.into_iter().map(|(_, d)| d).collect(),
            contact: ContactModel::new(stiffness, cs.restitution, cs.friction, 1.0 / 3.0),
            substeps: cs.substeps,
            gravity: Vec2::from(file.gravity),
            global_damping: cs.global_damping,
            coupling: super::coupling::coupling(&file.coupling, ibm, markers),
        });
    }
    None
}
