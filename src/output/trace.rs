//! The particle trace of `slurry run --trace`: every reported frame's moving disks (and with
//! `--trace-fixed` the fixed ones) as CSV, `t,id,x,y,vx,vy,omega,fx,fy` in SI units (s, m,
//! m/s, rad/s, N/m).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use crate::coupling::{Control, Frame, Observer};

/// Which disks a trace holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Traced {
    /// The moving disks (the default).
    #[default]
    Moving,
    /// Every disk, fixed ones too (their hydrodynamic force is the drag a validation reads).
    All,
}

/// An [`Observer`] that writes the disks of every `every`-th frame (and the last) as CSV rows.
pub struct TraceWriter {
    w: BufWriter<File>,
    every: u64,
    total: u64,
    traced: Traced,
}

impl TraceWriter {
    /// Creates `path` with its header row, for a run of `total` steps reporting every `every`.
    pub fn create(path: &Path, every: u64, total: u64, traced: Traced) -> std::io::Result<Self> {
        let mut w = BufWriter::new(File::create(path)?);
        writeln!(w, "t,id,x,y,vx,vy,omega,fx,fy")?;
        Ok(TraceWriter { w, every: every.max(1), total, traced })
    }

    /// Flushes the rows written.
    pub fn finish(mut self) -> std::io::Result<()> {
        self.w.flush()
    }
}

impl Observer for TraceWriter {
    type Error = std::io::Error;

    fn observe(&mut self, frame: &Frame<'_>) -> Result<Control, std::io::Error> {
        let reported = frame.step.is_multiple_of(self.every) || frame.step == self.total;
        let (Some(pp), true) = (frame.particles, reported) else { return Ok(Control::Continue) };
        let p = pp.dem().particles();
        for i in (0..p.len()).filter(|&i| self.traced == Traced::All || !p.is_fixed(i)) {
            let s = pp.state(i);
            writeln!(
                self.w,
                "{:.9e},{},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e}",
                frame.sim_time,
                s.id,
                s.position.x,
                s.position.y,
                s.velocity.x,
                s.velocity.y,
                s.omega,
                s.hydro_force.x,
                s.hydro_force.y
            )?;
        }
        Ok(Control::Continue)
    }
}
