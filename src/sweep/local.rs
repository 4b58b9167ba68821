//! The local backend: each trial is a child process of this same binary (`armprior train`, or
//! `armprior eval` for a PlaNet decision-time trial), its output appended to
//! `runs/<id>/trial.log`. A child gets SIGTERM when the sweep dies, however it dies
//! (`PR_SET_PDEATHSIG`), so a killed sweep leaves no trial training behind it; the child then
//! checkpoints, and the resumed sweep continues it from there.

use std::collections::BTreeMap;
use std::fs::File;
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context as _;

use super::run::{Ended, Executor, Launch};

pub struct Local {
    exe: PathBuf,
    children: BTreeMap<String, (Child, PathBuf)>,
}

impl Local {
    pub fn new() -> anyhow::Result<Self> {
        Ok(Self {
            exe: std::env::current_exe().context("finding the armprior binary")?,
            children: BTreeMap::new(),
        })
    }
}

impl Executor for Local {
    fn start(&mut self, launch: &Launch) -> anyhow::Result<()> {
        let run_dir = &launch.run_dir;
        wait_for_lock(run_dir)?;
        let log = run_dir.join("trial.log");
        let header = format!(
            "--- attempt {} at {}: armprior {}",
            launch.attempt,
            super::ledger::now(),
            launch.args.join(" ")
        );
        let child = spawn_logged(&self.exe, &launch.args, &log, &header)?;
        self.children.insert(launch.id.clone(), (child, log));
        Ok(())
    }

    fn poll(&mut self) -> Vec<(String, Ended)> {
        let mut ended = Vec::new();
        self.children
            .retain(|id, (child, log)| match child.try_wait() {
                Ok(None) => true,
                Ok(Some(status)) => {
                    let outcome = if status.success() {
                        Ended::Exited
                    } else {
                        Ended::Failed(failure_reason(log, &status.to_string()))
                    };
                    ended.push((id.clone(), outcome));
                    false
                }
                Err(e) => {
                    ended.push((id.clone(), Ended::Failed(format!("waiting for it: {e}"))));
                    false
                }
            });
        ended
    }

    fn stop_all(&mut self) {
        for (child, _) in self.children.values() {
            if let Ok(pid) = i32::try_from(child.id()) {
                // SAFETY: kill(2) on our own child's pid.
                unsafe {
                    libc::kill(pid, libc::SIGTERM);
                }
            }
        }
    }

    fn running(&self) -> usize {
        self.children.len()
    }
}

/// Starts `exe args` with its output appended to `log`, after the line `header`. The child gets
/// SIGTERM when this process dies, however it dies (`PR_SET_PDEATHSIG`), and then
/// checkpoints: a sweep's local trial, or a Slurm task's trial.
pub(crate) fn spawn_logged(
    exe: &Path,
    args: &[String],
    log: &Path,
    header: &str,
) -> anyhow::Result<Child> {
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .with_context(|| format!("opening {}", log.display()))?;
    use std::io::Write as _;
    writeln!(file, "{header}")?;
    let mut command = Command::new(exe);
    command
        .args(args)
        .stdin(Stdio::null())
        .stdout(file.try_clone()?)
        .stderr(file);
    // SAFETY: prctl is async-signal-safe and touches only the child's own state.
    unsafe {
        command.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    command
        .spawn()
        .with_context(|| format!("starting {}", exe.display()))
}

/// The last `error:` line the trial printed, or how it exited.
pub(crate) fn failure_reason(log: &Path, status: &str) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let attempt = text.rsplit("--- attempt ").next().unwrap_or_default();
    attempt
        .lines()
        .rev()
        .find(|l| l.starts_with("error:"))
        .map_or_else(|| status.to_owned(), |l| l.trim().to_owned())
}

/// A run folder is written by one `armprior train` at a time (it holds `DIR/.lock`). A trial
/// the sweep restarts may still be saving its checkpoint after SIGTERM: wait for it.
fn wait_for_lock(run_dir: &Path) -> anyhow::Result<()> {
    let path = run_dir.join(".lock");
    if !path.exists() {
        return Ok(());
    }
    let file = File::open(&path).with_context(|| format!("opening {}", path.display()))?;
    let deadline = Instant::now() + Duration::from_secs(180);
    loop {
        match file.try_lock() {
            Ok(()) => return Ok(()),
            Err(std::fs::TryLockError::WouldBlock) if Instant::now() < deadline => {
                std::thread::sleep(Duration::from_millis(200));
            }
            Err(e) => anyhow::bail!(
                "{} is still held by another armprior process ({e}); is an earlier sweep \
                 still running?",
                path.display()
            ),
        }
    }
}
