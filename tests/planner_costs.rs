//! Decision-time costs changed live: a planning evaluator scoring a PlaNet model takes new
//! cost weights from one put on `armprior/<run>/planner/costs` and scores again with them,
//! with no restart; malformed cost messages are refused, counted, and change nothing.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use armprior_bus::{self as bus, BusOptions, Inbox, Keys};
use armprior_common::{Algo, Config};
use armprior_evaluator::ScorecardMessage;
use armprior_planner::{ModelTrainer, PlanningAgent};
use zenoh::Wait as _;

fn next_card(cards: &Inbox, deadline: Duration) -> ScorecardMessage {
    let (_, bytes) = cards
        .recv_timeout(deadline)
        .expect("a scorecard within the deadline");
    serde_json::from_slice(&bytes).expect("a scorecard message")
}

/// The planner's row (the human reference row comes first).
fn planner_row(card: &ScorecardMessage) -> &armprior_evaluator::scorecard::Row {
    card.scorecard
        .rows
        .iter()
        .find(|r| r.agent.starts_with("planet"))
        .expect("a planner row")
}

fn control_mean(card: &ScorecardMessage) -> f64 {
    planner_row(card)
        .metrics
        .get("control_mean")
        .expect("control mean")
        .mean
}

#[test]
fn a_cost_weight_put_changes_the_running_planners_weights() {
    let mut config = Config::default();
    config.train.algo = Algo::Planet;
    // A small model and CEM keep each scorecard to about a second.
    let p = &mut config.planet;
    (p.model.deterministic, p.model.stochastic, p.model.hidden) = (16, 4, 16);
    (p.search.horizon, p.search.iterations) = (4, 3);
    (p.search.candidates, p.search.top_k) = (60, 6);
    config.env.episode_steps = 25;
    config.eval.rings = 1;
    config.eval.sectors = 2;
    let config = config.validated().unwrap();

    let session = BusOptions::default().open().unwrap();
    let keys = Keys::new("costs-live").unwrap();
    let (on_card, cards) = Inbox::bounded(64.into());
    let _cards = session
        .declare_subscriber(keys.all_scorecards())
        .callback(on_card)
        .wait()
        .unwrap();
    let (on_metrics, metrics) = Inbox::bounded(64.into());
    let _metrics = session
        .declare_subscriber(keys.metrics("evaluator", "e0"))
        .callback(on_metrics)
        .wait()
        .unwrap();
    let weights = bus::WeightsPublisher::new(&session, &keys, Algo::Planet).unwrap();
    // This test is the (unsigned, plain) model trainer: its session's token is up.
    let learner = bus::session_id(&session);
    let _alive = bus::alive(&session, &keys, "learner", &learner).unwrap();
    let model = ModelTrainer::new(&config.planet, &config.env, 0, tch::Device::Cpu)
        .export(&learner, 40, false);
    let stop = AtomicBool::new(false);

    /// Stops the evaluator however the test ends, so a failed assertion fails instead of
    /// waiting on the evaluator thread forever.
    struct StopOnDrop<'a>(&'a AtomicBool);
    impl Drop for StopOnDrop<'_> {
        fn drop(&mut self) {
            self.0.store(true, Ordering::Relaxed);
        }
    }

    std::thread::scope(|s| {
        let _stop = StopOnDrop(&stop);
        let evaluator = s.spawn(|| {
            let mut agent = PlanningAgent::new(
                &config.planet,
                &config.env,
                config.costs,
                false,
                tch::Device::Cpu,
            );
            let options = armprior_evaluator::worker::WorkerOptions {
                out: None,
                id: "e0",
                verify: bus::Verify::Nothing,
                refused_before: Default::default(),
            };
            armprior_evaluator::worker::run(&session, &keys, &config, &mut agent, options, &stop)
        });
        // The evaluator's subscriber may not be up yet; the publisher's cache serves it
        // when it is, and a repeat covers the time before.
        let start = Instant::now();
        let first = loop {
            weights
                .put(bus::trust::seal(None, bus::encode(&model)))
                .unwrap();
            if let Some((_, bytes)) = cards.recv_timeout(Duration::from_millis(500)) {
                break serde_json::from_slice::<ScorecardMessage>(&bytes).unwrap();
            }
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "no first scorecard"
            );
        };
        assert_eq!(first.planner_costs, "none");
        assert_eq!(first.policy_version, 0);
        while cards.try_recv().is_some() {}

        // Two malformed messages, then the real one, in one burst.
        let key = keys.planner_costs();
        session.put(&key, b"{not json".to_vec()).wait().unwrap();
        session
            .put(&key, br#"{"energy": -1.0}"#.to_vec())
            .wait()
            .unwrap();
        session
            .put(&key, br#"{"energy": 0.5}"#.to_vec())
            .wait()
            .unwrap();
        let rescored = loop {
            let card = next_card(&cards, Duration::from_secs(60));
            if card.planner_costs != "none" {
                break card;
            }
        };
        // The same model, scored again with the new weights: no restart, no new version.
        assert_eq!(rescored.planner_costs, "energy=0.5");
        assert_eq!(rescored.policy_version, first.policy_version);
        assert_eq!(planner_row(&rescored).agent, "planet (energy=0.5)");
        // The energy cost prices |a| exactly (it needs no decoding), so even an untrained
        // model's plans get gentler: a lower mean action norm than without costs.
        assert!(
            control_mean(&rescored) < control_mean(&first),
            "{} vs {}",
            control_mean(&rescored),
            control_mean(&first)
        );
        // The evaluator's metrics after the rescore count the two refused messages, each by
        // what was wrong: the syntax error as malformed, the negative weight as a bad value.
        let counted = (0..50).find_map(|_| {
            let (_, bytes) = metrics.recv_timeout(Duration::from_secs(1))?;
            let v: serde_json::Value = serde_json::from_slice(&bytes).ok()?;
            let rejected = &v["rejected"];
            (v["planner_costs"] == "energy=0.5").then(|| {
                Some((
                    rejected["garbage"].as_u64()?,
                    rejected["bad_value"].as_u64()?,
                ))
            })?
        });
        assert_eq!(counted, Some((1, 1)));
        stop.store(true, Ordering::Relaxed);
        assert!(evaluator.join().unwrap().unwrap().is_none());
    });
}
