//! An actor on a real (in-process) Zenoh session: it acts with the weights published to it,
//! and refuses malformed ones (garbage bytes, another wire version, wrong shapes, NaN, an older
//! version replayed) while it keeps acting with its last good policy.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use armprior_actor::ActorOptions;
use armprior_bus::{self as bus, BusOptions, Inbox, Keys, TransitionBatch, WeightsMessage};
use armprior_common::env::{ACTION_DIM, OBS_DIM};
use armprior_common::policy_net::{DenseLayer, PolicyWeights};
use armprior_common::{Algo, Config};

fn layer(inputs: usize, outputs: usize, value: f32) -> DenseLayer {
    DenseLayer {
        inputs,
        outputs,
        weight: vec![value; inputs * outputs],
        bias: vec![0.0; outputs],
    }
}

fn weights(version: u64) -> PolicyWeights {
    PolicyWeights {
        version,
        fc1: layer(OBS_DIM, 8, 0.01),
        fc2: layer(8, 8, 0.1),
        mean: layer(8, ACTION_DIM, 0.1),
        log_std: layer(8, ACTION_DIM, 0.0),
        log_std_bounds: [-5.0, 2.0],
    }
}

fn message(policy: PolicyWeights) -> Vec<u8> {
    bus::encode(&WeightsMessage {
        env_steps: 0,
        last: false,
        policy,
    })
}

/// Waits for the next batch whose policy version satisfies `ok`, failing after 20 s.
fn batch_where(inbox: &Inbox, ok: impl Fn(u64) -> bool) -> TransitionBatch {
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline {
        if let Some((_, bytes)) = inbox.recv_timeout(Duration::from_millis(100)) {
            let batch: TransitionBatch = bus::decode(&bytes).unwrap();
            batch.validate().unwrap();
            if ok(batch.policy_version) {
                return batch;
            }
        }
    }
    panic!("no batch with the expected policy version within 20 s");
}

#[test]
fn actor_keeps_its_last_good_policy_when_given_malformed_weights() {
    let session = BusOptions::default().open().unwrap();
    let keys = Keys::new("actor-test").unwrap();
    let mut config = Config::default();
    // No learner acknowledges here: let the actor run far ahead.
    config.bus.max_in_flight = 10_000_000;
    let config = config.validated().unwrap();
    let batches = bus::subscribe(&session, &keys.all_transitions(), 100_000).unwrap();
    let weights_key = bus::publisher(&session, &keys.weights(Algo::Sac), true).unwrap();
    let stop = AtomicBool::new(false);
    let options = ActorOptions {
        id: "a0".into(),
        first_episode: 0,
    };
    std::thread::scope(|s| {
        let actor = s.spawn(|| {
            let mut agent = bus::SacAgent::new("sac", true, 1);
            armprior_actor::run(&session, &keys, &config, &options, &mut agent, &stop)
        });
        // Random exploration first: policy version 0.
        batch_where(&batches, |v| v == 0);
        weights_key.put_bytes(message(weights(7))).unwrap();
        batch_where(&batches, |v| v == 7);

        let mut wrong_shape = weights(8);
        wrong_shape.fc2.weight.pop();
        let mut nan = weights(9);
        nan.mean.bias[1] = f32::NAN;
        let mut other_version = message(weights(10));
        // Wire version 1: a build from before `truncated` went on the wire.
        other_version[0] = 1;
        for bad in [
            vec![0xde, 0xad, 0xbe, 0xef],
            other_version,
            message(wrong_shape),
            message(nan),
            // A replay of older weights: well formed, but version 5 after version 7.
            message(weights(5)),
        ] {
            weights_key.put_bytes(bad).unwrap();
        }
        // Give the actor time to see all five, then check it still acts with version 7.
        std::thread::sleep(Duration::from_millis(500));
        while batches.try_recv().is_some() {}
        for _ in 0..5 {
            let batch = batch_where(&batches, |_| true);
            assert_eq!(batch.policy_version, 7);
        }
        stop.store(true, Ordering::Relaxed);
        let report = actor.join().unwrap().unwrap();
        assert_eq!(report.weights_rejected, 5);
        assert_eq!(report.policy_version, 7);
        assert!(report.env_steps > 0);
    });
}
