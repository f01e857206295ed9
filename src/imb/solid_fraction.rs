//! Exact area of a disk inside each lattice cell (lattice units, cell `(i, j)` is the unit
//! square `[i, i+1] × [j, j+1]`), by integrating the circle's chord height analytically.
//!
//! For a circle of radius `r` at the origin, the area over `[x₀, x₁]` above the line `y = h ≥ 0`
//! is `G(x̂₁) − G(x̂₀)` with `G(x) = ½ [x √(r² − x²) + r² asin(x/r)] − h x` and `x̂` clamped to
//! `[−s, s]`, `s = √(r² − h²)`. A box is the difference of two such strips; a box across
//! `y = 0` is split there and its lower part mirrored (physics references §3.4).

/// `G_h(x)` of the module doc for a line `h ≥ 0` below the circle's top, `s = √(r² − h²)`.
fn chord_integral(x: f64, h: f64, s: f64, r: f64) -> f64 {
    let x = x.clamp(-s, s);
    let q = (r * r - x * x).max(0.0).sqrt();
    0.5 * (x * q + r * r * (x / r).clamp(-1.0, 1.0).asin()) - h * x
}

fn strip_above(x0: f64, x1: f64, h: f64, r: f64) -> f64 {
    if h >= r {
        return 0.0;
    }
    let s = (r * r - h * h).sqrt();
    chord_integral(x1, h, s, r) - chord_integral(x0, h, s, r)
}

/// Area of the disk of radius `r` centred at the origin inside the box `[x0, x1] × [y0, y1]`.
pub fn box_area(x0: f64, x1: f64, y0: f64, y1: f64, r: f64) -> f64 {
    if y0 >= 0.0 {
        strip_above(x0, x1, y0, r) - strip_above(x0, x1, y1, r)
    } else if y1 <= 0.0 {
        box_area(x0, x1, -y1, -y0, r)
    } else {
        box_area(x0, x1, 0.0, -y0, r) + box_area(x0, x1, 0.0, y1, r)
    }
}

/// Whether the box `[x0, x1] × [y0, y1]` (relative to the centre) lies inside the circle of
/// radius `r` (`Some(1)`) or outside it (`Some(0)`), decided by its farthest and nearest points
/// without the integral; `None` for a box the circle crosses.
fn inside_or_outside(x0: f64, x1: f64, y0: f64, y1: f64, r: f64) -> Option<f64> {
    let far = |a: f64, b: f64| a.abs().max(b.abs());
    let near = |a: f64, b: f64| if a <= 0.0 && b >= 0.0 { 0.0 } else { a.abs().min(b.abs()) };
    let r2 = r * r;
    let (fx, fy) = (far(x0, x1), far(y0, y1));
    if fx * fx + fy * fy <= r2 {
        return Some(1.0);
    }
    let (nx, ny) = (near(x0, x1), near(y0, y1));
    if nx * nx + ny * ny >= r2 {
        return Some(0.0);
    }
    None
}

/// Solid fraction `ε ∈ [0, 1]` of cell `(i, j)` covered by the disk of radius `r` centred at
/// `c` (lattice units). A cell whose farthest corner lies inside the circle is covered (`ε =
/// 1`), one whose nearest point lies outside is not (`ε = 0`), both exactly and without the
/// integral; only the cells the circle crosses integrate it.
pub fn cell_fraction(i: i64, j: i64, cx: f64, cy: f64, r: f64) -> f64 {
    let x0 = i as f64 - cx;
    let y0 = j as f64 - cy;
    let (x1, y1) = (x0 + 1.0, y0 + 1.0);
    match inside_or_outside(x0, x1, y0, y1, r) {
        Some(e) => e,
        None => box_area(x0, x1, y0, y1, r).clamp(0.0, 1.0),
    }
}

/// `G_{|y|}(x)` of one grid line `y` (relative to the centre) at the column edges of a disk's
/// box, each computed once when first asked for: a cell shares its edges' values with its
/// neighbour in the row and its lines' with the rows above and below (at D/h = 10 that halves
/// the `asin` calls of one integral a cell).
struct Line {
    h: f64,
    s: f64,
    g: Vec<f64>,
}

impl Line {
    fn new(edges: usize) -> Self {
        Line { h: 0.0, s: 0.0, g: vec![f64::NAN; edges] }
    }

    /// Makes this the line `y` (its values unset).
    fn reset(&mut self, y: f64, r: f64) {
        self.h = y.abs();
        self.s = if self.h < r { (r * r - self.h * self.h).sqrt() } else { 0.0 };
        self.g.fill(f64::NAN);
    }

    /// `G` at edge `e`, at `x` from the centre (zero for a line at or beyond the circle's top).
    fn at(&mut self, e: usize, x: f64, r: f64) -> f64 {
        if self.h >= r {
            return 0.0;
        }
        if self.g[e].is_nan() {
            self.g[e] = chord_integral(x, self.h, self.s, r);
        }
        self.g[e]
    }
}

/// Calls `visit(i, j, ε)` for every cell the disk touches (ε > 0), row by row, with the
/// fractions of [`cell_fraction`] (the same integral, to its rounding: the cells' edges are
/// taken at `i − c_x` on both sides of an edge, so neighbours agree on it to the last bit).
pub fn for_each_covered_cell(cx: f64, cy: f64, r: f64, mut visit: impl FnMut(i64, i64, f64)) {
    let (i0, i1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
    let (j0, j1) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
    if i1 <= i0 || j1 <= j0 {
        return;
    }
    let edges = (i1 - i0) as usize + 1;
    let xs: Vec<f64> = (0..edges).map(|e| (i0 + e as i64) as f64 - cx).collect();
    let (mut bottom, mut top, mut zero) = (Line::new(edges), Line::new(edges), Line::new(edges));
    bottom.reset(j0 as f64 - cy, r);
    zero.reset(0.0, r);
    for j in j0..j1 {
        let (y0, y1) = (j as f64 - cy, (j + 1) as f64 - cy);
        top.reset(y1, r);
        for e in 0..edges - 1 {
            let (x0, x1) = (xs[e], xs[e + 1]);
            let eps = match inside_or_outside(x0, x1, y0, y1, r) {
                Some(v) => v,
                None => {
                    let strip = |line: &mut Line| line.at(e + 1, x1, r) - line.at(e, x0, r);
                    // The cases of `box_area`, term for term.
                    let area = if y0 >= 0.0 {
                        strip(&mut bottom) - strip(&mut top)
                    } else if y1 <= 0.0 {
                        strip(&mut top) - strip(&mut bottom)
                    } else {
                        let z = strip(&mut zero);
                        (z - strip(&mut bottom)) + (z - strip(&mut top))
                    };
                    area.clamp(0.0, 1.0)
                }
            };
            if eps > 0.0 {
                visit(i0 + e as i64, j, eps);
            }
        }
        std::mem::swap(&mut bottom, &mut top);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rng(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    #[test]
    fn covered_and_clear_cells_are_those_the_integral_gives() {
        // The shortcuts agree with the integral (to its rounding) on every cell of the box.
        let mut rnd = rng(11);
        for _ in 0..50 {
            let r = 0.3 + 15.0 * rnd();
            let (cx, cy) = (20.0 + rnd(), 20.0 + rnd());
            for j in (cy - r).floor() as i64 - 1..(cy + r).ceil() as i64 + 1 {
                for i in (cx - r).floor() as i64 - 1..(cx + r).ceil() as i64 + 1 {
                    let (x0, y0) = (i as f64 - cx, j as f64 - cy);
                    let integral = box_area(x0, x0 + 1.0, y0, y0 + 1.0, r).clamp(0.0, 1.0);
                    let e = cell_fraction(i, j, cx, cy, r);
                    assert!(
                        (e - integral).abs() < 1e-12,
                        "r {r} cell ({i}, {j}): {e} vs {integral}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_row_by_row_fractions_are_each_cells_own_integral() {
        // The shared edge and line values give every cell's integral to its rounding, and
        // the same cells (up to slivers below the rounding).
        let mut rnd = rng(17);
        for _ in 0..200 {
            let r = 0.3 + 25.0 * rnd();
            let (cx, cy) = (-3.0 + 60.0 * rnd(), -3.0 + 60.0 * rnd());
            let mut seen = std::collections::HashMap::new();
            for_each_covered_cell(cx, cy, r, |i, j, e| {
                assert!(seen.insert((i, j), e).is_none(), "cell ({i}, {j}) twice");
            });
            for j in (cy - r).floor() as i64 - 1..(cy + r).ceil() as i64 + 1 {
                for i in (cx - r).floor() as i64 - 1..(cx + r).ceil() as i64 + 1 {
                    let want = cell_fraction(i, j, cx, cy, r);
                    let got = seen.get(&(i, j)).copied().unwrap_or(0.0);
                    assert!(
                        (got - want).abs() < 1e-12,
                        "r {r} at ({cx}, {cy}), cell ({i}, {j}): {got} vs {want}"
                    );
                }
            }
        }
    }

    #[test]
    fn fractions_of_a_disk_sum_to_its_area() {
        // Σ ε = π r² to 1e-12 (relative) for random centres and radii (issue requirement).
        let mut rnd = rng(3);
        for _ in 0..200 {
            let r = 2.0 + 20.0 * rnd();
            let (cx, cy) = (50.0 + rnd(), 40.0 + rnd());
            let mut total = 0.0;
            for_each_covered_cell(cx, cy, r, |_, _, e| {
                assert!((0.0..=1.0).contains(&e));
                total += e;
            });
            let want = std::f64::consts::PI * r * r;
            assert!((total - want).abs() < 1e-12 * want, "r = {r}: {total} vs {want}");
        }
    }

    #[test]
    fn fractions_vary_continuously_as_the_disk_moves() {
        // Moving by d changes a cell's covered area by at most d times the length of the
        // boundary inside it (≤ √2 · 1.01 for r ≥ 3), so |Δε| ≤ 1.5 d.
        let r = 6.3;
        let d = 1e-3;
        for step in 0..2000 {
            let c = 20.0 + step as f64 * d;
            for j in 10..32 {
                for i in 10..40 {
                    let a = cell_fraction(i, j, c, 21.0 + 0.3 * c, r);
                    let b = cell_fraction(i, j, c + d, 21.0 + 0.3 * (c + d), r);
                    assert!(
                        (a - b).abs() <= 1.5 * d * 1.05,
                        "cell ({i}, {j}) jumps by {}",
                        (a - b).abs()
                    );
                }
            }
        }
    }

    #[test]
    fn simple_cases() {
        // A cell deep inside is full, far outside empty, the centre cell of a unit-radius disk
        // at a cell corner holds a quarter circle.
        assert_eq!(cell_fraction(0, 0, 0.5, 0.5, 5.0), 1.0);
        assert_eq!(cell_fraction(10, 0, 0.5, 0.5, 5.0), 0.0);
        let q = cell_fraction(0, 0, 0.0, 0.0, 1.0);
        assert!((q - std::f64::consts::PI / 4.0).abs() < 1e-15);
    }
}
