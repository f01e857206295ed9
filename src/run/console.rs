//! The command line's view of a run: progress on stderr (a bar redrawn in place on a terminal,
//! a line every two seconds otherwise), stopping cleanly on Ctrl-C, and the text of a
//! validated scenario's derived parameters.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use super::{Progress, Watch};
use crate::coupling::{Control, Frame};
use crate::scenario::Validated;

/// Progress on stderr, and a stop when `interrupted` is set.
pub struct Console {
    interrupted: Arc<AtomicBool>,
    quiet: bool,
    terminal: bool,
    last: Option<Instant>,
}

impl Console {
    /// Progress on stderr unless `quiet`, redrawn in place if stderr is a `terminal`; the run
    /// stops at the next frame once `interrupted` is set.
    pub fn new(interrupted: Arc<AtomicBool>, quiet: bool, terminal: bool) -> Self {
        Console { interrupted, quiet, terminal, last: None }
    }

    /// Ends the progress bar's line if a run of `total` steps stopped at `steps`.
    pub fn end(&self, steps: u64, total: u64) {
        if self.terminal && !self.quiet && steps != total {
            eprintln!();
        }
    }

    fn progress(&mut self, frame: &Frame<'_>, p: &Progress) {
        let now = Instant::now();
        let gap = if self.terminal { 0.2 } else { 2.0 };
        let due = self.last.is_none_or(|l| now.duration_since(l).as_secs_f64() >= gap);
        if !due && frame.step != p.total {
            return;
        }
        self.last = Some(now);
        let eta = p.eta_s.map(|s| format!("  ETA {s:.0} s")).unwrap_or_default();
        let text = format!(
            "step {}/{} ({:.1} %)  t = {:.4e} s  {:.0} MLUPS{eta}",
            frame.step,
            p.total,
            100.0 * p.fraction,
            frame.sim_time,
            p.mlups,
        );
        if self.terminal {
            let filled = (p.fraction * 30.0).round() as usize;
            eprint!("\r[{}{}] {text}\x1b[K", "#".repeat(filled), "-".repeat(30 - filled.min(30)));
            if frame.step == p.total {
                eprintln!();
            }
        } else {
            eprintln!("{text}");
        }
    }
}

impl Watch for Console {
    fn frame(&mut self, frame: &Frame<'_>, progress: &Progress) -> Control {
        if !self.quiet {
            self.progress(frame, progress);
        }
        if self.interrupted.load(Ordering::SeqCst) { Control::Stop } else { Control::Continue }
    }
}

/// The derived parameters of `v` as `slurry validate` prints them, `name` its path, the
/// warnings last.
pub fn describe(name: &str, v: &Validated) -> String {
    let d = &v.derived;
    let mut lines = vec![
        format!("valid: {name}"),
        format!("  lattice      {} × {} cells, h = {:e} m", d.nx, d.ny, d.h),
        format!("  time         Δt = {:e} s, τ = {}, {} steps", d.dt, d.tau, d.steps),
        format!("  viscosity    ν = {:e} (lattice)", d.nu_lattice),
        format!(
            "  peak speed   {:.4e} m/s ({}): Ma = {:.4}, cell Re = {:.3}, Re = {:.1}",
            d.peak_velocity,
            if d.peak_velocity_given { "given" } else { "estimated" },
            d.mach_max,
            d.cell_reynolds,
            d.domain_reynolds
        ),
        format!("  collision    {}, {} storage", d.collision, d.precision),
        format!("  memory       {:.1} MiB of lattice", d.lattice_bytes as f64 / 1048576.0),
    ];
    lines.extend(v.warnings.iter().map(|w| w.to_string()));
    lines.join("\n")
}
