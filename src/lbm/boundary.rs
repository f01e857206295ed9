//! Domain-side boundary conditions and the rule that resolves a population pulled from outside
//! the lattice.
//!
//! With pull streaming over post-collision populations `f*`, a population `f_i(x, t+1)` whose
//! source `x − c_i` lies outside the domain is obtained from the cell itself:
//! - periodic sides wrap the source index;
//! - walls use half-way bounce-back with Ladd's moving-wall correction,
//!   `f_i = f*_ī + 2 w_i ρ₀ (c_i·u_w)/c_s²` (Ladd 1994, J. Fluid Mech. 271:285, eq. 3.2;
//!   Krüger et al. 2017, eq. 5.27); a velocity inlet is the same rule with the prescribed
//!   profile as `u_w`, taken where each link crosses the side: a link normal to the side
//!   crosses it level with its node, a diagonal one at the cell edge between its node and the
//!   next one along the side, where `u_w` is the mean of the two nodes' values. (The node's
//!   own value on a diagonal link puts a momentum flux along the side of `u_w'/6` per node and
//!   step into the inlet, about as large as the viscous stress there, wherever the profile
//!   varies; the flow then leaves the inlet disturbed over some twenty cells, a disturbance
//!   that shrinks only at first order in the lattice spacing.)
//! - a pressure outlet uses anti-bounce-back,
//!   `f_i = −f*_ī + 2 w_i ρ_w [1 + (c_i·u_w)²/(2c_s⁴) − u_w²/(2c_s²)]` (Ginzburg et al. 2008;
//!   Krüger et al. 2017, eq. 5.53), with `u_w` the cell's own velocity (the shifted form
//!   stores `f − w`, so its `1` becomes `1 − ρ_b/ρ_w`).
//!
//! Where a diagonal source crosses two sides (a corner), a wall wins over an open side and an
//! open side over a periodic one.

use crate::lbm::Representation;
use crate::lbm::lattice::{C, OPPOSITE, W};
use crate::math::Real;

/// One side of the rectangular domain.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    /// x = 0.
    Left,
    /// x = width.
    Right,
    /// y = 0.
    Bottom,
    /// y = height.
    Top,
}

impl Side {
    /// The side's name as in the scenario (`left`, `right`, `bottom`, `top`).
    pub fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
            Side::Bottom => "bottom",
            Side::Top => "top",
        }
    }
}

/// A validated boundary condition for one side, in lattice units.
#[derive(Clone, Debug, PartialEq)]
pub enum Boundary {
    /// Periodic with the opposite side (which must be periodic too).
    Periodic,
    /// Half-way bounce-back wall moving with the given velocity (lattice units, default 0).
    Wall {
        /// Wall velocity `(u_x, u_y)` (lattice units).
        velocity: [f64; 2],
    },
    /// Velocity inlet: bounce-back with a prescribed velocity per boundary node.
    VelocityInlet {
        /// Velocity at each node along the side (lattice units), ordered by increasing x or y;
        /// a diagonal link takes the mean of the two nodes it crosses between.
        profile: Vec<[f64; 2]>,
    },
    /// Pressure outlet: anti-bounce-back at the given lattice density (`1 + p/(ρ₀ c_s² c²)`).
    PressureOutlet {
        /// Lattice density imposed at the outlet (dimensionless, 1 = reference pressure).
        density: f64,
    },
}

impl Boundary {
    /// `true` for periodic sides.
    pub fn is_periodic(&self) -> bool {
        matches!(self, Boundary::Periodic)
    }

    fn priority(&self) -> u8 {
        match self {
            Boundary::Periodic => 0,
            Boundary::VelocityInlet { .. } | Boundary::PressureOutlet { .. } => 1,
            Boundary::Wall { .. } => 2,
        }
    }
}

/// The four sides' conditions.
#[derive(Clone, Debug, PartialEq)]
pub struct Boundaries {
    /// Condition at x = 0.
    pub left: Boundary,
    /// Condition at x = width.
    pub right: Boundary,
    /// Condition at y = 0.
    pub bottom: Boundary,
    /// Condition at y = height.
    pub top: Boundary,
}

impl Boundaries {
    /// All four sides periodic.
    pub fn periodic() -> Self {
        Boundaries {
            left: Boundary::Periodic,
            right: Boundary::Periodic,
            bottom: Boundary::Periodic,
            top: Boundary::Periodic,
        }
    }

    /// The condition of a side.
    pub fn side(&self, side: Side) -> &Boundary {
        match side {
            Side::Left => &self.left,
            Side::Right => &self.right,
            Side::Bottom => &self.bottom,
            Side::Top => &self.top,
        }
    }
}

/// A side's rule, converted once to the storage float.
#[derive(Clone, Debug)]
pub(crate) enum EdgeRule<T> {
    Periodic,
    /// Bounce-back with `2 w_i ρ₀ c_i·u / c_s²` precomputed per node along the side and per
    /// direction.
    Bounce(Vec<[T; 9]>),
    /// Anti-bounce-back at density `ρ_w`, with `ρ_w − ρ_b` precomputed in `f64`.
    AntiBounce(T, T),
}

/// The boundary rules of the four sides, ready for the streaming kernel.
#[derive(Clone, Debug)]
pub(crate) struct Edges<T> {
    pub nx: usize,
    pub ny: usize,
    left: EdgeRule<T>,
    right: EdgeRule<T>,
    bottom: EdgeRule<T>,
    top: EdgeRule<T>,
    /// Corner priority of left, right, bottom, top ([`Boundary`]'s wall > open > periodic).
    priority: [u8; 4],
    /// Rest density `ρ_b` of the stored populations ([`crate::lbm::Representation`]).
    base: T,
}

fn bounce_terms<T: Real>(u: [f64; 2]) -> [T; 9] {
    let mut t = [T::ZERO; 9];
    for (i, ti) in t.iter_mut().enumerate() {
        let cu = C[i][0] as f64 * u[0] + C[i][1] as f64 * u[1];
        *ti = T::from_f64(6.0 * W[i] * cu);
    }
    t
}

/// The bounce-back terms of an inlet's `profile` (node values along the side): for node `k`
/// and direction `i`, the velocity where the link arriving at `k` crosses the side, the mean
/// of node `k`'s value and that of node `k − c_i` along the side (`axis`: the component of
/// `c_i` along it). Across an end of the side the neighbour is the wrapped node when the side
/// it meets is periodic, else node `k` itself (a wall there wins the corner and takes the link).
fn inlet_terms<T: Real>(profile: &[[f64; 2]], axis: usize, wraps: bool) -> Vec<[T; 9]> {
    let n = profile.len();
    (0..n)
        .map(|k| {
            std::array::from_fn(|i| {
                let s = k as i64 - C[i][axis] as i64;
                let m = if (0..n as i64).contains(&s) {
                    s as usize
                } else if wraps {
                    wrap(s, n)
                } else {
                    k
                };
                let u =
                    [0.5 * (profile[k][0] + profile[m][0]), 0.5 * (profile[k][1] + profile[m][1])];
                bounce_terms::<T>(u)[i]
            })
        })
        .collect()
}

fn rule<T: Real>(b: &Boundary, len: usize, base: f64, axis: usize, wraps: bool) -> EdgeRule<T> {
    match b {
        Boundary::Periodic => EdgeRule::Periodic,
        Boundary::Wall { velocity } => EdgeRule::Bounce(vec![bounce_terms(*velocity); len]),
        Boundary::VelocityInlet { profile } => EdgeRule::Bounce(inlet_terms(profile, axis, wraps)),
        Boundary::PressureOutlet { density } => {
            EdgeRule::AntiBounce(T::from_f64(*density), T::from_f64(*density - base))
        }
    }
}

/// Wraps an index that is at most one cell outside `0..n` (a compare and an add: no division).
#[inline(always)]
pub(crate) fn wrap(i: i64, n: usize) -> usize {
    let n = n as i64;
    (if i < 0 {
        i + n
    } else if i >= n {
        i - n
    } else {
        i
    }) as usize
}

impl<T: Real> Edges<T> {
    /// The rules of `b` for populations stored in `repr`. Bounce-back is the same in both
    /// forms (`w_ī = w_i`); anti-bounce-back subtracts `2 w_i ρ_b` from its equilibrium term.
    pub fn new(nx: usize, ny: usize, b: &Boundaries, repr: Representation) -> Self {
        let base = repr.base::<f64>();
        Edges {
            nx,
            ny,
            left: rule(&b.left, ny, base, 1, b.bottom.is_periodic()),
            right: rule(&b.right, ny, base, 1, b.bottom.is_periodic()),
            bottom: rule(&b.bottom, nx, base, 0, b.left.is_periodic()),
            top: rule(&b.top, nx, base, 0, b.left.is_periodic()),
            base: T::from_f64(base),
            priority: [
                b.left.priority(),
                b.right.priority(),
                b.bottom.priority(),
                b.top.priority(),
            ],
        }
    }

    /// `true` when row `y`'s vertical neighbours all exist (in the domain or periodic images).
    pub fn row_has_full_neighbours(&self, y: usize) -> bool {
        let periodic = |r: &EdgeRule<T>| matches!(r, EdgeRule::Periodic);
        (y > 0 || periodic(&self.bottom)) && (y + 1 < self.ny || periodic(&self.top))
    }

    /// `true` when the left and right sides are periodic: every link across them is the
    /// wrapped neighbour.
    pub fn periodic_x(&self) -> bool {
        matches!((&self.left, &self.right), (EdgeRule::Periodic, EdgeRule::Periodic))
    }

    /// For a cell `x` in `1..nx − 1` of row `y` (one that crosses no left or right side): the
    /// bounce-back terms along the bottom or top side that the population `f_i` arriving there
    /// crosses (indexed `[x][i]`, the term of [`Link::Bounce`]), or `None` when it comes from a
    /// cell (inside, or across a periodic side). Anti-bounce-back sides are `None` too: the
    /// callers (in-place streaming) have none.
    pub fn vertical_bounce(&self, y: usize, i: usize) -> Option<&[[T; 9]]> {
        let sy = y as i64 - C[i][1] as i64;
        let rule = if sy < 0 {
            &self.bottom
        } else if sy >= self.ny as i64 {
            &self.top
        } else {
            return None;
        };
        match rule {
            EdgeRule::Bounce(terms) => Some(terms),
            EdgeRule::Periodic | EdgeRule::AntiBounce(..) => None,
        }
    }

    /// Source row of a population with vertical velocity `cy` arriving at row `y`, when it exists.
    #[inline]
    pub fn source_row(&self, y: usize, cy: i32) -> usize {
        wrap(y as i64 - cy as i64, self.ny)
    }

    /// Where the population `f_i(x, y, t+1)` comes from: the source cell `x − c_i` (wrapped
    /// across periodic sides), or the rule of the side it crosses.
    #[inline(always)]
    pub fn link(&self, x: usize, y: usize, i: usize) -> Link<T> {
        // A cell off every side links to its neighbour whatever the sides are.
        if x.wrapping_sub(1) < self.nx.wrapping_sub(2)
            && y.wrapping_sub(1) < self.ny.wrapping_sub(2)
        {
            let (sx, sy) = (x as i64 - C[i][0] as i64, y as i64 - C[i][1] as i64);
            return Link::Cell(sx as usize, sy as usize);
        }
        self.link_across(x, y, i)
    }

    /// [`Self::link`] by the sides' rules, for any cell.
    #[inline(always)]
    fn link_across(&self, x: usize, y: usize, i: usize) -> Link<T> {
        let sx = x as i64 - C[i][0] as i64;
        let sy = y as i64 - C[i][1] as i64;
        let cross_x = if sx < 0 {
            Some((&self.left, self.priority[0], y))
        } else if sx >= self.nx as i64 {
            Some((&self.right, self.priority[1], y))
        } else {
            None
        };
        let cross_y = if sy < 0 {
            Some((&self.bottom, self.priority[2], x))
        } else if sy >= self.ny as i64 {
            Some((&self.top, self.priority[3], x))
        } else {
            None
        };
        let chosen = match (cross_x, cross_y) {
            (None, None) => None,
            (Some(a), None) | (None, Some(a)) => Some(a),
            (Some(a), Some(b)) => Some(if b.1 >= a.1 { b } else { a }),
        };
        match chosen {
            None => Link::Cell(sx as usize, sy as usize),
            Some((rule, _, along)) => match rule {
                EdgeRule::Periodic => Link::Cell(wrap(sx, self.nx), wrap(sy, self.ny)),
                EdgeRule::Bounce(terms) => Link::Bounce(terms[along][i]),
                EdgeRule::AntiBounce(rho_w, excess) => Link::AntiBounce(*rho_w, *excess),
            },
        }
    }

    /// `true` when some side is a pressure outlet (anti-bounce-back), which needs every
    /// post-collision population of its cell at once.
    pub fn has_anti_bounce(&self) -> bool {
        [&self.left, &self.right, &self.bottom, &self.top]
            .iter()
            .any(|r| matches!(r, EdgeRule::AntiBounce(..)))
    }

    /// Resolves `f_i(x, y, t+1)` for one direction `i` given a reader of post-collision values
    /// `get(x, y, i)`, the force density `force` on the cell in the last collision, and a slot
    /// for the cell's own velocity `u = (Σ f* c − F/2)/ρ` used by anti-bounce-back (computed
    /// lazily, once per cell).
    #[inline]
    pub fn pull(
        &self,
        get: &impl Fn(usize, usize, usize) -> T,
        x: usize,
        y: usize,
        i: usize,
        force: (T, T),
        own_velocity: &mut Option<(T, T)>,
    ) -> T {
        match self.link(x, y, i) {
            Link::Cell(sx, sy) => get(sx, sy, i),
            Link::Bounce(term) => get(x, y, OPPOSITE[i]) + term,
            Link::AntiBounce(rho_w, excess) => {
                let (ux, uy) = *own_velocity.get_or_insert_with(|| {
                    let mut rho = self.base;
                    let mut jx = T::ZERO;
                    let mut jy = T::ZERO;
                    for k in 0..9 {
                        let v = get(x, y, k);
                        rho += v;
                        jx += T::from_f64(C[k][0] as f64) * v;
                        jy += T::from_f64(C[k][1] as f64) * v;
                    }
                    let half = T::from_f64(0.5);
                    ((jx - half * force.0) / rho, (jy - half * force.1) / rho)
                });
                let cu = T::from_f64(C[i][0] as f64) * ux + T::from_f64(C[i][1] as f64) * uy;
                let usq = ux * ux + uy * uy;
                let w = T::from_f64(2.0 * W[i]);
                -get(x, y, OPPOSITE[i])
                    + w * (excess + rho_w * (T::from_f64(4.5) * cu * cu - T::from_f64(1.5) * usq))
            }
        }
    }
}

/// Where a population arriving at a cell comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Link<T> {
    /// From this cell (inside the domain, or the periodic image).
    Cell(usize, usize),
    /// Bounced back at a wall or inlet: the cell's own opposite population plus this term.
    Bounce(T),
    /// Anti-bounce-back at a pressure outlet of this lattice density `ρ_w` (and `ρ_w − ρ_b`).
    AntiBounce(T, T),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_cell_links_as_the_sides_rules_say() {
        // The shortcut for cells off every side agrees with the sides' rules at every cell and
        // direction, for walls, periodic sides, an inlet and an outlet, on lattices down to
        // 1 × 1 (where no cell is off every side, and the shortcut must take none).
        let wall = Boundary::Wall { velocity: [0.01, -0.02] };
        let sides = [
            Boundaries {
                left: wall.clone(),
                right: wall.clone(),
                bottom: wall.clone(),
                top: wall.clone(),
            },
            Boundaries {
                left: Boundary::Periodic,
                right: Boundary::Periodic,
                bottom: wall.clone(),
                top: Boundary::Wall { velocity: [0.05, 0.0] },
            },
            Boundaries::periodic(),
        ];
        for (nx, ny) in [(7, 5), (3, 3), (2, 4), (1, 1)] {
            let inlet = Boundaries {
                left: Boundary::VelocityInlet { profile: vec![[0.02, 0.0]; ny] },
                right: Boundary::PressureOutlet { density: 1.001 },
                bottom: Boundary::Periodic,
                top: Boundary::Periodic,
            };
            for b in sides.iter().chain([&inlet]) {
                let e = Edges::<f64>::new(nx, ny, b, Representation::Shifted);
                for y in 0..ny {
                    for x in 0..nx {
                        for i in 0..9 {
                            assert_eq!(
                                e.link(x, y, i),
                                e.link_across(x, y, i),
                                "{nx}x{ny} ({x}, {y}) {i}"
                            );
                        }
                    }
                }
            }
        }
    }
}
