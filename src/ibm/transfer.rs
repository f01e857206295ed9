//! The two Lagrangian–Eulerian transfers of the immersed boundary method (the operations that
//! IBAMR names `interpolate` and `spread`), in lattice units (`h = 1`, cell `(i, j)` centred at
//! `(i + ½, j + ½)`):
//! - `U(X) = Σ_x u(x) δ_h(x − X)` (gather, one marker at a time);
//! - `f(x) += Σ_l F_l δ_h(x − X_l) Δs_l` (scatter, in marker order).
//!
//! With the same kernel, `spread` is the adjoint of `interpolate` in the inner products
//! `⟨u, f⟩ = Σ_x u·f` and `⟨U, F⟩ = Σ_l U·F Δs_l`. Periodic axes wrap; nodes beyond a wall
//! are dropped (the kernel is truncated there).

use crate::ibm::delta::DeltaKernel;
use crate::math::Vec2;

/// The lattice the markers live on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Whether x and y are periodic.
    pub periodic: [bool; 2],
}

impl Grid {
    fn wrap(&self, i: i64, axis: usize) -> Option<usize> {
        let n = if axis == 0 { self.nx } else { self.ny } as i64;
        if self.periodic[axis] {
            Some(i.rem_euclid(n) as usize)
        } else if (0..n).contains(&i) {
            Some(i as usize)
        } else {
            None
        }
    }

    /// Calls `visit(x, y, weight)` for every node in the kernel's support around `p`
    /// (lattice units from the domain corner).
    pub fn for_each_node(
        &self,
        kernel: DeltaKernel,
        p: Vec2,
        mut visit: impl FnMut(usize, usize, f64),
    ) {
        let (fx, wx) = kernel.stencil(p.x - 0.5);
        let (fy, wy) = kernel.stencil(p.y - 0.5);
        let w = kernel.width();
        for b in 0..w {
            let Some(y) = self.wrap(fy + b as i64, 1) else { continue };
            for a in 0..w {
                let Some(x) = self.wrap(fx + a as i64, 0) else { continue };
                visit(x, y, wx[a] * wy[b]);
            }
        }
    }
}

/// Interpolates a nodal velocity field `u(x, y)` at `p`.
pub fn interpolate(
    grid: &Grid,
    kernel: DeltaKernel,
    p: Vec2,
    u: &impl Fn(usize, usize) -> Vec2,
) -> Vec2 {
    let mut acc = Vec2::ZERO;
    grid.for_each_node(kernel, p, |x, y, w| acc = acc + u(x, y).scale(w));
    acc
}

/// Spreads a force density `force` (per unit boundary length) carried by a marker of arc
/// length `ds` at `p` onto the nodes, through `add(x, y, f)`.
pub fn spread(
    grid: &Grid,
    kernel: DeltaKernel,
    p: Vec2,
    force: Vec2,
    ds: f64,
    mut add: impl FnMut(usize, usize, Vec2),
) {
    grid.for_each_node(kernel, p, |x, y, w| add(x, y, force.scale(w * ds)));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(nx: usize, ny: usize) -> Vec<Vec2> {
        (0..nx * ny)
            .map(|k| {
                let (x, y) = ((k % nx) as f64, (k / nx) as f64);
                Vec2::new((0.3 * x).sin() + 0.1 * y, (0.2 * y).cos() - 0.05 * x)
            })
            .collect()
    }

    #[test]
    fn spreading_conserves_momentum_and_is_the_adjoint_of_interpolation() {
        let grid = Grid { nx: 24, ny: 20, periodic: [true, false] };
        let u = field(24, 20);
        let get = |x: usize, y: usize| u[y * 24 + x];
        let markers: Vec<(Vec2, Vec2, f64)> = (0..37)
            .map(|l| {
                let a = l as f64 * 0.17;
                // Around x = 0 the stencil wraps; y stays clear of the walls.
                (
                    Vec2::new(2.0 * a.cos() + 0.3, 10.0 + 4.0 * a.sin()),
                    Vec2::new(a.sin(), 0.5 - a.cos()),
                    0.3 + 0.01 * l as f64,
                )
            })
            .collect();
        for k in [DeltaKernel::Hat2, DeltaKernel::Roma3, DeltaKernel::Peskin4, DeltaKernel::Cosine4]
        {
            let mut f = vec![Vec2::ZERO; 24 * 20];
            let mut total = Vec2::ZERO;
            for (p, force, ds) in &markers {
                spread(&grid, k, *p, *force, *ds, |x, y, v| f[y * 24 + x] = f[y * 24 + x] + v);
                total = total + force.scale(*ds);
            }
            let spread_total = f.iter().fold(Vec2::ZERO, |a, b| a + *b);
            assert!((spread_total - total).norm() < 1e-13, "{k:?}: momentum");
            let eulerian: f64 = (0..24 * 20).map(|c| u[c].dot(f[c])).sum();
            let lagrangian: f64 = markers
                .iter()
                .map(|(p, force, ds)| interpolate(&grid, k, *p, &get).dot(*force) * ds)
                .sum();
            assert!(
                (eulerian - lagrangian).abs() < 1e-12 * eulerian.abs().max(1.0),
                "{k:?}: adjoint"
            );
        }
    }

    #[test]
    fn interpolation_reproduces_linear_fields() {
        // Kernels with zero first moment interpolate linear fields exactly.
        let grid = Grid { nx: 30, ny: 30, periodic: [false, false] };
        let lin =
            |x: usize, y: usize| Vec2::new(0.5 + 0.1 * (x as f64 + 0.5), -0.2 * (y as f64 + 0.5));
        for k in [DeltaKernel::Hat2, DeltaKernel::Roma3, DeltaKernel::Peskin4] {
            for n in 0..50 {
                let p = Vec2::new(10.0 + 0.137 * n as f64, 12.0 + 0.091 * n as f64);
                let got = interpolate(&grid, k, p, &lin);
                let want = Vec2::new(0.5 + 0.1 * p.x, -0.2 * p.y);
                assert!((got - want).norm() < 1e-13, "{k:?} at {p:?}");
            }
        }
    }
}
