//! The Slurm backend: the sweep's trials run as Slurm job arrays, and the sweep process is
//! only a watcher that may die. What it submits and what happened is kept in files on the
//! shared filesystem, never only in the scheduler (which forgets a finished job after
//! `MinJobAge`, and keeps no history without an accounting database):
//!
//! - `DIR/slurm/submissions.csv`: every submission, its array job id once sbatch answered;
//! - `DIR/slurm/sub-N.sbatch`, `sub-N.trials`: its batch script and its trials (task i runs
//!   line i), `sub-N-<task>.out` the tasks' own output;
//! - `runs/<id>/slurm-attempts.csv`: each start, requeue and end of the trial, written by the
//!   task itself ([`task`]);
//! - `DIR/slurm/live-endpoint`: where a running watcher's live table listens.
//!
//! Each poll the watcher reads the queue (`squeue --name`) and those files, and decides each
//! trial: done when its scorecard is there; running or queued when a task of one of the
//! sweep's arrays holds it; otherwise it is submitted (again), unless its failures used up
//! `retries`. A watcher started again (`--resume`) therefore re-attaches to what is queued
//! or running and submits only the rest; killing it never cancels a job (`--cancel` does).
//! Training trials go first, in arrays of at most `MaxArraySize` tasks, throttled to
//! `--parallel` (`%N`) when it was given; a decision-time evaluation is submitted with its
//! model's task as an `afterok` dependency, or without one when its model is done.

pub mod cluster;
pub mod options;
pub mod script;
pub mod task;

use std::collections::BTreeMap;
use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};
use serde::{Deserialize, Serialize};

pub use options::SlurmOptions;

use super::ledger::{now, Ledger, Record, State};
use super::spec::{SweepSpec, Trial, TrialKind};
use task::Event;

/// How often the watcher reads the queue: often enough that a 4-trial test sweep sees each
/// change within seconds, rarely enough that a watcher of a thousand trials is one squeue call
/// every few seconds (Slurm's own guidance is not to poll in tight loops).
const POLL: Duration = Duration::from_secs(5);

/// squeue failures in a row the watcher rides out (a controller restarting, a slow RPC)
/// before it gives up; the jobs go on either way.
const QUEUE_FAILURES: u32 = 12;

/// One submission, a row of `DIR/slurm/submissions.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Row {
    n: usize,
    /// The array job id; empty until sbatch answered (a watcher killed in between finds it
    /// again by the job's comment).
    job: String,
    trials: usize,
    /// The job's `--dependency` (its evaluations' models, `afterok`, and the piece of a split
    /// array before it, `afterany`); empty without one. Folders written before the split
    /// pieces had dependencies named it `after`.
    #[serde(alias = "after")]
    dependency: String,
    submitted: String,
}

struct Submissions {
    path: PathBuf,
    rows: Vec<Row>,
}

impl Submissions {
    fn open(slurm_dir: &Path) -> anyhow::Result<Self> {
        let path = slurm_dir.join("submissions.csv");
        let rows = if path.is_file() {
            csv::Reader::from_path(&path)
                .with_context(|| format!("reading {}", path.display()))?
                .deserialize()
                .collect::<Result<Vec<Row>, _>>()
                .with_context(|| format!("{} is not a list of submissions", path.display()))?
        } else {
            Vec::new()
        };
        Ok(Self { path, rows })
    }

    /// Rewritten whole through a temporary file, as the ledger is.
    fn save(&self) -> anyhow::Result<()> {
        super::ledger::write_csv(&self.path, &self.rows)
    }
}

/// The name of every job of the sweep in `dir`: `armprior-<folder name>`.
pub fn job_name(dir: &Path) -> String {
    format!("armprior-{}", super::live::sweep_name(dir))
}

/// The sweep's own token (`DIR/slurm/token`, made once), in each job's comment: it tells the
/// sweep's jobs from those of another sweep of the same folder name.
fn token(slurm_dir: &Path) -> anyhow::Result<String> {
    let path = slurm_dir.join("token");
    if let Ok(text) = std::fs::read_to_string(&path) {
        return Ok(text.trim().to_owned());
    }
    let mut bytes = [0u8; 8];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .context("reading /dev/urandom")?;
    let token: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
    std::fs::write(&path, &token).with_context(|| format!("writing {}", path.display()))?;
    Ok(token)
}

/// Where a trial stands in the queue: (array job, task index, its queue entry).
type Place = (String, usize, cluster::Queued);

/// Where each trial is queued, from the submissions and the queue: the newest submission
/// that holds it wins.
fn places(
    rows: &[Row],
    queue: &BTreeMap<(String, usize), cluster::Queued>,
    trials_of: impl Fn(usize) -> Vec<String>,
) -> BTreeMap<String, Place> {
    let mut places = BTreeMap::new();
    for row in rows.iter().filter(|r| !r.job.is_empty()) {
        for (task, id) in trials_of(row.n).into_iter().enumerate() {
            if let Some(q) = queue.get(&(row.job.clone(), task)) {
                places.insert(id, (row.job.clone(), task, q.clone()));
            }
        }
    }
    places
}

/// What the files say of one trial.
#[derive(Debug, Default, PartialEq)]
struct Seen {
    starts: u32,
    /// Starts after Slurm requeued the task (`SLURM_RESTART_COUNT` > 0).
    requeues: u32,
    /// Failed attempts, and submissions that left the queue without starting.
    failures: u32,
    /// Why the last failure happened.
    reason: String,
    /// When the first start and the last event were.
    first: String,
    last: String,
}

impl Seen {
    fn of(
        run_dir: &Path,
        id: &str,
        rows: &[Row],
        trials_of: &dyn Fn(usize) -> Vec<String>,
        queued: Option<&Place>,
    ) -> Self {
        let attempts = task::read_attempts(run_dir);
        let mut seen = Seen::default();
        for a in &attempts {
            match a.event {
                Event::Started => {
                    if seen.starts == 0 {
                        seen.first = a.time.clone();
                    }
                    seen.starts += 1;
                    if a.restart > 0 {
                        seen.requeues += 1;
                    }
                }
                Event::Failed => {
                    seen.failures += 1;
                    seen.reason = a.detail.clone();
                }
                _ => {}
            }
            seen.last = a.time.clone();
        }
        // A submission of this trial that is not queued and left no event never started.
        for row in rows.iter().filter(|r| !r.job.is_empty()) {
            let Some(task) = trials_of(row.n).iter().position(|t| t == id) else {
                continue;
            };
            let here = queued.is_some_and(|(job, t, _)| *job == row.job && *t == task);
            if !here && !attempts.iter().any(|a| a.job == row.job) {
                seen.failures += 1;
                seen.reason = format!(
                    "slurm job {}_{task} left the queue without starting (see slurm/sub-{}-{task}.out)",
                    row.job, row.n
                );
            }
        }
        seen
    }
}

struct Watcher<'a> {
    dir: PathBuf,
    slurm_dir: PathBuf,
    spec: &'a SweepSpec,
    trials: Vec<Trial>,
    ledger: Ledger,
    subs: Submissions,
    /// Each submission's trials, read once.
    sub_trials: std::cell::RefCell<BTreeMap<usize, Vec<String>>>,
    token: String,
    name: String,
    exe: PathBuf,
    max_array: usize,
    /// Each trial's failures when this watcher started: `retries` counts from there.
    base_failures: BTreeMap<String, u32>,
}

impl Watcher<'_> {
    fn trials_of(&self, n: usize) -> Vec<String> {
        self.sub_trials
            .borrow_mut()
            .entry(n)
            .or_insert_with(|| task::submission_trials(&self.slurm_dir, n).unwrap_or_default())
            .clone()
    }

    /// Where each trial is queued: the newest submission that holds it wins.
    fn places(
        &mut self,
        queue: &BTreeMap<(String, usize), cluster::Queued>,
    ) -> anyhow::Result<BTreeMap<String, Place>> {
        // A submission whose job id was never recorded (the watcher died as sbatch answered)
        // is found by its comment.
        let mut adopted = false;
        for row in self.subs.rows.iter_mut().filter(|r| r.job.is_empty()) {
            let comment = format!("armprior-{}-{}", self.token, row.n);
            if let Some(((job, _), _)) = queue.iter().find(|(_, q)| q.comment == comment) {
                row.job = job.clone();
                adopted = true;
            }
        }
        if adopted {
            self.subs.save()?;
        }
        Ok(places(&self.subs.rows, queue, |n| self.trials_of(n)))
    }

    /// Whether `sweep --cancel` cancelled the sweep's jobs (it leaves `slurm/cancelled`).
    fn cancelled(&self) -> bool {
        self.slurm_dir.join("cancelled").exists()
    }

    /// One pass: reads the queue and the files, records each trial's state, submits what is
    /// neither done, queued nor failed for good. Returns whether every trial has ended.
    fn poll(&mut self, say: &dyn Fn(&str)) -> anyhow::Result<bool> {
        let queue = cluster::queue(&self.name)?;
        let mut places = self.places(&queue)?;
        let rows = self.subs.rows.clone();
        let mut to_submit = Vec::new();
        for trial in self.trials.clone() {
            if self.review(&trial, &rows, &mut places, say)? {
                to_submit.push(trial);
            }
        }
        if self.cancelled() {
            // `sweep --cancel` came while this pass read the queue: it owns the ledger now,
            // and nothing it cancelled is submitted again.
            say("the sweep's jobs were cancelled (`sweep --cancel`); the watcher stops");
            return Ok(true);
        }
        self.submit(&to_submit, &mut places, say)?;
        self.ledger.save()?;
        Ok(self
            .ledger
            .records
            .iter()
            .all(|r| matches!(r.state, State::Done | State::Failed)))
    }

    /// Brings `trial`'s ledger record up to date from its attempts, its scorecard and its
    /// place in the queue; true when it is neither done, queued nor failed for good, and so
    /// is to be submitted.
    fn review(
        &mut self,
        trial: &Trial,
        rows: &[Row],
        places: &mut BTreeMap<String, Place>,
        say: &dyn Fn(&str),
    ) -> anyhow::Result<bool> {
        let run_dir = self.dir.join("runs").join(&trial.id);
        let place = places.get(&trial.id).cloned();
        let seen = Seen::of(
            &run_dir,
            &trial.id,
            rows,
            &|n| self.trials_of(n),
            place.as_ref(),
        );
        // Failures counted before this watcher started are not charged to its retries.
        let base = *self
            .base_failures
            .entry(trial.id.clone())
            .or_insert(seen.failures);
        let retries = self.spec.retries;
        let record = self.ledger.get_mut(&trial.id);
        // The trial's own record of its starts, whoever watched them.
        record.attempts = seen.starts;
        record.requeues = seen.requeues;
        if !seen.first.is_empty() {
            record.started = seen.first.clone();
        }
        if record.state == State::Done {
            return Ok(false);
        }
        if let Some((job, task, q)) = &place {
            if q.reason.starts_with("DependencyNeverSatisfied") {
                // Its model failed: out of the queue; it goes in again after the model.
                let _ = cluster::cancel_task(job, *task);
                task::withdraw(&run_dir, job, *task, "its model failed")?;
                places.remove(&trial.id);
                record.state = State::Pending;
                record.reason = "waits for its model".into();
                return Ok(false);
            }
            if q.state == "RUNNING" && !record.reason.contains("RUNNING") {
                say(&format!("{} running as slurm job {job}_{task}", trial.id));
            }
            record.state = State::Running;
            record.reason = format!("slurm {}", q.describe(job, *task));
            return Ok(false);
        }
        // Done once its task has left the queue, not when the scorecard appears: the task
        // records the trial's end (and its time, the ledger's `ended`) after the trial exits,
        // and a watcher that ended in between left the trial's attempts without their end.
        if run_dir.join("scorecard.json").is_file() {
            record.state = State::Done;
            record.ended = if seen.last.is_empty() {
                now()
            } else {
                seen.last.clone()
            };
            record.reason.clear();
            say(&format!("{} done", trial.id));
            return Ok(false);
        }
        if record.state == State::Failed {
            return Ok(false);
        }
        Ok(retry_or_fail(record, &seen, base, retries, say))
    }

    /// Submits the training trials in arrays, then each evaluation after its model.
    fn submit(
        &mut self,
        trials: &[Trial],
        places: &mut BTreeMap<String, Place>,
        say: &dyn Fn(&str),
    ) -> anyhow::Result<()> {
        let train: Vec<&Trial> = trials
            .iter()
            .filter(|t| t.kind == TrialKind::Train)
            .collect();
        self.submit_array(&train, Vec::new(), places, say)?;
        let mut groups: BTreeMap<Vec<String>, Vec<&Trial>> = BTreeMap::new();
        for trial in trials {
            let TrialKind::Evaluate { model } = &trial.kind else {
                continue;
            };
            let state = self.ledger.get(model).map(|r| r.state);
            if state == Some(State::Done) {
                groups.entry(Vec::new()).or_default().push(trial);
            } else if state == Some(State::Failed) {
                let record = self.ledger.get_mut(&trial.id);
                record.state = State::Failed;
                record.reason = format!("its model trial {model} failed");
            } else if let Some((job, task, _)) = places.get(model) {
                groups
                    .entry(vec![format!("{job}_{task}")])
                    .or_default()
                    .push(trial);
            } else {
                self.ledger.get_mut(&trial.id).reason = format!("waits for its model {model}");
            }
        }
        for (after, group) in groups {
            self.submit_array(&group, after, places, say)?;
        }
        Ok(())
    }

    /// Submits `trials` as one array, or in pieces of at most `MaxArraySize` tasks. The pieces
    /// of a throttled array run one after the other (`afterany` the piece before), so that
    /// no more than `--parallel` of its trials run at once however it was split.
    fn submit_array(
        &mut self,
        trials: &[&Trial],
        after: Vec<String>,
        places: &mut BTreeMap<String, Place>,
        say: &dyn Fn(&str),
    ) -> anyhow::Result<()> {
        let throttled = self.spec.parallel < trials.len();
        let mut follows = None;
        for chunk in trials.chunks(self.max_array) {
            let job = self.submit_one(chunk, after.clone(), follows.take(), places, say)?;
            follows = throttled.then_some(job);
        }
        Ok(())
    }

    fn submit_one(
        &mut self,
        trials: &[&Trial],
        after: Vec<String>,
        follows: Option<String>,
        places: &mut BTreeMap<String, Place>,
        say: &dyn Fn(&str),
    ) -> anyhow::Result<String> {
        let n = self.subs.rows.iter().map(|r| r.n + 1).max().unwrap_or(0);
        let ids: Vec<String> = trials.iter().map(|t| t.id.clone()).collect();
        let list = self.slurm_dir.join(format!("sub-{n}.trials"));
        std::fs::write(
            &list,
            ids.iter().map(|id| format!("{id}\n")).collect::<String>(),
        )
        .with_context(|| format!("writing {}", list.display()))?;
        self.sub_trials.borrow_mut().insert(n, ids.clone());
        let options = &self.spec.slurm;
        let cpus = options
            .cpus_per_trial
            .unwrap_or_else(|| self.spec.base.eval.workers.max(1));
        let mem_mib = trials
            .iter()
            .map(|t| options::default_memory_mib(&t.config))
            .max();
        let submission = script::Submission {
            n,
            count: trials.len(),
            throttle: (self.spec.parallel < trials.len()).then_some(self.spec.parallel),
            after,
            follows,
            name: &self.name,
            comment: format!("armprior-{}-{n}", self.token),
            cpus,
            mem_mib,
            mem: options.mem_per_trial.as_deref(),
        };
        let dependency = submission.dependency().unwrap_or_default();
        let text = script::write(&submission, options, &self.exe, &self.dir)?;
        let path = self.slurm_dir.join(format!("sub-{n}.sbatch"));
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
        // Recorded before sbatch runs, so a watcher killed as it answers finds the job by its
        // comment instead of submitting the trials twice.
        self.subs.rows.push(Row {
            n,
            job: String::new(),
            trials: trials.len(),
            dependency: dependency.clone(),
            submitted: now(),
        });
        self.subs.save()?;
        let job = cluster::submit(&path)?;
        self.subs.rows.last_mut().expect("just pushed").job = job.clone();
        self.subs.save()?;
        for (task, id) in ids.iter().enumerate() {
            places.insert(
                id.clone(),
                (
                    job.clone(),
                    task,
                    cluster::Queued {
                        state: "PENDING".into(),
                        reason: String::new(),
                        comment: String::new(),
                    },
                ),
            );
            let record = self.ledger.get_mut(id);
            record.state = State::Running;
            record.reason = format!("submitted as slurm {job}_{task}");
        }
        let message = format!(
            "submitted {} trials as slurm job {job} (slurm/sub-{n}.sbatch){}",
            trials.len(),
            if dependency.is_empty() {
                String::new()
            } else {
                format!(", dependency {dependency}")
            }
        );
        super::ledger::log_line(&self.dir, &message)?;
        say(&message);
        Ok(job)
    }
}

/// A trial out of the queue and not done: failed for good once it failed more than
/// `retries` times since `base` (the failures this watcher found when it started), and marked
/// so; otherwise true, to be submitted (again).
fn retry_or_fail(
    record: &mut Record,
    seen: &Seen,
    base: u32,
    retries: u32,
    say: &dyn Fn(&str),
) -> bool {
    if seen.failures > base + retries {
        record.state = State::Failed;
        record.ended = now();
        record.reason = seen.reason.clone();
        say(&format!(
            "{} failed, no retries left: {}",
            record.id, seen.reason
        ));
        return false;
    }
    if seen.failures > base {
        say(&format!(
            "{} failed, will retry: {}",
            record.id, seen.reason
        ));
    }
    true
}

/// Watches the sweep's trials on Slurm until every one has ended, `stop` is set, or
/// `sweep --cancel` cancelled them. Returns without cancelling anything.
pub fn run(
    dir: &Path,
    spec: &SweepSpec,
    trials: Vec<Trial>,
    ledger: Ledger,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    cluster::preflight()?;
    let dir = std::fs::canonicalize(dir)
        .with_context(|| format!("finding the absolute path of {}", dir.display()))?;
    let slurm_dir = dir.join("slurm");
    std::fs::create_dir_all(&slurm_dir)
        .with_context(|| format!("creating {}", slurm_dir.display()))?;
    let _ = std::fs::remove_file(slurm_dir.join("cancelled"));
    let ids: Vec<String> = trials.iter().map(|t| t.id.clone()).collect();
    let live = start_live(&dir, &spec.slurm, ids)?;
    let mut watcher = Watcher {
        token: token(&slurm_dir)?,
        name: job_name(&dir),
        exe: std::env::current_exe().context("finding the armprior binary")?,
        max_array: cluster::max_array_size()?.max(1),
        subs: Submissions::open(&slurm_dir)?,
        sub_trials: Default::default(),
        slurm_dir: slurm_dir.clone(),
        dir: dir.clone(),
        spec,
        trials,
        ledger,
        base_failures: BTreeMap::new(),
    };
    let say = |line: &str| eprintln!("{line}");
    let mut failures = 0;
    let result = loop {
        if watcher.cancelled() {
            say("the sweep's jobs were cancelled (`sweep --cancel`); the watcher stops");
            break Ok(());
        }
        match watcher.poll(&say) {
            Ok(true) => break Ok(()),
            Ok(false) => failures = 0,
            Err(e) if format!("{e:#}").starts_with("squeue") && failures < QUEUE_FAILURES => {
                failures += 1;
                tracing::warn!("reading the queue ({failures} in a row): {e:#}");
            }
            Err(e) => break Err(e),
        }
        let until = Instant::now() + POLL;
        while Instant::now() < until && !stop.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(100));
        }
        if stop.load(Ordering::Relaxed) {
            say(&format!(
                "the watcher stops; the jobs go on: `armprior sweep --resume {0}` watches them \
                 again, `armprior sweep --cancel {0}` cancels them",
                dir.display()
            ));
            break Ok(());
        }
    };
    if let Some(live) = live {
        live.stop();
    }
    let _ = std::fs::remove_file(slurm_dir.join("live-endpoint"));
    result
}

/// The live table, listening on every interface at the given or a free port, its endpoint
/// for the trials written to `DIR/slurm/live-endpoint`. None when it cannot start: the sweep
/// completes from its files without it.
fn start_live(
    dir: &Path,
    options: &SlurmOptions,
    ids: Vec<String>,
) -> anyhow::Result<Option<super::live::Live>> {
    let (advertised, port) = match &options.live_endpoint {
        Some(endpoint) => (endpoint.clone(), options::live_endpoint_port(endpoint)?),
        None => {
            let port = std::net::TcpListener::bind("0.0.0.0:0")
                .and_then(|l| l.local_addr())
                .context("finding a free port for the live table")?
                .port();
            (format!("tcp/{}:{port}", hostname()), port)
        }
    };
    match super::live::Live::listen(dir, ids, format!("tcp/0.0.0.0:{port}"), advertised.clone()) {
        Ok(live) => {
            std::fs::write(
                dir.join("slurm").join("live-endpoint"),
                format!("{advertised}\n"),
            )?;
            Ok(Some(live))
        }
        Err(e) => {
            tracing::warn!("no live table ({e:#}); the sweep completes from its files");
            Ok(None)
        }
    }
}

fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most buf.len() bytes into buf.
    let ok = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } == 0;
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    match std::str::from_utf8(&buf[..end]) {
        Ok(name) if ok && !name.is_empty() => name.to_owned(),
        _ => "localhost".into(),
    }
}

/// `trial id -> its place in the queue`, for `sweep --status`; empty when Slurm does not
/// answer.
pub fn queue_states(dir: &Path) -> BTreeMap<String, String> {
    let slurm_dir = dir.join("slurm");
    let (Ok(subs), Ok(queue)) = (
        Submissions::open(&slurm_dir),
        cluster::queue(&job_name(dir)),
    ) else {
        return BTreeMap::new();
    };
    places(&subs.rows, &queue, |n| {
        task::submission_trials(&slurm_dir, n).unwrap_or_default()
    })
    .into_iter()
    .map(|(id, (job, task, q))| (id, q.describe(&job, task)))
    .collect()
}

/// `armprior sweep --cancel DIR`: cancels every job of the sweep; the trials stay resumable
/// (a running one checkpoints on Slurm's SIGTERM) and `--resume DIR` submits them again.
pub fn cancel(dir: &Path) -> anyhow::Result<()> {
    let (spec, mut ledger) = super::open(dir)?;
    if spec.backend != super::spec::Backend::Slurm {
        bail!(
            "the sweep in {} runs on the {} backend: --cancel is for Slurm jobs; stop it with \
             Ctrl-C (or SIGTERM to its process), and its trials checkpoint",
            dir.display(),
            spec.backend
        );
    }
    let slurm_dir = dir.join("slurm");
    let subs = Submissions::open(&slurm_dir)?;
    // The marker first: a watcher that reads it submits nothing again and leaves the ledger
    // to this command.
    std::fs::write(slurm_dir.join("cancelled"), format!("{}\n", now()))?;
    let queue = cluster::queue(&job_name(dir))?;
    let mut cancelled = 0;
    for row in subs.rows.iter().filter(|r| !r.job.is_empty()) {
        let ids = task::submission_trials(&slurm_dir, row.n).unwrap_or_default();
        let mut held = false;
        for (i, id) in ids.iter().enumerate() {
            let Some(q) = queue.get(&(row.job.clone(), i)) else {
                continue;
            };
            held = true;
            if q.state == "PENDING" {
                task::withdraw(&dir.join("runs").join(id), &row.job, i, "sweep --cancel")?;
            }
            cancelled += 1;
        }
        if held {
            cluster::cancel(&row.job)?;
        }
    }
    for record in &mut ledger.records {
        // The counts from the trials' own records, which no watcher may have read yet.
        let (starts, requeues) = task::starts(&dir.join("runs").join(&record.id));
        record.attempts = starts;
        record.requeues = requeues;
        if record.state == State::Running {
            record.state = State::Pending;
            record.reason = "cancelled by sweep --cancel".into();
        }
    }
    ledger.save()?;
    eprintln!(
        "cancelled {cancelled} queued or running trials of {}; `armprior sweep --resume {0}` \
         submits them again",
        dir.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(n: usize, job: &str) -> Row {
        Row {
            n,
            job: job.into(),
            trials: 2,
            dependency: String::new(),
            submitted: String::new(),
        }
    }

    #[test]
    fn a_trial_is_retried_until_it_failed_retries_times_more_than_when_the_watcher_started() {
        let mut record = Ledger::create(tempfile::tempdir().unwrap().path(), ["t".to_owned()])
            .unwrap()
            .records
            .remove(0);
        let seen = |failures| Seen {
            failures,
            reason: "exit status: 1".into(),
            ..Seen::default()
        };
        // Two failures found at the start (base 2), one retry allowed: a third is retried,
        // a fourth is the end.
        assert!(retry_or_fail(&mut record, &seen(2), 2, 1, &|_| ()));
        assert!(retry_or_fail(&mut record, &seen(3), 2, 1, &|_| ()));
        assert_eq!(record.state, State::Pending);
        assert!(!retry_or_fail(&mut record, &seen(4), 2, 1, &|_| ()));
        assert_eq!(
            (record.state, record.reason.as_str()),
            (State::Failed, "exit status: 1")
        );
    }

    #[test]
    fn a_submission_that_left_the_queue_unstarted_counts_as_a_failure_and_a_withdrawn_one_does_not()
    {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        let trials = |n: usize| match n {
            0 => vec!["a".to_owned(), "b".to_owned()],
            _ => vec!["b".to_owned()],
        };
        // Job 10 ran "b" (task 1) and it failed; job 11 took it again and left the queue
        // without a start; job 12 holds it now.
        let event = |job: &str, event, detail: &str| task::Attempt {
            job: job.into(),
            task: 1,
            restart: 0,
            node: "n".into(),
            time: "2026-12-23T12:00:00Z".into(),
            event,
            detail: detail.into(),
        };
        for a in [
            event("10", Event::Started, ""),
            event("10", Event::Failed, "error: boom"),
        ] {
            task::append(run, &a).unwrap();
        }
        let rows = [row(0, "10"), row(1, "11"), row(2, "12")];
        let queued: Place = (
            "12".into(),
            0,
            cluster::Queued {
                state: "PENDING".into(),
                reason: "Priority".into(),
                comment: String::new(),
            },
        );
        let seen = Seen::of(run, "b", &rows, &trials, Some(&queued));
        assert_eq!(seen.starts, 1);
        assert_eq!(seen.failures, 2, "{seen:?}");
        assert!(
            seen.reason.contains("11_0 left the queue without starting"),
            "{}",
            seen.reason
        );
        // Withdrawn by the watcher: not a failure.
        task::withdraw(run, "11", 0, "its model failed").unwrap();
        let seen = Seen::of(run, "b", &rows, &trials, Some(&queued));
        assert_eq!(seen.failures, 1, "{seen:?}");
        assert_eq!(seen.reason, "error: boom");
    }
}
