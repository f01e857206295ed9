//! Per-cell collision operators with Guo forcing, as small pure functions.
//!
//! Every operator maps the streamed populations `f` of one cell and the force density `F` acting
//! on it (lattice units) to the post-collision populations, in place. The macroscopic velocity is
//! `u = (Σ f_i c_i + F/2)/ρ` (Guo, Zheng & Shi 2002, Phys. Rev. E 65:046308, eq. 20), and the
//! forcing term is `S_i = w_i [(c_i − u)/c_s² + (c_i·u) c_i/c_s⁴]·F` (their eq. 19), weighted
//! by `(1 − ω/2)` for each relaxed part.

use crate::lbm::Representation;
use crate::lbm::lattice::W;
use crate::math::{Lanes, Real};

/// The collision model of a fluid, chosen once per run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CollisionModel {
    /// Single relaxation time (Bhatnagar, Gross & Krook 1954; Qian et al. 1992).
    Bgk,
    /// Two relaxation times (Ginzburg, Verhaeghe & d'Humières 2008, Commun. Comput. Phys.
    /// 3:427) with magic parameter `Λ = (τ⁺ − ½)(τ⁻ − ½)` (default 3/16: the bounce-back wall
    /// sits exactly half-way for Poiseuille flow whatever the viscosity).
    Trt {
        /// Magic parameter `Λ` (dimensionless, default 3/16).
        magic: f64,
    },
    /// Multiple relaxation times in the moment basis of Lallemand & Luo (2000, Phys. Rev. E
    /// 61:6546, eqs. 14–16); the shear rate is `s_ν = 1/τ`.
    Mrt(MrtRates),
}

impl CollisionModel {
    /// The names of the models, as users select them.
    pub const NAMES: [&'static str; 3] = ["bgk", "trt", "mrt"];

    /// The model's name as users select it (`bgk`, `trt`, `mrt`).
    pub fn name(&self) -> &'static str {
        match self {
            CollisionModel::Bgk => "bgk",
            CollisionModel::Trt { .. } => "trt",
            CollisionModel::Mrt(_) => "mrt",
        }
    }

    /// The model called `name` (one of [`CollisionModel::NAMES`]) with its default parameters:
    /// TRT with `Λ = 3/16`, MRT with [`MrtRates::default`].
    pub fn with_defaults(name: &str) -> Option<CollisionModel> {
        match name {
            "bgk" => Some(CollisionModel::Bgk),
            "trt" => Some(CollisionModel::Trt { magic: 3.0 / 16.0 }),
            "mrt" => Some(CollisionModel::Mrt(MrtRates::default())),
            _ => None,
        }
    }

    /// Whether the model is single-relaxation (BGK), the least stable near `τ = ½`.
    pub fn is_bgk(&self) -> bool {
        matches!(self, CollisionModel::Bgk)
    }
}

/// A collision model's operator in the storage float, built once per solver: the closed set the
/// kernels are monomorphised over ([`with_operator!`] matches it outside the cell loops).
#[derive(Clone, Debug)]
pub(crate) enum Operator<T> {
    /// [`Bgk`].
    Bgk(Bgk<T>),
    /// [`Trt`].
    Trt(Trt<T>),
    /// [`Mrt`].
    Mrt(Mrt<T>),
}

impl<T: Real> Operator<T> {
    /// The operator of `model` at relaxation time `tau`, for populations stored as `repr`.
    pub(crate) fn new(model: CollisionModel, tau: f64, repr: Representation) -> Self {
        match model {
            CollisionModel::Bgk => Operator::Bgk(Bgk::new(tau).stored(repr)),
            CollisionModel::Trt { magic } => Operator::Trt(Trt::new(tau, magic).stored(repr)),
            CollisionModel::Mrt(rates) => Operator::Mrt(Mrt::new(tau, rates).stored(repr)),
        }
    }
}

/// `with_operator!(op_ref, name => expr)`: evaluates `expr` with `name` bound to the concrete
/// operator inside an [`Operator`], one monomorphised copy of `expr` per model.
macro_rules! with_operator {
    ($op:expr, $name:ident => $e:expr) => {
        match $op {
            $crate::lbm::collision::Operator::Bgk($name) => $e,
            $crate::lbm::collision::Operator::Trt($name) => $e,
            $crate::lbm::collision::Operator::Mrt($name) => $e,
        }
    };
}
pub(crate) use with_operator;

/// A validated relaxation time `τ > ½` (dimensionless; `ν = (τ − ½)/3` in lattice units). The
/// one place the lattice's bounds on `τ` are written.
#[derive(Clone, Copy, Debug, PartialEq, PartialOrd)]
pub struct Tau(f64);

impl Tau {
    /// Below this `τ` BGK is marginally stable (0.51).
    pub const NEAR_HALF: f64 = 0.51;
    /// Above this `τ` wall positions and time accuracy degrade (2.0).
    pub const LARGE: f64 = 2.0;

    /// `tau` if it exceeds ½ (a NaN does not).
    pub fn new(tau: f64) -> Option<Tau> {
        (tau > 0.5).then_some(Tau(tau))
    }

    /// The value.
    pub fn get(self) -> f64 {
        self.0
    }

    /// Whether `τ < 0.51`, where BGK is marginally stable.
    pub fn is_near_half(self) -> bool {
        self.0 < Self::NEAR_HALF
    }

    /// Whether `τ > 2`, where wall positions and time accuracy degrade.
    pub fn is_large(self) -> bool {
        self.0 > Self::LARGE
    }
}

/// The non-hydrodynamic relaxation rates of the D2Q9 MRT model (dimensionless, in (0, 2)).
/// Defaults are Lallemand & Luo's linear-stability optimum: `s_e = 1.64`, `s_ε = 1.54`,
/// `s_q = 1.9`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MrtRates {
    /// Energy rate `s_e` (sets the bulk viscosity), default 1.64.
    pub s_e: f64,
    /// Energy-square rate `s_ε`, default 1.54.
    pub s_eps: f64,
    /// Energy-flux rate `s_q`, default 1.9.
    pub s_q: f64,
}

impl Default for MrtRates {
    fn default() -> Self {
        MrtRates { s_e: 1.64, s_eps: 1.54, s_q: 1.9 }
    }
}

/// TRT antisymmetric rate from the symmetric one and `Λ`:
/// `ω⁻ = 2(2 − ω⁺) / (2 + (4Λ − 1) ω⁺)` (Ginzburg et al. 2008, from `Λ = (1/ω⁺ − ½)(1/ω⁻ − ½)`).
pub fn trt_omega_minus(omega_plus: f64, magic: f64) -> f64 {
    2.0 * (2.0 - omega_plus) / (2.0 + (4.0 * magic - 1.0) * omega_plus)
}

/// A collision operator specialised for one run (rates precomputed in the storage float).
///
/// Operators work on blocks of `L` cells stored as `f[i][l]`, so that every arithmetic step is
/// one vector operation across the block. A single cell is the block `L = 1`: the vector and the
/// scalar path execute the same IEEE operations in the same order and agree bit for bit.
pub trait Collide<T: Real>: Sync + Send {
    /// Collides `L` cells in place. `force[0][l], force[1][l]` is the force density on cell
    /// `l` (lattice units); `None` skips the forcing term altogether.
    fn collide_block<const L: usize>(&self, f: &mut [[T; L]; 9], force: Option<&[[T; L]; 2]>);

    /// Collides one cell in place (the block `L = 1`).
    #[inline(always)]
    fn collide(&self, f: &mut [T; 9], force: Option<(T, T)>) {
        let mut b: [[T; 1]; 9] = std::array::from_fn(|i| [f[i]]);
        let fb = force.map(|(x, y)| [[x], [y]]);
        self.collide_block::<1>(&mut b, fb.as_ref());
        for i in 0..9 {
            f[i] = b[i][0];
        }
    }
}

/// `c_i · v` for the D2Q9 velocity `i`, written so that it folds to at most one addition when
/// `i` is known at compile time (exact: the components of `c_i` are 0 and ±1).
#[inline(always)]
pub fn dot_c<T: Real>(i: usize, vx: T, vy: T) -> T {
    match i {
        0 => T::ZERO,
        1 => vx,
        2 => vy,
        3 => -vx,
        4 => -vy,
        5 => vx + vy,
        6 => vy - vx,
        7 => -(vx + vy),
        _ => vx - vy,
    }
}

/// Zeroth and first moments `(Σ f_i, j_x, j_y)` of a cell, summed in a fixed order: the density
/// and momentum of raw populations; of shifted ones, `ρ − 1` and the momentum.
#[inline(always)]
pub fn moments<T: Real>(f: &[T; 9]) -> (T, T, T) {
    let rho = f[0] + f[1] + f[2] + f[3] + f[4] + f[5] + f[6] + f[7] + f[8];
    let jx = f[1] - f[3] + f[5] - f[6] - f[7] + f[8];
    let jy = f[2] - f[4] + f[5] + f[6] - f[7] - f[8];
    (rho, jx, jy)
}

/// One equilibrium population as stored, `f_i^eq − w_i ρ_b = w_i [s + ρ (3 c·u + 9/2 (c·u)² −
/// 3/2 u²)]` (Qian et al. 1992; Krüger et al. 2017, eq. 3.54), given the stored density sum
/// `s = ρ − ρ_b`, the density `ρ`, `c·u` and `3/2 u²`. With the raw representation (`ρ_b =
/// 0`, `s = ρ`) this is the equilibrium itself; with the shifted one (`ρ_b = 1`) it is the
/// deviation from the rest state, whose digits a short float keeps (see
/// [`crate::lbm::Representation`]).
#[inline(always)]
pub(crate) fn feq_i<T: Real>(i: usize, s: T, rho: T, cu: T, usq15: T) -> T {
    T::from_f64(W[i]) * (s + rho * (T::from_f64(3.0) * cu + T::from_f64(4.5) * cu * cu - usq15))
}

/// One Guo source term `w_i [3 (c_i·F − u·F) + 9 (c_i·u)(c_i·F)]`, given `c·u`, `c·F`, `u·F`.
#[inline(always)]
fn guo_i<T: Real>(i: usize, cu: T, cf: T, uf: T) -> T {
    T::from_f64(W[i]) * (T::from_f64(3.0) * (cf - uf) + T::from_f64(9.0) * cu * cf)
}

/// Second-order equilibrium `f_i^eq(ρ, u)` of one cell.
#[inline(always)]
pub fn equilibrium<T: Real>(rho: T, ux: T, uy: T) -> [T; 9] {
    equilibrium_stored(rho, rho, ux, uy)
}

/// The equilibrium as stored with rest density `ρ_b`: `f_i^eq(ρ, u) − w_i ρ_b`, given
/// `s = ρ − ρ_b` (computed by the caller where it is exact) and `ρ`.
#[inline(always)]
pub fn equilibrium_stored<T: Real>(s: T, rho: T, ux: T, uy: T) -> [T; 9] {
    let usq15 = T::from_f64(1.5) * (ux * ux + uy * uy);
    std::array::from_fn(|i| feq_i(i, s, rho, dot_c(i, ux, uy), usq15))
}

/// Guo's forcing term without its relaxation weight:
/// `S_i = w_i [3 (c_i − u)·F + 9 (c_i·u)(c_i·F)]` (Guo et al. 2002, eq. 19 with `c_s² = 1/3`).
#[inline(always)]
pub fn guo_source<T: Real>(ux: T, uy: T, fx: T, fy: T) -> [T; 9] {
    let uf = ux * fx + uy * fy;
    std::array::from_fn(|i| guo_i(i, dot_c(i, ux, uy), dot_c(i, fx, fy), uf))
}

/// The moments of a block of cells that BGK and TRT start from, for rest density `ρ_b` (with
/// the stored density sum `s = Σ f_i`, `ρ = ρ_b + s`): the momentum `p = Σ f_i c_i + F/2`, the
/// velocity `u = p/ρ` (Guo et al. 2002, eq. 20), and `a = s − 3/2 ρu²` (from `p·u`).
///
/// The sums share their partial sums (the populations moving east, west, north, south), as a
/// stencil compiler would: 14 additions for `s`, `j_x`, `j_y`.
#[derive(Clone, Copy)]
struct Moments<T, const L: usize> {
    px: Lanes<T, L>,
    py: Lanes<T, L>,
    ux: Lanes<T, L>,
    uy: Lanes<T, L>,
    a: Lanes<T, L>,
}

#[inline(always)]
fn block_moments<T: Real, const L: usize>(
    f: &[Lanes<T, L>; 9],
    force: Option<&[[T; L]; 2]>,
    base: T,
) -> Moments<T, L> {
    let east = f[1] + f[5] + f[8];
    let west = f[3] + f[6] + f[7];
    let north = f[2] + f[5] + f[6];
    let south = f[4] + f[7] + f[8];
    let s = ((f[0] + f[2]) + f[4]) + (east + west);
    let (jx, jy) = (east - west, north - south);
    let inv = Lanes::splat(T::ONE) / (Lanes::splat(base) + s);
    let half = Lanes::of(0.5);
    let (px, py) = match force {
        Some(fc) => (half.fma(Lanes(fc[0]), jx), half.fma(Lanes(fc[1]), jy)),
        None => (jx, jy),
    };
    let (ux, uy) = (px * inv, py * inv);
    let a = Lanes::of(-1.5).fma(px.fma(ux, py * uy), s);
    Moments { px, py, ux, uy, a }
}

/// A block's nine planes as lanes.
#[inline(always)]
fn load<T: Real, const L: usize>(f: &[[T; L]; 9]) -> [Lanes<T, L>; 9] {
    [
        Lanes(f[0]),
        Lanes(f[1]),
        Lanes(f[2]),
        Lanes(f[3]),
        Lanes(f[4]),
        Lanes(f[5]),
        Lanes(f[6]),
        Lanes(f[7]),
        Lanes(f[8]),
    ]
}

/// Runs `$body` for the four pairs `(i, ī)` of the Lallemand–Luo ordering with `$w` their
/// weight (axis 1/9, diagonal 1/36) and `$cu`, `$cp` the projections `c_i·u`, `c_i·p` (those
/// of `c_ī` are their negatives); `$fp` is `c_i·F` given `(F_x, F_y)`.
macro_rules! for_pairs {
    ($m:expr, |$i:ident, $o:ident, $w:ident, $cu:ident, $cp:ident, $fp:ident| $body:block) => {{
        let m = $m;
        {
            let ($i, $o, $w, $cu, $cp) = (1, 3, W[1], m.ux, m.px);
            let $fp = |fx: Lanes<T, L>, _fy: Lanes<T, L>| fx;
            $body
        }
        {
            let ($i, $o, $w, $cu, $cp) = (2, 4, W[2], m.uy, m.py);
            let $fp = |_fx: Lanes<T, L>, fy: Lanes<T, L>| fy;
            $body
        }
        {
            let ($i, $o, $w, $cu, $cp) = (5, 7, W[5], m.ux + m.uy, m.px + m.py);
            let $fp = |fx: Lanes<T, L>, fy: Lanes<T, L>| fx + fy;
            $body
        }
        {
            let ($i, $o, $w, $cu, $cp) = (6, 8, W[6], m.uy - m.ux, m.py - m.px);
            let $fp = |fx: Lanes<T, L>, fy: Lanes<T, L>| fy - fx;
            $body
        }
    }};
}

/// BGK: `f_i ← (1 − ω) f_i + ω f_i^eq + (1 − ω/2) S_i`, `ω = 1/τ` (Qian et al. 1992; Guo et
/// al. 2002, eq. 19).
///
/// Per pair `(i, ī)`, with `c·u` and `c·p` of `c_i` (those of `c_ī` are their negatives) and
/// `a = s − 3/2 ρu²`, the relaxed equilibrium and source split into the part both members share
/// and the part whose sign flips: `ω f^eq + G S = w [ωa − 3G u·F + c·u (9/2 ω c·p + 9G c·F)]
/// ± 3w (ω c·p + G c·F)` with `G = 1 − ω/2`; each population then costs one addition and one
/// fused multiply–add.
#[derive(Clone, Copy, Debug)]
pub struct Bgk<T> {
    omega: T,
    keep: T,
    force_weight: T,
    base: T,
    /// `ω w` for the rest, axis and diagonal directions.
    omega_w: [T; 3],
    /// `9/2 ω w` and `3 ω w` for the axis and diagonal directions.
    omega_w45: [T; 2],
    omega_w3: [T; 2],
}

impl<T: Real> Bgk<T> {
    /// BGK with relaxation time `τ` (> ½).
    pub fn new(tau: f64) -> Self {
        let omega = 1.0 / tau;
        let c = T::from_f64;
        Bgk {
            omega: c(omega),
            keep: c(1.0 - omega),
            force_weight: c(1.0 - 0.5 * omega),
            base: T::ZERO,
            omega_w: [c(omega * W[0]), c(omega * W[1]), c(omega * W[5])],
            omega_w45: [c(4.5 * omega * W[1]), c(4.5 * omega * W[5])],
            omega_w3: [c(3.0 * omega * W[1]), c(3.0 * omega * W[5])],
        }
    }

    /// The same operator on populations stored in `repr`.
    pub fn stored(self, repr: Representation) -> Self {
        Bgk { base: repr.base(), ..self }
    }
}

impl<T: Real> Collide<T> for Bgk<T> {
    #[inline(always)]
    fn collide_block<const L: usize>(&self, f: &mut [[T; L]; 9], force: Option<&[[T; L]; 2]>) {
        let v = load(f);
        let m = block_moments(&v, force, self.base);
        let keep = Lanes::splat(self.keep);
        match force {
            None => {
                let [w0, wa, wd] = self.omega_w.map(|c| Lanes::splat(c) * m.a);
                f[0] = keep.fma(v[0], w0).0;
                for_pairs!(m, |i, o, w, cu, cp, _fp| {
                    let class = usize::from(w != W[1]);
                    let wa = if class == 0 { wa } else { wd };
                    let shared = Lanes::splat(self.omega_w45[class]).fma(cp * cu, wa);
                    let flip = Lanes::splat(self.omega_w3[class]) * cp;
                    f[i] = keep.fma(v[i], shared + flip).0;
                    f[o] = keep.fma(v[o], shared - flip).0;
                });
            }
            Some(fc) => {
                let (omega, g) = (Lanes::splat(self.omega), Lanes::splat(self.force_weight));
                let (fx, fy) = (Lanes(fc[0]), Lanes(fc[1]));
                let uf = m.ux.fma(fx, m.uy * fy);
                let base = omega.fma(m.a, Lanes::of(-3.0) * g * uf);
                f[0] = keep.fma(v[0], Lanes::of(W[0]) * base).0;
                for_pairs!(m, |i, o, w, cu, cp, fp| {
                    let gcf = g * fp(fx, fy);
                    let t = (Lanes::of(4.5) * omega).fma(cp, Lanes::of(9.0) * gcf);
                    let shared = (Lanes::of(w) * cu).fma(t, Lanes::of(w) * base);
                    let flip = Lanes::of(3.0 * w) * omega.fma(cp, gcf);
                    f[i] = keep.fma(v[i], shared + flip).0;
                    f[o] = keep.fma(v[o], shared - flip).0;
                });
            }
        }
    }
}

/// TRT: the symmetric and antisymmetric parts `f^± = (f_i ± f_ī)/2` relax with `ω⁺ = 1/τ` and
/// `ω⁻` from the magic parameter; the forcing splits the same way (Ginzburg et al. 2008; Seta
/// 2013 for the forcing split).
///
/// Per pair, `f_i ← A f_i + B f_ī + E_i` and `f_ī ← A f_ī + B f_i + E_ī`, with `A = 1 − (ω⁺ +
/// ω⁻)/2`, `B = (ω⁻ − ω⁺)/2` and `E = ω⁺ e⁺ + G⁺ S⁺ ± (ω⁻ e⁻ + G⁻ S⁻)`: the symmetric part
/// `w [ω⁺a − 3G⁺u·F + c·u (9/2 ω⁺ c·p + 9G⁺ c·F)]`, the antisymmetric `3w (ω⁻ c·p + G⁻ c·F)`,
/// `G^± = 1 − ω^±/2` (the same update as relaxing `f^±` separately, in two fused
/// multiply–adds a population).
#[derive(Clone, Copy, Debug)]
pub struct Trt<T> {
    omega_p: T,
    omega_m: T,
    weight_p: T,
    weight_m: T,
    base: T,
    /// `A`, `B`.
    own: T,
    mirror: T,
    /// `ω⁺ w` for the rest, axis and diagonal directions.
    omega_w: [T; 3],
    /// `9/2 ω⁺ w` and `3 ω⁻ w` for the axis and diagonal directions.
    omega_w45: [T; 2],
    omega_m_w3: [T; 2],
}

impl<T: Real> Trt<T> {
    /// TRT with relaxation time `τ` (> ½) and magic parameter `Λ` (> 0).
    pub fn new(tau: f64, magic: f64) -> Self {
        let op = 1.0 / tau;
        let om = trt_omega_minus(op, magic);
        let c = T::from_f64;
        Trt {
            omega_p: c(op),
            omega_m: c(om),
            weight_p: c(1.0 - 0.5 * op),
            weight_m: c(1.0 - 0.5 * om),
            base: T::ZERO,
            own: c(1.0 - 0.5 * (op + om)),
            mirror: c(0.5 * (om - op)),
            omega_w: [c(op * W[0]), c(op * W[1]), c(op * W[5])],
            omega_w45: [c(4.5 * op * W[1]), c(4.5 * op * W[5])],
            omega_m_w3: [c(3.0 * om * W[1]), c(3.0 * om * W[5])],
        }
    }

    /// The same operator on populations stored in `repr`.
    pub fn stored(self, repr: Representation) -> Self {
        Trt { base: repr.base(), ..self }
    }
}

impl<T: Real> Collide<T> for Trt<T> {
    #[inline(always)]
    fn collide_block<const L: usize>(&self, f: &mut [[T; L]; 9], force: Option<&[[T; L]; 2]>) {
        let v = load(f);
        let m = block_moments(&v, force, self.base);
        let (own, mirror) = (Lanes::splat(self.own), Lanes::splat(self.mirror));
        let keep = Lanes::splat(T::ONE - self.omega_p);
        match force {
            None => {
                let [w0, wa, wd] = self.omega_w.map(|c| Lanes::splat(c) * m.a);
                f[0] = keep.fma(v[0], w0).0;
                for_pairs!(m, |i, o, w, cu, cp, _fp| {
                    let class = usize::from(w != W[1]);
                    let wa = if class == 0 { wa } else { wd };
                    let sym = Lanes::splat(self.omega_w45[class]).fma(cp * cu, wa);
                    let anti = Lanes::splat(self.omega_m_w3[class]) * cp;
                    f[i] = own.fma(v[i], mirror.fma(v[o], sym + anti)).0;
                    f[o] = own.fma(v[o], mirror.fma(v[i], sym - anti)).0;
                });
            }
            Some(fc) => {
                let (op, om) = (Lanes::splat(self.omega_p), Lanes::splat(self.omega_m));
                let (gp, gm) = (Lanes::splat(self.weight_p), Lanes::splat(self.weight_m));
                let (fx, fy) = (Lanes(fc[0]), Lanes(fc[1]));
                let uf = m.ux.fma(fx, m.uy * fy);
                // `ω⁺a − 3G⁺ u·F`, the part of the symmetric increment every direction shares.
                let base = op.fma(m.a, Lanes::of(-3.0) * gp * uf);
                f[0] = keep.fma(v[0], Lanes::of(W[0]) * base).0;
                for_pairs!(m, |i, o, w, cu, cp, fp| {
                    let cf = fp(fx, fy);
                    let t = (Lanes::of(4.5) * op).fma(cp, Lanes::of(9.0) * gp * cf);
                    let sym = (Lanes::of(w) * cu).fma(t, Lanes::of(w) * base);
                    let anti = Lanes::of(3.0 * w) * om.fma(cp, gm * cf);
                    f[i] = own.fma(v[i], mirror.fma(v[o], sym + anti)).0;
                    f[o] = own.fma(v[o], mirror.fma(v[i], sym - anti)).0;
                });
            }
        }
    }
}

/// MRT in the Lallemand–Luo basis `m = (ρ, e, ε, j_x, q_x, j_y, q_y, p_xx, p_xy)`, with Guo
/// forcing applied in moment space as `(I − S/2) M S` (Guo & Zheng 2008; Lallemand & Luo 2000).
/// The inverse transform uses `M⁻¹ = Mᵀ D⁻¹`, `D = diag(9, 36, 36, 6, 12, 6, 12, 4, 4)`, whose
/// factors are folded into the rates (`−s_e/36`, …) once, at construction.
#[derive(Clone, Copy, Debug)]
pub struct Mrt<T> {
    base: T,
    /// `−s_e/36`, `−s_ε/36`, `−s_q/12`, `−s_ν/4`: relaxation and `D⁻¹` together.
    k_e: T,
    k_eps: T,
    k_q: T,
    k_nu: T,
    /// Guo's source in moment space with its `(1 − s/2)` weights and `D⁻¹`: `(1 − s_e/2)/6`,
    /// `(1 − s_ε/2)/6`, `(1 − s_q/2)/12`, `(1 − s_ν/2)/2` and `(1 − s_ν/2)/4`.
    g_e: T,
    g_eps: T,
    g_q: T,
    g_xx: T,
    g_xy: T,
}

impl<T: Real> Mrt<T> {
    /// MRT with shear relaxation `s_ν = 1/τ` and the given non-hydrodynamic rates.
    pub fn new(tau: f64, rates: MrtRates) -> Self {
        let c = T::from_f64;
        let s_nu = 1.0 / tau;
        Mrt {
            base: T::ZERO,
            k_e: c(-rates.s_e / 36.0),
            k_eps: c(-rates.s_eps / 36.0),
            k_q: c(-rates.s_q / 12.0),
            k_nu: c(-s_nu / 4.0),
            g_e: c((1.0 - 0.5 * rates.s_e) / 6.0),
            g_eps: c((1.0 - 0.5 * rates.s_eps) / 6.0),
            g_q: c((1.0 - 0.5 * rates.s_q) / 12.0),
            g_xx: c((1.0 - 0.5 * s_nu) / 2.0),
            g_xy: c((1.0 - 0.5 * s_nu) / 4.0),
        }
    }

    /// The same operator on populations stored in `repr`.
    pub fn stored(self, repr: Representation) -> Self {
        Mrt { base: repr.base(), ..self }
    }
}

impl<T: Real> Collide<T> for Mrt<T> {
    #[inline(always)]
    fn collide_block<const L: usize>(&self, f: &mut [[T; L]; 9], force: Option<&[[T; L]; 2]>) {
        let v = load(f);
        let (two, three, four) = (Lanes::of(2.0), Lanes::of(3.0), Lanes::of(4.0));
        // Sums shared between the moments: axis pairs, diagonal pairs, their differences.
        let (a13, a24) = (v[1] + v[3], v[2] + v[4]);
        let (d57, d68) = (v[5] + v[7], v[6] + v[8]);
        let (axis, diag) = (a13 + a24, d57 + d68);
        let (pxx, pxy) = (a13 - a24, d57 - d68);
        // Moments of the stored populations; those of the rest state `w_i ρ_b` are
        // `(ρ_b, −2ρ_b, ρ_b, 0, …)`, so only `e` and `ε` of the equilibrium change.
        let sum = v[0] + axis + diag;
        let e = two.fma(diag, -axis) - four * v[0];
        let eps = four.fma(v[0], diag) - two * axis;
        let dx = (v[5] - v[6]) + (v[8] - v[7]);
        let dy = (v[5] + v[6]) - (v[7] + v[8]);
        let (m13, m24) = (v[1] - v[3], v[2] - v[4]);
        let (jx, jy) = (m13 + dx, m24 + dy);
        let (qx, qy) = (Lanes::of(-2.0).fma(m13, dx), Lanes::of(-2.0).fma(m24, dy));
        let inv = Lanes::splat(T::ONE) / (Lanes::splat(self.base) + sum);
        let half = Lanes::of(0.5);
        // `p = ρu`: momentum with half the force (Guo et al. 2002, eq. 20).
        let (px, py) = match force {
            Some(fc) => (half.fma(Lanes(fc[0]), jx), half.fma(Lanes(fc[1]), jy)),
            None => (jx, jy),
        };
        let (ux, uy) = (px * inv, py * inv);
        let ru2 = three * px.fma(ux, py * uy);
        // Departures from equilibrium, relaxed and scaled by D⁻¹: e_eq = 3ρu² − 2s, ε_eq = s −
        // 3ρu², q_eq = −ρu, p_xx,eq = ρ(u_x² − u_y²), p_xy,eq = ρ u_x u_y.
        let mut a_e = Lanes::splat(self.k_e) * (e - (ru2 - two * sum));
        let mut a_eps = Lanes::splat(self.k_eps) * (eps - (sum - ru2));
        let k_q = Lanes::splat(self.k_q);
        let mut a_qx = k_q * (qx + px);
        let mut a_qy = k_q * (qy + py);
        let k_nu = Lanes::splat(self.k_nu);
        let mut a_xx = k_nu * (pxx - px.fma(ux, -(py * uy)));
        let mut a_xy = k_nu * (pxy - px * uy);
        // `j`'s share, `F/6` (zero without a force, and then left out).
        let mut a_j = None;
        if let Some(fc) = force {
            // Moments of Guo's source: (0, 6u·F, −6u·F, Fx, −Fx, Fy, −Fy, 2(uxFx − uyFy),
            // uxFy + uyFx), weighted and scaled.
            let (fx, fy) = (Lanes(fc[0]), Lanes(fc[1]));
            let uf = ux.fma(fx, uy * fy);
            a_e = Lanes::splat(self.g_e).fma(uf, a_e);
            a_eps = a_eps - Lanes::splat(self.g_eps) * uf;
            let g_q = Lanes::splat(self.g_q);
            a_qx = a_qx - g_q * fx;
            a_qy = a_qy - g_q * fy;
            a_xx = Lanes::splat(self.g_xx).fma(ux.fma(fx, -(uy * fy)), a_xx);
            a_xy = Lanes::splat(self.g_xy).fma(ux.fma(fy, uy * fx), a_xy);
            let sixth = Lanes::of(1.0 / 6.0);
            a_j = Some((sixth * fx, sixth * fy));
        }
        // Back to populations, `Mᵀ` applied to the scaled changes, sharing the sums of each
        // pair of opposite directions.
        let axis_c = -a_e - two * a_eps;
        let diag_c = two.fma(a_e, a_eps);
        let minus_two = Lanes::of(-2.0);
        let (xs, ys, xd, yd) = match a_j {
            Some((a_jx, a_jy)) => {
                (minus_two.fma(a_qx, a_jx), minus_two.fma(a_qy, a_jy), a_jx + a_qx, a_jy + a_qy)
            }
            None => (minus_two * a_qx, minus_two * a_qy, a_qx, a_qy),
        };
        let (t13, t24) = (axis_c + a_xx, axis_c - a_xx);
        let (t57, t68) = (diag_c + a_xy, diag_c - a_xy);
        let (p57, p68) = (xd + yd, yd - xd);
        f[0] = four.fma(a_eps - a_e, v[0]).0;
        f[1] = (v[1] + (t13 + xs)).0;
        f[3] = (v[3] + (t13 - xs)).0;
        f[2] = (v[2] + (t24 + ys)).0;
        f[4] = (v[4] + (t24 - ys)).0;
        f[5] = (v[5] + (t57 + p57)).0;
        f[7] = (v[7] + (t57 - p57)).0;
        f[6] = (v[6] + (t68 + p68)).0;
        f[8] = (v[8] + (t68 - p68)).0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> [f64; 9] {
        let mut f = equilibrium(1.02, 0.03, -0.02);
        let bumps = [0.001, -0.002, 0.0015, 0.0007, -0.0011, 0.0004, -0.0003, 0.0002, 0.0009];
        for i in 0..9 {
            f[i] += bumps[i] * W[i];
        }
        f
    }

    #[test]
    fn equilibrium_has_the_right_moments() {
        let feq = equilibrium::<f64>(1.1, 0.05, -0.03);
        let (rho, jx, jy) = moments(&feq);
        assert!((rho - 1.1).abs() < 1e-15);
        assert!((jx - 1.1 * 0.05).abs() < 1e-15);
        assert!((jy + 1.1 * 0.03).abs() < 1e-15);
    }

    #[test]
    fn guo_source_moments() {
        // Σ S_i = 0 and Σ S_i c_i = F (Guo et al. 2002, eq. 12–13).
        let s = guo_source::<f64>(0.02, -0.01, 1e-3, 2e-3);
        let (m0, mx, my) = moments(&s);
        assert!(m0.abs() < 1e-18);
        assert!((mx - 1e-3).abs() < 1e-17);
        assert!((my - 2e-3).abs() < 1e-17);
    }

    fn check_conservation<C: Collide<f64>>(op: &C) {
        let f0 = sample();
        let (rho0, jx0, jy0) = moments(&f0);
        let mut f = f0;
        op.collide(&mut f, None);
        let (rho, jx, jy) = moments(&f);
        assert!((rho - rho0).abs() < 1e-15);
        assert!((jx - jx0).abs() < 1e-15 && (jy - jy0).abs() < 1e-15);
        // With a force, momentum grows by exactly F (one time step).
        let mut f = f0;
        op.collide(&mut f, Some((1e-4, -2e-4)));
        let (rho, jx, jy) = moments(&f);
        assert!((rho - rho0).abs() < 1e-15);
        assert!((jx - jx0 - 1e-4).abs() < 1e-15 && (jy - jy0 + 2e-4).abs() < 1e-15);
    }

    #[test]
    fn all_models_conserve_mass_and_momentum() {
        check_conservation(&Bgk::<f64>::new(0.8));
        check_conservation(&Trt::<f64>::new(0.8, 3.0 / 16.0));
        check_conservation(&Mrt::<f64>::new(0.8, MrtRates::default()));
    }

    #[test]
    fn equilibrium_is_a_fixed_point() {
        let feq = equilibrium(0.97, -0.04, 0.06);
        for model in 0..3 {
            let mut f = feq;
            match model {
                0 => Bgk::<f64>::new(0.6).collide(&mut f, None),
                1 => Trt::<f64>::new(0.6, 0.25).collide(&mut f, None),
                _ => Mrt::<f64>::new(0.6, MrtRates::default()).collide(&mut f, None),
            }
            for i in 0..9 {
                assert!((f[i] - feq[i]).abs() < 2e-16, "model {model} dir {i}");
            }
        }
    }

    #[test]
    fn trt_and_mrt_reduce_to_bgk_with_equal_rates() {
        let tau = 0.7;
        let om = 1.0 / tau;
        // Λ such that ω⁻ = ω⁺: Λ = (τ − ½)².
        let magic = (tau - 0.5) * (tau - 0.5);
        assert!((trt_omega_minus(om, magic) - om).abs() < 1e-14);
        let rates = MrtRates { s_e: om, s_eps: om, s_q: om };
        for forced in [false, true] {
            let (mut a, mut b, mut c) = (sample(), sample(), sample());
            if forced {
                Bgk::<f64>::new(tau).collide(&mut a, Some((3e-4, -1e-4)));
                Trt::<f64>::new(tau, magic).collide(&mut b, Some((3e-4, -1e-4)));
                Mrt::<f64>::new(tau, rates).collide(&mut c, Some((3e-4, -1e-4)));
            } else {
                Bgk::<f64>::new(tau).collide(&mut a, None);
                Trt::<f64>::new(tau, magic).collide(&mut b, None);
                Mrt::<f64>::new(tau, rates).collide(&mut c, None);
            }
            for i in 0..9 {
                assert!((a[i] - b[i]).abs() < 1e-15, "trt dir {i}");
                assert!((a[i] - c[i]).abs() < 1e-15, "mrt dir {i}: {} vs {}", a[i], c[i]);
            }
        }
    }

    /// The textbook updates, written from the equilibrium and Guo's source directly (Krüger et
    /// al. 2017, eqs. 3.54, 6.25; Guo et al. 2002, eq. 19; Ginzburg et al. 2008 for TRT's
    /// split), against which the operators' factored forms are checked.
    fn textbook(f: [f64; 9], force: (f64, f64), omega_p: f64, omega_m: f64) -> [f64; 9] {
        let (rho, jx, jy) = moments(&f);
        let (ux, uy) = ((jx + 0.5 * force.0) / rho, (jy + 0.5 * force.1) / rho);
        let feq = equilibrium(rho, ux, uy);
        let src = guo_source(ux, uy, force.0, force.1);
        std::array::from_fn(|i| {
            let o = crate::lbm::lattice::OPPOSITE[i];
            let (fp, fm) = (0.5 * (f[i] + f[o]), 0.5 * (f[i] - f[o]));
            let (ep, em) = (0.5 * (feq[i] + feq[o]), 0.5 * (feq[i] - feq[o]));
            let (sp, sm) = (0.5 * (src[i] + src[o]), 0.5 * (src[i] - src[o]));
            f[i] - omega_p * (fp - ep) - omega_m * (fm - em)
                + (1.0 - 0.5 * omega_p) * sp
                + (1.0 - 0.5 * omega_m) * sm
        })
    }

    #[test]
    fn bgk_and_trt_match_the_textbook_update() {
        let tau = 0.63;
        let magic = 3.0 / 16.0;
        let (op, om) = (1.0 / tau, trt_omega_minus(1.0 / tau, magic));
        for (k, force) in [(0.0, 0.0), (3e-4, -1e-4), (-2e-5, 7e-5)].into_iter().enumerate() {
            let mut cell = sample();
            cell[k + 2] += 0.004;
            let forced = (force != (0.0, 0.0)).then_some(force);
            let (mut a, mut b) = (cell, cell);
            Bgk::<f64>::new(tau).collide(&mut a, forced);
            Trt::<f64>::new(tau, magic).collide(&mut b, forced);
            let (want_a, want_b) = (textbook(cell, force, op, op), textbook(cell, force, op, om));
            for i in 0..9 {
                assert!((a[i] - want_a[i]).abs() < 1e-16, "bgk dir {i}: {} vs {}", a[i], want_a[i]);
                assert!((b[i] - want_b[i]).abs() < 1e-16, "trt dir {i}: {} vs {}", b[i], want_b[i]);
            }
            // The shifted form (`f − w`, rest density 1) relaxes to the same populations.
            let shifted: [f64; 9] = std::array::from_fn(|i| cell[i] - W[i]);
            let (mut c, mut d) = (shifted, shifted);
            Bgk::<f64>::new(tau).stored(Representation::Shifted).collide(&mut c, forced);
            Trt::<f64>::new(tau, magic).stored(Representation::Shifted).collide(&mut d, forced);
            for i in 0..9 {
                assert!((c[i] + W[i] - want_a[i]).abs() < 1e-16, "shifted bgk dir {i}");
                assert!((d[i] + W[i] - want_b[i]).abs() < 1e-16, "shifted trt dir {i}");
            }
        }
    }

    #[test]
    fn trt_magic_table() {
        // Physics reference §4.2: τ⁺ = 0.6, Λ = 3/16 → τ⁻ = 2.375.
        let om = trt_omega_minus(1.0 / 0.6, 3.0 / 16.0);
        assert!((1.0 / om - 2.375).abs() < 1e-12);
    }
}
