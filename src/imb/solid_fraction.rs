//! Exact area of a disk inside each lattice cell (lattice units, cell `(i, j)` is the unit
//! square `[i, i+1] × [j, j+1]`), by integrating the circle's chord height analytically.
//!
//! For a circle of radius `r` at the origin, the area over `[x₀, x₁]` above the line `y = h ≥ 0`
//! is `G(x̂₁) − G(x̂₀)` with `G(x) = ½ [x √(r² − x²) + r² asin(x/r)] − h x` and `x̂` clamped to
//! `[−s, s]`, `s = √(r² − h²)`. A box is the difference of two such strips; a box across
//! `y = 0` is split there and its lower part mirrored (physics references §3.4).

fn strip_above(x0: f64, x1: f64, h: f64, r: f64) -> f64 {
    if h >= r {
        return 0.0;
    }
    let s = (r * r - h * h).sqrt();
    let g = |x: f64| {
        let x = x.clamp(-s, s);
        let q = (r * r - x * x).max(0.0).sqrt();
        0.5 * (x * q + r * r * (x / r).clamp(-1.0, 1.0).asin()) - h * x
    };
    g(x1) - g(x0)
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

/// Solid fraction `ε ∈ [0, 1]` of cell `(i, j)` covered by the disk of radius `r` centred at
/// `c` (lattice units). A cell whose farthest corner lies inside the circle is covered (`ε =
/// 1`), one whose nearest point lies outside is not (`ε = 0`), both exactly and without the
/// integral; only the cells the circle crosses integrate it.
pub fn cell_fraction(i: i64, j: i64, cx: f64, cy: f64, r: f64) -> f64 {
    let x0 = i as f64 - cx;
    let y0 = j as f64 - cy;
    let (x1, y1) = (x0 + 1.0, y0 + 1.0);
    let far = |a: f64, b: f64| a.abs().max(b.abs());
    let near = |a: f64, b: f64| if a <= 0.0 && b >= 0.0 { 0.0 } else { a.abs().min(b.abs()) };
    let r2 = r * r;
    let (fx, fy) = (far(x0, x1), far(y0, y1));
    if fx * fx + fy * fy <= r2 {
        return 1.0;
    }
    let (nx, ny) = (near(x0, x1), near(y0, y1));
    if nx * nx + ny * ny >= r2 {
        return 0.0;
    }
    box_area(x0, x1, y0, y1, r).clamp(0.0, 1.0)
}

/// Calls `visit(i, j, ε)` for every cell the disk touches (ε > 0), row by row.
pub fn for_each_covered_cell(cx: f64, cy: f64, r: f64, mut visit: impl FnMut(i64, i64, f64)) {
    let (i0, i1) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
    let (j0, j1) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
    for j in j0..j1 {
        for i in i0..i1 {
            let e = cell_fraction(i, j, cx, cy, r);
            if e > 0.0 {
                visit(i, j, e);
            }
        }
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
