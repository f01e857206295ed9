//! Fluid fields sampled for `/fluid/grid`: every `stride`-th cell along x and y, float32 in SI
//! units, interleaved per cell in the order asked for (the `foxglove.Grid` layout: row-major,
//! y the slow index, `cell_stride = 4·fields`).

use rayon::prelude::*;

use crate::imb::for_each_covered_cell;
use crate::lbm::Fluid;
use crate::scenario::FieldKind;
use crate::units::UnitSystem;

/// Disks in lattice units, for the solid-fraction field.
#[derive(Clone, Copy, Debug)]
pub struct DiskShapes<'a> {
    /// Centres (cells).
    pub centre: &'a [[f64; 2]],
    /// Radii (cells).
    pub radius: &'a [f64],
}

/// Samples `fields` of `fluid` on every `stride`-th cell; returns the packed little-endian
/// float32 bytes and the grid's `(columns, rows)`.
pub fn sample(
    fluid: &Fluid,
    units: &UnitSystem,
    fields: &[FieldKind],
    stride: usize,
    disks: Option<DiskShapes<'_>>,
) -> (Vec<u8>, usize, usize) {
    let (nx, ny) = (fluid.params().nx, fluid.params().ny);
    let s = stride.max(1);
    let (cols, rows) = (nx.div_ceil(s), ny.div_ceil(s));
    let nf = fields.len();
    let mut out = vec![0u8; cols * rows * nf * 4];
    if nf == 0 {
        return (out, cols, rows);
    }
    let solid = if fields.contains(&FieldKind::SolidFraction) {
        disks.map(|d| solid_fraction(d, nx, ny, s, cols, rows))
    } else {
        None
    };
    let to_si = |u: f64| units.velocity_to_si(u);
    let velocity = |x: usize, y: usize| {
        let (_, ux, uy) = fluid.macroscopic(x, y);
        (ux, uy)
    };
    out.par_chunks_mut(cols * nf * 4).enumerate().for_each(|(r, row)| {
        let y = r * s;
        for c in 0..cols {
            let x = c * s;
            let (rho, ux, uy) = fluid.macroscopic(x, y);
            for (k, f) in fields.iter().enumerate() {
                let v = match f {
                    FieldKind::Speed => to_si((ux * ux + uy * uy).sqrt()),
                    FieldKind::Ux => to_si(ux),
                    FieldKind::Uy => to_si(uy),
                    FieldKind::Density => rho * units.rho0,
                    FieldKind::Pressure => units.lattice_density_to_pressure(rho),
                    FieldKind::Vorticity => vorticity(&velocity, x, y, nx, ny) / units.dt,
                    FieldKind::SolidFraction => solid.as_ref().map_or(0.0, |sf| sf[r * cols + c]),
                };
                let at = (c * nf + k) * 4;
                row[at..at + 4].copy_from_slice(&(v as f32).to_le_bytes());
            }
        }
    });
    (out, cols, rows)
}

/// Lattice vorticity `∂u_y/∂x − ∂u_x/∂y` at `(x, y)` by central differences (one-sided at the
/// lattice edges), in 1/step.
fn vorticity(
    u: &impl Fn(usize, usize) -> (f64, f64),
    x: usize,
    y: usize,
    nx: usize,
    ny: usize,
) -> f64 {
    let (xm, xp) = (x.saturating_sub(1), (x + 1).min(nx - 1));
    let (ym, yp) = (y.saturating_sub(1), (y + 1).min(ny - 1));
    let duy_dx = if xp > xm { (u(xp, y).1 - u(xm, y).1) / (xp - xm) as f64 } else { 0.0 };
    let dux_dy = if yp > ym { (u(x, yp).0 - u(x, ym).0) / (yp - ym) as f64 } else { 0.0 };
    duy_dx - dux_dy
}

/// Exact solid area fraction of each sampled cell (cells outside the lattice wrap, as in a
/// periodic direction; a disk never crosses a wall).
fn solid_fraction(
    d: DiskShapes<'_>,
    nx: usize,
    ny: usize,
    s: usize,
    cols: usize,
    rows: usize,
) -> Vec<f64> {
    let mut sf = vec![0.0; cols * rows];
    for (c, &r) in d.centre.iter().zip(d.radius) {
        for_each_covered_cell(c[0], c[1], r, |i, j, e| {
            let x = i.rem_euclid(nx as i64) as usize;
            let y = j.rem_euclid(ny as i64) as usize;
            if x.is_multiple_of(s) && y.is_multiple_of(s) {
                let k = (y / s) * cols + x / s;
                sf[k] = (sf[k] + e).min(1.0);
            }
        });
    }
    sf
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lbm::{Boundaries, CollisionModel, FluidParams, Precision};

    fn shear(nx: usize, ny: usize, k: f64) -> Fluid {
        let params = FluidParams {
            nx,
            ny,
            tau: 0.8,
            collision: CollisionModel::Bgk,
            boundaries: Boundaries::periodic(),
            body_force: [0.0, 0.0],
        };
        // u_x = k·y, u_y = 0: vorticity −k everywhere away from the wrap.
        Fluid::new(params, Precision::F64, |_, y| (1.0, k * y as f64, 0.0)).expect("solver")
    }

    fn floats(b: &[u8]) -> Vec<f32> {
        b.chunks(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
    }

    #[test]
    fn linear_shear_has_its_vorticity_and_speed() {
        let units = UnitSystem { h: 1e-3, dt: 1e-3, rho0: 1000.0 };
        let k = 1e-4;
        let f = shear(8, 16, k);
        let (b, cols, rows) =
            sample(&f, &units, &[FieldKind::Speed, FieldKind::Vorticity], 2, None);
        assert_eq!((cols, rows), (4, 8));
        let v = floats(&b);
        // Row 3 is y = 6: speed k·6 in lattice units → ×(h/dt) = 1 m/s per lattice unit.
        let at = |r: usize, c: usize, k: usize| v[(r * cols + c) * 2 + k];
        assert!((at(3, 1, 0) as f64 - k * 6.0).abs() < 1e-9);
        // Vorticity −k per step, / dt.
        assert!((at(3, 1, 1) as f64 + k / 1e-3).abs() < 1e-6, "{}", at(3, 1, 1));
    }

    #[test]
    fn solid_fraction_of_a_disk_sums_to_its_area() {
        let units = UnitSystem { h: 1.0, dt: 1.0, rho0: 1.0 };
        let f = shear(32, 32, 0.0);
        let centre = [[15.3, 16.7]];
        let radius = [5.2];
        let d = DiskShapes { centre: &centre, radius: &radius };
        let (b, _, _) = sample(&f, &units, &[FieldKind::SolidFraction], 1, Some(d));
        let area: f64 = floats(&b).iter().map(|&e| e as f64).sum();
        let exact = std::f64::consts::PI * 5.2 * 5.2;
        assert!((area - exact).abs() < 1e-4 * exact, "{area} vs {exact}");
    }
}
