//! `armprior train` at a tiny size: the run folder it writes, and that `armprior eval
//! --policy DIR` scores the trained policy exactly as the run's own final scorecard did.

mod support;

use std::process::Command;
use std::time::Duration;

use serde_json::Value;

fn armprior(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args(args)
        .output()
        .expect("the armprior binary runs")
}

#[test]
fn tiny_training_run_writes_its_folder_and_evaluates_from_it() {
    let dir = tempfile::tempdir().unwrap();
    let config = support::write_tiny(dir.path());
    let run = dir.path().join("run");
    let out = armprior(&[
        "train",
        "--config",
        &config,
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
        "episodes.csv",
        "checkpoint/actor.safetensors",
        "checkpoint/critic.safetensors",
        "checkpoint/counters.json",
        "checkpoint/critic.adam.safetensors",
        "checkpoint/replay.bin",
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
    // And the same episodes: the evaluator's final evaluation, target by target, is the
    // one `eval` writes (both the trained policy's and the random policy's).
    let episodes = |d: &std::path::Path| std::fs::read_to_string(d.join("episodes.csv")).unwrap();
    assert_eq!(episodes(&run), episodes(&eval_dir));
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

#[test]
fn killed_run_resumes_from_its_checkpoint_and_continues_the_curve() {
    let dir = tempfile::tempdir().unwrap();
    let config = support::write_tiny(dir.path());
    let run = dir.path().join("run");
    let run_arg = run.to_str().unwrap();
    let mut first = support::Proc::spawn(
        "first",
        dir.path(),
        &[
            "train", "--config", &config, "--steps", "1000000", "--out", run_arg,
        ],
    );
    // Kill the run (SIGKILL, no chance to clean up) once it has checkpointed past 800 steps.
    let counters = run.join("checkpoint/counters.json");
    let saved = support::eventually(Duration::from_secs(120), "a checkpoint", || {
        let text = std::fs::read_to_string(&counters).ok()?;
        let v: Value = serde_json::from_str(&text).ok()?;
        (v["env_steps"].as_u64()? >= 800).then_some(v)
    });
    first.kill();
    let at = saved["env_steps"].as_u64().unwrap();

    // The resumed run trains each step once; its curve has a row every 200 steps.
    let steps = support::resume_600_more_and_check(&run, at);
    assert!(steps.len() as u64 >= (at + 600) / 200, "{steps:?}");
    assert!(run.join("scorecard.json").is_file());
}

#[test]
fn resuming_a_run_killed_after_its_last_checkpoint_still_writes_the_final_scorecard() {
    // A run killed after its final checkpoint but before its final scorecard: the resumed
    // learner has nothing left to train and sends its last weights at once. The evaluator
    // must still score them (it once waited forever, having subscribed too late).
    let dir = tempfile::tempdir().unwrap();
    let config = support::write_tiny(dir.path());
    let run = dir.path().join("run");
    let run_arg = run.to_str().unwrap();
    support::armprior_ok(&[
        "train", "--config", &config, "--steps", "600", "--out", run_arg,
    ]);
    std::fs::remove_file(run.join("scorecard.json")).unwrap();
    for _ in 0..3 {
        let mut resumed =
            support::Proc::spawn("resumed", dir.path(), &["train", "--resume", run_arg]);
        resumed.wait_success(Duration::from_secs(120));
        assert!(run.join("scorecard.json").is_file(), "{}", resumed.log());
        std::fs::remove_file(run.join("scorecard.json")).unwrap();
    }
}

#[test]
fn resume_takes_a_mid_swap_checkpoint_and_refuses_counters_that_do_not_fit() {
    let dir = tempfile::tempdir().unwrap();
    let config = support::write_tiny(dir.path());
    let run = dir.path().join("run");
    let run_arg = run.to_str().unwrap();
    support::armprior_ok(&[
        "train", "--config", &config, "--steps", "1000", "--out", run_arg,
    ]);
    // Killed between the two renames of a checkpoint swap: only checkpoint.old is left.
    std::fs::rename(run.join("checkpoint"), run.join("checkpoint.old")).unwrap();
    let steps = support::resume_600_more_and_check(&run, 1000);
    assert!(steps.contains(&1000), "{steps:?}");
    assert!(!run.join("checkpoint.old").exists());

    // Counters that claim more steps than the replay ever took in.
    let path = run.join("checkpoint/counters.json");
    let mut counters: Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    counters["env_steps"] = Value::from(u64::MAX);
    std::fs::write(&path, counters.to_string()).unwrap();
    let out = armprior(&["train", "--resume", run_arg, "--steps", "2000"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("replay.bin") && err.contains("do not belong together"),
        "{err}"
    );
}
