//! Warnings a run raises while it goes on (the validation's come before it): the Mach number
//! above the accuracy limit, a contact overlap past half the depth at which the run fails, and
//! IBM steps that stopped at the iteration limit. Each kind is counted, with the step it first
//! held; the recording logs them to `/log` (each kind once, unconverged IBM steps at most 21
//! times) and the summary lists them with the validation's warnings.

use serde::Serialize;

use crate::coupling::Frame;
use crate::lbm::MACH_ACCURACY_LIMIT;

/// One kind of run-time warning, as the summary reports it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunWarning {
    /// `mach`, `overlap` or `ibm_unconverged`.
    pub kind: &'static str,
    /// The scenario key that cures it (JSON pointer).
    pub pointer: &'static str,
    /// `lbm`, `dem` or `ibm`.
    pub subsystem: &'static str,
    /// The first occurrence, as logged.
    pub message: String,
    /// Reported frames on which it held (for `mach`, monitor checks; for `ibm_unconverged`,
    /// steps, when the run reports them all).
    pub count: u64,
    /// The step at which it first held.
    pub first_step: u64,
}

/// What a frame raised for `/log`: subsystem and message (all at level warning).
pub type Notice = (&'static str, String);

/// Unconverged IBM steps logged one by one before they are only counted.
const IBM_NOTICES: u32 = 20;

/// The run-time warnings seen so far.
#[derive(Clone, Debug, Default)]
pub struct RunWarnings {
    list: Vec<RunWarning>,
    ibm_noticed: u32,
}

/// [`RunWarnings`] as a checkpoint carries them (JSON).
#[derive(serde::Deserialize, Serialize)]
struct Saved {
    list: Vec<SavedWarning>,
    ibm_noticed: u32,
}

#[derive(serde::Deserialize, Serialize)]
struct SavedWarning {
    kind: String,
    message: String,
    count: u64,
    first_step: u64,
}

/// A kind of run-time warning: its name, the scenario key that cures it, its subsystem.
type Kind = (&'static str, &'static str, &'static str);

const MACH: Kind = ("mach", "/time", "lbm");
const OVERLAP: Kind = ("overlap", "/contact/stiffness", "dem");
const IBM_UNCONVERGED: Kind = ("ibm_unconverged", "/coupling/tolerance", "ibm");

/// Every kind.
const KINDS: [Kind; 3] = [MACH, OVERLAP, IBM_UNCONVERGED];

impl RunWarnings {
    /// The warnings seen, in the order they first held.
    pub fn list(&self) -> &[RunWarning] {
        &self.list
    }

    /// The warnings as JSON, for a checkpoint: a resumed run goes on counting them.
    pub fn save(&self) -> String {
        let saved = Saved {
            list: self
                .list
                .iter()
                .map(|w| SavedWarning {
                    kind: w.kind.into(),
                    message: w.message.clone(),
                    count: w.count,
                    first_step: w.first_step,
                })
                .collect(),
            ibm_noticed: self.ibm_noticed,
        };
        serde_json::to_string(&saved).unwrap_or_default()
    }

    /// The warnings [`RunWarnings::save`] wrote (`None`: not such a text; kinds this build
    /// does not know are left out).
    pub fn restore(text: &str) -> Option<Self> {
        let saved: Saved = serde_json::from_str(text).ok()?;
        let list = saved
            .list
            .into_iter()
            .filter_map(|w| {
                let &(kind, pointer, subsystem) = KINDS.iter().find(|k| k.0 == w.kind)?;
                let (message, count, first_step) = (w.message, w.count, w.first_step);
                Some(RunWarning { kind, pointer, subsystem, message, count, first_step })
            })
            .collect();
        Some(RunWarnings { list, ibm_noticed: saved.ibm_noticed })
    }

    /// Counts `kind` on this frame; a new kind gets `message()`. Returns whether it is new.
    fn hold(
        &mut self,
        (kind, pointer, subsystem): Kind,
        step: u64,
        message: impl FnOnce() -> String,
    ) -> Option<String> {
        if let Some(w) = self.list.iter_mut().find(|w| w.kind == kind) {
            w.count += 1;
            return None;
        }
        let message = message();
        self.list.push(RunWarning {
            kind,
            pointer,
            subsystem,
            message: message.clone(),
            count: 1,
            first_step: step,
        });
        Some(message)
    }

    /// Checks a frame; returns what it raises for `/log`.
    pub fn observe(&mut self, frame: &Frame<'_>) -> Vec<Notice> {
        let mut out = Vec::new();
        if let Some(s) = frame.stats
            && s.max_mach() > MACH_ACCURACY_LIMIT
            && let Some(m) = self.hold(MACH, frame.step, || {
                format!(
                    "step {}: Mach {:.3} exceeds the accuracy limit {MACH_ACCURACY_LIMIT} (compressibility error grows as Ma²); lower the time step or raise τ",
                    frame.step,
                    s.max_mach()
                )
            })
        {
            out.push(("lbm", m));
        }
        let Some(pp) = frame.particles else { return out };
        // Half the depth at which the run fails.
        let limit = pp.dem().params().max_overlap_fraction;
        let deepest = pp.dem().deepest_overlap();
        if deepest > 0.5 * limit
            && let Some(m) = self.hold(OVERLAP, frame.step, || {
                format!(
                    "by step {}: a contact overlap reached {:.1} % of the radius (the run fails at {:.0} %); stiffen the contact",
                    frame.step,
                    100.0 * deepest,
                    100.0 * limit
                )
            })
        {
            out.push(("dem", m));
        }
        if frame.step == 0 {
            return out;
        }
        let bad: Vec<(u32, u32, f64)> = pp
            .ibm_convergence()
            .iter()
            .enumerate()
            .filter(|(_, c)| !c.converged)
            .map(|(k, c)| (pp.dem().particles().id(k).0, c.iterations, c.residual))
            .collect();
        let unconverged = |(id, it, res): (u32, u32, f64)| {
            format!(
                "step {}: IBM iteration for particle {id} stopped at {it} iterations with marker slip {res:.3e} above the tolerance",
                frame.step
            )
        };
        let Some(&first) = bad.first() else { return out };
        let _ = self.hold(IBM_UNCONVERGED, frame.step, || unconverged(first));
        for b in bad {
            if self.ibm_noticed > IBM_NOTICES {
                break;
            }
            self.ibm_noticed += 1;
            out.push(("ibm", if self.ibm_noticed > IBM_NOTICES {
                format!(
                    "step {}: IBM iteration not converged again; further cases are counted in /solver/stats.ibm_unconverged",
                    frame.step
                )
            } else {
                unconverged(b)
            }));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saved_warnings_come_back_as_they_were() {
        let mut w = RunWarnings::default();
        for step in [10, 20, 30] {
            let _ = w.hold(MACH, step, || format!("step {step}"));
        }
        let _ = w.hold(OVERLAP, 25, || "deep".into());
        w.ibm_noticed = 3;
        let back = RunWarnings::restore(&w.save()).expect("restore");
        assert_eq!(back.list(), w.list());
        assert_eq!(back.ibm_noticed, 3);
        assert!(RunWarnings::restore("not json").is_none());
    }
}
