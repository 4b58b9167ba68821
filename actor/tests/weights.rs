//! An actor on a real (in-process) Zenoh session: it acts with the weights published to it,
//! and refuses malformed or untrusted ones (garbage bytes, another wire version, wrong shapes,
//! NaN, an older version replayed, unsigned, signed by another key, from a session that is not
//! a live learner) while it keeps acting with its last good policy; a forged `last` or `done`
//! does not stop it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use armprior_actor::ActorOptions;
use armprior_bus::{
    self as bus, BusOptions, Inbox, Keys, Progress, Signer, TransitionBatch, Verify, WeightsMessage,
};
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

/// A weights message from session `learner`, encoded (not yet sealed).
fn message(learner: &str, policy: PolicyWeights, last: bool) -> Vec<u8> {
    bus::encode(&WeightsMessage {
        learner: learner.into(),
        env_steps: 0,
        last,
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
    let progress_key = bus::publisher(&session, &keys.progress(), false).unwrap();
    // This test is the learner: its session's token is up, and it holds the signing key.
    let learner = bus::session_id(&session);
    let _alive = bus::alive(&session, &keys, "learner", &learner).unwrap();
    let (key, _) = Signer::generate().unwrap();
    let (forger, _) = Signer::generate().unwrap();
    let signed = |policy: PolicyWeights| key.seal(message(&learner, policy, false));
    let stop = AtomicBool::new(false);
    let options = ActorOptions {
        id: "a0".into(),
        first_episode: 0,
        verify: Verify::SignedBy(key.public_key()),
        refused_before: Default::default(),
    };
    std::thread::scope(|s| {
        let actor = s.spawn(|| {
            let mut agent = armprior_agent::SacAgent::new("sac", true, 1);
            armprior_actor::run(&session, &keys, &config, &options, &mut agent, &stop)
        });
        // Random exploration first: policy version 0.
        batch_where(&batches, |v| v == 0);
        weights_key.put_bytes(signed(weights(7))).unwrap();
        batch_where(&batches, |v| v == 7);

        let mut wrong_shape = weights(8);
        wrong_shape.fc2.weight.pop();
        let mut nan = weights(9);
        nan.mean.bias[1] = f32::NAN;
        let mut other_version = signed(weights(10));
        // Wire version 2: a build from before weights were sealed.
        other_version[0] = 2;
        for bad in [
            vec![0xde, 0xad, 0xbe, 0xef],
            other_version,
            signed(wrong_shape),
            signed(nan),
            // A replay of older weights: well formed, but version 5 after version 7.
            signed(weights(5)),
            // The probe's takeover, three ways: unsigned, signed by another key, and signed
            // but from a session that is no live learner; each says it is the run's last.
            bus::trust::seal(None, message(&learner, weights(777_777), true)),
            forger.seal(message(&learner, weights(777_777), true)),
            key.seal(message("0123abcd", weights(777_777), true)),
        ] {
            weights_key.put_bytes(bad).unwrap();
        }
        // A forged `done` from a session that is no live learner.
        progress_key
            .put(&Progress {
                learner: "0123abcd".into(),
                done: true,
                ..Progress::default()
            })
            .unwrap();
        // Give the actor time to see them all, then check it still acts with version 7.
        std::thread::sleep(Duration::from_millis(500));
        while batches.try_recv().is_some() {}
        for _ in 0..5 {
            let batch = batch_where(&batches, |_| true);
            assert_eq!(batch.policy_version, 7);
        }
        stop.store(true, Ordering::Relaxed);
        let report = actor.join().unwrap().unwrap();
        assert_eq!(report.weights_rejected, 8);
        assert_eq!(report.policy_version, 7);
        assert!(report.env_steps > 0);
    });
}
