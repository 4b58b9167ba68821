//! The sweep's one scheduling loop, whichever backend runs the trials: start ready trials up
//! to `parallel`, record how each ends in the ledger (done, interrupted, failed with its
//! reason and retried up to `retries` times), show progress, and on SIGINT/SIGTERM stop the
//! running trials (they checkpoint) and leave them pending for `--resume`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use armprior_common::curve::Curve;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

use super::ledger::{now, Ledger, State};
use super::spec::{SweepSpec, Trial, TrialKind};

/// One start of one trial.
pub struct Launch {
    pub id: String,
    pub run_dir: PathBuf,
    pub attempt: u32,
    /// The armprior arguments that run it.
    pub args: Vec<String>,
}

/// How a started trial ended.
pub enum Ended {
    /// It exited cleanly: done if it wrote its scorecard, else stopped (resumable).
    Exited,
    Failed(String),
}

/// What runs the trials.
pub trait Executor {
    fn start(&mut self, launch: &Launch) -> anyhow::Result<()>;
    /// The trials that ended since the last call.
    fn poll(&mut self) -> Vec<(String, Ended)>;
    /// Asks every running trial to stop (checkpoint and exit).
    fn stop_all(&mut self);
    fn running(&self) -> usize;
}

/// The arguments of the trial's next start, given where its run folder stands.
pub type Arguments<'a> = dyn Fn(&Trial, bool) -> Vec<String> + 'a;

pub struct Sweep<'a> {
    pub dir: &'a Path,
    pub spec: &'a SweepSpec,
    pub trials: Vec<Trial>,
    pub ledger: Ledger,
    /// The arguments of a trial's start: (trial, resume from its checkpoint).
    pub arguments: &'a Arguments<'a>,
    /// Each trial's attempts before this invocation: a failed trial gets `retries` more
    /// starts in each (`--resume` after a fix tries it again).
    pub before: std::collections::BTreeMap<String, u32>,
}

impl Sweep<'_> {
    /// Runs the pending trials to the end or until `stop`.
    pub fn run(&mut self, executor: &mut dyn Executor, stop: &AtomicBool) -> anyhow::Result<()> {
        let progress = Progress::new(self);
        let started = Instant::now();
        let mut stopping: Option<Instant> = None;
        loop {
            for (id, ended) in executor.poll() {
                self.ended(&id, ended, stopping.is_some(), &progress)?;
            }
            if stop.load(Ordering::Relaxed) && stopping.is_none() {
                progress.say("stopping: the running trials checkpoint and stay pending");
                executor.stop_all();
                stopping = Some(Instant::now());
            }
            if let Some(since) = stopping {
                if executor.running() == 0 {
                    break;
                }
                if since.elapsed() > Duration::from_secs(300) {
                    anyhow::bail!("trials still running 300 s after the stop");
                }
            } else {
                while executor.running() < self.spec.parallel {
                    let Some(trial) = self.next_ready() else {
                        break;
                    };
                    self.start(executor, &trial, &progress)?;
                }
                if executor.running() == 0 {
                    break;
                }
            }
            progress.update(self, started);
            std::thread::sleep(Duration::from_millis(250));
        }
        progress.finish();
        Ok(())
    }

    /// The first pending training trial, else the first pending decision-time trial whose
    /// model is trained; a trial whose model failed for good fails with it. Models go first
    /// so that every core trains one while there are models left, and the evaluations fill
    /// the slots after: in seed order, a third seed's model waited behind the first two
    /// seeds' evaluations and then trained alone.
    fn next_ready(&mut self) -> Option<Trial> {
        let pending =
            |ledger: &Ledger, id: &str| ledger.get(id).map(|r| r.state) == Some(State::Pending);
        if let Some(trial) = self
            .trials
            .iter()
            .find(|t| t.kind == TrialKind::Train && pending(&self.ledger, &t.id))
        {
            return Some(trial.clone());
        }
        for trial in &self.trials {
            if !pending(&self.ledger, &trial.id) {
                continue;
            }
            match &trial.kind {
                TrialKind::Train => return Some(trial.clone()),
                TrialKind::Evaluate { model } => match self.ledger.get(model).map(|r| r.state) {
                    Some(State::Done) => return Some(trial.clone()),
                    Some(State::Failed) => {
                        let record = self.ledger.get_mut(&trial.id);
                        record.state = State::Failed;
                        record.reason = format!("its model trial {model} failed");
                        let _ = self.ledger.save();
                    }
                    _ => {}
                },
            }
        }
        None
    }

    fn start(
        &mut self,
        executor: &mut dyn Executor,
        trial: &Trial,
        progress: &Progress,
    ) -> anyhow::Result<()> {
        let run_dir = self.dir.join("runs").join(&trial.id);
        let resume = trial.kind == TrialKind::Train && has_checkpoint(&run_dir);
        let record = self.ledger.get_mut(&trial.id);
        record.attempts += 1;
        record.state = State::Running;
        record.started = now();
        record.ended.clear();
        let launch = Launch {
            id: trial.id.clone(),
            run_dir,
            attempt: record.attempts,
            args: (self.arguments)(trial, resume),
        };
        self.ledger.save()?;
        let how = if resume {
            "resumed from its checkpoint"
        } else {
            "started"
        };
        self.log(&format!("{} {how} (attempt {})", trial.id, launch.attempt))?;
        progress.say(&format!("{} {how} (attempt {})", trial.id, launch.attempt));
        if let Err(e) = executor.start(&launch) {
            self.ended(&trial.id, Ended::Failed(format!("{e:#}")), false, progress)?;
        }
        Ok(())
    }

    fn ended(
        &mut self,
        id: &str,
        ended: Ended,
        stopping: bool,
        progress: &Progress,
    ) -> anyhow::Result<()> {
        let finished = self
            .dir
            .join("runs")
            .join(id)
            .join("scorecard.json")
            .is_file();
        let retries = self.spec.retries + self.before.get(id).copied().unwrap_or(0);
        let record = self.ledger.get_mut(id);
        record.ended = now();
        let message = match ended {
            Ended::Exited if finished => {
                record.state = State::Done;
                record.reason.clear();
                format!("{id} done")
            }
            Ended::Exited => {
                record.state = State::Pending;
                record.reason = "stopped before the end; continues from its checkpoint".into();
                format!("{id} stopped; it continues from its checkpoint on --resume")
            }
            Ended::Failed(reason) => {
                record.reason = reason.clone();
                if stopping {
                    record.state = State::Pending;
                    format!("{id} ended with the stop: {reason}")
                } else if record.attempts <= retries {
                    record.state = State::Pending;
                    format!(
                        "{id} failed (attempt {}), will retry: {reason}",
                        record.attempts
                    )
                } else {
                    record.state = State::Failed;
                    format!(
                        "{id} failed (attempt {}, no retries left): {reason}",
                        record.attempts
                    )
                }
            }
        };
        // The ledger first: it is what a resumed sweep trusts. A kill between the two leaves
        // sweep.log a line short, never a done trial pending again.
        self.ledger.save()?;
        self.log(&message)?;
        progress.say(&message);
        Ok(())
    }

    /// One line of `DIR/sweep.log`.
    fn log(&self, line: &str) -> anyhow::Result<()> {
        super::ledger::log_line(self.dir, line)
    }
}

/// The `armprior` arguments of a trial's start, whichever backend runs it: `runs` is the
/// sweep's `runs/` folder as the trial sees it, `connect` the endpoint of the live table (none:
/// the trial publishes its scorecards to no one but its files).
pub fn trial_arguments(
    trial: &Trial,
    resume: bool,
    runs: &Path,
    connect: Option<&str>,
) -> Vec<String> {
    let run_dir = runs.join(&trial.id);
    let path = |p: &Path| p.display().to_string();
    let mut args: Vec<String> = match &trial.kind {
        TrialKind::Train if resume => vec!["train".into(), "--resume".into(), path(&run_dir)],
        TrialKind::Train => vec![
            "train".into(),
            "--config".into(),
            path(&run_dir.join("trial.toml")),
            "--out".into(),
            path(&run_dir),
        ],
        TrialKind::Evaluate { model } => {
            return vec![
                "eval".into(),
                "--policy".into(),
                path(&runs.join(model)),
                "--config".into(),
                path(&run_dir.join("trial.toml")),
                "--out".into(),
                path(&run_dir),
            ]
        }
    };
    args.extend(["--run".into(), trial.id.clone()]);
    if let Some(connect) = connect {
        args.extend(["--connect".into(), connect.to_owned()]);
    }
    args
}

/// Whether a trial's run folder holds a checkpoint to continue from.
pub fn has_checkpoint(run_dir: &Path) -> bool {
    run_dir.join("checkpoint").join("counters.json").is_file()
        || run_dir.join("checkpoint.old").is_dir()
}

/// The last row of a run's learning curve: environment steps and the latest evaluation's
/// success rate (read from `metrics.csv`, which every backend's trial writes).
pub fn latest(run_dir: &Path) -> Option<(u64, Option<f64>)> {
    let curve = Curve::read(&run_dir.join("metrics.csv")).ok()?;
    Some((curve.rows.last()?.env_steps, curve.latest_eval()))
}

/// One bar for the sweep (trials done / running / failed / pending and the ETA) and one line
/// per running trial (its step and latest evaluation). Drawn on stderr when it is a terminal;
/// event lines are printed either way.
struct Progress {
    multi: MultiProgress,
    bar: ProgressBar,
    lines: std::cell::RefCell<std::collections::BTreeMap<String, ProgressBar>>,
    total_steps: f64,
}

impl Progress {
    fn new(sweep: &Sweep) -> Self {
        let multi = MultiProgress::with_draw_target(ProgressDrawTarget::stderr());
        let bar = multi.add(ProgressBar::new(1000));
        bar.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {msg} (ETA {eta})")
                .expect("a valid template")
                .progress_chars("=> "),
        );
        let total_steps = sweep.trials.iter().map(trial_weight).sum::<f64>().max(1.0);
        Self {
            multi,
            bar,
            lines: Default::default(),
            total_steps,
        }
    }

    fn say(&self, line: &str) {
        if self.bar.is_hidden() {
            eprintln!("{line}");
        } else {
            self.bar.println(line);
        }
    }

    fn update(&self, sweep: &Sweep, _started: Instant) {
        let l = &sweep.ledger;
        let mut done = 0.0;
        let mut lines = self.lines.borrow_mut();
        for trial in &sweep.trials {
            let Some(record) = l.get(&trial.id) else {
                continue;
            };
            match record.state {
                State::Done => done += trial_weight(trial),
                State::Running => {
                    let run_dir = sweep.dir.join("runs").join(&trial.id);
                    let (steps, eval) = latest(&run_dir).unwrap_or((0, None));
                    let total = trial.config.train.steps;
                    if trial.kind == TrialKind::Train {
                        done += steps.min(total) as f64;
                    }
                    let line = lines.entry(trial.id.clone()).or_insert_with(|| {
                        let line = self.multi.add(ProgressBar::new_spinner());
                        line.set_style(
                            ProgressStyle::with_template("  {msg}").expect("a valid template"),
                        );
                        line
                    });
                    line.set_message(match trial.kind {
                        TrialKind::Train => format!(
                            "{}: {steps}/{total} steps{}",
                            trial.id,
                            eval.map_or(String::new(), |e| format!(", eval {:.0}%", 100.0 * e))
                        ),
                        TrialKind::Evaluate { .. } => format!("{}: evaluating", trial.id),
                    });
                }
                _ => {}
            }
        }
        lines.retain(|id, line| {
            let running = l.get(id).map(|r| r.state) == Some(State::Running);
            if !running {
                line.finish_and_clear();
                self.multi.remove(line);
            }
            running
        });
        self.bar
            .set_position((1000.0 * done / self.total_steps).round() as u64);
        self.bar.set_message(format!(
            "{} done, {} running, {} failed, {} pending",
            l.count(State::Done),
            l.count(State::Running),
            l.count(State::Failed),
            l.count(State::Pending)
        ));
    }

    fn finish(&self) {
        for line in self.lines.borrow().values() {
            line.finish_and_clear();
        }
        self.bar.finish_and_clear();
    }
}

/// A trial's share of the sweep's work, in environment steps, for the ETA only. An evaluation
/// counts as a twentieth of a training run: a rough guess, and a wrong one only skews the ETA.
fn trial_weight(trial: &Trial) -> f64 {
    match trial.kind {
        TrialKind::Train => trial.config.train.steps as f64,
        TrialKind::Evaluate { .. } => trial.config.train.steps as f64 / 20.0,
    }
}
