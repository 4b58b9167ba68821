//! Helpers the process-level tests share: free ports, child processes that die with the
//! test, and a tiny training config.

#![allow(dead_code)]

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A training config small enough for a test: 32-unit networks, learning after 400 steps,
/// a 2x4 grid, frequent logs, evaluations and checkpoints.
pub const TINY: &str = "\
[sac]
hidden = 32
batch_size = 64
learning_starts = 400
weight_publish_period = 10

[train]
actors = 2
eval_period = 600
log_period = 200
checkpoint_period = 400

[eval]
rings = 2
sectors = 4

[bus]
metrics_period = 0.2
";

pub fn write_tiny(dir: &Path) -> String {
    let path = dir.join("tiny.toml");
    std::fs::write(&path, TINY).unwrap();
    path.to_str().unwrap().to_owned()
}

/// 16-unit model, 4-step horizon of 30 candidates, training after 200 steps at 0.5 model
/// steps per transition, a 1x2 grid.
pub const TINY_PLANET: &str = "\
[train]
algo = \"planet\"
actors = 1
eval_period = 400
log_period = 200
checkpoint_period = 400

[planet.model]
deterministic = 16
stochastic = 4
hidden = 16

[planet.train]
batch_size = 8
chunk_length = 10
learning_starts = 200
update_to_data_ratio = 0.5
weight_publish_period = 10

[planet.search]
horizon = 4
iterations = 2
candidates = 30
top_k = 5

[eval]
rings = 1
sectors = 2

[bus]
metrics_period = 0.2
";

pub fn write_tiny_planet(dir: &Path) -> String {
    let path = dir.join("planet.toml");
    std::fs::write(&path, TINY_PLANET).unwrap();
    path.to_str().unwrap().to_owned()
}

/// A loopback port nothing listens on right now.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A child process killed when dropped, its stderr kept in a file for failure messages.
pub struct Proc {
    pub name: String,
    pub child: Child,
    log: std::path::PathBuf,
}

impl Proc {
    pub fn spawn<S: AsRef<std::ffi::OsStr>>(name: &str, dir: &Path, args: &[S]) -> Self {
        let log = dir.join(format!("{name}.log"));
        let child = Command::new(env!("CARGO_BIN_EXE_armprior"))
            .args(args)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .expect("the armprior binary starts");
        Self {
            name: name.to_owned(),
            child,
            log,
        }
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits for the process to exit on its own and asserts it succeeded.
    pub fn wait_success(&mut self, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                assert!(
                    status.success(),
                    "{} failed ({status}):\n{}",
                    self.name,
                    self.log()
                );
                return;
            }
            if Instant::now() > deadline {
                panic!(
                    "{} still running after {timeout:?}:\n{}",
                    self.name,
                    self.log()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Sends `signal` to the process: SIGSTOP freezes it (it sends nothing more, yet its
    /// sessions stay open until it is killed), SIGINT asks it to stop as Ctrl-C does.
    pub fn signal(&self, signal: libc::c_int) {
        let pid = libc::pid_t::try_from(self.child.id()).expect("a pid fits pid_t");
        // SAFETY: kill(2) on our own child's pid; it has no memory effects here.
        let sent = unsafe { libc::kill(pid, signal) };
        assert_eq!(sent, 0, "signal {signal} to {}", self.name);
    }

    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A role's own arguments, then the ones that say where its run is (`--connect ... --run ...`).
pub fn role_args(own: &[&str], bus: &[&str]) -> Vec<String> {
    own.iter().chain(bus).map(|s| s.to_string()).collect()
}

/// Polls `f` until it returns `Some`, failing with `what` after `timeout`.
pub fn eventually<T>(timeout: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        if Instant::now() > deadline {
            panic!("timed out waiting for {what}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Waits until something accepts TCP connections on `127.0.0.1:port`.
pub fn wait_for_port(port: u16, timeout: Duration) {
    eventually(timeout, &format!("a listener on port {port}"), || {
        std::net::TcpStream::connect(("127.0.0.1", port)).ok()
    });
}

/// Runs the armprior binary to completion and asserts it succeeded; returns its stdout.
pub fn armprior_ok(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args(args)
        .output()
        .expect("the armprior binary runs");
    assert!(
        out.status.success(),
        "armprior {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The env_steps column of a run folder's `metrics.csv`.
pub fn curve_steps(run: &Path) -> Vec<u64> {
    let text = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect()
}

/// Resumes the tiny run in `run` (checkpointed at `at` steps) for 600 more steps and checks
/// that it trained each step exactly once: UTD 1 after the tiny config's 400 learning-start
/// steps over both parts, and one learning curve, strictly increasing, ending at the target.
/// Returns the curve's step column.
pub fn resume_600_more_and_check(run: &Path, at: u64) -> Vec<u64> {
    let target = (at + 600).to_string();
    armprior_ok(&[
        "train",
        "--resume",
        run.to_str().unwrap(),
        "--steps",
        &target,
    ]);
    let text = std::fs::read_to_string(run.join("checkpoint/counters.json")).unwrap();
    let end: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(end["env_steps"].as_u64(), Some(at + 600), "{end}");
    assert_eq!(end["updates"].as_u64(), Some(at + 600 - 400), "{end}");
    let steps = curve_steps(run);
    assert!(steps.windows(2).all(|w| w[0] < w[1]), "{steps:?}");
    assert_eq!(steps.last(), Some(&(at + 600)), "{steps:?}");
    steps
}
