//! `DIR/trials.csv`: each trial's state (pending, running, done, failed), attempts, start and
//! end times and the reason of its last failure. Rewritten whole (to a temporary file, then
//! renamed) on every change, so a sweep killed at any moment leaves a readable ledger.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum State {
    Pending,
    Running,
    Done,
    Failed,
}

impl State {
    pub fn name(self) -> &'static str {
        match self {
            Self::Pending => "pending",
            Self::Running => "running",
            Self::Done => "done",
            Self::Failed => "failed",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    pub id: String,
    pub state: State,
    /// Starts so far, the current one included.
    pub attempts: u32,
    /// RFC 3339 (UTC), empty before the first start.
    pub started: String,
    pub ended: String,
    /// Why the last attempt failed or stopped; empty when it did not.
    pub reason: String,
    /// Starts after the scheduler requeued the trial (Slurm: a time limit, `scontrol requeue`,
    /// preemption), counted among `attempts`; 0 on the local and swarm backends. A ledger
    /// written before this column reads as 0.
    #[serde(default)]
    pub requeues: u32,
}

pub struct Ledger {
    path: PathBuf,
    pub records: Vec<Record>,
}

impl Ledger {
    /// A ledger of `ids`, all pending.
    pub fn create(dir: &Path, ids: impl IntoIterator<Item = String>) -> anyhow::Result<Self> {
        let ledger = Self {
            path: dir.join("trials.csv"),
            records: ids
                .into_iter()
                .map(|id| Record {
                    id,
                    state: State::Pending,
                    attempts: 0,
                    started: String::new(),
                    ended: String::new(),
                    reason: String::new(),
                    requeues: 0,
                })
                .collect(),
        };
        ledger.save()?;
        Ok(ledger)
    }

    pub fn open(dir: &Path) -> anyhow::Result<Self> {
        let path = dir.join("trials.csv");
        let mut reader =
            csv::Reader::from_path(&path).with_context(|| format!("reading {}", path.display()))?;
        let records = reader
            .deserialize()
            .collect::<Result<Vec<Record>, _>>()
            .with_context(|| format!("{} is not a sweep's trial ledger", path.display()))?;
        Ok(Self { path, records })
    }

    pub fn save(&self) -> anyhow::Result<()> {
        write_csv(&self.path, &self.records)
    }

    pub fn get(&self, id: &str) -> Option<&Record> {
        self.records.iter().find(|r| r.id == id)
    }

    /// The record of `id`; every id the sweep schedules is in its ledger.
    pub fn get_mut(&mut self, id: &str) -> &mut Record {
        self.records
            .iter_mut()
            .find(|r| r.id == id)
            .expect("every scheduled trial is in the ledger")
    }

    pub fn count(&self, state: State) -> usize {
        self.records.iter().filter(|r| r.state == state).count()
    }
}

/// Writes `rows` to the CSV file `path` through a temporary file and a rename, so that a
/// process killed at any moment leaves the old file or the new one, never half of one.
pub fn write_csv<T: Serialize>(path: &Path, rows: &[T]) -> anyhow::Result<()> {
    let tmp = path.with_extension("csv.tmp");
    let mut writer =
        csv::Writer::from_path(&tmp).with_context(|| format!("writing {}", tmp.display()))?;
    for row in rows {
        writer.serialize(row)?;
    }
    writer.flush()?;
    drop(writer);
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

/// Appends one line, after the time, to the sweep's `DIR/sweep.log`.
pub fn log_line(dir: &Path, line: &str) -> anyhow::Result<()> {
    use std::io::Write as _;
    let path = dir.join("sweep.log");
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("writing {}", path.display()))?;
    writeln!(file, "{} {line}", now())?;
    Ok(())
}

/// Now, as RFC 3339 in UTC.
pub fn now() -> String {
    time::OffsetDateTime::now_utc()
        .format(&time::format_description::well_known::Rfc3339)
        .unwrap_or_default()
}

/// Seconds between two RFC 3339 times, when both parse.
pub fn seconds_between(start: &str, end: &str) -> Option<f64> {
    use time::format_description::well_known::Rfc3339;
    let a = time::OffsetDateTime::parse(start, &Rfc3339).ok()?;
    let b = time::OffsetDateTime::parse(end, &Rfc3339).ok()?;
    Some((b - a).as_seconds_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ledger_round_trips_with_reasons_that_hold_commas_and_quotes() {
        let dir = tempfile::tempdir().unwrap();
        let mut ledger = Ledger::create(dir.path(), ["a".to_owned(), "b".to_owned()]).unwrap();
        let r = ledger.get_mut("b");
        r.state = State::Failed;
        r.attempts = 2;
        r.reason = "error: sac.batch_size = 0, \"must be >= 1\"".into();
        ledger.save().unwrap();
        let back = Ledger::open(dir.path()).unwrap();
        assert_eq!(back.records, ledger.records);
        assert_eq!(back.count(State::Pending), 1);
    }

    #[test]
    fn seconds_between_two_rfc3339_times() {
        // 12:00:00 to 12:01:30.5 is 90.5 s.
        let s = seconds_between("2026-12-15T12:00:00Z", "2026-12-15T12:01:30.5Z").unwrap();
        assert!((s - 90.5).abs() < 1e-9, "{s}");
    }
}
