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
