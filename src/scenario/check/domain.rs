//! The domain and its sides: the lattice a spacing cuts the domain into, the side conditions
//! (periodic sides in pairs, walls sliding only along themselves), and their lattice form.

use serde_json::json;

use crate::lbm::{Boundaries, Boundary, Side};
use crate::scenario::issue::Collector;
use crate::scenario::schema::{BoundariesSpec, BoundarySpec, DomainSpec, ProfileSpec};
use crate::units::UnitSystem;

/// The lattice of the domain, as far as it could be checked.
pub(super) struct Lattice {
    /// Whether the spacing is positive and finite.
    pub(super) spacing_ok: bool,
    /// Cells along x, when the width is a whole number of spacings.
    pub(super) nx: Option<usize>,
    /// Cells along y, when the height is a whole number of spacings.
    pub(super) ny: Option<usize>,
}

/// Checks the spacing and the domain's extent, and cuts it into cells.
pub(super) fn lattice(c: &mut Collector, d: &DomainSpec) -> Lattice {
    let h_ok = c.positive("/domain/spacing", d.spacing, "the lattice spacing");
    let w_ok = c.positive("/domain/width", d.width, "the width");
    let ht_ok = c.positive("/domain/height", d.height, "the height");
    let nx = if h_ok && w_ok { cells(c, "/domain/width", d.width, d.spacing) } else { None };
    let ny = if h_ok && ht_ok { cells(c, "/domain/height", d.height, d.spacing) } else { None };
    Lattice { spacing_ok: h_ok, nx, ny }
}

/// Cells along a side of `length` [m] at spacing `h` [m], when it is a whole number of them.
fn cells(c: &mut Collector, pointer: &str, length: f64, h: f64) -> Option<usize> {
    let n = length / h;
    let rounded = n.round();
    if rounded < 1.0 {
        c.error(
            pointer,
            "the domain must span at least one cell",
            json!(length),
            &format!("≥ spacing = {h}"),
        );
        return None;
    }
    if (n - rounded).abs() > 1e-6 * rounded.max(1.0) {
        c.error(
            pointer,
            format!("must be a whole number of cells (it is {n:.6} spacings)"),
            json!(length),
            &format!("a multiple of the spacing {h}, e.g. {}", rounded * h),
        );
        return None;
    }
    Some(rounded as usize)
}

/// The four sides with their names, in the order left, right, bottom, top.
fn sides(b: &BoundariesSpec) -> [(Side, &BoundarySpec); 4] {
    [(Side::Left, &b.left), (Side::Right, &b.right), (Side::Bottom, &b.bottom), (Side::Top, &b.top)]
}

/// Checks the side conditions; returns the largest speed a wall or an inlet imposes [m/s].
pub(super) fn boundaries(c: &mut Collector, b: &BoundariesSpec) -> f64 {
    let sides = sides(b);
    for ((s1, b1), (s2, b2)) in [(sides[0], sides[1]), (sides[2], sides[3])] {
        let (p1, p2) = (*b1 == BoundarySpec::Periodic {}, *b2 == BoundarySpec::Periodic {});
        if p1 != p2 {
            let (lonely, other) = if p1 { (s1, s2) } else { (s2, s1) };
            c.error(
                &format!("/domain/boundaries/{}", lonely.name()),
                format!("periodic side without its pair: {} is not periodic", other.name()),
                json!("periodic"),
                &format!("both {} and {} periodic, or neither", s1.name(), s2.name()),
            );
        }
    }
    let mut peak: f64 = 0.0;
    for (side, spec) in sides {
        let ptr = format!("/domain/boundaries/{}", side.name());
        let normal = if matches!(side, Side::Left | Side::Right) { 0 } else { 1 };
        match spec {
            BoundarySpec::Wall { velocity } => {
                if c.finite_vec(&format!("{ptr}/velocity"), *velocity) {
                    if velocity[normal] != 0.0 {
                        c.error(
                            &format!("{ptr}/velocity/{normal}"),
                            "a wall may only slide along itself",
                            json!(velocity[normal]),
                            "0",
                        );
                    }
                    peak = peak.max(velocity[0].hypot(velocity[1]));
                }
            }
            BoundarySpec::VelocityInlet { velocity, .. } => {
                if c.finite_vec(&format!("{ptr}/velocity"), *velocity) {
                    peak = peak.max(velocity[0].hypot(velocity[1]));
                }
            }
            BoundarySpec::PressureOutlet { pressure } => {
                if !pressure.is_finite() {
                    c.error(
                        &format!("{ptr}/pressure"),
                        "must be finite",
                        json!(pressure),
                        "finite gauge pressure [Pa]",
                    );
                }
            }
            BoundarySpec::Periodic {} => {}
        }
    }
    peak
}

/// Whether walls bound the domain across flow along `axis` (0 = x: bottom and top walls).
pub(super) fn walls_across(b: &BoundariesSpec, axis: usize) -> bool {
    if axis == 0 {
        matches!(b.bottom, BoundarySpec::Wall { .. }) && matches!(b.top, BoundarySpec::Wall { .. })
    } else {
        matches!(b.left, BoundarySpec::Wall { .. }) && matches!(b.right, BoundarySpec::Wall { .. })
    }
}

/// Whether the domain is not periodic along `axis` (0 = x).
pub(super) fn open_along(b: &BoundariesSpec, axis: usize) -> bool {
    if axis == 0 {
        !matches!(b.left, BoundarySpec::Periodic {})
    } else {
        !matches!(b.bottom, BoundarySpec::Periodic {})
    }
}

/// Whether x and y are periodic.
pub(super) fn periodic(b: &BoundariesSpec) -> [bool; 2] {
    [matches!(b.left, BoundarySpec::Periodic {}), matches!(b.bottom, BoundarySpec::Periodic {})]
}

/// The side conditions in lattice units on an `nx × ny` lattice (inlet profiles sampled at the
/// cell centres, outlet pressures as densities).
pub(super) fn to_lattice(
    b: &BoundariesSpec,
    units: &UnitSystem,
    nx: usize,
    ny: usize,
) -> Boundaries {
    let vel = |v: [f64; 2]| [units.velocity_to_lattice(v[0]), units.velocity_to_lattice(v[1])];
    let convert = |side: Side, spec: &BoundarySpec| -> Boundary {
        let len = if matches!(side, Side::Left | Side::Right) { ny } else { nx };
        match spec {
            BoundarySpec::Periodic {} => Boundary::Periodic,
            BoundarySpec::Wall { velocity } => Boundary::Wall { velocity: vel(*velocity) },
            BoundarySpec::VelocityInlet { velocity, profile } => {
                let u = vel(*velocity);
                let profile = (0..len)
                    .map(|j| match profile {
                        ProfileSpec::Uniform => u,
                        ProfileSpec::Parabolic => {
                            let s = j as f64 + 0.5;
                            let k = 4.0 * s * (len as f64 - s) / (len as f64 * len as f64);
                            [u[0] * k, u[1] * k]
                        }
                    })
                    .collect();
                Boundary::VelocityInlet { profile }
            }
            BoundarySpec::PressureOutlet { pressure } => {
                Boundary::PressureOutlet { density: units.pressure_to_lattice_density(*pressure) }
            }
        }
    };
    Boundaries {
        left: convert(Side::Left, &b.left),
        right: convert(Side::Right, &b.right),
        bottom: convert(Side::Bottom, &b.bottom),
        top: convert(Side::Top, &b.top),
    }
}
