//! Each body's own block of the forcing system, solved exactly: the preconditioner of the
//! conjugate gradients in [`super::forcing`] ([`super::Relaxation::ConjugateGradient`]).
//!
//! A body's block is `K_b = A ⊗ I₂ + U S Uᵀ` (lattice units): `A_lm = Σ_x δ_l(x) δ_m(x)` the
//! interpolation–spreading operator of its `n` markers (symmetric positive definite while the
//! markers are distinct), `U = [e_x, e_y, t]` its rigid modes (`t_l = ẑ × r_l`, `r_l` the
//! marker's arm) and `S = ρ̄ diag(1/m, 1/m, 1/J)` its mobility (zero for a fixed body, whose
//! block is `A ⊗ I₂`). `A` is factored once a solve by Cholesky, in its envelope (the
//! two velocity components share it) and the rigid modes enter by the Woodbury identity in
//! the form that needs no inverse of `S` (Hager 1989, SIAM Rev. 31:221, eq. (1.1) rearranged),
//!
//! `K_b⁻¹ = Ã⁻¹ − Y (I + S G)⁻¹ S Yᵀ`, `Ã = A ⊗ I₂`, `Y = Ã⁻¹ U`, `G = Uᵀ Y` (3 × 3),
//!
//! so an application costs two pairs of triangular solves. For a body alone in its cluster the
//! preconditioned conjugate gradients then converge in one sweep (the preconditioner is the
//! system's inverse); bodies whose kernels share nodes are coupled only through those nodes,
//! which block Jacobi leaves to the outer iteration (Saad 2003, Iterative Methods for Sparse
//! Linear Systems, §10.1).

use crate::math::Vec2;

/// Bodies with more markers than this are left unpreconditioned: their factorisation
/// (`n³/6` multiply–adds a step) would cost more than the sweeps it saves.
pub(crate) const MAX_MARKERS: usize = 512;

/// The exact inverse of one body's block.
#[derive(Clone, Debug)]
struct BodyBlock {
    /// The body's markers (indices into the solve's marker list), in order.
    markers: Vec<usize>,
    /// Cholesky factor of `A`.
    chol: Cholesky,
    /// `A⁻¹ 1`, `A⁻¹ (−r_y)`, `A⁻¹ r_x`, marker by marker.
    y: Vec<[f64; 3]>,
    /// `(I + S G)⁻¹ S`; zero for a fixed body.
    m: [[f64; 3]; 3],
    /// The markers' arms `r_l`.
    arms: Vec<Vec2>,
}

/// Block Jacobi over the bodies, each block solved exactly; markers of a body without a block
/// (too many markers, or a singular `A`) pass unchanged.
#[derive(Clone, Debug, Default)]
pub(crate) struct Preconditioner {
    blocks: Vec<BodyBlock>,
}

impl Preconditioner {
    /// The blocks of every body: `stencils[l]` the nodes (indices below `n_nodes`) and weights
    /// of marker `l`, `bodies[l]` its body, `arm[l]` its arm, `mobility[b]` `(ρ̄ /m, ρ̄ /J)` of
    /// body `b` (lattice units).
    pub(crate) fn new(
        stencils: &[&[(usize, f64)]],
        n_nodes: usize,
        bodies: &[usize],
        arm: &[Vec2],
        mobility: &[(f64, f64)],
    ) -> Self {
        let mut of_body: Vec<Vec<usize>> = vec![Vec::new(); mobility.len()];
        let mut local = vec![0usize; bodies.len()];
        for (l, &b) in bodies.iter().enumerate() {
            local[l] = of_body[b].len();
            of_body[b].push(l);
        }
        let at = NodeMarkers::new(stencils, n_nodes);
        let blocks = of_body
            .into_iter()
            .enumerate()
            .filter(|(_, m)| !m.is_empty() && m.len() <= MAX_MARKERS)
            .filter_map(|(b, markers)| {
                let a = transfer_matrix(b, &markers, stencils, &at, bodies, &local);
                BodyBlock::new(markers, a, arm, mobility[b])
            })
            .collect();
        Preconditioner { blocks }
    }

    /// Bodies with a block.
    #[cfg(test)]
    fn blocks(&self) -> usize {
        self.blocks.len()
    }

    /// `z = P⁻¹ r`.
    pub(crate) fn apply(&self, r: &[Vec2], z: &mut [Vec2]) {
        z.copy_from_slice(r);
        let mut zxy = Vec::new();
        for b in &self.blocks {
            b.apply(r, z, &mut zxy);
        }
    }
}

impl BodyBlock {
    fn new(markers: Vec<usize>, a: Vec<f64>, arm: &[Vec2], (s_m, s_j): (f64, f64)) -> Option<Self> {
        let n = markers.len();
        let chol = Cholesky::new(a, n)?;
        let arms: Vec<Vec2> = markers.iter().map(|&l| arm[l]).collect();
        // The three right-hand sides in one pass over the factor.
        let mut y: Vec<[f64; 3]> = arms.iter().map(|r| [1.0, -r.y, r.x]).collect();
        chol.solve_many(&mut y);
        let m = if s_m == 0.0 && s_j == 0.0 {
            [[0.0; 3]; 3]
        } else {
            let sum = |c: usize| y.iter().map(|v| v[c]).sum::<f64>();
            let (g02, g12) = (sum(1), sum(2));
            let g22 = arms.iter().zip(&y).map(|(r, v)| -r.y * v[1] + r.x * v[2]);
            let g = [[sum(0), 0.0, g02], [0.0, sum(0), g12], [g02, g12, g22.sum()]];
            let s = [s_m, s_m, s_j];
            let mut k = [[0.0; 3]; 3];
            for (i, row) in k.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = f64::from(u8::from(i == j)) + s[i] * g[i][j];
                }
            }
            let inv = inverse3(k)?;
            let mut m = [[0.0; 3]; 3];
            for (i, row) in m.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v = inv[i][j] * s[j];
                }
            }
            m
        };
        Some(BodyBlock { markers, chol, y, m, arms })
    }

    /// Overwrites the body's markers in `z` with `K_b⁻¹ r` (its markers' part of `r`).
    fn apply(&self, r: &[Vec2], z: &mut [Vec2], zxy: &mut Vec<[f64; 2]>) {
        zxy.clear();
        zxy.extend(self.markers.iter().map(|&l| [r[l].x, r[l].y]));
        // Both components in one pass over the factor.
        self.chol.solve_many(zxy);
        let mut u = [0.0; 3];
        for (&[a, b], r) in zxy.iter().zip(&self.arms) {
            u[0] += a;
            u[1] += b;
            u[2] += -r.y * a + r.x * b;
        }
        let c: [f64; 3] = std::array::from_fn(|i| (0..3).map(|j| self.m[i][j] * u[j]).sum());
        for (k, &l) in self.markers.iter().enumerate() {
            let [one, tx, ty] = self.y[k];
            let x = zxy[k][0] - c[0] * one - c[2] * tx;
            let y = zxy[k][1] - c[1] * one - c[2] * ty;
            z[l] = Vec2::new(x, y);
        }
    }
}

/// The markers whose stencils reach each node, with their weights (node by node).
struct NodeMarkers {
    start: Vec<usize>,
    entries: Vec<(usize, f64)>,
}

impl NodeMarkers {
    fn new(stencils: &[&[(usize, f64)]], n_nodes: usize) -> Self {
        let mut start = vec![0usize; n_nodes + 1];
        for st in stencils {
            for &(k, _) in *st {
                start[k + 1] += 1;
            }
        }
        for k in 0..n_nodes {
            start[k + 1] += start[k];
        }
        let mut fill = start.clone();
        let mut entries = vec![(0, 0.0); start[n_nodes]];
        for (l, st) in stencils.iter().enumerate() {
            for &(k, w) in *st {
                entries[fill[k]] = (l, w);
                fill[k] += 1;
            }
        }
        NodeMarkers { start, entries }
    }

    fn at(&self, k: usize) -> &[(usize, f64)] {
        &self.entries[self.start[k]..self.start[k + 1]]
    }
}

/// Body `b`'s `A_ij = Σ_x δ_i(x) δ_j(x)` over the nodes its markers' stencils share, full
/// `n × n` by rows (`markers[i]` the solve's index of the body's marker `i`, `local[l]` the
/// index of marker `l` within its body).
fn transfer_matrix(
    b: usize,
    markers: &[usize],
    stencils: &[&[(usize, f64)]],
    at: &NodeMarkers,
    bodies: &[usize],
    local: &[usize],
) -> Vec<f64> {
    let n = markers.len();
    let mut a = vec![0.0; n * n];
    for (i, &l) in markers.iter().enumerate() {
        for &(k, wi) in stencils[l] {
            for &(m, wj) in at.at(k) {
                if bodies[m] == b {
                    a[i * n + local[m]] += wi * wj;
                }
            }
        }
    }
    a
}

/// A Cholesky factor `L` (`a = L Lᵀ`) held in its matrix's envelope: row `i` of `L` is zero
/// left of `first[i]`, the first non-zero column of row `i` of `a` (George & Liu 1981,
/// Computer Solution of Large Sparse Positive Definite Systems, ch. 4: the factor keeps the
/// envelope). A body's markers go round it in order and each marker's stencil reaches only
/// its neighbours', so `A` is banded but for its last rows, which reach round to the first
/// markers: for 31 markers round a disk of D/h = 10 with the 4-point kernel, the envelope
/// holds 0.13–0.17 of the dense factor's multiply–adds and a solve 0.42–0.47 of the dense one's
/// (counted on a model ring: 31 evenly spaced markers of radius 5, each reaching the nodes
/// within two cells, the range over where the ring sits on the lattice).
#[derive(Clone, Debug)]
struct Cholesky {
    n: usize,
    /// `L` by rows (`n × n`; zero outside the envelope, the upper triangle unused).
    l: Vec<f64>,
    first: Vec<usize>,
}

impl Cholesky {
    /// The factor of the symmetric `a` (`n × n` by rows), or `None` when a pivot falls below
    /// 1e-10 of its diagonal entry (`a` singular to working precision).
    fn new(mut a: Vec<f64>, n: usize) -> Option<Self> {
        let first: Vec<usize> =
            (0..n).map(|i| (0..i).find(|&j| a[i * n + j] != 0.0).unwrap_or(i)).collect();
        for j in 0..n {
            let diag = a[j * n + j];
            let d = diag - (first[j]..j).map(|k| a[j * n + k] * a[j * n + k]).sum::<f64>();
            if d.is_nan() || d <= 1e-10 * diag {
                return None;
            }
            let d = d.sqrt();
            a[j * n + j] = d;
            for i in j + 1..n {
                if first[i] > j {
                    continue;
                }
                let k0 = first[i].max(first[j]);
                let s = a[i * n + j] - (k0..j).map(|k| a[i * n + k] * a[j * n + k]).sum::<f64>();
                a[i * n + j] = s / d;
            }
        }
        Some(Cholesky { n, l: a, first })
    }

    /// Solves `L Lᵀ x = b` in place for `K` right-hand sides at once (`x[i][c]`: unknown `i`
    /// of right-hand side `c`; each as a solve of its own would compute it, in the same order):
    /// forward along the rows of `L`, backward by columns of `Lᵀ` (each row of `L` subtracted
    /// once its unknown is known).
    fn solve_many<const K: usize>(&self, x: &mut [[f64; K]]) {
        let (n, l) = (self.n, &self.l);
        for i in 0..n {
            let f = self.first[i];
            let mut s = [0.0; K];
            for (a, xk) in l[i * n + f..i * n + i].iter().zip(&x[f..i]) {
                for c in 0..K {
                    s[c] += a * xk[c];
                }
            }
            let d = l[i * n + i];
            for c in 0..K {
                x[i][c] = (x[i][c] - s[c]) / d;
            }
        }
        for i in (0..n).rev() {
            let d = l[i * n + i];
            for c in 0..K {
                x[i][c] /= d;
            }
            let (xi, f) = (x[i], self.first[i]);
            for (xk, a) in x[f..i].iter_mut().zip(&l[i * n + f..i * n + i]) {
                for c in 0..K {
                    xk[c] -= a * xi[c];
                }
            }
        }
    }
}

/// The inverse of a 3 × 3 matrix by its adjugate, or `None` when it is singular.
fn inverse3(k: [[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let c = |i: usize, j: usize| {
        let (i1, i2) = ((i + 1) % 3, (i + 2) % 3);
        let (j1, j2) = ((j + 1) % 3, (j + 2) % 3);
        k[i1][j1] * k[i2][j2] - k[i1][j2] * k[i2][j1]
    };
    let det = k[0][0] * c(0, 0) + k[0][1] * c(0, 1) + k[0][2] * c(0, 2);
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    // inv[i][j] = cofactor(j, i) / det.
    Some(std::array::from_fn(|i| std::array::from_fn(|j| c(j, i) / det)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small symmetric positive definite matrix `B Bᵀ + I`, by rows.
    fn spd(n: usize) -> Vec<f64> {
        let b = |i: usize, j: usize| ((i * 7 + j * 3) % 5) as f64 - 2.0;
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|k| b(i, k) * b(j, k)).sum::<f64>();
            }
            a[i * n + i] += 1.0;
        }
        a
    }

    #[test]
    fn the_cholesky_solve_inverts_the_matrix() {
        let n = 7;
        let a = spd(n);
        let b: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let solves = |a: &[f64], n: usize, b: &[f64]| {
            let l = Cholesky::new(a.to_vec(), n).expect("positive definite");
            // Each right-hand side alone, and two at once (the second one negated and halved).
            let mut x: Vec<[f64; 1]> = b.iter().map(|&v| [v]).collect();
            l.solve_many(&mut x);
            let mut x2: Vec<[f64; 2]> = b.iter().map(|&v| [v, -0.5 * v]).collect();
            l.solve_many(&mut x2);
            for i in 0..n {
                let ax: f64 = (0..n).map(|j| a[i * n + j] * x[j][0]).sum();
                assert!((ax - b[i]).abs() < 1e-12, "row {i}: {ax} vs {}", b[i]);
                assert_eq!(x2[i][0], x[i][0], "row {i}: the same solve, column by column");
                assert_eq!(x2[i][1], -0.5 * x[i][0], "row {i}");
            }
            l
        };
        assert_eq!(solves(&a, n, &b).first, vec![0; n], "a full matrix's envelope is full");
        // A ring's matrix: banded (two neighbours each side) but for the corners that close it.
        let n = 12;
        let mut ring = vec![0.0; n * n];
        for i in 0..n {
            for d in [-2i64, -1, 0, 1, 2] {
                let j = (i as i64 + d).rem_euclid(n as i64) as usize;
                ring[i * n + j] = [0.05, 0.3, 1.0, 0.3, 0.05][(d + 2) as usize];
            }
        }
        let rhs: Vec<f64> = (0..n).map(|i| (0.7 * i as f64).cos()).collect();
        let l = solves(&ring, n, &rhs);
        assert_eq!(l.first, [0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 0, 0]);
        // The factor, zero left of its envelope, reproduces the matrix.
        for i in 0..n {
            assert!(l.l[i * n..i * n + l.first[i]].iter().all(|&v| v == 0.0), "row {i}");
            for j in 0..n {
                let llt: f64 = (0..=i.min(j)).map(|k| l.l[i * n + k] * l.l[j * n + k]).sum();
                assert!((llt - ring[i * n + j]).abs() < 1e-14, "({i}, {j}): {llt}");
            }
        }
        // A singular matrix (two equal rows) is refused, not factored into infinities.
        let mut s = vec![1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert!(Cholesky::new(std::mem::take(&mut s), 3).is_none());
    }

    #[test]
    fn the_three_by_three_inverse_is_one() {
        let k = [[2.0, 0.5, -1.0], [0.3, 1.5, 0.2], [-0.7, 0.1, 3.0]];
        let inv = inverse3(k).expect("regular");
        for i in 0..3 {
            for j in 0..3 {
                let p: f64 = (0..3).map(|m| k[i][m] * inv[m][j]).sum();
                assert!((p - f64::from(u8::from(i == j))).abs() < 1e-14, "({i},{j}) {p}");
            }
        }
        assert!(inverse3([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]]).is_none());
    }

    #[test]
    fn a_bodys_block_is_inverted_with_its_rigid_modes() {
        // Five markers on a hand-made stencil set (node k, weight w), one free body: applying
        // the block to K z must give z back, K = A ⊗ I₂ + U S Uᵀ assembled term by term.
        let st: Vec<Vec<(usize, f64)>> = vec![
            vec![(0, 0.5), (1, 0.3), (2, 0.2)],
            vec![(1, 0.4), (2, 0.4), (3, 0.2)],
            vec![(2, 0.1), (3, 0.6), (4, 0.3)],
            vec![(4, 0.5), (5, 0.5)],
            vec![(5, 0.2), (6, 0.7), (0, 0.1)],
        ];
        let stencils: Vec<&[(usize, f64)]> = st.iter().map(Vec::as_slice).collect();
        let n = st.len();
        let arm: Vec<Vec2> = (0..n)
            .map(|l| {
                let a = 2.0 * std::f64::consts::PI * l as f64 / n as f64;
                Vec2::new(3.0 * a.cos(), 3.0 * a.sin())
            })
            .collect();
        let (s_m, s_j) = (0.37, 0.052);
        let pre = Preconditioner::new(&stencils, 7, &[0; 5], &arm, &[(s_m, s_j)]);
        assert_eq!(pre.blocks(), 1);
        let z: Vec<Vec2> = (0..n).map(|l| Vec2::new(l as f64 - 1.7, 0.3 * l as f64)).collect();
        // K z: A on each component, then the rigid response s_m Σ z + s_j (Σ t·z) t.
        let mut kz = vec![Vec2::ZERO; n];
        for (l, kzl) in kz.iter_mut().enumerate() {
            for (m, zm) in z.iter().enumerate() {
                let a: f64 = st[l]
                    .iter()
                    .map(|&(k, w)| st[m].iter().filter(|e| e.0 == k).map(|e| w * e.1).sum::<f64>())
                    .sum();
                *kzl = *kzl + zm.scale(a);
            }
        }
        let t = |r: Vec2| Vec2::new(-r.y, r.x);
        let sum = z.iter().fold(Vec2::ZERO, |s, v| s + *v);
        let spin: f64 = z.iter().zip(&arm).map(|(v, r)| t(*r).dot(*v)).sum();
        for (l, kzl) in kz.iter_mut().enumerate() {
            *kzl = *kzl + sum.scale(s_m) + t(arm[l]).scale(s_j * spin);
        }
        let mut back = vec![Vec2::ZERO; n];
        pre.apply(&kz, &mut back);
        for (a, b) in back.iter().zip(&z) {
            assert!((*a - *b).norm() < 1e-12, "{a:?} vs {b:?}");
        }
        // Fixed bodies (no mobility): each block is its own `A⁻¹`, as if the body were alone.
        let fixed = Preconditioner::new(&stencils, 7, &[0, 0, 0, 0, 1], &arm, &[(0.0, 0.0); 2]);
        let r = vec![Vec2::new(1.0, -2.0); n];
        let mut out = vec![Vec2::ZERO; n];
        fixed.apply(&r, &mut out);
        assert_eq!(fixed.blocks(), 2);
        let one = Preconditioner::new(&stencils[4..], 7, &[0], &arm[4..], &[(0.0, 0.0)]);
        let mut o = [Vec2::ZERO];
        one.apply(&r[4..], &mut o);
        assert_eq!(out[4], o[0]);
    }
}
