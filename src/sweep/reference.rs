//! What a sweep compares against, and the probe that measures it during a run.
//!
//! Each reference names its source. Analytic: plane Poiseuille flow (`u(y) = G y (H − y)/(2μ)`)
//! and Ergun's correlation for a packed bed (Ergun 1952, `Δp/L = 150 μ (1−n)² v/(n³ D²) +
//! 1.75 ρ (1−n) v²/(n³ D)`). Published: the settling disk of Wan & Turek (2006, IJNMF 51:531)
//! as re-plotted by Rezaee (physics references §1.3): terminal speed 5.45–5.50 cm/s (taken as
//! 5.475), floor reached at 0.79–0.80 s (taken as 0.795 s), read to about ±1 %. Otherwise the
//! sweep's own most expensive run.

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
    /// The first of Wan & Turek, Ergun and Poiseuille that fits the scene, else the finest.
    Auto,
    /// Plane Poiseuille flow (no particles, walls at bottom and top, periodic along x).
    Poiseuille,
    /// Ergun's correlation (fixed disks, periodic on all sides, body force along x).
    Ergun,
    /// Wan & Turek's settling disk (their 2 cm × 6 cm box).
    WanTurek,
    /// The sweep's most expensive completed run.
    Finest,
}

impl ReferenceChoice {
    /// Parses `auto`, `poiseuille`, `ergun`, `wan-turek` or `finest`.
    pub fn parse(s: &str) -> Result<Self, SweepError> {
        Ok(match s {
            "auto" => Self::Auto,
            "poiseuille" => Self::Poiseuille,
            "ergun" => Self::Ergun,
            "wan-turek" | "wan_turek" => Self::WanTurek,
            "finest" => Self::Finest,
            _ => {
                return Err(SweepError::Reference(format!(
                    "unknown reference `{s}` (auto, poiseuille, ergun, wan-turek, finest)"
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
            Reference::Ergun => {
                "Ergun (1952): dp/L = 150 mu (1-n)^2 v/(n^3 D^2) + 1.75 rho (1-n) v^2/(n^3 D) \
                 with n the fluid area fraction, D the mean disk diameter and dp/L = n G (the \
                 body force acts on the fluid only); error = |v_s / v_Ergun - 1|, v_s the \
                 volume-mean u_x at the end"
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
            ReferenceChoice::Auto => {
                Ok([Reference::WanTurek, Reference::Ergun, Reference::Poiseuille]
                    .into_iter()
                    .find(|&r| fits(r, v).is_ok())
                    .unwrap_or(Reference::Finest))
            }
            ReferenceChoice::Poiseuille => fit(Reference::Poiseuille),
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
        Reference::Ergun => {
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
        Reference::Ergun => {
            let (n, d) = bed_geometry(v);
            let f = &v.file.fluid;
            let want =
                ergun_velocity(n * f.body_force[0], f.density * f.viscosity, f.density, n, d);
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
    fn relative_differences_need_finite_values() {
        assert_eq!(relative(Some(1.1), Some(1.0)).map(|e| (e * 1e9).round()), Some(1e8));
        assert_eq!(relative(Some(f64::NAN), Some(1.0)), None);
        assert_eq!(relative(Some(1.0), Some(0.0)), None);
    }
}
