//! `armprior train` at a tiny size: the run folder it writes, and that `armprior eval
//! --policy DIR` scores the trained policy exactly as the run's own final scorecard did.

use std::process::Command;

use serde_json::Value;

const TINY: &str = "\
[sac]
hidden = 32
batch_size = 64
learning_starts = 400
weight_publish_period = 10

[train]
actors = 2
eval_period = 600
log_period = 200
";

fn armprior(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args(args)
        .output()
        .expect("the armprior binary runs")
}

#[test]
fn tiny_training_run_writes_its_folder_and_evaluates_from_it() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("tiny.toml");
    std::fs::write(&config, TINY).unwrap();
    let run = dir.path().join("run");
    let out = armprior(&[
        "train",
        "--config",
        config.to_str().unwrap(),
        "--steps",
        "1000",
        "--costs",
        "energy=0.1",
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for file in [
        "config.toml",
        "metrics.csv",
        "learning_curve.svg",
        "policy.json",
        "scorecard.json",
        "scorecard.md",
        "checkpoint/actor.safetensors",
        "checkpoint/critic.safetensors",
        "checkpoint/counters.json",
    ] {
        assert!(run.join(file).is_file(), "missing {file}");
    }
    // The learning curve: a row every 200 of 1000 steps; 1000 - 400 = 600 updates at UTD 1.
    let curve = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let rows: Vec<&str> = curve.lines().collect();
    assert_eq!(rows.len(), 1 + 5, "{curve}");
    assert!(rows[0].starts_with("env_steps,updates,"));
    assert!(rows[5].starts_with("1000,600,"), "{}", rows[5]);
    // The resolved config records the cost mix.
    let resolved = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(resolved.contains("energy = 0.1"), "{resolved}");

    let card: Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("scorecard.json")).unwrap())
            .unwrap();
    let agents: Vec<&str> = card["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["agent"].as_str().unwrap())
        .collect();
    assert_eq!(agents, ["human", "sac (energy=0.1)", "random"]);

    let eval_dir = dir.path().join("eval");
    let out = armprior(&[
        "eval",
        "--policy",
        run.to_str().unwrap(),
        "--out",
        eval_dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let again: Value =
        serde_json::from_str(&std::fs::read_to_string(eval_dir.join("scorecard.json")).unwrap())
            .unwrap();
    // Same weights, same config from the run folder, same seed: the same row.
    assert_eq!(again["rows"][1], card["rows"][1]);
}

#[test]
fn eval_of_a_folder_without_a_policy_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let out = armprior(&["eval", "--policy", dir.path().to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("is") && err.contains("a training run?"),
        "{err}"
    );
}
