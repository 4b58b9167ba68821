//! The distributed roles as separate processes through `armprior router` on loopback: a
//! learner, two actors and an evaluator. Transitions flow from both actors, weights come back
//! (the actors act with a trained policy version), and a final scorecard is published on the
//! bus and written into the run folder. A third actor, there first and alone, is killed (SIGKILL)
//! mid-run: the learner notices it leave, and the run completes without it. An evaluator
//! that comes up only after the learner finished still scores the final weights.

mod support;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Duration;

use armprior_bus::{self as bus, BusOptions, Keys, TransitionBatch, WeightsMessage};
use support::{free_port, write_tiny, Proc};

/// The tiny config written into `dir`, a free loopback endpoint for the router, and the
/// run folder.
fn setup(dir: &Path) -> (String, String, PathBuf) {
    let config = write_tiny(dir);
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    (config, endpoint, dir.join("run"))
}

/// A client session of the router at `endpoint`, once it answers (within 20 s).
fn router_client(endpoint: &str) -> zenoh::Session {
    support::eventually(Duration::from_secs(20), "the router", || {
        BusOptions::client(endpoint).open().ok()
    })
}

#[test]
fn learner_two_actors_and_an_evaluator_train_through_a_router() {
    let dir = tempfile::tempdir().unwrap();
    let (config, endpoint, run_dir) = setup(dir.path());
    let run = run_dir.to_str().unwrap();
    let _router = Proc::spawn("router", dir.path(), &["router", "--listen", &endpoint]);
    // The test's own client watches everything of the run.
    let session = router_client(&endpoint);
    let keys = Keys::new("it").unwrap();
    let inbox = bus::subscribe(&session, &keys.all(), 100_000).unwrap();
    let learner_metrics =
        bus::subscribe(&session, &keys.metrics("learner", "l0"), 100_000).unwrap();

    let bus_args = ["--connect", endpoint.as_str(), "--run", "it"];
    let with = |own: &[&str]| support::role_args(own, &bus_args);
    let learner_args = with(&[
        "learner", "--config", &config, "--steps", "1500", "--out", run,
    ]);
    let mut learner = Proc::spawn("learner", dir.path(), &learner_args);
    // a3 joins alone, and the run cannot end before a1 and a2 come: on a fast machine
    // three actors' 1500 steps took well under a second, and a kill timed by the learner's
    // metrics (every 0.2 s) came after the run had finished. Frozen at its first batch, a3
    // sends nothing more; killed once the learner counts it, it leaves mid-run for certain.
    let a3_args = with(&["actor", "--id", "a3"]);
    let mut doomed = Proc::spawn("actor-a3", dir.path(), &a3_args);
    // Every sample as it comes (no pause between them), so that a3 stops within its first
    // batches.
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    loop {
        assert!(std::time::Instant::now() < deadline, "no batch from a3");
        if let Some((key, _)) = inbox.recv_timeout(Duration::from_millis(100)) {
            if key.starts_with("armprior/it/transitions/a3.") {
                break;
            }
        }
    }
    doomed.signal(libc::SIGSTOP);
    support::eventually(Duration::from_secs(60), "a3 taken in", || {
        let (_, bytes) = learner_metrics.recv_timeout(Duration::from_millis(100))?;
        let m: bus::LearnerMetrics = serde_json::from_slice(&bytes).ok()?;
        (m.actors >= 1).then_some(m)
    });
    doomed.kill();
    let left = support::eventually(
        Duration::from_secs(60),
        "the learner notice a3 leave",
        || {
            let log = learner.log();
            let line = log
                .lines()
                .find(|l| l.contains("an actor left the run") && l.contains("a3."))?;
            Some(line.to_owned())
        },
    );
    eprintln!("{left}");

    let a1_args = with(&["actor", "--id", "a1"]);
    let a2_args = with(&["actor", "--id", "a2"]);
    let eval_args = with(&["evaluator", "--id", "e1", "--out", run]);
    let mut actors = [
        Proc::spawn("actor-a1", dir.path(), &a1_args),
        Proc::spawn("actor-a2", dir.path(), &a2_args),
    ];
    let mut evaluator = Proc::spawn("evaluator", dir.path(), &eval_args);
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
            // NAME.SESSION: the actor's name, then its Zenoh session id.
            let (name, session) = batch.actor.split_once('.').unwrap();
            assert!(!session.is_empty(), "{}", batch.actor);
            senders.insert(name.to_owned());
            acted_with.insert(batch.policy_version);
        } else if key == keys.weights(armprior_common::Algo::Sac) {
            // Sealed, unsigned on this plain bus.
            let body = bus::Verify::Nothing.open(&bytes).unwrap();
            let message: WeightsMessage = bus::decode(&body).unwrap();
            message.policy.validate().unwrap();
            weight_versions.insert(message.policy.version);
        } else if key.starts_with("armprior/it/scorecards/") {
            let card: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
            if card["last"] == true {
                last_card = Some(card);
            }
        }
    }
    senders.remove("a3");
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

#[test]
fn a_router_restarted_mid_run_is_rejoined_by_every_role_and_the_run_completes() {
    let dir = tempfile::tempdir().unwrap();
    let (config, endpoint, run_dir) = setup(dir.path());
    let run = run_dir.to_str().unwrap();
    let router_args = ["router", "--listen", endpoint.as_str()];
    let mut router = Proc::spawn("router", dir.path(), &router_args);
    let bus_args = ["--connect", endpoint.as_str(), "--run", "rr"];
    let with = |own: &[&str]| support::role_args(own, &bus_args);
    let learner_args = with(&[
        "learner", "--config", &config, "--steps", "3000", "--out", run,
    ]);
    router_client(&endpoint);
    let mut learner = Proc::spawn("learner", dir.path(), &learner_args);
    let mut actor = Proc::spawn("actor", dir.path(), &with(&["actor", "--id", "a1"]));
    let eval_args = with(&["evaluator", "--id", "e1", "--out", run]);
    let mut evaluator = Proc::spawn("evaluator", dir.path(), &eval_args);
    let keys = Keys::new("rr").unwrap();
    // The learner's live metrics, seen by a fresh client of the router at `endpoint`.
    let learner_steps = |timeout: Duration| -> Option<(u64, Duration)> {
        let start = std::time::Instant::now();
        let session = router_client(&endpoint);
        let metrics = bus::subscribe(&session, &keys.metrics("learner", "l0"), 1000).unwrap();
        let (_, bytes) = metrics.recv_timeout(timeout)?;
        let m: bus::LearnerMetrics = serde_json::from_slice(&bytes).unwrap();
        bus::close(&session);
        Some((m.env_steps, start.elapsed()))
    };
    // Watched on one session from the start: a fresh client per look took long enough that
    // on a fast machine the 3000 steps could be in before the router went down.
    let watcher = router_client(&endpoint);
    let metrics = bus::subscribe(&watcher, &keys.metrics("learner", "l0"), 1000).unwrap();
    support::eventually(Duration::from_secs(120), "600 steps taken in", || {
        let (_, bytes) = metrics.recv_timeout(Duration::from_millis(100))?;
        let m: bus::LearnerMetrics = serde_json::from_slice(&bytes).ok()?;
        (m.env_steps >= 600).then_some(())
    });
    // The actor frozen while the router is down, so that the run is mid-way for certain
    // when it comes back: down for 2 s, then up again on the same endpoint.
    actor.signal(libc::SIGSTOP);
    router.kill();
    std::thread::sleep(Duration::from_secs(2));
    let _router = Proc::spawn("router-again", dir.path(), &router_args);
    let (steps, after) = learner_steps(Duration::from_secs(60)).expect("the learner back");
    eprintln!("learner metrics {after:?} after the router restart, at {steps} steps");
    assert!(
        steps < 3000,
        "the run ended before the router came back ({steps} steps)"
    );
    actor.signal(libc::SIGCONT);
    learner.wait_success(Duration::from_secs(240));
    evaluator.wait_success(Duration::from_secs(60));
    actor.wait_success(Duration::from_secs(30));
    let counters: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run_dir.join("checkpoint/counters.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(counters["env_steps"], 3000);
    assert!(run_dir.join("scorecard.json").is_file());
}

#[test]
fn an_evaluator_that_comes_up_after_the_learner_finished_still_scores_the_final_weights() {
    // The learner and its actor finish with no evaluator on the bus; one comes up only
    // then. Without the learner staying on the bus (`bus.final_scorecard_wait`), the final
    // weights died with its publisher's late-joiner cache and this evaluator waited forever.
    let dir = tempfile::tempdir().unwrap();
    let (config, endpoint, run_dir) = setup(dir.path());
    let run = run_dir.to_str().unwrap();
    let _router = Proc::spawn("router", dir.path(), &["router", "--listen", &endpoint]);
    router_client(&endpoint);
    let bus_args = ["--connect", endpoint.as_str(), "--run", "late"];
    let with = |own: &[&str]| support::role_args(own, &bus_args);
    let learner_args = with(&[
        "learner", "--config", &config, "--steps", "1000", "--out", run,
    ]);
    let mut learner = Proc::spawn("learner", dir.path(), &learner_args);
    let mut actor = Proc::spawn("actor", dir.path(), &with(&["actor", "--id", "a1"]));
    actor.wait_success(Duration::from_secs(240));
    support::eventually(
        Duration::from_secs(60),
        "the finished learner waiting for a scorecard",
        || {
            let log = learner.log();
            log.contains("waiting for an evaluator to score the final weights")
                .then_some(())
        },
    );
    assert!(!run_dir.join("scorecard.json").exists());

    let eval_args = with(&["evaluator", "--id", "e1", "--out", run]);
    let mut evaluator = Proc::spawn("evaluator", dir.path(), &eval_args);
    evaluator.wait_success(Duration::from_secs(120));
    // Well inside bus.final_scorecard_wait (300 s): it left on the scorecard.
    learner.wait_success(Duration::from_secs(30));
    let card: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("scorecard.json")).unwrap())
            .unwrap();
    // The trained row, over the tiny grid's 2 rings x 4 sectors.
    assert_eq!(card["rows"][1]["episodes"], 8, "{card}");
}
