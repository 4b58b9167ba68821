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
use super::super::spec::{SweepSpec, Trial, TrialKind};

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

/// Where this task runs, from the variables Slurm sets in every array task.
struct TaskEnv {
    /// `SLURM_ARRAY_TASK_ID`: the line of `sub-N.trials` it runs.
    index: usize,
    /// `SLURM_ARRAY_JOB_ID`: the array's job id, the one the watcher recorded.
    job: String,
    /// `SLURM_JOB_ID`: this task's own job id, the one `scontrol requeue` takes.
    own_job: String,
    /// `SLURM_RESTART_COUNT`: how many times Slurm requeued it (0 when unset).
    restart: u32,
    node: String,
}

impl TaskEnv {
    fn read() -> anyhow::Result<Self> {
        Ok(Self {
            index: env_var("SLURM_ARRAY_TASK_ID")?
                .parse()
                .context("SLURM_ARRAY_TASK_ID is not a number")?,
            job: env_var("SLURM_ARRAY_JOB_ID")?,
            own_job: env_var("SLURM_JOB_ID")?,
            restart: std::env::var("SLURM_RESTART_COUNT")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(0),
            node: std::env::var("SLURMD_NODENAME").unwrap_or_default(),
        })
    }

    /// Appends `event` to the trial's attempts, as this task's.
    fn record(
        &self,
        run_dir: &Path,
        event: Event,
        detail: impl Into<String>,
    ) -> anyhow::Result<()> {
        append(
            run_dir,
            &Attempt {
                job: self.job.clone(),
                task: self.index,
                restart: self.restart,
                node: self.node.clone(),
                time: super::super::ledger::now(),
                event,
                detail: detail.into(),
            },
        )
    }
}

/// The signals a task acts on, as flags set by their handlers.
struct Signals {
    /// SIGUSR1: the time limit is near.
    usr1: Arc<AtomicBool>,
    /// SIGTERM or SIGINT: a requeue, a preemption or a cancel, sent to the trial too.
    term: Arc<AtomicBool>,
}

impl Signals {
    fn install() -> anyhow::Result<Self> {
        let signals = Self {
            usr1: Arc::new(AtomicBool::new(false)),
            term: Arc::new(AtomicBool::new(false)),
        };
        signal_hook::flag::register(signal_hook::consts::SIGUSR1, Arc::clone(&signals.usr1))?;
        signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&signals.term))?;
        signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&signals.term))?;
        Ok(signals)
    }

    fn terminated(&self) -> bool {
        self.term.load(Ordering::Relaxed)
    }
}

/// How a task ends, from how its trial ended.
#[derive(Debug, PartialEq, Eq)]
enum Outcome {
    /// The trial's scorecard is there.
    Done,
    /// It failed on its own (not stopped by a signal).
    Failed,
    /// A signal stopped it and it checkpointed; it continues when the job runs again.
    Stopped,
    /// It checkpointed at the time limit: the task requeues its own job.
    Requeue,
}

/// What a task does after its trial ended. `finished`: the scorecard is there; `success`: the
/// trial exited 0; `terminated`: Slurm sent SIGTERM (it requeues, preempts or cancels the
/// job itself); `time_limit`: SIGUSR1 came and the task stopped the trial.
fn outcome(finished: bool, success: bool, terminated: bool, time_limit: bool) -> Outcome {
    match (finished, success, terminated, time_limit) {
        (true, ..) => Outcome::Done,
        (false, false, false, false) => Outcome::Failed,
        (false, true, false, true) => Outcome::Requeue,
        _ => Outcome::Stopped,
    }
}

/// `armprior slurm-task DIR N`: runs this array task's trial; returns the process's exit
/// status.
pub fn run(dir: &Path, submission: usize) -> anyhow::Result<u8> {
    let task = TaskEnv::read()?;
    let slurm_dir = dir.join("slurm");
    let trial = this_trial(dir, submission, task.index)?;
    let run_dir = dir.join("runs").join(&trial.id);
    let finished = || run_dir.join("scorecard.json").is_file();
    if finished() {
        // A requeue after the trial's end: nothing is trained twice.
        task.record(&run_dir, Event::Done, "already done")?;
        return Ok(0);
    }
    // Installed before the child starts, so no signal falls between.
    let signals = Signals::install()?;
    let resume = trial.kind == TrialKind::Train && has_checkpoint(&run_dir);
    let connect = reachable_live_endpoint(&slurm_dir);
    let args = trial_arguments(&trial, resume, &dir.join("runs"), connect.as_deref());
    let log = run_dir.join("trial.log");
    let header = format!(
        "--- slurm job {}_{} (restart {}) on {} at {}: armprior {}",
        task.job,
        task.index,
        task.restart,
        task.node,
        super::super::ledger::now(),
        args.join(" ")
    );
    let exe = std::env::current_exe().context("finding the armprior binary")?;
    let child = super::super::local::spawn_logged(&exe, &args, &log, &header)?;
    let started = if resume {
        "resumed from its checkpoint"
    } else {
        "started"
    };
    task.record(&run_dir, Event::Started, started)?;
    let (status, time_limit) = supervise(child, &signals)?;
    let reason = || super::super::local::failure_reason(&log, &status.to_string());
    match outcome(
        finished(),
        status.success(),
        signals.terminated(),
        time_limit,
    ) {
        Outcome::Done => {
            task.record(&run_dir, Event::Done, "")?;
            Ok(0)
        }
        Outcome::Failed => {
            task.record(&run_dir, Event::Failed, reason())?;
            Ok(1)
        }
        Outcome::Stopped if !status.success() => {
            // Stopped from outside while it saved: it resumes from its last checkpoint.
            task.record(&run_dir, Event::Stopped, reason())?;
            Ok(STOPPED)
        }
        Outcome::Stopped => {
            task.record(&run_dir, Event::Stopped, "checkpointed on a signal")?;
            Ok(STOPPED)
        }
        Outcome::Requeue => match super::cluster::requeue(&task.own_job) {
            Ok(()) => {
                task.record(&run_dir, Event::Requeued, "its time limit came")?;
                Ok(0)
            }
            Err(e) => {
                // The job ends; the watcher resubmits the trial.
                task.record(&run_dir, Event::Stopped, format!("requeue refused: {e:#}"))?;
                Ok(STOPPED)
            }
        },
    }
}

/// The trial on line `index` of submission `submission`'s list, from the sweep's spec.
fn this_trial(dir: &Path, submission: usize, index: usize) -> anyhow::Result<Trial> {
    let ids = submission_trials(&dir.join("slurm"), submission)?;
    let Some(id) = ids.get(index) else {
        bail!(
            "task {index} of submission {submission}: sub-{submission}.trials lists {} trials",
            ids.len()
        );
    };
    let spec = SweepSpec::read(&dir.join("sweep.toml"))?;
    spec.trials()?
        .into_iter()
        .find(|t| &t.id == id)
        .with_context(|| format!("trial {id} is not in {}", dir.join("sweep.toml").display()))
}

/// Waits for the trial to end. On SIGUSR1 (the time limit near) it stops the trial once
/// (SIGTERM; the trial checkpoints); on SIGTERM it does nothing, since Slurm signalled the
/// trial too. Returns the trial's exit status and whether the time limit stopped it.
fn supervise(
    mut child: std::process::Child,
    signals: &Signals,
) -> anyhow::Result<(std::process::ExitStatus, bool)> {
    let mut time_limit = false;
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok((status, time_limit));
        }
        if signals.usr1.swap(false, Ordering::Relaxed) && !time_limit {
            time_limit = true;
            if let Ok(pid) = i32::try_from(child.id()) {
                // SAFETY: kill(2) on our own child's pid.
                unsafe {
                    libc::kill(pid, libc::SIGTERM);
                }
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    }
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
    fn a_trial_stopped_by_a_signal_resumes_and_only_the_time_limit_requeues_from_the_task() {
        // (finished, exited 0, SIGTERM from Slurm, SIGUSR1 stopped it)
        assert_eq!(outcome(true, false, true, true), Outcome::Done);
        assert_eq!(outcome(true, true, false, false), Outcome::Done);
        assert_eq!(outcome(false, false, false, false), Outcome::Failed);
        // Checkpointed at the time limit: the task requeues; under a SIGTERM as well, Slurm
        // is already requeueing or cancelling the job itself.
        assert_eq!(outcome(false, true, false, true), Outcome::Requeue);
        assert_eq!(outcome(false, true, true, true), Outcome::Stopped);
        // Signalled from outside, whether it exited 0 or not: stopped, never failed.
        assert_eq!(outcome(false, false, true, false), Outcome::Stopped);
        assert_eq!(outcome(false, false, false, true), Outcome::Stopped);
        assert_eq!(outcome(false, true, true, false), Outcome::Stopped);
        // Exited 0 with no scorecard and no signal (a trial stopped from elsewhere).
        assert_eq!(outcome(false, true, false, false), Outcome::Stopped);
    }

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
