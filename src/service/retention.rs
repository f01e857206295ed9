//! Retention: the files of ended jobs are removed, oldest end first, once they are older than
//! `--retain` or while the job files take more than `--max-disk`. Their rows stay, marked
//! `expired` with the time, so a job's status, summary and warnings are still answered; a
//! queued or running job's files are never touched.

use std::path::Path;
use std::time::{Duration, SystemTime};

use crate::output::recorder::rfc3339;
use crate::service::ServiceError;
use crate::service::jobs::Jobs;

/// What is kept (`slurry serve --retain`, `--max-disk-mib`); both off by default.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Retention {
    /// Files of jobs that ended longer ago than this are removed.
    pub max_age: Option<Duration>,
    /// Beyond this many bytes of job files, the oldest ended jobs' files are removed.
    pub max_disk_bytes: Option<u64>,
}

impl Retention {
    /// Whether anything is ever removed.
    pub fn is_on(&self) -> bool {
        self.max_age.is_some() || self.max_disk_bytes.is_some()
    }
}

/// Parses a duration as `--retain` takes it: a number and a unit, `s`, `m`, `h` or `d`
/// (`30d`, `12h`).
pub fn parse_duration(s: &str) -> Result<Duration, String> {
    let s = s.trim();
    let (num, unit) = s.split_at(s.find(|c: char| !c.is_ascii_digit()).unwrap_or(s.len()));
    let n: u64 = num.parse().map_err(|_| format!("{s:?}: a whole number and s, m, h or d"))?;
    let k = match unit {
        "s" => 1,
        "m" => 60,
        "h" => 3600,
        "d" => 86_400,
        _ => return Err(format!("{s:?}: the unit is s, m, h or d")),
    };
    Ok(Duration::from_secs(n.saturating_mul(k)))
}

/// Bytes under `dir`, recursively (0 if it does not exist).
pub fn disk_usage(dir: &Path) -> u64 {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    entries
        .flatten()
        .map(|e| match e.file_type() {
            Ok(t) if t.is_dir() => disk_usage(&e.path()),
            Ok(_) => e.metadata().map_or(0, |m| m.len()),
            Err(_) => 0,
        })
        .sum()
}

/// Removes what `r` says must go at `now`; returns the ids whose files were removed.
pub fn apply(jobs: &Jobs, r: &Retention, now: SystemTime) -> Result<Vec<String>, ServiceError> {
    if !r.is_on() {
        return Ok(Vec::new());
    }
    let ended = jobs.db().ended_unexpired()?;
    let cutoff = r.max_age.and_then(|a| now.checked_sub(a)).map(rfc3339);
    let mut used = match r.max_disk_bytes {
        Some(_) => Some(jobs.files_bytes()?),
        None => None,
    };
    let stamp = rfc3339(now);
    let mut removed = Vec::new();
    for (id, finished) in ended {
        let too_old = cutoff.as_deref().is_some_and(|c| finished.as_str() < c);
        let too_big = matches!((used, r.max_disk_bytes), (Some(u), Some(m)) if u > m);
        if !too_old && !too_big {
            // Oldest first: once one is kept for both reasons, every later one is too.
            break;
        }
        // Marked first: a crash between the two leaves a row that says expired and files that
        // the next pass does not see again, never a served row whose files are half gone.
        if !jobs.db().expire(&id, &stamp)? {
            continue;
        }
        let size = match jobs.remove_files(&id) {
            Ok(n) => n,
            Err(e) => {
                tracing::error!(job = %id, error = %e, "removing an expired job's files");
                0
            }
        };
        if let Some(u) = used.as_mut() {
            *u = u.saturating_sub(size);
        }
        tracing::info!(job = %id, bytes = size, "retention removed the job's files");
        removed.push(id);
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_read_with_their_unit() {
        assert_eq!(parse_duration("30d"), Ok(Duration::from_secs(30 * 86_400)));
        assert_eq!(parse_duration("12h"), Ok(Duration::from_secs(43_200)));
        assert_eq!(parse_duration("90s"), Ok(Duration::from_secs(90)));
        assert!(parse_duration("12").is_err());
        assert!(parse_duration("h").is_err());
        assert!(parse_duration("3w").is_err());
    }
}
