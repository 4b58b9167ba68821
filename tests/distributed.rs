//! The distributed roles as separate processes through `armprior router` on loopback: a
//! learner, two actors and an evaluator. Transitions flow from both actors, weights come back
//! (the actors act with a trained policy version), and a final scorecard is published on the
//! bus and written into the run folder.

mod support;

use std::collections::BTreeSet;
use std::time::Duration;

use armprior_bus::{self as bus, BusOptions, Inbox, Keys, TransitionBatch, WeightsMessage};
use support::{free_port, write_tiny, Proc};
use zenoh::Wait as _;

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

#[test]
fn learner_two_actors_and_an_evaluator_train_through_a_router() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_tiny(dir.path());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let run_dir = dir.path().join("run");
    let run = run_dir.to_str().unwrap();
    let _router = Proc::spawn("router", dir.path(), &["router", "--listen", &endpoint]);
    // The test's own client watches everything of the run.
    let session = support::eventually(Duration::from_secs(20), "the router", || {
        BusOptions::client(&endpoint).open().ok()
    });
    let keys = Keys::new("it").unwrap();
    let (on_sample, inbox) = Inbox::bounded(100_000.into());
    let _sub = session
        .declare_subscriber(keys.all())
        .callback(on_sample)
        .wait()
        .unwrap();

    let bus_args = ["--connect", endpoint.as_str(), "--run", "it"];
    let with = |extra: &[&str]| -> Vec<String> {
        extra
            .iter()
            .chain(bus_args.iter())
            .map(|s| s.to_string())
            .collect()
    };
    let learner_args = with(&[
        "learner", "--config", &config, "--steps", "1500", "--out", run,
    ]);
    let mut learner = Proc::spawn("learner", dir.path(), &strs(&learner_args));
    let a1_args = with(&["actor", "--id", "a1"]);
    let a2_args = with(&["actor", "--id", "a2"]);
    let eval_args = with(&["evaluator", "--id", "e1", "--out", run]);
    let mut actors = [
        Proc::spawn("actor-a1", dir.path(), &strs(&a1_args)),
        Proc::spawn("actor-a2", dir.path(), &strs(&a2_args)),
    ];
    let mut evaluator = Proc::spawn("evaluator", dir.path(), &strs(&eval_args));

    learner.wait_success(Duration::from_secs(240));
    evaluator.wait_success(Duration::from_secs(60));
    for actor in &mut actors {
        actor.wait_success(Duration::from_secs(30));
    }

    let mut senders = BTreeSet::new();
    let mut acted_with = BTreeSet::new();
    let mut weight_versions = BTreeSet::new();
    let mut last_card = None;
    while let Some((key, bytes)) = inbox.try_recv() {
        if key.starts_with("armprior/it/transitions/") {
            let batch: TransitionBatch = bus::decode(&bytes).unwrap();
            batch.validate().unwrap();
            senders.insert(batch.actor.clone());
            acted_with.insert(batch.policy_version);
        } else if key == keys.weights(armprior_common::Algo::Sac) {
            let message: WeightsMessage = bus::decode(&bytes).unwrap();
            message.policy.validate().unwrap();
            weight_versions.insert(message.policy.version);
        } else if key.starts_with("armprior/it/scorecards/") {
            let card: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
            if card["last"] == true {
                last_card = Some(card);
            }
        }
    }
    assert_eq!(senders, BTreeSet::from(["a1".to_owned(), "a2".to_owned()]));
    // Weights came back: published versions, and batches collected with one of them.
    assert!(
        weight_versions.iter().any(|&v| v > 0),
        "{weight_versions:?}"
    );
    assert!(
        acted_with
            .iter()
            .any(|v| weight_versions.contains(v) && *v > 0),
        "actors used versions {acted_with:?}, published {weight_versions:?}"
    );
    let card = last_card.expect("a final scorecard on the bus");
    // Rows: human, the trained policy, random. The tiny grid is 2 rings x 4 sectors: 8
    // episodes per row.
    assert_eq!(card["scorecard"]["rows"][1]["episodes"], 8, "{card}");
    assert_eq!(card["scorecard"]["rows"][2]["agent"], "random", "{card}");
    let rate = card["success_rate"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&rate));
    for file in [
        "scorecard.json",
        "scorecard.md",
        "metrics.csv",
        "policy.json",
        "checkpoint/counters.json",
    ] {
        assert!(run_dir.join(file).is_file(), "missing {file}");
    }
    let counters: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run_dir.join("checkpoint/counters.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(counters["env_steps"], 1500);
    // Update-to-data ratio 1 after 400 learning-start steps: 1100 updates.
    assert_eq!(counters["updates"], 1100);
}
