//! What a sweep compares against, and the probe that measures it during a run.
//!
//! Each reference names its source. Analytic: plane Poiseuille flow (`u(y) = G y (H − y)/(2μ)`).
//! Exact: Stokes flow through a square array of cylinders (Sangani & Acrivos 1982, Int. J.
//! Multiphase Flow 8:193, Table 1; physics references §5.2), interpolated in the solid fraction.
//! A correlation: Ergun's for a packed bed (Ergun 1952, `Δp/L = 150 μ (1−n)² v/(n³ D²) +
//! 1.75 ρ (1−n) v²/(n³ D)`), a fit for random 3D sphere packs kept as the seed paper's
//! comparison. Published: the settling disk of Wan & Turek (2006, IJNMF 51:531) as re-plotted by
//! Rezaee (physics references §1.3): terminal speed 5.45–5.50 cm/s (taken as 5.475), floor
//! reached at 0.79–0.80 s (taken as 0.795 s), read to about ±1 %. Otherwise the sweep's own most
//! expensive run.
//!
//! A body force `G` on the fluid of a periodic bed stands for a mean pressure gradient of the
//! same size, `−∂p/∂x = G`: in the pores the body-force-driven flow solves `ρ (u·∇)u = −∇p' +
//! μ∇²u + G` with a periodic `p'`, which is the pressure-driven problem `ρ (u·∇)u = −∇p + μ∇²u`
//! with `p = p' − G x`. (The drag on the solids differs between the two by the gradient acting
//! on the solid area; the velocity field, which permeability and Ergun relate to the gradient,
//! does not.)

use std::f64::consts::PI;

use crate::coupling::{Control, Frame, Observer};
use crate::lbm::Boundary;
use crate::scenario::Validated;

use super::{QuantityReport, SweepError};

/// Wan & Turek's terminal settling speed [m/s] (physics references §1.3: 5.45–5.50 cm/s).
pub const WAN_TUREK_TERMINAL_SPEED: f64 = 0.05475;
/// Wan & Turek's time for the disk to reach the floor [s] (§1.3: 0.79–0.80 s).
pub const WAN_TUREK_LANDING_TIME: f64 = 0.795;
/// The disk has landed when the gap below it is this fraction of its diameter (the final
/// centre height of §1.3, 0.14–0.15 cm for D = 0.25 cm, is a gap of about 0.1 D).
pub const LANDING_GAP: f64 = 0.1;

/// What the user asks to compare against (`--reference`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReferenceChoice {
    /// The first of Wan & Turek, Sangani & Acrivos, Ergun and Poiseuille that fits the scene,
    /// else the finest.
    Auto,
    /// Plane Poiseuille flow (no particles, walls at bottom and top, periodic along x).
    Poiseuille,
    /// Sangani & Acrivos' square array (equal fixed disks on a square lattice filling a
    /// periodic box, body force along x).
    SanganiAcrivos,
    /// Ergun's correlation (fixed disks, periodic on all sides, body force along x).
    Ergun,
    /// Wan & Turek's settling disk (their 2 cm × 6 cm box).
    WanTurek,
    /// The sweep's most expensive completed run.
    Finest,
}

impl ReferenceChoice {
    /// Parses `auto`, `poiseuille`, `sangani-acrivos`, `ergun`, `wan-turek` or `finest`.
    pub fn parse(s: &str) -> Result<Self, SweepError> {
        Ok(match s {
            "auto" => Self::Auto,
            "poiseuille" => Self::Poiseuille,
            "sangani-acrivos" | "sangani_acrivos" => Self::SanganiAcrivos,
            "ergun" => Self::Ergun,
            "wan-turek" | "wan_turek" => Self::WanTurek,
            "finest" => Self::Finest,
            _ => {
                return Err(SweepError::Reference(format!(
                    "unknown reference `{s}` (auto, poiseuille, sangani-acrivos, ergun, wan-turek, \
                     finest)"
                )));
            }
        })
    }
}

/// The reference a sweep uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reference {
    /// Analytic plane Poiseuille profile; error = relative L2 difference of the x-averaged
    /// profile.
    Poiseuille,
    /// The square array's exact superficial velocity in Stokes flow; error = relative
    /// difference.
    SanganiAcrivos,
    /// Ergun's superficial velocity; error = relative difference.
    Ergun,
    /// Wan & Turek; error = the larger relative difference of terminal speed and landing time.
    WanTurek,
    /// The most expensive completed run; error = largest relative difference of its quantities.
    Finest,
}

impl Reference {
    /// Name as written in reports.
    pub fn name(self) -> &'static str {
        match self {
            Reference::Poiseuille => "poiseuille",
            Reference::SanganiAcrivos => "sangani-acrivos",
            Reference::Ergun => "ergun",
            Reference::WanTurek => "wan-turek",
            Reference::Finest => "finest",
        }
    }

    /// What the error means and where the reference comes from.
    pub fn description(self) -> &'static str {
        match self {
            Reference::Poiseuille => {
                "analytic plane Poiseuille flow u(y) = G y (H - y) / (2 mu) with the half-way \
                 walls at the lattice edges; error = relative L2 difference of the x-averaged \
                 u_x profile at the end of the run"
            }
            Reference::SanganiAcrivos => {
                "Sangani & Acrivos (1982, Int. J. Multiphase Flow 8:193, Table 1): Stokes flow \
                 through a square array of cylinders, permeability K = mu v_s / G at the \
                 array's solid fraction phi (log of the drag over Gebart's close-packing form \
                 interpolated by cubics between the tabulated 0.05-0.75, within 0.2 % of the \
                 dilute expansion at 0.15; Hasimoto's dilute expansion below 0.05), the body \
                 force G standing for a mean pressure gradient of the same size; error = \
                 |v_s / (K G / mu) - 1|, v_s the volume-mean u_x at the end; a Stokes-flow \
                 reference, so the Reynolds number rho v_s D / mu is reported beside it"
            }
            Reference::Ergun => {
                "Ergun (1952): dp/L = 150 mu (1-n)^2 v/(n^3 D^2) + 1.75 rho (1-n) v^2/(n^3 D) \
                 with n the fluid area fraction, D the mean disk diameter and dp/L = G (a body \
                 force on the fluid of a periodic bed is a mean pressure gradient of the same \
                 size); a fit for random 3D sphere packs, not an exact reference for 2D arrays; \
                 error = |v_s / v_Ergun - 1|, v_s the volume-mean u_x at the end"
            }
            Reference::WanTurek => {
                "Wan & Turek (2006), as re-plotted by Rezaee (physics references section 1.3): \
                 terminal speed 5.475 cm/s (5.45-5.50), floor reached at 0.795 s (0.79-0.80; \
                 landed = gap below 0.1 D), both read to about 1 %; error = the larger relative \
                 difference"
            }
            Reference::Finest => {
                "the sweep's completed run with the most cell updates (ties: f64 storage, then \
                 the longest wall time); error = the largest relative difference of the \
                 quantities measured"
            }
        }
    }

    /// Resolves a choice against the base scenario; an explicit choice that does not fit the
    /// scene is refused with the reason.
    pub fn resolve(choice: ReferenceChoice, v: &Validated) -> Result<Reference, SweepError> {
        let fit = |r: Reference| fits(r, v).map(|()| r);
        match choice {
            ReferenceChoice::Auto => Ok([
                Reference::WanTurek,
                Reference::SanganiAcrivos,
                Reference::Ergun,
                Reference::Poiseuille,
            ]
            .into_iter()
            .find(|&r| fits(r, v).is_ok())
            .unwrap_or(Reference::Finest)),
            ReferenceChoice::Poiseuille => fit(Reference::Poiseuille),
            ReferenceChoice::SanganiAcrivos => fit(Reference::SanganiAcrivos),
            ReferenceChoice::Ergun => fit(Reference::Ergun),
            ReferenceChoice::WanTurek => fit(Reference::WanTurek),
            ReferenceChoice::Finest => Ok(Reference::Finest),
        }
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 0.01 * b.abs()
}

/// Whether `r` applies to the scene, or why not.
pub fn fits(r: Reference, v: &Validated) -> Result<(), SweepError> {
    let b = &v.fluid.boundaries;
    let wall = |s: &Boundary| matches!(s, Boundary::Wall { velocity } if *velocity == [0.0, 0.0]);
    let f = &v.file;
    let g = f.fluid.body_force;
    let why = |m: &str| Err(SweepError::Reference(format!("{} does not fit: {m}", r.name())));
    match r {
        Reference::Finest => Ok(()),
        Reference::Poiseuille => {
            if v.particles.is_some() {
                return why("the scene has particles");
            }
            if !(b.left.is_periodic() && wall(&b.bottom) && wall(&b.top)) {
                return why("needs periodic left/right sides and resting walls at bottom and top");
            }
            if g[0] == 0.0 || g[1] != 0.0 {
                return why("needs a body force along x only");
            }
            Ok(())
        }
        Reference::Ergun | Reference::SanganiAcrivos => {
            let Some(p) = &v.particles else { return why("the scene has no particles") };
            if p.disks.iter().any(|d| !d.fixed) {
                return why("every disk must be fixed");
            }
            if !(b.left.is_periodic() && b.bottom.is_periodic()) {
                return why("needs periodic sides all round");
            }
            if g[0] <= 0.0 || g[1] != 0.0 {
                return why("needs a positive body force along x only");
            }
            if r == Reference::SanganiAcrivos {
                let a = match square_array(v) {
                    Ok(a) => a,
                    Err(m) => return why(&m),
                };
                if square_array_permeability(a.solid_fraction).is_none() {
                    return why(&format!(
                        "the solid fraction {:.4} is outside the table (up to {})",
                        a.solid_fraction, SQUARE_ARRAY_MAX_FRACTION
                    ));
                }
            }
            Ok(())
        }
        Reference::WanTurek => {
            let Some(p) = &v.particles else { return why("the scene has no particles") };
            let [d] = p.disks.as_slice() else { return why("needs exactly one disk") };
            let closed = [&b.left, &b.right, &b.bottom, &b.top].into_iter().all(wall);
            let at_rest = d.velocity.norm() == 0.0 && d.omega == 0.0;
            let ok = closed
                && !d.fixed
                && at_rest
                && close(d.position.x, 0.01)
                && close(d.position.y, 0.04)
                && g == [0.0, 0.0]
                && close(f.domain.width, 0.02)
                && close(f.domain.height, 0.06)
                && close(d.radius, 0.00125)
                && close(d.density, 1250.0)
                && close(f.fluid.density, 1000.0)
                && close(f.fluid.viscosity, 1e-5)
                && close(p.gravity.y, -9.81)
                && p.gravity.x == 0.0;
            if ok {
                Ok(())
            } else {
                why("not Wan & Turek's box, disk (at rest at (1, 4) cm) and fluid")
            }
        }
    }
}

/// Sangani & Acrivos (1982), Table 1 (physics references §5.2): solid area fraction `φ` and
/// the drag per unit length on one cylinder of a square array in Stokes flow, `F/(μU)`, with
/// `U` the superficial velocity.
const SANGANI_ACRIVOS: [(f64, f64); 9] = [
    (0.05, 15.56),
    (0.10, 24.83),
    (0.20, 51.53),
    (0.30, 102.90),
    (0.40, 217.89),
    (0.50, 532.55),
    (0.60, 1763.0),
    (0.70, 13520.0),
    (0.75, 126300.0),
];

/// The densest square array the reference covers (the table's last row; touching disks are
/// at π/4 ≈ 0.785).
pub const SQUARE_ARRAY_MAX_FRACTION: f64 = 0.75;

/// Gebart's (1992, J. Compos. Mater. 26:1100) near-touching drag `F/(μU)` of a square array at
/// solid fraction `phi`: `K/a² = 16/(9π√2) (√(φ_max/φ) − 1)^{5/2}`, `φ_max = π/4`. It carries
/// the table's steep rise, so the interpolation works on the smooth ratio to it.
fn gebart_drag(phi: f64) -> f64 {
    let k = 16.0 / (9.0 * PI * 2f64.sqrt()) * ((PI / 4.0 / phi).sqrt() - 1.0).powf(2.5);
    PI / (phi * k)
}

/// Hasimoto's (1959, JFM 5:317) dilute expansion as extended by Sangani & Acrivos, `F/(μU) =
/// 4π / (−½ ln φ − 0.738 + φ − 0.887 φ² + 2.038 φ³)`: within 0.07 % of the table up to 0.1.
fn dilute_drag(phi: f64) -> f64 {
    4.0 * PI / (-0.5 * phi.ln() - 0.738 + phi - 0.887 * phi * phi + 2.038 * phi.powi(3))
}

/// The dimensionless drag `F/(μU)` of a square array at solid fraction `phi` (Sangani &
/// Acrivos 1982): the dilute expansion below the table's first row, then the four-point cubic
/// through the nearest rows of `ln(F / F_Gebart)`; `None` outside `(0, 0.75]`.
pub fn square_array_drag(phi: f64) -> Option<f64> {
    let t = &SANGANI_ACRIVOS;
    if !(phi > 0.0 && phi <= SQUARE_ARRAY_MAX_FRACTION) {
        return None;
    }
    if phi < t[0].0 {
        return Some(dilute_drag(phi));
    }
    let k = t.iter().rposition(|&(p, _)| p <= phi).unwrap_or(0).min(t.len() - 2);
    let first = k.saturating_sub(1).min(t.len() - 4);
    let nodes = &t[first..first + 4];
    let y = |(p, f): (f64, f64)| (f / gebart_drag(p)).ln();
    let mut log_ratio = 0.0;
    for (i, &ni) in nodes.iter().enumerate() {
        let w: f64 = nodes
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != i)
            .map(|(_, nj)| (phi - nj.0) / (ni.0 - nj.0))
            .product();
        log_ratio += w * y(ni);
    }
    Some(log_ratio.exp() * gebart_drag(phi))
}

/// The permeability of a square array over the squared disk radius, `K/a² = π/(φ F/(μU))`
/// (Sangani & Acrivos 1982, with `K = μ U L²/F`); `None` outside `(0, 0.75]`.
pub fn square_array_permeability(phi: f64) -> Option<f64> {
    square_array_drag(phi).map(|f| PI / (phi * f))
}

/// Equal disks on a square lattice that fills the periodic box, one to a lattice site.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SquareArray {
    /// Disk radius [m].
    pub radius: f64,
    /// Lattice pitch [m].
    pub pitch: f64,
    /// Solid area fraction `π a²/L²`.
    pub solid_fraction: f64,
}

/// The scene's disks as a square array, or why they are not one (different radii, a box that
/// is not a whole number of square cells, disks off the lattice or two on one site).
pub fn square_array(v: &Validated) -> Result<SquareArray, String> {
    let disks = v.particles.as_ref().map_or(&[][..], |p| p.disks.as_slice());
    let Some(first) = disks.first() else { return Err("the scene has no disks".into()) };
    let (w, h) = (v.file.domain.width, v.file.domain.height);
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(f64::MIN_POSITIVE);
    if disks.iter().any(|d| !same(d.radius, first.radius)) {
        return Err("the disks' radii differ".into());
    }
    let n = disks.len();
    let mx = ((n as f64 * w / h).sqrt().round() as usize).max(1);
    let my = n / mx;
    let pitch = w / mx as f64;
    if mx * my != n || !same(h / my as f64, pitch) {
        return Err(format!("{n} disks do not fill the {w} m x {h} m box as square cells"));
    }
    let mut taken = vec![false; n];
    for d in disks {
        let site = |x: f64, x0: f64, m: usize| {
            let s = (x - x0) / pitch;
            let r = s.round();
            ((s - r).abs() <= 1e-6).then(|| r.rem_euclid(m as f64) as usize)
        };
        let (Some(i), Some(j)) =
            (site(d.position.x, first.position.x, mx), site(d.position.y, first.position.y, my))
        else {
            return Err(format!(
                "a disk at ({}, {}) is off the {pitch} m lattice",
                d.position.x, d.position.y
            ));
        };
        if std::mem::replace(&mut taken[j * mx + i], true) {
            return Err("two disks share a lattice site".into());
        }
    }
    let solid_fraction = PI * first.radius * first.radius / (pitch * pitch);
    Ok(SquareArray { radius: first.radius, pitch, solid_fraction })
}

/// Ergun's superficial velocity [m/s] for pressure gradient `dp_dl` [Pa/m], viscosity `mu`
/// [Pa·s], density `rho` [kg/m³], porosity `n` and grain diameter `d` [m] (the positive root of
/// Ergun's quadratic).
pub fn ergun_velocity(dp_dl: f64, mu: f64, rho: f64, n: f64, d: f64) -> f64 {
    let a = 150.0 * mu * (1.0 - n).powi(2) / (n.powi(3) * d * d);
    let b = 1.75 * rho * (1.0 - n) / (n.powi(3) * d);
    // The root written without cancellation: 2c / (a + √(a² + 4bc)).
    2.0 * dp_dl / (a + (a * a + 4.0 * b * dp_dl).sqrt())
}

/// Porosity (fluid area fraction) and mean diameter [m] of the scene's disks.
pub fn bed_geometry(v: &Validated) -> (f64, f64) {
    let disks = v.particles.as_ref().map_or(&[][..], |p| p.disks.as_slice());
    let area: f64 = disks.iter().map(|d| PI * d.radius * d.radius).sum();
    let n = 1.0 - area / (v.file.domain.width * v.file.domain.height);
    let d = 2.0 * disks.iter().map(|d| d.radius).sum::<f64>() / disks.len().max(1) as f64;
    (n, d)
}

/// Relative difference `|a/b − 1|`, `None` unless both are finite and `b ≠ 0`.
pub fn relative(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(a), Some(b)) if a.is_finite() && b.is_finite() && b != 0.0 => {
            Some((a / b - 1.0).abs())
        }
        _ => None,
    }
}

/// Watches a run for the quantities its reference needs: the first moving disk's peak
/// downward speed and landing time, its final state, and the fluid's x-averaged u_x profile
/// at the last step.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Probe {
    total: u64,
    profile_wanted: bool,
    peak_down: f64,
    peak_speed: f64,
    landed: Option<f64>,
    final_velocity: Option<[f64; 2]>,
    profile: Option<Vec<f64>>,
}

impl Probe {
    /// A probe for a run of `total` steps; `profile` asks for the final u_x profile.
    pub fn new(total: u64, profile: bool) -> Self {
        Probe {
            total,
            profile_wanted: profile,
            peak_down: 0.0,
            peak_speed: 0.0,
            landed: None,
            final_velocity: None,
            profile: None,
        }
    }
}

/// A sweep's run is watched by its probe alone.
impl crate::run::Watch for Probe {
    fn frame(&mut self, frame: &Frame<'_>, _progress: &crate::run::Progress) -> Control {
        let Ok(c) = self.observe(frame);
        c
    }
}

impl Observer for Probe {
    type Error = std::convert::Infallible;

    fn observe(&mut self, frame: &Frame<'_>) -> Result<Control, Self::Error> {
        if let Some(pp) = frame.particles {
            let p = pp.dem().particles();
            if let Some(i) = (0..p.len()).find(|&i| !p.is_fixed(i)) {
                let s = pp.state(i);
                self.peak_down = self.peak_down.max(-s.velocity.y);
                self.peak_speed = self.peak_speed.max(s.velocity.norm());
                let r = p.radius(i);
                if self.landed.is_none() && s.position.y - r <= LANDING_GAP * 2.0 * r {
                    self.landed = Some(frame.sim_time);
                }
                self.final_velocity = Some([s.velocity.x, s.velocity.y]);
            }
        }
        if self.profile_wanted && frame.step == self.total {
            let (nx, ny) = (frame.fluid.params().nx, frame.fluid.params().ny);
            let u = frame.fluid.velocity_field();
            self.profile = Some(
                (0..ny)
                    .map(|y| {
                        let row = &u[y * nx..(y + 1) * nx];
                        row.iter().map(|c| c[0]).sum::<f64>() / nx as f64
                    })
                    .collect(),
            );
        }
        Ok(Control::Continue)
    }
}

/// The quantities of a finished run against its reference, and the run's error (`None` for
/// [`Reference::Finest`], filled in once the sweep is complete, and for runs that did not
/// produce the quantities).
pub fn assess(
    r: Reference,
    v: &Validated,
    probe: &Probe,
    mean_velocity: [f64; 2],
    max_speed: f64,
) -> (Vec<QuantityReport>, Option<f64>) {
    let q = |name: &str, unit: &str, value: Option<f64>, expected| QuantityReport {
        name: name.into(),
        unit: unit.into(),
        value: value.filter(|v| v.is_finite()),
        expected,
    };
    match r {
        Reference::Poiseuille => {
            let d = &v.derived;
            let (a, nu) = (d.body_force_lattice[0], d.nu_lattice);
            let hgt = d.ny as f64;
            let exact = |y: usize| {
                let s = y as f64 + 0.5;
                a / (2.0 * nu) * s * (hgt - s)
            };
            let err = probe.profile.as_ref().map(|p| {
                let (mut num, mut den) = (0.0, 0.0);
                for (y, u) in p.iter().enumerate() {
                    num += (u - exact(y)).powi(2);
                    den += exact(y).powi(2);
                }
                (num / den).sqrt()
            });
            let g = v.file.fluid.body_force[0];
            let mu = v.file.fluid.density * v.file.fluid.viscosity;
            let umax = g * v.file.domain.height.powi(2) / (8.0 * mu);
            let measured = probe.profile.as_ref().map(|p| {
                let peak = p.iter().fold(0.0f64, |m, &u| if u.abs() > m.abs() { u } else { m });
                v.units.velocity_to_si(peak)
            });
            (
                vec![
                    q("peak_velocity", "m/s", measured, Some(umax)),
                    q("profile_l2_error", "1", err, None),
                ],
                err,
            )
        }
        Reference::SanganiAcrivos => {
            let f = &v.file.fluid;
            let (g, mu) = (f.body_force[0], f.density * f.viscosity);
            let array = square_array(v).ok();
            let k = array.and_then(|a| {
                square_array_permeability(a.solid_fraction).map(|k| k * a.radius * a.radius)
            });
            let want = k.map(|k| k * g / mu);
            let vs = mean_velocity[0];
            let got = Some(vs);
            let re = array.map(|a| f.density * vs * 2.0 * a.radius / mu);
            (
                vec![
                    q("superficial_velocity", "m/s", got, want),
                    q("permeability", "m^2", Some(mu * vs / g), k),
                    q("reynolds", "1", re, None),
                ],
                relative(got, want),
            )
        }
        Reference::Ergun => {
            let (n, d) = bed_geometry(v);
            let f = &v.file.fluid;
            let want = ergun_velocity(f.body_force[0], f.density * f.viscosity, f.density, n, d);
            let got = Some(mean_velocity[0]);
            (vec![q("superficial_velocity", "m/s", got, Some(want))], relative(got, Some(want)))
        }
        Reference::WanTurek => {
            let speed = (probe.peak_down > 0.0).then_some(probe.peak_down);
            let e1 = relative(speed, Some(WAN_TUREK_TERMINAL_SPEED));
            let e2 = relative(probe.landed, Some(WAN_TUREK_LANDING_TIME));
            let err = match (e1, e2) {
                (Some(a), Some(b)) => Some(a.max(b)),
                _ => None,
            };
            (
                vec![
                    q("terminal_speed", "m/s", speed, Some(WAN_TUREK_TERMINAL_SPEED)),
                    q("landing_time", "s", probe.landed, Some(WAN_TUREK_LANDING_TIME)),
                ],
                err,
            )
        }
        Reference::Finest => {
            let qs = if probe.final_velocity.is_some() {
                vec![
                    q("peak_speed", "m/s", Some(probe.peak_speed), None),
                    q("final_vx", "m/s", probe.final_velocity.map(|u| u[0]), None),
                    q("final_vy", "m/s", probe.final_velocity.map(|u| u[1]), None),
                ]
            } else {
                vec![
                    q("mean_vx", "m/s", Some(mean_velocity[0]), None),
                    q("mean_vy", "m/s", Some(mean_velocity[1]), None),
                    q("max_speed", "m/s", Some(max_speed), None),
                ]
            };
            (qs, None)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ergun_velocity_solves_ergun_equation() {
        let (mu, rho, n, d) = (1e-3, 1000.0, 0.4325, 0.0017);
        for dp in [1.0, 43.25, 1e4, 1e7] {
            let v = ergun_velocity(dp, mu, rho, n, d);
            let back = 150.0 * mu * (1.0 - n).powi(2) * v / (n.powi(3) * d * d)
                + 1.75 * rho * (1.0 - n) * v * v / (n.powi(3) * d);
            assert!((back / dp - 1.0).abs() < 1e-12, "{dp}: {back}");
        }
    }

    #[test]
    fn square_array_drag_is_the_table_between_its_limits() {
        // Through every row of Sangani & Acrivos' table.
        for (phi, f) in SANGANI_ACRIVOS {
            let got = square_array_drag(phi).expect("in range");
            assert!((got / f - 1.0).abs() < 1e-12, "{phi}: {got} vs {f}");
        }
        // The dilute expansion, valid to about 0.2 (physics references §5.2: 1.5 % at 0.2).
        for phi in [0.06, 0.08, 0.12, 0.15] {
            let (got, dilute) = (square_array_drag(phi).expect("in range"), dilute_drag(phi));
            assert!((got / dilute - 1.0).abs() < 3e-3, "{phi}: {got} vs {dilute}");
        }
        // Continuous at the first row, where the expansion takes over (0.04 % apart there).
        let (below, at) = (square_array_drag(0.0499999).expect("dilute"), SANGANI_ACRIVOS[0].1);
        assert!((below / at - 1.0).abs() < 1e-3);
        // Gebart's form near touching (3 % at 0.7, 0.3 % at 0.75), and monotone throughout.
        let g = square_array_drag(0.73).expect("in range") / gebart_drag(0.73);
        assert!(g > 1.0 && g < 1.03, "{g}");
        let mut last = 0.0;
        for i in 1..=750 {
            let f = square_array_drag(i as f64 * 1e-3).expect("in range");
            assert!(f > last, "not increasing at {i}e-3");
            last = f;
        }
        assert_eq!(square_array_drag(0.76), None);
        assert_eq!(square_array_drag(0.0), None);
        // K/a² as tabulated: 1.265 at 0.1, 1.180e-2 at 0.5; the seed's bed (0.5675) 4.88e-3.
        let k = |phi| square_array_permeability(phi).expect("in range");
        assert!((k(0.1) / 1.265 - 1.0).abs() < 1e-3);
        assert!((k(0.5) / 1.180e-2 - 1.0).abs() < 1e-3);
        assert!((k(0.5675) / 4.876e-3 - 1.0).abs() < 1e-3, "{}", k(0.5675));
    }

    #[test]
    fn relative_differences_need_finite_values() {
        assert_eq!(relative(Some(1.1), Some(1.0)).map(|e| (e * 1e9).round()), Some(1e8));
        assert_eq!(relative(Some(f64::NAN), Some(1.0)), None);
        assert_eq!(relative(Some(1.0), Some(0.0)), None);
    }
}
