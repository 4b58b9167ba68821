//! What an operator's typo can no longer do: a run named `..` or `../../x` writes nothing
//! anywhere, in `train` and in `learner`; a folder that holds a finished run is refused
//! without `--resume` or `--overwrite`, and kept whole.

mod support;

use std::path::Path;
use std::process::{Command, Output};

fn armprior_in(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_armprior"))
        .current_dir(cwd)
        .args(args)
        .output()
        .expect("the armprior binary runs")
}

/// Every path under `dir`, relative, sorted.
fn tree(dir: &Path) -> Vec<String> {
    let mut paths = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        paths.push(path.strip_prefix(dir).unwrap().display().to_string());
        if path.is_dir() {
            paths.extend(
                tree(&path)
                    .into_iter()
                    .map(|p| format!("{}/{p}", path.file_name().unwrap().to_string_lossy())),
            );
        }
    }
    paths.sort();
    paths
}

#[test]
fn run_names_that_are_paths_are_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    // The commands run two folders down, so `..` and `../../x` would land inside `dir`.
    let cwd = dir.path().join("a/b");
    std::fs::create_dir_all(&cwd).unwrap();
    let attempts: [&[&str]; 6] = [
        &["train", "--run", "..", "--steps", "10"],
        &["train", "--run", ".", "--steps", "10"],
        &["learner", "--connect", "tcp/127.0.0.1:1", "--run", ".."],
        &[
            "learner",
            "--connect",
            "tcp/127.0.0.1:1",
            "--run",
            "../../escape",
        ],
        &["learner", "--connect", "tcp/127.0.0.1:1", "--run", "a/**"],
        &[
            "evaluator",
            "--connect",
            "tcp/127.0.0.1:1",
            "--run",
            "*",
            "--wait",
            "1",
        ],
    ];
    for args in attempts {
        let out = armprior_in(&cwd, args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(stderr.contains("run name"), "{args:?}: {stderr}");
        assert_eq!(tree(dir.path()), ["a", "a/b"], "{args:?} wrote a file");
    }
}

#[test]
fn a_finished_run_is_kept_whole_unless_resumed_or_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    // A finished run's folder, as `train` leaves it (the probe's: a 41-line curve).
    std::fs::create_dir_all(run.join("checkpoint")).unwrap();
    let curve: String = (0..41).map(|i| format!("{}\n", 1000 * i)).collect();
    let files = [
        (
            "checkpoint/counters.json",
            "{\"env_steps\": 40000}".to_owned(),
        ),
        ("policy.json", "{}".to_owned()),
        ("metrics.csv", curve),
        ("scorecard.json", "{}".to_owned()),
    ];
    for (name, text) in &files {
        std::fs::write(run.join(name), text).unwrap();
    }
    let config = support::write_tiny(dir.path());
    let out = armprior_in(
        dir.path(),
        &[
            "train",
            "--config",
            &config,
            "--out",
            run.to_str().unwrap(),
            "--steps",
            "10",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("already holds a run") && stderr.contains("--overwrite"),
        "{stderr}"
    );
    for (name, text) in &files {
        assert_eq!(
            &std::fs::read_to_string(run.join(name)).unwrap(),
            text,
            "{name}"
        );
    }
    assert!(!run.join("config.toml").exists() && !run.join(".lock").exists());
    // `eval` into a trained run's folder is refused too, even with --overwrite.
    let out = armprior_in(
        dir.path(),
        &[
            "eval",
            "--policy",
            "scripted",
            "--out",
            run.to_str().unwrap(),
            "--overwrite",
        ],
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("trained run"));
    assert_eq!(
        std::fs::read_to_string(run.join("scorecard.json")).unwrap(),
        "{}"
    );
}
