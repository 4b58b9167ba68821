//! `armprior sweep` on the local backend, run as a user runs it: tiny trials, killed mid-way
//! and resumed; a trial whose own validation refuses its config, recorded and retried; bad
//! specs refused before anything runs; the live table read off the bus while it runs.

mod support;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, SystemTime};

use support::{armprior_ok, curve_steps, eventually, write_tiny, Proc};

/// `trials.csv` as (id, state, attempts, reason) rows; none while it does not exist yet.
fn ledger(dir: &Path) -> Vec<(String, String, u32, String)> {
    let Ok(mut reader) = csv::Reader::from_path(dir.join("trials.csv")) else {
        return Vec::new();
    };
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            (
                r[0].to_owned(),
                r[1].to_owned(),
                r[2].parse().unwrap(),
                r[5].to_owned(),
            )
        })
        .collect()
}

fn states(dir: &Path) -> Vec<String> {
    ledger(dir).into_iter().map(|r| r.1).collect()
}

fn modified(path: &Path) -> SystemTime {
    std::fs::metadata(path).unwrap().modified().unwrap()
}

#[test]
fn a_local_sweep_killed_mid_way_resumes_and_trains_every_trial_once() {
    let tmp = tempfile::tempdir().unwrap();
    let config = write_tiny(tmp.path());
    let dir = tmp.path().join("sweep");
    let dir_arg = dir.to_str().unwrap();
    let mut sweep = Proc::spawn(
        "sweep",
        tmp.path(),
        &[
            "sweep",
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
    );
    // Kill it (SIGKILL: no chance to clean up) once a trial is done and another has
    // checkpointed part of the way.
    let interrupted = eventually(
        Duration::from_secs(400),
        "a done and a checkpointed trial",
        || {
            let rows = ledger(&dir);
            rows.iter().any(|r| r.1 == "done").then_some(())?;
            rows.iter().find_map(|r| {
                let run = dir.join("runs").join(&r.0);
                let counters =
                    std::fs::read_to_string(run.join("checkpoint/counters.json")).ok()?;
                let v: serde_json::Value = serde_json::from_str(&counters).ok()?;
                (r.1 == "running" && v["env_steps"].as_u64()? < 3000).then(|| r.0.clone())
            })
        },
    );
    sweep.kill();
    let done_before: Vec<String> = ledger(&dir)
        .into_iter()
        .filter(|r| r.1 == "done")
        .map(|r| r.0)
        .collect();
    let stamps: Vec<SystemTime> = done_before
        .iter()
        .map(|id| modified(&dir.join("runs").join(id).join("scorecard.json")))
        .collect();
    // The trials it left running got SIGTERM when it died; the resumed sweep waits for
    // their checkpoints and continues them.
    armprior_ok(&["sweep", "--resume", dir_arg]);

    let rows = ledger(&dir);
    assert_eq!(rows.len(), 4, "{rows:?}");
    assert!(rows.iter().all(|r| r.1 == "done"), "{rows:?}");
    let log = std::fs::read_to_string(dir.join("sweep.log")).unwrap();
    for (id, stamp) in done_before.iter().zip(&stamps) {
        // A trial done before the kill is not trained again.
        assert_eq!(
            modified(&dir.join("runs").join(id).join("scorecard.json")),
            *stamp,
            "{id}"
        );
    }
    for r in &rows {
        let done = log
            .lines()
            .filter(|l| l.ends_with(&format!(" {} done", r.0)))
            .count();
        // The ledger records a trial done before sweep.log says so: a kill between the two
        // leaves a trial done (and not trained again, above) without its log line.
        let lines = if done_before.contains(&r.0) {
            0..=1
        } else {
            1..=1
        };
        assert!(lines.contains(&done), "{} done {done} times:\n{log}", r.0);
    }
    assert!(
        log.contains(&format!("{interrupted} resumed from its checkpoint")),
        "{log}"
    );
    // The interrupted trial trained each step once: one strictly increasing curve to 3000.
    let steps = curve_steps(&dir.join("runs").join(&interrupted));
    assert!(steps.windows(2).all(|w| w[0] < w[1]), "{steps:?}");
    assert_eq!(steps.last(), Some(&3000));

    // The results: a row per trial, Table 1 at w = 0.1, the plots.
    let results = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    assert_eq!(results.lines().count(), 1 + 4, "{results}");
    assert!(results
        .lines()
        .next()
        .unwrap()
        .contains("control_mean_mean"));
    let table = std::fs::read_to_string(dir.join("table.md")).unwrap();
    for row in [
        "## w = 0.1",
        "| human |",
        "| random |",
        "| baseline | 2 |",
        "| energy | 2 |",
    ] {
        assert!(table.contains(row), "{row:?} missing:\n{table}");
    }
    for plot in [
        "control_mean.svg",
        "velocity_peaks.svg",
        "curves-energy.svg",
        "curves-none.svg",
    ] {
        let svg = std::fs::read_to_string(dir.join("plots").join(plot)).unwrap();
        assert!(svg.contains("<svg") && svg.contains("cost weight") || plot.starts_with("curves"));
    }
    let status = armprior_ok(&["sweep", "--status", dir_arg]);
    assert!(
        status.contains("4 done, 0 running, 0 failed, 0 pending"),
        "{status}"
    );
}

#[test]
fn a_trial_its_own_validation_refuses_is_recorded_with_the_reason_and_retried() {
    let tmp = tempfile::tempdir().unwrap();
    let config = write_tiny(tmp.path());
    let dir = tmp.path().join("sweep");
    let dir_arg = dir.to_str().unwrap();
    let planned = armprior_ok(&[
        "sweep",
        "--plan",
        "--config",
        &config,
        "--costs",
        "none",
        "--seeds",
        "1,2",
        "--steps",
        "600",
        "--parallel",
        "1",
        "--retries",
        "1",
        "--out",
        dir_arg,
    ]);
    assert_eq!(
        planned.lines().collect::<Vec<_>>(),
        ["sac-torque-none-seed1", "sac-torque-none-seed2"]
    );
    assert!(states(&dir).iter().all(|s| s == "pending"));
    // Break the second trial's own config: its `armprior train` refuses it.
    let trial = dir.join("runs/sac-torque-none-seed2/trial.toml");
    let good = std::fs::read_to_string(&trial).unwrap();
    assert!(good.contains("batch_size = 64"));
    std::fs::write(&trial, good.replace("batch_size = 64", "batch_size = 0")).unwrap();

    let out = Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args(["sweep", "--resume", dir_arg])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("1 trials failed"), "{stderr}");
    let rows = ledger(&dir);
    assert_eq!(rows[0].1, "done", "{rows:?}");
    // Started once and retried once (--retries 1), then left failed with the trial's reason.
    assert_eq!((rows[1].1.as_str(), rows[1].2), ("failed", 2), "{rows:?}");
    assert!(rows[1].3.contains("batch_size"), "{rows:?}");
    let status = armprior_ok(&["sweep", "--status", dir_arg]);
    assert!(
        status.contains("failed   sac-torque-none-seed2") && status.contains("batch_size"),
        "{status}"
    );

    // Fixed, resumed: the failed trial runs again (and passes); the done one does not.
    std::fs::write(&trial, good).unwrap();
    let stamp = modified(&dir.join("runs/sac-torque-none-seed1/scorecard.json"));
    armprior_ok(&["sweep", "--resume", dir_arg]);
    let rows = ledger(&dir);
    assert_eq!((rows[1].1.as_str(), rows[1].2), ("done", 3), "{rows:?}");
    assert_eq!(rows[0].2, 1, "{rows:?}");
    assert_eq!(
        modified(&dir.join("runs/sac-torque-none-seed1/scorecard.json")),
        stamp
    );
}

#[test]
fn bad_sweep_specs_are_refused_before_anything_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("sweep");
    let dir_arg = dir.to_str().unwrap();
    let refused = |args: &[&str], expected: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_armprior"))
            .arg("sweep")
            .args(args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} ran");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    };
    let bad_config = tmp.path().join("bad.toml");
    std::fs::write(&bad_config, "[sac]\nbatch_size = 0\n").unwrap();
    let bad_config = bad_config.to_str().unwrap();
    let base = ["--seeds", "1", "--out", dir_arg];
    let with = |extra: &[&'static str]| -> Vec<String> {
        extra.iter().chain(&base).map(|s| s.to_string()).collect()
    };
    for (args, expected) in [
        (
            with(&["--costs", "enrgy", "--weights", "0.1"]),
            "unknown cost \"enrgy\"",
        ),
        (
            with(&["--costs", "energy", "--weights", "-0.1"]),
            "weight -0.1",
        ),
        (with(&["--costs", "energy"]), "the weight axis is empty"),
        (
            with(&["--costs", "", "--weights", "0.1"]),
            "the cost axis is empty",
        ),
        (
            with(&["--costs", "none", "--threads", "0"]),
            "--threads 0: each trial needs at least one libtorch thread",
        ),
        (
            with(&[
                "--costs",
                "energy",
                "--weights",
                "0.1",
                "--cost-warmup=-0.5",
            ]),
            "sac.cost_warmup = -0.5",
        ),
        (
            with(&["--costs", "none", "--partition", "cpu"]),
            "go with --backend slurm",
        ),
        (
            with(&[
                "--costs",
                "none",
                "--backend",
                "slurm",
                "--partition",
                "cpu\n#SBATCH --uid=0",
            ]),
            "give a name of letters, digits",
        ),
        (
            with(&[
                "--costs",
                "none",
                "--backend",
                "slurm",
                "--sbatch=--array=0-9",
            ]),
            "the slurm backend sets --array itself",
        ),
    ] {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(&args, expected);
    }
    refused(
        &[
            "--costs", "none", "--config", bad_config, "--seeds", "1", "--out", dir_arg,
        ],
        "batch_size",
    );
    assert!(!dir.exists(), "a refused sweep wrote its folder");
    // A folder that holds another sweep.
    armprior_ok(&[
        "sweep", "--plan", "--costs", "none", "--seeds", "1", "--out", dir_arg,
    ]);
    let ledger_before = std::fs::read_to_string(dir.join("trials.csv")).unwrap();
    refused(
        &["--costs", "none", "--seeds", "2", "--out", dir_arg],
        "already holds a sweep: continue it with `armprior sweep --resume",
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("trials.csv")).unwrap(),
        ledger_before
    );
    refused(
        &["--resume", tmp.path().to_str().unwrap()],
        "holds no sweep",
    );
}

/// Two sweeps on one machine, each at `--parallel 1`, gave each trial every core's libtorch
/// threads and ran at a fifth of their speed; `--threads` is what the user sets then.
#[test]
fn sweep_threads_sets_every_trials_libtorch_threads_and_eval_workers() {
    let tmp = tempfile::tempdir().unwrap();
    let trial_threads = |dir: &Path| -> Vec<(i64, i64)> {
        let runs = dir.join("runs");
        let mut found: Vec<(i64, i64)> = std::fs::read_dir(&runs)
            .unwrap()
            .map(|entry| {
                let text =
                    std::fs::read_to_string(entry.unwrap().path().join("trial.toml")).unwrap();
                let config: toml::Table = toml::from_str(&text).unwrap();
                (
                    config["train"]["torch_threads"].as_integer().unwrap(),
                    config["eval"]["workers"].as_integer().unwrap(),
                )
            })
            .collect();
        found.sort_unstable();
        found
    };
    let plan = |name: &str, flags: &str| {
        let out = tmp.path().join(name);
        let mut args = vec!["sweep", "--plan", "--costs", "none", "--parallel", "1"];
        args.extend(flags.split_whitespace());
        args.extend(["--out", out.to_str().unwrap()]);
        armprior_ok(&args);
        trial_threads(&out)
    };
    assert_eq!(
        plan("given", "--seeds 1,2 --threads 3"),
        vec![(3, 3), (3, 3)]
    );
    // Without it, the cores shared out: at --parallel 1 every core.
    let cores = std::thread::available_parallelism().unwrap().get() as i64;
    assert_eq!(plan("shared", "--seeds 1"), vec![(cores, cores)]);
}

#[test]
fn the_live_table_shows_every_trial_off_the_bus_while_the_sweep_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let config = write_tiny(tmp.path());
    let dir = tmp.path().join("live");
    let dir_arg = dir.to_str().unwrap();
    let mut sweep = Proc::spawn(
        "sweep",
        tmp.path(),
        &[
            "sweep",
            "--config",
            &config,
            "--costs",
            "none",
            "--seeds",
            "1,2",
            "--steps",
            "1800",
            "--parallel",
            "2",
            "--out",
            dir_arg,
        ],
    );
    eventually(Duration::from_secs(60), "live.json", || {
        dir.join("live.json").is_file().then_some(())
    });
    let watch = Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args(["watch", "--sweep", dir_arg, "--until-done"])
        .output()
        .unwrap();
    let printed = String::from_utf8_lossy(&watch.stdout);
    assert!(
        watch.status.success(),
        "{printed}\n{}",
        String::from_utf8_lossy(&watch.stderr)
    );
    // The last table printed: both trials at their final scorecard, at 1800 steps.
    let last = printed.rsplit("| trial |").next().unwrap();
    for id in ["sac-torque-none-seed1", "sac-torque-none-seed2"] {
        let line = last
            .lines()
            .find(|l| l.starts_with(&format!("| {id} |")))
            .unwrap();
        assert!(
            line.contains("| 1800 |") && line.contains("| yes |"),
            "{line}"
        );
    }
    assert!(last.contains("0 scorecards refused"), "{last}");
    sweep.wait_success(Duration::from_secs(300));
    assert!(
        !dir.join("live.json").exists(),
        "live.json outlived the sweep"
    );
}

#[test]
fn a_planet_sweep_trains_one_model_per_seed_and_prices_each_cost_at_decision_time() {
    let tmp = tempfile::tempdir().unwrap();
    let config = support::write_tiny_planet(tmp.path());
    let dir = tmp.path().join("planet");
    let dir_arg = dir.to_str().unwrap();
    #[rustfmt::skip]
    armprior_ok(&[
        "sweep", "--config", &config, "--costs", "none,energy", "--weights", "0.1,0.5",
        "--seeds", "1", "--steps", "600", "--parallel", "2", "--out", dir_arg,
    ]);
    let rows = ledger(&dir);
    let ids: Vec<&str> = rows.iter().map(|r| r.0.as_str()).collect();
    // One model, then the baseline and energy at two weights, each an evaluation of it.
    assert_eq!(
        ids,
        [
            "planet-torque-model-seed1",
            "planet-torque-none-seed1",
            "planet-torque-energy0.1-seed1",
            "planet-torque-energy0.5-seed1",
        ]
    );
    assert!(rows.iter().all(|r| r.1 == "done"), "{rows:?}");
    let runs = dir.join("runs");
    assert!(runs
        .join("planet-torque-model-seed1/model.safetensors")
        .is_file());
    for id in &ids[1..] {
        let run = runs.join(id);
        // Scored, not retrained: no learning curve, no checkpoint of its own.
        assert!(run.join("scorecard.json").is_file(), "{id}");
        assert!(!run.join("metrics.csv").exists(), "{id} trained");
        assert!(!run.join("checkpoint").exists(), "{id} trained");
    }
    // Every evaluation started after the model was done.
    let log = std::fs::read_to_string(dir.join("sweep.log")).unwrap();
    let at = |needle: &str| {
        log.find(needle)
            .unwrap_or_else(|| panic!("{needle}: {log}"))
    };
    let model_done = at("planet-torque-model-seed1 done");
    for id in &ids[1..] {
        assert!(at(&format!("{id} started")) > model_done, "{log}");
    }
    let card =
        std::fs::read_to_string(runs.join("planet-torque-energy0.5-seed1/config.toml")).unwrap();
    assert!(card.contains("energy = 0.5"), "{card}");
    let table = std::fs::read_to_string(dir.join("table.md")).unwrap();
    assert!(
        table.contains("## w = 0.5") && table.contains("| energy | 1 |"),
        "{table}"
    );
}

#[test]
fn planet_models_train_before_any_evaluation_takes_a_slot() {
    let tmp = tempfile::tempdir().unwrap();
    let config = support::write_tiny_planet(tmp.path());
    let dir = tmp.path().join("planet");
    #[rustfmt::skip]
    armprior_ok(&[
        "sweep", "--config", &config, "--costs", "none", "--seeds", "1,2", "--steps", "400",
        "--parallel", "1", "--out", dir.to_str().unwrap(),
    ]);
    // In seed order the trials are model 1, its evaluation, model 2, its evaluation; one at a
    // time, the second model starts before the first evaluation, so that with more slots
    // every model trains beside another instead of alone at the end.
    let log = std::fs::read_to_string(dir.join("sweep.log")).unwrap();
    let started: Vec<&str> = log
        .lines()
        .filter_map(|l| l.strip_suffix(" started (attempt 1)"))
        .map(|l| l.rsplit(' ').next().unwrap())
        .collect();
    assert_eq!(
        started,
        [
            "planet-torque-model-seed1",
            "planet-torque-model-seed2",
            "planet-torque-none-seed1",
            "planet-torque-none-seed2",
        ],
        "{log}"
    );
}
