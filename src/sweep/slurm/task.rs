//! One array task of a Slurm sweep: `armprior slurm-task DIR N`, the one command of every batch
//! script the backend writes. It reads its trial from `DIR/slurm/sub-N.trials` (line
//! `SLURM_ARRAY_TASK_ID`), decides on the spot whether to start it or continue it from its
//! checkpoint, and runs it as a child process (`armprior train`, or `armprior eval` for a
//! decision-time trial) with its output appended to `runs/<id>/trial.log`, as the local
//! backend does. It is the batch shell itself (the script `exec`s it), so the signals Slurm
//! sends the batch shell reach it:
//!
//! - **SIGUSR1** (`--signal=B:USR1@S`, S seconds before the time limit): it stops the trial
//!   (SIGTERM; the trial checkpoints), then `scontrol requeue`s its own job, which runs this
//!   same command again after Slurm's hold and continues the trial from its checkpoint.
//! - **SIGTERM** (`scontrol requeue`, preemption, `scancel`): Slurm signals every process of
//!   the job, the trial included, so the trial checkpoints on its own. The task waits for it
//!   and does not signal it again: a second SIGTERM makes a trial exit at once, without its
//!   checkpoint (`cli::stop`).
//!
//! What happened is appended to `runs/<id>/slurm-attempts.csv` (one line an event), the record
//! the watcher reads: Slurm forgets a finished job after `MinJobAge`, and the watcher may not
//! be running at all.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context as _};
use serde::{Deserialize, Serialize};

use super::super::run::{has_checkpoint, trial_arguments};
use super::super::spec::{SweepSpec, TrialKind};

/// The exit status of a task whose trial stopped (checkpointed) before its end: not 0, so
/// that an evaluation waiting on this model (`afterok`) does not start on a model that is not
/// there; the watcher resubmits it.
pub const STOPPED: u8 = 75;

/// What a task did, one line of `slurm-attempts.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Event {
    /// It started (or continued) the trial.
    Started,
    /// The trial ended with its scorecard.
    Done,
    /// The trial stopped before its end and checkpointed (a signal).
    Stopped,
    /// Its time limit came: the trial checkpointed and the task requeued its job.
    Requeued,
    /// The trial failed; `detail` says why.
    Failed,
    /// Written by the watcher, not a task: it took the task out of the queue before it
    /// started (its model failed, or `sweep --cancel`), so that leaving the queue unstarted
    /// is not counted as a failure.
    Withdrawn,
}

/// One line of `slurm-attempts.csv`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Attempt {
    /// The array job's id and the task's index in it.
    pub job: String,
    pub task: usize,
    /// `SLURM_RESTART_COUNT`: how many times Slurm requeued this task before this start.
    pub restart: u32,
    pub node: String,
    /// RFC 3339, UTC.
    pub time: String,
    pub event: Event,
    pub detail: String,
}

/// The file of a trial's attempts.
pub fn attempts_file(run_dir: &Path) -> PathBuf {
    run_dir.join("slurm-attempts.csv")
}

/// Every event of a trial, oldest first; none when it never started on Slurm. A line cut
/// short (a task killed while writing it) is skipped.
pub fn read_attempts(run_dir: &Path) -> Vec<Attempt> {
    let Ok(mut reader) = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_path(attempts_file(run_dir))
    else {
        return Vec::new();
    };
    reader.deserialize().filter_map(Result::ok).collect()
}

/// A trial's starts on Slurm, and how many of them followed a requeue of its job.
pub fn starts(run_dir: &Path) -> (u32, u32) {
    let started: Vec<Attempt> = read_attempts(run_dir)
        .into_iter()
        .filter(|a| a.event == Event::Started)
        .collect();
    let requeued = started.iter().filter(|a| a.restart > 0).count();
    (started.len() as u32, requeued as u32)
}

/// Records that the watcher took task `task` of job `job` out of the queue before it ran.
pub fn withdraw(run_dir: &Path, job: &str, task: usize, why: &str) -> anyhow::Result<()> {
    append(
        run_dir,
        &Attempt {
            job: job.to_owned(),
            task,
            restart: 0,
            node: String::new(),
            time: super::super::ledger::now(),
            event: Event::Withdrawn,
            detail: why.to_owned(),
        },
    )
}

pub(super) fn append(run_dir: &Path, attempt: &Attempt) -> anyhow::Result<()> {
    let path = attempts_file(run_dir);
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))?;
    // One write of one whole line: appends of whole lines from one writer at a time (Slurm
    // runs one instance of a task at a time) read back whole.
    let mut line = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    line.serialize(attempt)?;
    let bytes = line.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?;
    (&file).write_all(&bytes)?;
    file.sync_all()?;
    Ok(())
}

/// The trial ids of submission `n`, one a line.
pub fn submission_trials(slurm_dir: &Path, n: usize) -> anyhow::Result<Vec<String>> {
    let path = slurm_dir.join(format!("sub-{n}.trials"));
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    Ok(text.lines().map(str::to_owned).collect())
}

fn env_var(name: &str) -> anyhow::Result<String> {
    std::env::var(name).with_context(|| {
        format!("{name} is not set: `armprior slurm-task` runs inside a Slurm array job")
    })
}

/// `armprior slurm-task DIR N`: runs this array task's trial; returns the process's exit
/// status.
pub fn run(dir: &Path, submission: usize) -> anyhow::Result<u8> {
    let index: usize = env_var("SLURM_ARRAY_TASK_ID")?
        .parse()
        .context("SLURM_ARRAY_TASK_ID is not a number")?;
    let job = env_var("SLURM_ARRAY_JOB_ID")?;
    let own_job = env_var("SLURM_JOB_ID")?;
    let restart = std::env::var("SLURM_RESTART_COUNT")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let node = std::env::var("SLURMD_NODENAME").unwrap_or_default();
    let slurm_dir = dir.join("slurm");
    let ids = submission_trials(&slurm_dir, submission)?;
    let Some(id) = ids.get(index) else {
        bail!(
            "task {index} of submission {submission}: sub-{submission}.trials lists {} trials",
            ids.len()
        );
    };
    let spec = SweepSpec::read(&dir.join("sweep.toml"))?;
    let trials = spec.trials()?;
    let Some(trial) = trials.iter().find(|t| &t.id == id) else {
        bail!("trial {id} is not in {}", dir.join("sweep.toml").display());
    };
    let run_dir = dir.join("runs").join(id);
    let record = |event: Event, detail: String| {
        append(
            &run_dir,
            &Attempt {
                job: job.clone(),
                task: index,
                restart,
                node: node.clone(),
                time: super::super::ledger::now(),
                event,
                detail,
            },
        )
    };
    let finished = || run_dir.join("scorecard.json").is_file();
    if finished() {
        // A requeue after the trial's end: nothing is trained twice.
        record(Event::Done, "already done".into())?;
        return Ok(0);
    }

    // Installed before the child starts, so no signal falls between.
    let usr1 = Arc::new(AtomicBool::new(false));
    let term = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGUSR1, Arc::clone(&usr1))?;
    signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&term))?;
    signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&term))?;

    let resume = trial.kind == TrialKind::Train && has_checkpoint(&run_dir);
    let connect = reachable_live_endpoint(&slurm_dir);
    let args = trial_arguments(trial, resume, &dir.join("runs"), connect.as_deref());
    let log = run_dir.join("trial.log");
    let header = format!(
        "--- slurm job {job}_{index} (restart {restart}) on {node} at {}: armprior {}",
        super::super::ledger::now(),
        args.join(" ")
    );
    let exe = std::env::current_exe().context("finding the armprior binary")?;
    let mut child = super::super::local::spawn_logged(&exe, &args, &log, &header)?;
    record(
        Event::Started,
        if resume {
            "resumed from its checkpoint".into()
        } else {
            "started".into()
        },
    )?;
    let mut time_limit = false;
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        if usr1.swap(false, Ordering::Relaxed) && !time_limit {
            time_limit = true;
            if let Ok(pid) = i32::try_from(child.id()) {
                // SAFETY: kill(2) on our own child's pid.
                unsafe {
                    libc::kill(pid, libc::SIGTERM);
                }
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    if finished() {
        record(Event::Done, String::new())?;
        return Ok(0);
    }
    if !status.success() {
        let reason = super::super::local::failure_reason(&log, &status.to_string());
        if term.load(Ordering::Relaxed) || time_limit {
            // Stopped from outside while it saved: it resumes from its last checkpoint.
            record(Event::Stopped, reason)?;
            return Ok(STOPPED);
        }
        record(Event::Failed, reason)?;
        return Ok(1);
    }
    if time_limit && !term.load(Ordering::Relaxed) {
        return match super::cluster::requeue(&own_job) {
            Ok(()) => {
                record(Event::Requeued, "its time limit came".into())?;
                Ok(0)
            }
            Err(e) => {
                // The job ends; the watcher resubmits the trial.
                record(Event::Stopped, format!("requeue refused: {e:#}"))?;
                Ok(STOPPED)
            }
        };
    }
    record(Event::Stopped, "checkpointed on a signal".into())?;
    Ok(STOPPED)
}

/// The live table's endpoint the watcher left in `DIR/slurm/live-endpoint`, when a TCP
/// connection to it opens within 2 s: a trial whose watcher is gone (or unreachable from its
/// node) runs without one, and the sweep completes from the files.
fn reachable_live_endpoint(slurm_dir: &Path) -> Option<String> {
    let endpoint = std::fs::read_to_string(slurm_dir.join("live-endpoint")).ok()?;
    let endpoint = endpoint.trim().to_owned();
    let address = endpoint.strip_prefix("tcp/")?;
    use std::net::ToSocketAddrs as _;
    let reachable = address
        .to_socket_addrs()
        .ok()?
        .any(|a| std::net::TcpStream::connect_timeout(&a, Duration::from_secs(2)).is_ok());
    reachable.then_some(endpoint)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attempts_read_back_in_order_and_a_torn_last_line_is_skipped() {
        let dir = tempfile::tempdir().unwrap();
        let at = |event, restart| Attempt {
            job: "12".into(),
            task: 3,
            restart,
            node: "n1".into(),
            time: "2026-12-23T12:00:00Z".into(),
            event,
            detail: "error: a reason, with a comma".into(),
        };
        append(dir.path(), &at(Event::Started, 0)).unwrap();
        append(dir.path(), &at(Event::Stopped, 0)).unwrap();
        append(dir.path(), &at(Event::Started, 1)).unwrap();
        // A task killed mid-write leaves half a line.
        let mut file = std::fs::OpenOptions::new()
            .append(true)
            .open(attempts_file(dir.path()))
            .unwrap();
        file.write_all(b"12,3,1,n1,2026-12-23T12:").unwrap();
        let read = read_attempts(dir.path());
        assert_eq!(
            read,
            vec![
                at(Event::Started, 0),
                at(Event::Stopped, 0),
                at(Event::Started, 1)
            ]
        );
        assert!(read_attempts(&dir.path().join("none")).is_empty());
    }
}
