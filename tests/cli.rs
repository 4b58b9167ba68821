//! Integration tests that run the real `armprior` binary at the default sizes (an evaluation
//! of the 32-target grid takes well under a second).

use std::path::Path;
use std::process::{Command, Output};

use serde_json::Value;

fn armprior(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args(args)
        .output()
        .expect("the armprior binary runs")
}

/// `armprior eval ARGS --out DIR`, which must succeed; returns its stdout.
fn eval_into(dir: &Path, args: &[&str]) -> String {
    let mut all = vec!["eval"];
    all.extend_from_slice(args);
    all.extend(["--out", dir.to_str().unwrap()]);
    let out = armprior(&all);
    assert!(out.status.success(), "{args:?}: {}", stderr(&out));
    String::from_utf8(out.stdout).unwrap()
}

/// `armprior metrics FILE ARGS` on a CSV written to a fresh temporary file.
fn metrics_of(csv: &str, args: &[&str]) -> Output {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("reach.csv");
    std::fs::write(&file, csv).unwrap();
    let mut all = vec!["metrics", file.to_str().unwrap()];
    all.extend_from_slice(args);
    armprior(&all)
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn scorecard(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("scorecard.json")).expect("scorecard.json");
    serde_json::from_str(&text).expect("scorecard.json is JSON")
}

fn row<'a>(card: &'a Value, agent: &str) -> &'a Value {
    card["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["agent"] == agent)
        .unwrap_or_else(|| panic!("no {agent} row in {card}"))
}

fn mean(row: &Value, metric: &str) -> f64 {
    row["metrics"][metric]["mean"].as_f64().unwrap()
}

#[test]
fn scripted_policy_reaches_the_default_grid_in_both_control_modes() {
    for control in ["torque", "velocity"] {
        let dir = tempfile::tempdir().unwrap();
        eval_into(dir.path(), &["--policy", "scripted", "--control", control]);
        let card = scorecard(dir.path());
        let scripted = row(&card, "scripted");
        let random = row(&card, "random");
        assert_eq!(scripted["episodes"], 32);
        assert!(
            scripted["success_rate"].as_f64().unwrap() >= 0.95,
            "{control}: {scripted}"
        );
        // A random policy reaches only a minority of the grid.
        assert!(
            random["success_rate"].as_f64().unwrap() < 0.5,
            "{control}: {random}"
        );
        // Far below random: path length, peaks and spectral arc length at most half.
        for metric in [
            "normalised_path_length",
            "velocity_peaks",
            "spectral_arc_length",
        ] {
            let (s, r) = (mean(scripted, metric), mean(random, metric));
            assert!(
                s < 0.5 * r,
                "{control} {metric}: scripted {s} vs random {r}"
            );
        }
        // The straight-line reach has a single bell-shaped speed peak on (almost) every target.
        assert!(
            mean(scripted, "velocity_peaks") <= 1.1,
            "{control}: {scripted}"
        );
        // The human row is there, with a null where the paper's value is not legible.
        assert_eq!(mean(row(&card, "human"), "normalised_path_length"), 1.2);
        assert!(row(&card, "human")["metrics"]["jerk_variation"].is_null());
    }
}

#[test]
fn eval_writes_scorecard_trajectories_plot_and_config() {
    let dir = tempfile::tempdir().unwrap();
    let stdout = eval_into(
        dir.path(),
        &["--policy", "random", "--grid", "2x3", "--seed", "7"],
    );
    assert!(
        stdout.starts_with("| agent | episodes | success |"),
        "{stdout}"
    );
    for file in [
        "scorecard.json",
        "scorecard.md",
        "trajectories.svg",
        "speed_profiles.svg",
        "config.toml",
        "episodes.csv",
    ] {
        assert!(dir.path().join(file).is_file(), "missing {file}");
    }
    let csvs = std::fs::read_dir(dir.path().join("trajectories"))
        .unwrap()
        .count();
    assert_eq!(csvs, 6, "one CSV per target of the 2x3 grid");
    let svg = std::fs::read_to_string(dir.path().join("trajectories.svg")).unwrap();
    assert!(svg.contains("random: "), "legend missing");
    // Random alone: no second reference row.
    assert_eq!(scorecard(dir.path())["rows"].as_array().unwrap().len(), 2);
}

#[test]
fn metrics_of_an_exported_trajectory_match_the_scorecard() {
    // One target, so the scorecard's min = max = mean is that episode's metric.
    let dir = tempfile::tempdir().unwrap();
    eval_into(dir.path(), &["--policy", "scripted", "--grid", "0.5,0.3"]);
    let csv = dir.path().join("trajectories").join("scripted_000.csv");
    let out = armprior(&["metrics", csv.to_str().unwrap(), "--target", "0.5,0.3"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let metrics: Value = serde_json::from_slice(&out.stdout).unwrap();
    let card = scorecard(dir.path());
    let scripted = row(&card, "scripted");
    for (name, value) in metrics.as_object().unwrap() {
        let from_card = scripted["metrics"][name]["mean"].as_f64().unwrap();
        let from_csv = value.as_f64().unwrap();
        // The CSV prints shortest round-trip decimals, so the values agree to rounding.
        assert!(
            (from_card - from_csv).abs() <= 1e-9 * from_card.abs().max(1.0),
            "{name}"
        );
    }
}

/// `episodes.csv` holds each episode's own metrics: its rows, averaged by hand here, give
/// back the scorecard's success rate and means, which the evaluator summarises separately.
#[test]
fn episodes_csv_has_a_row_per_agent_and_target_averaging_to_the_scorecard() {
    let dir = tempfile::tempdir().unwrap();
    eval_into(dir.path(), &["--policy", "scripted", "--grid", "2x4"]);
    let text = std::fs::read_to_string(dir.path().join("episodes.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        header[..7],
        ["agent", "episode", "target_x", "target_y", "success", "steps", "return"]
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // Scripted and the random reference row, 8 targets each, numbered as the trajectories.
    assert_eq!(rows.len(), 16);
    let card = scorecard(dir.path());
    for agent in ["scripted", "random"] {
        let mine: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == agent).collect();
        let numbers: Vec<&str> = mine.iter().map(|r| r[1]).collect();
        assert_eq!(numbers, ["0", "1", "2", "3", "4", "5", "6", "7"], "{agent}");
        let reached = mine.iter().filter(|r| r[4] == "true").count();
        let from_card = row(&card, agent);
        assert_eq!(
            reached as f64 / 8.0,
            from_card["success_rate"].as_f64().unwrap(),
            "{agent}"
        );
        for metric in ["normalised_duration", "velocity_peaks", "control_mean"] {
            let column = header.iter().position(|h| *h == metric).unwrap();
            let sum: f64 = mine.iter().map(|r| r[column].parse::<f64>().unwrap()).sum();
            let (by_hand, card_mean) = (sum / 8.0, mean(from_card, metric));
            assert!(
                (by_hand - card_mean).abs() <= 1e-9 * card_mean.abs().max(1.0),
                "{agent} {metric}: {by_hand} against {card_mean}"
            );
        }
    }
}

#[test]
fn metrics_of_a_minimal_csv_differentiate_positions() {
    // A straight 0.3 m move along +x with the minimum-jerk time law over 1 s, sampled at
    // 20 Hz: one speed peak and a path exactly the direct length.
    let mut csv = String::from("t,x,y\n");
    for k in 0..=20 {
        let t = k as f64 * 0.05;
        let x = 0.3 * t.powi(3) * (10.0 - 15.0 * t + 6.0 * t * t);
        csv.push_str(&format!("{t},{x},0.2\n"));
    }
    let out = metrics_of(&csv, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    let m: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!((m["normalised_path_length"].as_f64().unwrap() - 1.0).abs() < 1e-12);
    assert_eq!(m["distance_to_direct_path"].as_f64().unwrap(), 0.0);
    // T_move / D = 1.0 s / 0.3 m.
    assert!((m["normalised_duration"].as_f64().unwrap() - 1.0 / 0.3).abs() < 1e-12);
    assert_eq!(m["velocity_peaks"].as_f64().unwrap(), 1.0);
    assert!(m["joint_variation"].is_null() && m["control_mean"].is_null());
}

fn failing_metrics(csv: &str) -> String {
    let out = metrics_of(csv, &[]);
    assert!(!out.status.success(), "accepted {csv:?}");
    let err = stderr(&out);
    assert_eq!(err.trim().lines().count(), 1, "not one line: {err}");
    err
}

#[test]
fn bad_trajectory_csv_gets_a_one_line_error_naming_the_problem() {
    assert!(failing_metrics("t,x\n0,0\n1,1\n2,2\n").contains("missing required column 'y'"));
    assert!(failing_metrics("t,x,y\n0,0,0\n1,oops,0\n2,0,0\n")
        .contains("line 3, column 'x': \"oops\" is not a number"));
    assert!(failing_metrics("t,x,y\n0,0,0\n1,1,0\n").contains("2 data rows"));
    assert!(failing_metrics("t,x,y\n0,0,0\n2,1,0\n1,2,0\n")
        .contains("line 4, column 't': time 1 does not increase"));
}

#[test]
fn missing_file_and_bad_target_are_clear_errors() {
    let out = armprior(&["metrics", "/nonexistent/reach.csv"]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("reading /nonexistent/reach.csv"),
        "{}",
        stderr(&out)
    );
    let out = metrics_of("t,x,y\n0,0,0\n1,1,0\n2,2,0\n", &["--target", "1;2"]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("expected X,Y"), "{}", stderr(&out));
}

#[test]
fn bad_config_is_rejected_with_the_field_named() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.toml");
    std::fs::write(&file, "[env]\ntarget_tolerance = -0.05\n").unwrap();
    let out = armprior(&[
        "eval",
        "--config",
        file.to_str().unwrap(),
        "--out",
        "unused",
    ]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("env.target_tolerance = -0.05"),
        "{}",
        stderr(&out)
    );

    std::fs::write(&file, "[env]\nepisode_stepz = 10\n").unwrap();
    let out = armprior(&["eval", "--config", file.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("unknown field `episode_stepz`"),
        "{}",
        stderr(&out)
    );

    let out = armprior(&["eval", "--costs", "enrgy=0.1"]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("unknown cost \"enrgy\""),
        "{}",
        stderr(&out)
    );

    let out = armprior(&["eval", "--policy", "clever"]);
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("expected random, scripted or a training run"),
        "{}",
        stderr(&out)
    );
}
