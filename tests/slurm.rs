//! `armprior sweep --backend slurm` on a real one-node Slurm cluster that the test starts
//! itself (Debian's slurm-wlm and munge, which scripts/setup.sh installs): munged, slurmctld
//! and slurmd run as root from a temporary folder, on ports of their own, without an
//! accounting database. A 4-trial sweep runs from a relocated bundle (deploy/bundle.sh), two
//! trials at a time; one running trial is requeued mid-way (`scontrol requeue`), the watcher
//! is SIGKILLed and resumed, and the test checks that every trial was done once, the requeued
//! one continued from its checkpoint on one learning curve, nothing ran twice at once and
//! nothing queued or running was submitted again. Then `sweep --cancel` and a resume, and a
//! trial that reaches its time limit, checkpoints, requeues itself and continues. Every daemon is stopped by its PID and no
//! job is left behind, whatever the outcome.

mod support;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use support::{curve_steps, eventually, write_tiny};

/// A one-node cluster in a temporary folder; dropping it cancels every job and stops the
/// daemons.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    /// The cluster `deploy/slurm-one-node.sh` starts (it checks what the cluster needs: the
    /// packages, root, Slurm's default ports free), pinned to 2 CPUs and 16 GB whatever the
    /// machine, with `cred_expire` at 15 s: it is also how long Slurm holds a requeued job
    /// before it runs again (slurm.conf(5)), 120 s by default, which the two requeues below
    /// would only wait out. 15 s still outlasts a batch launch here by far.
    fn start(dir: &Path) -> Self {
        let out = Command::new(one_node_script())
            .arg("start")
            .arg(dir)
            .env("SLURM_ONE_NODE_CPUS", "2")
            .env("SLURM_ONE_NODE_MEMORY_MB", "16000")
            .env("SLURM_ONE_NODE_CRED_EXPIRE", "15")
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "deploy/slurm-one-node.sh start: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        Self {
            dir: dir.to_owned(),
            conf: dir.join("slurm.conf"),
        }
    }

    /// A Slurm command (or armprior) talking to this cluster.
    fn command(&self, program: &str) -> Command {
        let mut command = Command::new(program);
        command.env("SLURM_CONF", &self.conf);
        command
    }

    fn output(&self, program: &str, args: &[&str]) -> String {
        let out = self.command(program).args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{program} {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// Sets `MaxArraySize` (array indices 0 to `n` - 1) and has the daemons read it.
    fn set_max_array_size(&self, n: usize) {
        let conf = std::fs::read_to_string(&self.conf).unwrap();
        std::fs::write(&self.conf, format!("{conf}MaxArraySize={n}\n")).unwrap();
        self.output("scontrol", &["reconfigure"]);
        eventually(Duration::from_secs(30), "the new MaxArraySize", || {
            self.output("scontrol", &["show", "config"])
                .lines()
                .any(|l| {
                    l.split_whitespace().collect::<Vec<_>>()
                        == ["MaxArraySize", "=", &n.to_string()]
                })
                .then_some(())
        });
    }

    /// Waits (up to a minute) until no job is queued or running.
    fn wait_until_empty(&self) {
        eventually(Duration::from_secs(60), "the queue to empty", || {
            std::thread::sleep(Duration::from_millis(200));
            self.queue().is_empty().then_some(())
        });
    }

    /// squeue's tasks: (job_task, state).
    fn queue(&self) -> Vec<(String, String)> {
        self.output("squeue", &["-h", "-r", "-o", "%F_%K|%T"])
            .lines()
            .filter_map(|l| l.split_once('|'))
            .map(|(a, b)| (a.to_owned(), b.to_owned()))
            .collect()
    }
}

/// The processes whose command line holds `needle` (one of its arguments), from /proc.
fn processes_with(needle: &str) -> Vec<i32> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|entry| {
            let pid: i32 = entry.file_name().to_str()?.parse().ok()?;
            let cmdline = std::fs::read(entry.path().join("cmdline")).ok()?;
            cmdline
                .split(|&b| b == 0)
                .any(|arg| arg == needle.as_bytes())
                .then_some(pid)
        })
        .collect()
}

fn signal_all(pids: &[i32], signal: libc::c_int) {
    for &pid in pids {
        // SAFETY: kill(2) on a trial process this test's cluster started.
        unsafe {
            libc::kill(pid, signal);
        }
    }
}

fn one_node_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/slurm-one-node.sh")
}

impl Drop for Cluster {
    /// Cancels every job and stops the daemons (`deploy/slurm-one-node.sh stop`).
    fn drop(&mut self) {
        let _ = Command::new(one_node_script())
            .arg("stop")
            .arg(&self.dir)
            .status();
    }
}

/// A trial's attempts as (job, restart, time, event, detail), from its slurm-attempts.csv.
fn attempts(run: &Path) -> Vec<(String, u32, String, String, String)> {
    let Ok(mut reader) = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_path(run.join("slurm-attempts.csv"))
    else {
        return Vec::new();
    };
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            (
                r[0].to_owned(),
                r[2].parse().unwrap(),
                r[4].to_owned(),
                r[5].to_owned(),
                r[6].to_owned(),
            )
        })
        .collect()
}

fn ledger_of(dir: &Path) -> BTreeMap<String, (String, u32, u32)> {
    let mut reader = csv::Reader::from_path(dir.join("trials.csv")).unwrap();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            (
                r[0].to_owned(),
                (
                    r[1].to_owned(),
                    r[2].parse().unwrap(),
                    r[6].parse().unwrap(),
                ),
            )
        })
        .collect()
}

/// A watcher process, killed when dropped (a failed assertion leaves none behind).
struct Watcher(Child);

impl Watcher {
    fn try_wait(&mut self) -> std::io::Result<Option<std::process::ExitStatus>> {
        self.0.try_wait()
    }

    /// SIGKILL, and waits for it.
    fn kill(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Drop for Watcher {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The watcher, its output in a file.
fn watcher(cluster: &Cluster, exe: &Path, dir: &Path, args: &[&str], log: &str) -> Watcher {
    Watcher(
        cluster
            .command(exe.to_str().unwrap())
            .args(args)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(dir.join(log)).unwrap())
            .spawn()
            .unwrap(),
    )
}

#[test]
fn a_slurm_sweep_requeued_and_its_watcher_killed_ends_with_every_trial_done_once() {
    let tmp = tempfile::tempdir().unwrap();
    let cluster = Cluster::start(&tmp.path().join("cluster"));
    // Each part's start, with the time since the test began (shown with --nocapture, or
    // when the test fails): what the test's minutes go to.
    let began = std::time::Instant::now();
    let phase = |name: &str| eprintln!("{:>6.1} s: {name}", began.elapsed().as_secs_f64());
    phase("requeue and a killed watcher");
    // The sweep runs from a bundle moved away from the checkout, as on a cluster's shared
    // filesystem.
    let bundle = tmp.path().join("bundle");
    let status = Command::new(concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/bundle.sh"))
        .arg(&bundle)
        .args(["--binary", env!("CARGO_BIN_EXE_armprior")])
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "deploy/bundle.sh failed");
    let exe = bundle.join("bin/armprior");
    let config = write_tiny(tmp.path());
    let dir = tmp.path().join("sweep");
    let dir_arg = dir.to_str().unwrap();
    let mut first = watcher(
        &cluster,
        &exe,
        tmp.path(),
        &[
            "sweep",
            "--backend",
            "slurm",
            "--config",
            &config,
            "--costs",
            "none,energy",
            "--weights",
            "0.1",
            "--seeds",
            "1,2",
            "--steps",
            "3000",
            "--parallel",
            "2",
            "--out",
            dir_arg,
        ],
        "watcher-1.log",
    );
    let watcher_log =
        |name: &str| std::fs::read_to_string(tmp.path().join(name)).unwrap_or_default();

    // One array of the 4 trials, 2 at a time: requeue a running one once it checkpointed
    // part of the way.
    let (requeued, task) = eventually(
        Duration::from_secs(600),
        "a running trial part of the way",
        || {
            if let Ok(Some(status)) = first.try_wait() {
                panic!(
                    "the watcher exited ({status}):\n{}",
                    watcher_log("watcher-1.log")
                );
            }
            std::thread::sleep(Duration::from_millis(500));
            let queue = cluster.queue();
            let running: Vec<&(String, String)> =
                queue.iter().filter(|q| q.1 == "RUNNING").collect();
            assert!(running.len() <= 2, "more than 2 trials at once: {queue:?}");
            let trials = std::fs::read_to_string(dir.join("slurm/sub-0.trials")).ok()?;
            running.iter().find_map(|(job_task, _)| {
                let index: usize = job_task.rsplit('_').next()?.parse().ok()?;
                let id = trials.lines().nth(index)?.to_owned();
                let counters = std::fs::read_to_string(
                    dir.join("runs").join(&id).join("checkpoint/counters.json"),
                )
                .ok()?;
                let v: serde_json::Value = serde_json::from_str(&counters).ok()?;
                (v["env_steps"].as_u64()? < 2400).then(|| (id, job_task.clone()))
            })
        },
    );
    cluster.output("scontrol", &["requeue", &task]);
    // The watcher dies without a word; the jobs go on.
    first.kill();
    let queued_at_kill = cluster.queue();
    assert!(
        !queued_at_kill.is_empty(),
        "killing the watcher ended the jobs"
    );
    // --status shows each trial's Slurm state beside the ledger's, from the queue.
    let status = cluster
        .command(exe.to_str().unwrap())
        .args(["sweep", "--status", dir_arg])
        .output()
        .unwrap();
    let status = String::from_utf8_lossy(&status.stdout);
    assert!(
        status
            .lines()
            .any(|l| l.contains(&requeued) && l.contains("[slurm: ") && l.contains(&task)),
        "{status}"
    );

    let mut second = watcher(
        &cluster,
        &exe,
        tmp.path(),
        &["sweep", "--resume", dir_arg],
        "watcher-2.log",
    );
    let status = eventually(
        Duration::from_secs(1800),
        "the resumed sweep to end",
        || second.try_wait().unwrap(),
    );
    assert!(
        status.success(),
        "the resumed watcher failed:\n{}",
        watcher_log("watcher-2.log")
    );

    // Nothing queued or running was submitted again: the one array holds every trial.
    let submissions = std::fs::read_to_string(dir.join("slurm/submissions.csv")).unwrap();
    assert_eq!(submissions.lines().count(), 2, "{submissions}");
    let script = std::fs::read_to_string(dir.join("slurm/sub-0.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0-3%2\n"), "{script}");

    let ledger = ledger_of(&dir);
    assert_eq!(ledger.len(), 4);
    for (id, (state, starts, requeues)) in &ledger {
        let run = dir.join("runs").join(id);
        assert_eq!(state, "done", "{id}");
        assert!(run.join("scorecard.json").is_file(), "{id}");
        let events = attempts(&run);
        let (want_starts, want_requeues) = if *id == requeued { (2, 1) } else { (1, 0) };
        assert_eq!(
            (*starts, *requeues),
            (want_starts, want_requeues),
            "{id}: {events:?}"
        );
        // Never twice at once: each start follows the end of the one before.
        let kinds: Vec<&str> = events.iter().map(|e| e.3.as_str()).collect();
        let expected: &[&str] = if *id == requeued {
            &["started", "stopped", "started", "done"]
        } else {
            &["started", "done"]
        };
        assert_eq!(kinds, expected, "{id}: {events:?}");
        assert!(
            events.windows(2).all(|w| w[0].2 <= w[1].2),
            "{id}: {events:?}"
        );
        if *id == requeued {
            // The same job, run again by Slurm, continued from the checkpoint.
            assert_eq!(events[2].0, events[0].0);
            assert_eq!(events[2].1, 1);
            assert_eq!(events[2].4, "resumed from its checkpoint");
        }
        // One learning curve, strictly increasing, ending at the budget: no step twice.
        let steps = curve_steps(&run);
        assert!(steps.windows(2).all(|w| w[0] < w[1]), "{id}: {steps:?}");
        assert_eq!(steps.last(), Some(&3000), "{id}: {steps:?}");
    }

    // The results as the local backend writes them: one row a trial, the table beside.
    let results = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    assert_eq!(results.lines().count(), 5, "{results}");
    assert!(results.starts_with("id,"), "{results}");
    let table = std::fs::read_to_string(dir.join("table.md")).unwrap();
    for id in ledger.keys() {
        assert!(
            table.contains(id.as_str()) || results.contains(id.as_str()),
            "{id}"
        );
    }
    // The watcher ends once every task has left the queue; nothing is left for the next part.
    cluster.wait_until_empty();

    phase("cancel");
    // `sweep --cancel` cancels on purpose: the running trial checkpoints, the queued one is
    // withdrawn (not a failure), and --resume submits both again.
    let dir = tmp.path().join("cancelled");
    let dir_arg = dir.to_str().unwrap();
    let mut third = watcher(
        &cluster,
        &exe,
        tmp.path(),
        &[
            "sweep",
            "--backend",
            "slurm",
            "--config",
            &config,
            "--costs",
            "none",
            "--seeds",
            "1,2",
            "--steps",
            "3000",
            "--parallel",
            "1",
            "--retries",
            "0",
            "--out",
            dir_arg,
        ],
        "watcher-3.log",
    );
    // The trial is frozen (SIGSTOP) as soon as it has checkpointed, until the cancel is in,
    // so that it is still running when the cancel reaches it: on a fast machine a 3000-step
    // trial could run from its first checkpoint to its end before `sweep --cancel` had
    // started, and was then done, not stopped.
    let (running, frozen) = eventually(Duration::from_secs(600), "a trial part of the way", || {
        std::thread::sleep(Duration::from_millis(100));
        let trials = std::fs::read_to_string(dir.join("slurm/sub-0.trials")).ok()?;
        trials.lines().find_map(|id| {
            let run = dir.join("runs").join(id);
            if !run.join("checkpoint/counters.json").is_file() {
                return None;
            }
            let pids = processes_with(&run.display().to_string());
            signal_all(&pids, libc::SIGSTOP);
            (!pids.is_empty()).then(|| (id.to_owned(), pids))
        })
    });
    let out = cluster
        .command(exe.to_str().unwrap())
        .args(["sweep", "--cancel", dir_arg])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Slurm has signalled the job once nothing of it is RUNNING; the trial then takes its
    // SIGTERM as soon as it runs again.
    eventually(
        Duration::from_secs(60),
        "the cancel to reach the job",
        || (!cluster.queue().iter().any(|q| q.1 == "RUNNING")).then_some(()),
    );
    signal_all(&frozen, libc::SIGCONT);
    let status = eventually(
        Duration::from_secs(60),
        "the watcher to see the cancel",
        || third.try_wait().unwrap(),
    );
    assert!(status.success(), "{}", watcher_log("watcher-3.log"));
    eventually(
        Duration::from_secs(120),
        "the cancelled jobs to end",
        || cluster.queue().is_empty().then_some(()),
    );
    for (id, (state, _, _)) in &ledger_of(&dir) {
        assert_eq!(state, "pending", "{id}");
    }
    let mut fourth = watcher(
        &cluster,
        &exe,
        tmp.path(),
        &["sweep", "--resume", dir_arg],
        "watcher-4.log",
    );
    let status = eventually(
        Duration::from_secs(1200),
        "the resumed sweep to end",
        || fourth.try_wait().unwrap(),
    );
    assert!(status.success(), "{}", watcher_log("watcher-4.log"));
    for (id, (state, starts, _)) in &ledger_of(&dir) {
        assert_eq!(state, "done", "{id}");
        let kinds: Vec<String> = attempts(&dir.join("runs").join(id))
            .into_iter()
            .map(|e| e.3)
            .collect();
        if *id == running {
            assert_eq!(kinds, ["started", "stopped", "started", "done"], "{id}");
            assert_eq!(*starts, 2);
        } else {
            assert_eq!(kinds, ["withdrawn", "started", "done"], "{id}");
            assert_eq!(*starts, 1);
        }
    }
    // The watcher ends once every task has left the queue; nothing is left for the next part.
    cluster.wait_until_empty();

    phase("time limit");
    // A time limit: signalled 60 s before its 3 minutes (Slurm may signal up to 60 s early,
    // so not in the first minute), the trial checkpoints and its task requeues the job,
    // which continues it from the checkpoint. Cancelled once it did.
    let dir = tmp.path().join("limited");
    let dir_arg = dir.to_str().unwrap();
    let _fifth = watcher(
        &cluster,
        &exe,
        tmp.path(),
        &[
            "sweep",
            "--backend",
            "slurm",
            "--config",
            &config,
            "--costs",
            "none",
            "--seeds",
            "1",
            "--steps",
            "1000000",
            "--time",
            "3",
            "--signal-before",
            "60",
            "--out",
            dir_arg,
        ],
        "watcher-5.log",
    );
    let run = dir.join("runs/sac-torque-none-seed1");
    let events = eventually(
        Duration::from_secs(900),
        "a requeue at the time limit and its rerun",
        || {
            std::thread::sleep(Duration::from_millis(500));
            let events = attempts(&run);
            (events.len() >= 3).then_some(events)
        },
    );
    let kinds: Vec<&str> = events.iter().map(|e| e.3.as_str()).collect();
    assert_eq!(kinds[..3], ["started", "requeued", "started"], "{events:?}");
    assert_eq!(
        (events[2].0.as_str(), events[2].1),
        (events[0].0.as_str(), 1),
        "{events:?}"
    );
    assert_eq!(events[2].4, "resumed from its checkpoint");
    let out = cluster
        .command(exe.to_str().unwrap())
        .args(["sweep", "--cancel", dir_arg])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    eventually(Duration::from_secs(120), "the cancelled job to end", || {
        cluster.queue().is_empty().then_some(())
    });
    let steps = curve_steps(&run);
    assert!(steps.windows(2).all(|w| w[0] < w[1]), "{steps:?}");
    assert_eq!(
        ledger_of(&dir)["sac-torque-none-seed1"].2,
        1,
        "one requeue in the ledger"
    );

    phase("planet");
    // PlaNet: the model first, its decision-time evaluations after it (afterok), submitted
    // together.
    let config = support::write_tiny_planet(tmp.path());
    let dir = tmp.path().join("planet");
    let dir_arg = dir.to_str().unwrap();
    let mut sixth = watcher(
        &cluster,
        &exe,
        tmp.path(),
        &[
            "sweep",
            "--backend",
            "slurm",
            "--config",
            &config,
            "--costs",
            "none,energy",
            "--weights",
            "0.1",
            "--seeds",
            "1",
            "--steps",
            "600",
            "--out",
            dir_arg,
        ],
        "watcher-6.log",
    );
    let status = eventually(Duration::from_secs(900), "the PlaNet sweep to end", || {
        sixth.try_wait().unwrap()
    });
    assert!(status.success(), "{}", watcher_log("watcher-6.log"));
    let submissions = std::fs::read_to_string(dir.join("slurm/submissions.csv")).unwrap();
    let model_job = submissions
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .nth(1)
        .unwrap()
        .to_owned();
    let script = std::fs::read_to_string(dir.join("slurm/sub-1.sbatch")).unwrap();
    assert!(
        script.contains(&format!("#SBATCH --dependency=afterok:{model_job}_0\n")),
        "{script}"
    );
    let runs = dir.join("runs");
    // The watcher was reachable, so the trial published to its live table.
    let log = std::fs::read_to_string(runs.join("planet-torque-model-seed1/trial.log")).unwrap();
    assert!(log.contains(" --connect tcp/"), "{log}");
    let model_done = attempts(&runs.join("planet-torque-model-seed1"))
        .into_iter()
        .find(|e| e.3 == "done")
        .expect("the model is done")
        .2;
    for id in ["planet-torque-none-seed1", "planet-torque-energy0.1-seed1"] {
        let events = attempts(&runs.join(id));
        let kinds: Vec<&str> = events.iter().map(|e| e.3.as_str()).collect();
        assert_eq!(kinds, ["started", "done"], "{id}");
        assert!(
            events[0].2 >= model_done,
            "{id} started before its model was done"
        );
        assert!(runs.join(id).join("scorecard.json").is_file(), "{id}");
    }
    cluster.wait_until_empty();

    phase("reproduction");
    // A reproduction: each part's sweep on Slurm in turn, the paper's planner adopting the
    // model-based part's models when its turn comes, and the report written at the end.
    let dir = tmp.path().join("reproduction");
    let dir_arg = dir.to_str().unwrap();
    let mut reproduction = watcher(
        &cluster,
        &exe,
        tmp.path(),
        &[
            "reproduce",
            "--backend",
            "slurm",
            "--quick",
            "--setting",
            "paper",
            "--seeds",
            "1",
            "--parallel",
            "2",
            "--out",
            dir_arg,
        ],
        "reproduction.log",
    );
    let status = eventually(Duration::from_secs(1800), "the reproduction to end", || {
        reproduction.try_wait().unwrap()
    });
    assert!(status.success(), "{}", watcher_log("reproduction.log"));
    for (part, count) in [
        ("model-free", 16),
        ("model-based", 17),
        ("paper-planner", 7),
    ] {
        let part_dir = dir.join("paper").join(part);
        let ledger = ledger_of(&part_dir);
        assert_eq!(ledger.len(), count, "{part}");
        for (id, (state, starts, _)) in &ledger {
            if part == "paper-planner" && id.contains("-model-") {
                // Adopted from model-based/, never trained here.
                assert_eq!((state.as_str(), *starts), ("done", 0), "{part} {id}");
                continue;
            }
            assert_eq!((state.as_str(), *starts), ("done", 1), "{part} {id}");
            assert_eq!(
                attempts(&part_dir.join("runs").join(id))
                    .iter()
                    .map(|e| e.3.as_str())
                    .collect::<Vec<_>>(),
                ["started", "done"],
                "{part} {id} ran as a Slurm task"
            );
        }
    }
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("paper/paper-planner"), "{report}");
    cluster.wait_until_empty();

    phase("split array");
    // An array larger than the cluster's MaxArraySize goes in pieces, the second after the
    // first (afterany), so that the throttle still holds across them.
    cluster.set_max_array_size(2);
    let config = write_tiny(tmp.path());
    let dir = tmp.path().join("split");
    let dir_arg = dir.to_str().unwrap();
    let mut seventh = watcher(
        &cluster,
        &exe,
        tmp.path(),
        &[
            "sweep",
            "--backend",
            "slurm",
            "--config",
            &config,
            "--costs",
            "none",
            "--seeds",
            "1,2,3",
            "--steps",
            "600",
            "--parallel",
            "1",
            "--out",
            dir_arg,
        ],
        "watcher-7.log",
    );
    let status = eventually(Duration::from_secs(900), "the split sweep to end", || {
        let queue = cluster.queue();
        let running = queue.iter().filter(|q| q.1 == "RUNNING").count();
        assert!(running <= 1, "more than 1 trial at once: {queue:?}");
        std::thread::sleep(Duration::from_millis(200));
        seventh.try_wait().unwrap()
    });
    assert!(status.success(), "{}", watcher_log("watcher-7.log"));
    let submissions = std::fs::read_to_string(dir.join("slurm/submissions.csv")).unwrap();
    let first_job = submissions
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .nth(1)
        .unwrap()
        .to_owned();
    assert_eq!(submissions.lines().count(), 3, "{submissions}");
    let first = std::fs::read_to_string(dir.join("slurm/sub-0.sbatch")).unwrap();
    assert!(first.contains("#SBATCH --array=0-1%1\n"), "{first}");
    assert!(!first.contains("--dependency"), "{first}");
    let second = std::fs::read_to_string(dir.join("slurm/sub-1.sbatch")).unwrap();
    assert!(second.contains("#SBATCH --array=0-0\n"), "{second}");
    assert!(
        second.contains(&format!("#SBATCH --dependency=afterany:{first_job}\n")),
        "{second}"
    );
    for (id, (state, starts, _)) in &ledger_of(&dir) {
        assert_eq!((state.as_str(), *starts), ("done", 1), "{id}");
    }
    cluster.wait_until_empty();
    phase("end");
}
