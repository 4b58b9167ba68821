//! PlaNet end to end with a tiny model: the distributed `armprior planner` role with an actor
//! and an evaluator through a router, and the embedded `armprior train --algo planet` whose
//! run folder `armprior eval --policy DIR --costs ...` scores with decision-time costs.

mod support;

use std::time::Duration;

use armprior_bus::{self as bus, BusOptions, Inbox, Keys, ModelMessage, TransitionBatch};
use armprior_common::Algo;
use support::{free_port, Proc};
use zenoh::Wait as _;

fn write_config(dir: &std::path::Path) -> String {
    support::write_tiny_planet(dir)
}

fn counters(run: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(run.join("checkpoint/counters.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn planner_role_trains_a_world_model_for_an_actor_and_an_evaluator() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let run_dir = dir.path().join("run");
    let run = run_dir.to_str().unwrap();
    let _router = Proc::spawn("router", dir.path(), &["router", "--listen", &endpoint]);
    let session = support::eventually(Duration::from_secs(20), "the router", || {
        BusOptions::client(&endpoint).open().ok()
    });
    let keys = Keys::new("pl").unwrap();
    let (on_sample, inbox) = Inbox::bounded(100_000.into());
    let _sub = session
        .declare_subscriber(keys.all())
        .callback(on_sample)
        .wait()
        .unwrap();
    let role = |extra: &[&str]| -> Vec<String> {
        let bus = ["--connect", endpoint.as_str(), "--run", "pl"];
        extra.iter().chain(&bus).map(|s| s.to_string()).collect()
    };
    let spawn = |name: &str, args: Vec<String>| {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        Proc::spawn(name, dir.path(), &args)
    };
    let mut planner = spawn(
        "planner",
        role(&[
            "planner", "--steps", "600", "--config", &config, "--out", run,
        ]),
    );
    let mut actor = spawn("actor", role(&["actor", "--id", "a1"]));
    let mut evaluator = spawn(
        "evaluator",
        role(&["evaluator", "--id", "e1", "--out", run]),
    );

    planner.wait_success(Duration::from_secs(240));
    evaluator.wait_success(Duration::from_secs(120));
    actor.wait_success(Duration::from_secs(30));

    let mut model_versions = Vec::new();
    let mut planned_with = Vec::new();
    let mut last_card = None;
    while let Some((key, bytes)) = inbox.try_recv() {
        if key == keys.weights(Algo::Planet) {
            let body = bus::Verify::Nothing.open(&bytes).unwrap();
            let message: ModelMessage = bus::decode(&body).unwrap();
            assert!(message
                .tensors
                .iter()
                .all(|t| t.data.iter().all(|v| v.is_finite())));
            model_versions.push(message.version);
        } else if key.starts_with("armprior/pl/transitions/") {
            let batch: TransitionBatch = bus::decode(&bytes).unwrap();
            planned_with.push(batch.policy_version);
        } else if key.starts_with("armprior/pl/scorecards/") {
            let card: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
            if card["last"] == true {
                last_card = Some(card);
            }
        }
    }
    // The model went out every 10 training steps and the actor planned with it.
    assert!(
        model_versions.iter().any(|&v| v >= 10),
        "{model_versions:?}"
    );
    assert!(
        planned_with
            .iter()
            .any(|v| *v > 0 && model_versions.contains(v)),
        "actor used {planned_with:?}, published {model_versions:?}"
    );
    let card = last_card.expect("a final scorecard on the bus");
    assert_eq!(
        card["scorecard"]["rows"][1]["agent"], "planet (none)",
        "{card}"
    );
    assert_eq!(card["scorecard"]["rows"][1]["episodes"], 2, "{card}");
    assert_eq!(card["planner_costs"], "none");
    assert!(run_dir.join("model.safetensors").is_file());
    assert!(run_dir.join("checkpoint/sequences.bin").is_file());
    // 0.5 training steps per transition after 200 learning-start steps: (600 - 200) / 2.
    let c = counters(&run_dir);
    assert_eq!(
        (c["env_steps"].as_u64(), c["updates"].as_u64()),
        (Some(600), Some(200))
    );
    let curve = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    assert!(
        curve.starts_with(
            "env_steps,updates,seconds,episodes,train/episode_return,\
train/success_rate,losses/observation,losses/reward,losses/kl,kl,grad_norm,grad_norm_max,"
        ),
        "{curve}"
    );
}

#[test]
fn a_trained_planet_run_is_scored_with_any_decision_time_costs() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_config(dir.path());
    let run_dir = dir.path().join("run");
    let run = run_dir.to_str().unwrap();
    let mut train = Proc::spawn(
        "train",
        dir.path(),
        &[
            "train", "--config", &config, "--steps", "500", "--seed", "7", "--out", run,
        ],
    );
    train.wait_success(Duration::from_secs(240));
    assert_eq!(counters(&run_dir)["updates"], 150);
    // Resumed from its checkpoint (model, Adam moments, episodes), the run goes on to 700
    // steps at the same ratio: (700 - 200) / 2 training steps in all.
    let mut resumed = Proc::spawn(
        "resume",
        dir.path(),
        &["train", "--resume", run, "--steps", "700"],
    );
    resumed.wait_success(Duration::from_secs(240));
    assert_eq!(counters(&run_dir)["updates"], 250);

    // A fresh evaluation of the run, nothing else given, plans the episodes of the run's own
    // final evaluation (seeded by the run's seed, 7, not 0): the same row, to the last digit.
    let again = dir.path().join("again");
    let mut eval = Proc::spawn(
        "eval-again",
        dir.path(),
        &["eval", "--policy", run, "--out", again.to_str().unwrap()],
    );
    eval.wait_success(Duration::from_secs(120));
    let card = |dir: &std::path::Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join("scorecard.json")).unwrap()).unwrap()
    };
    assert_eq!(card(&again)["rows"][1], card(&run_dir)["rows"][1]);
    let resolved = std::fs::read_to_string(again.join("config.toml")).unwrap();
    assert!(resolved.contains("seed = 7"), "{resolved}");

    let out = dir.path().join("eval");
    let mut eval = Proc::spawn(
        "eval",
        dir.path(),
        &[
            "eval",
            "--policy",
            run,
            "--costs",
            "energy=0.5,directness=0.1",
            "--candidates",
            "40",
            "--out",
            out.to_str().unwrap(),
        ],
    );
    eval.wait_success(Duration::from_secs(120));
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("scorecard.json")).unwrap())
            .unwrap();
    let agents: Vec<&str> = card["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["agent"].as_str().unwrap())
        .collect();
    assert_eq!(
        agents,
        ["human", "planet (energy=0.5,directness=0.1)", "random"]
    );
    assert_eq!(card["rows"][1]["episodes"], 2);
    // The model was planned with at the asked setting, recorded in the output's config.
    let resolved = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(resolved.contains("candidates = 40"), "{resolved}");

    // The paper's planner is one flag away, and the scorecard's config says it planned so.
    let paper = dir.path().join("paper");
    let mut eval = Proc::spawn(
        "eval-paper",
        dir.path(),
        &[
            "eval",
            "--policy",
            run,
            "--planner",
            "paper",
            "--out",
            paper.to_str().unwrap(),
        ],
    );
    eval.wait_success(Duration::from_secs(240));
    let resolved = std::fs::read_to_string(paper.join("config.toml")).unwrap();
    for line in [
        "planner = \"cem\"",
        "iterations = 10",
        "candidates = 1000",
        "top_k = 100",
        "init_std = 1.0",
        "discount = 1.0",
        "imagined_termination = false",
    ] {
        assert!(resolved.contains(line), "{line} not in {resolved}");
    }

    // planbench side by side on the trained model. Model steps per action by hand: the
    // paper's 10 x 1000 sequences of its own horizon, 12: 120000. At the config's horizon 4,
    // iCEM (2 iterations, 30 candidates, top 5, decay 1.25, elite fraction 0.3) scores 30
    // fresh and 2 shifted elites, then round(30 / 1.25) = 24 fresh, the 2 carried elites and
    // the mean: 59 sequences, 236 steps (the timed actions after the first plan warm).
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args([
            "planbench",
            "--policy",
            run,
            "--planners",
            "paper,icem",
            "--actions",
            "2",
            "--horizons",
            "4",
            "--train-steps",
            "1",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let row = |name: &str| -> Vec<String> {
        let line = stdout
            .lines()
            .find(|l| l.starts_with(&format!("| {name} | ")))
            .unwrap_or_else(|| panic!("no {name} row in {stdout}"));
        line.split('|').map(|c| c.trim().to_owned()).collect()
    };
    assert_eq!(row("paper")[3..5], ["10000", "120000"]);
    assert_eq!(row("icem")[3..5], ["59", "236"]);
    // The grid table (the tiny config's 2 targets) has both planners too.
    assert!(stdout.contains("Grid evaluation of"), "{stdout}");
    let grid_rows = stdout
        .lines()
        .filter(|l| l.starts_with("| paper |") || l.starts_with("| icem |"))
        .count();
    assert_eq!(grid_rows, 4, "{stdout}");

    // A device that does not exist is refused naming the choices.
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args(["eval", "--policy", run, "--device", "tpu"])
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("expected \"cpu\", \"cuda\" or \"auto\""),
        "{stderr}"
    );

    // A SAC-less folder: asking for a PlaNet model that is not there says what is missing.
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    // A run folder's config.toml is whole, as armprior writes it.
    let whole = armprior_common::Config::parse(support::TINY_PLANET, None).unwrap();
    std::fs::write(empty.join("config.toml"), whole.to_toml()).unwrap();
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args(["eval", "--policy", empty.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("model.safetensors"), "{stderr}");
}
