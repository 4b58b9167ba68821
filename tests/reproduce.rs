//! `armprior reproduce --quick`: the paper's whole pipeline at tiny budgets, run as a user runs
//! it, and its report checked section by section; bad requests refused before anything runs.

mod support;

use std::process::Command;

use support::armprior_ok;

fn trials(dir: &std::path::Path) -> Vec<(String, String)> {
    let mut reader = csv::Reader::from_path(dir.join("trials.csv")).unwrap();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            (r[0].to_owned(), r[1].to_owned())
        })
        .collect()
}

#[test]
fn a_quick_reproduction_writes_a_report_with_every_section() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("repro");
    let dir_arg = dir.to_str().unwrap();
    armprior_ok(&[
        "reproduce",
        "--quick",
        "--seeds",
        "2",
        "--parallel",
        "2",
        "--out",
        dir_arg,
    ]);

    // The baseline and five costs at three weights, per seed; PlaNet adds its model per seed.
    let free = trials(&dir.join("model-free"));
    let based = trials(&dir.join("model-based"));
    assert_eq!(free.len(), 2 * 16, "{free:?}");
    assert_eq!(based.len(), 2 * 17, "{based:?}");
    assert!(free.iter().chain(&based).all(|t| t.1 == "done"));
    assert!(free.iter().any(|t| t.0 == "sac-torque-energy0.01-seed1"));
    assert!(based.iter().any(|t| t.0 == "planet-torque-model-seed0"));

    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for section in [
        "**Quick run (`--quick`)**",
        "## What ran",
        "- Seeds 0, 1 (each experiment once per seed)",
        "each cost ramped in over the first 40% of the updates",
        "All 66 trials are done.",
        "## Where the time went",
        "| SAC agents (model-free) | 32 |",
        "| PlaNet models | 2 |",
        "| decision-time evaluations | 32 |",
        "## Table 1: model-free agents, w = 0.1",
        "## Table 1, model-based: the costs at decision time, w = 0.1",
        "## The weights",
        "### Model-free",
        "### Model-based",
        "| energy w = 0.5 | 2 |",
        "## Figures",
        "![Fig. 1b",
        "![Fig. 1c",
        "## The paper's claims",
    ] {
        assert!(report.contains(section), "no {section:?} in:\n{report}");
    }
    // Both Table 1s: human, random, baseline and the five costs, each over two seeds.
    let table_rows = |heading: &str| -> Vec<String> {
        let start = report.find(heading).unwrap();
        report[start..]
            .lines()
            .skip_while(|l| !l.starts_with("| agent"))
            .skip(2)
            .take_while(|l| l.starts_with('|'))
            .map(|l| l.split('|').nth(1).unwrap().trim().to_owned())
            .collect()
    };
    let agents = [
        "human",
        "random",
        "baseline",
        "duration",
        "energy",
        "directness",
        "smoothness",
        "continuity",
    ];
    assert_eq!(table_rows("## Table 1: model-free"), agents);
    assert_eq!(table_rows("## Table 1, model-based"), agents);

    // The figures: SVGs with their axes, drawn from the seed-0 policies.
    let paths = std::fs::read_to_string(dir.join("figures/fig1b-paths.svg")).unwrap();
    assert!(
        paths.starts_with("<svg") && paths.contains("x (m)"),
        "{paths}"
    );
    assert!(paths.contains("energy (w = 0.1, seed 0)") && paths.contains("baseline (seed 0)"));
    let joints = std::fs::read_to_string(dir.join("figures/fig1c-joint-velocities.svg")).unwrap();
    assert!(joints.contains("joint velocity (rad/s)"));
    assert!(joints.contains("continuity (w = 0.1, seed 0): joint 3"));

    // The claims table: 5 costs for each per-cost claim (learns the task, own metric, all
    // metrics, grows with the weight, decision-time own metric, less than model-free), and the
    // two single claims.
    let claims: Vec<&str> = report
        .lines()
        .skip_while(|l| !l.starts_with("| claim |"))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .collect();
    assert_eq!(claims.len(), 6 * 5 + 2, "{claims:#?}");
    for line in &claims {
        assert!(
            line.contains("**yes**") || line.contains("**no**"),
            "two seeds of every trial, so every case is tested: {line}"
        );
    }
    // Under the paper's objective (the quick preset's) the duration cost is the same for every
    // plan, so the planner picks the same actions:
    // the same scores on both seeds, and every interval of a difference of 0 holds 0.
    let duration = claims
        .iter()
        .find(|l| l.contains("model-based duration") && l.contains("changes nothing"))
        .unwrap();
    assert!(
        duration.contains("**yes**")
            && duration.contains("the same scores as the baseline on 2 of 2 seeds"),
        "{duration}"
    );

    // The report is rewritten from the folder alone, to the same text.
    std::fs::remove_file(dir.join("report.md")).unwrap();
    armprior_ok(&["reproduce", "--report", dir_arg]);
    let again = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert_eq!(again, report);

    // A finished reproduction resumes to nothing left to run.
    armprior_ok(&["reproduce", "--resume", dir_arg]);
    assert!(trials(&dir.join("model-free"))
        .iter()
        .all(|t| t.1 == "done"));
}

#[test]
fn bad_reproduction_requests_are_refused_before_anything_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let refused = |args: &[&str], needle: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_armprior"))
            .args(args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} ran");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    };
    let out = tmp.path().join("r");
    let out_arg = out.to_str().unwrap();
    refused(
        &["reproduce", "--seeds", "0", "--out", out_arg],
        "--seeds 0",
    );
    refused(
        &[
            "reproduce",
            "--quick",
            "--confidence",
            "1.5",
            "--out",
            out_arg,
        ],
        "--confidence 1.5",
    );
    refused(
        &[
            "reproduce",
            "--quick",
            "--resamples",
            "10",
            "--out",
            out_arg,
        ],
        "at least 100 resamples",
    );
    refused(
        &["reproduce", "--quick", "--sac-steps", "0", "--out", out_arg],
        "train.steps",
    );
    refused(
        &["reproduce", "--quick", "--threads", "0", "--out", out_arg],
        "--threads 0",
    );
    refused(
        &[
            "reproduce",
            "--quick",
            "--cost-warmup",
            "1.5",
            "--out",
            out_arg,
        ],
        "sac.cost_warmup = 1.5",
    );
    assert!(!out.exists(), "a refused request made its folder");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    refused(&["reproduce", "--quick", "--out", out_arg], "is not empty");
    refused(&["reproduce", "--resume", out_arg], "holds no reproduction");
    refused(&["reproduce", "--report", out_arg], "holds no reproduction");
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
}

/// `reproduce` shared the cores out with no way to say otherwise, so two reproductions (or a
/// reproduction beside a sweep) on one machine oversubscribed it as two sweeps did; `--threads`
/// reaches every trial of both sweeps, and `--plan` writes them without running any.
#[test]
fn reproduce_threads_sets_every_trials_libtorch_threads_and_plan_runs_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let plan = |name: &str, flags: &str| -> std::path::PathBuf {
        let dir = tmp.path().join(name);
        let mut args = vec!["reproduce", "--plan", "--quick", "--seeds", "1"];
        args.extend(flags.split_whitespace());
        args.extend(["--out", dir.to_str().unwrap()]);
        armprior_ok(&args);
        dir
    };
    // Each trial's (train.torch_threads, planet.train_threads, eval.workers), over both
    // sweeps.
    let threads = |dir: &std::path::Path| -> Vec<(i64, i64, i64)> {
        let mut found = Vec::new();
        for part in ["model-free", "model-based"] {
            for entry in std::fs::read_dir(dir.join(part).join("runs")).unwrap() {
                let text =
                    std::fs::read_to_string(entry.unwrap().path().join("trial.toml")).unwrap();
                let config: toml::Table = toml::from_str(&text).unwrap();
                found.push((
                    config["train"]["torch_threads"].as_integer().unwrap(),
                    config["planet"]["train_threads"].as_integer().unwrap(),
                    config["eval"]["workers"].as_integer().unwrap(),
                ));
            }
        }
        found
    };
    // SAC's trials spend their threads inside libtorch, PlaNet's on the training step's
    // shares of the batch (at most the quick preset's 8 sequences), each with one libtorch
    // thread.
    let expected = |n: i64| {
        // The model-free trials keep the default, which they do not read.
        let untouched = armprior_common::PlanetConfig::default().train_threads as i64;
        let mut all = vec![(n, untouched, n); 16];
        all.extend(vec![(1, n.min(8), n); 17]);
        all
    };

    let given = plan("given", "--parallel 1 --threads 3");
    // One seed: the baseline and five costs at three weights (16), PlaNet with its model (17).
    assert_eq!(threads(&given), expected(3));
    let mut ledgers = trials(&given.join("model-free"));
    ledgers.extend(trials(&given.join("model-based")));
    assert!(ledgers.iter().all(|t| t.1 == "pending"), "{ledgers:?}");
    assert!(
        !given.join("report.md").exists(),
        "a plan wrote a report of nothing"
    );

    // Without it, the cores shared out: at --parallel 1 every core.
    let cores = std::thread::available_parallelism().unwrap().get() as i64;
    let shared = plan("shared", "--parallel 1");
    assert_eq!(threads(&shared), expected(cores));
}
