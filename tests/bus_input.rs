//! Hostile input on the transitions key of a running `armprior train --listen`: garbage
//! bytes, a message of an unknown wire version, wrong dimensions and NaNs, then a flood of
//! 20 payloads of 50 MB. The learner refuses each one, counts it by kind in its live metrics
//! (the flood as inbox drops), its memory stays bounded, and its replay buffer and weights
//! stay finite; the run still finishes with a scorecard.

mod support;

use std::time::Duration;

use armprior_bus::{self as bus, BusOptions, Inbox, Keys, LearnerMetrics, TransitionBatch};
use armprior_common::env::OBS_DIM;
use armprior_common::policy_net::PolicyWeights;
use armprior_common::transition::Transition;
use support::{eventually, free_port, write_tiny, Proc};
use zenoh::Wait as _;

fn good_transition() -> Transition {
    Transition {
        obs: [0.1; OBS_DIM],
        action: [0.0, 0.5, -0.5],
        reward: 0.01,
        next_obs: [0.1; OBS_DIM],
        terminated: false,
        truncated: false,
    }
}

#[test]
fn learner_rejects_and_counts_bad_transitions_and_stays_finite() {
    let dir = tempfile::tempdir().unwrap();
    let config = write_tiny(dir.path());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let run_dir = dir.path().join("run");
    let mut train = Proc::spawn(
        "train",
        dir.path(),
        &[
            "train",
            "--config",
            &config,
            // Far more steps than the test needs: the run must outlive the flood, whose
            // effect is read from the learner's /proc status, so the test stops it (SIGTERM,
            // a stop that checkpoints) when it has seen enough. With 3000 steps, a learner
            // twice as fast had finished before the flood was counted.
            "--steps",
            "1000000",
            "--run",
            "hostile",
            "--listen",
            &endpoint,
            "--out",
            run_dir.to_str().unwrap(),
        ],
    );
    let session = eventually(Duration::from_secs(30), "the train listener", || {
        BusOptions::client(&endpoint).open().ok()
    });
    let keys = Keys::new("hostile").unwrap();
    let (on_metrics, metrics) = Inbox::bounded(10_000.into());
    let _sub = session
        .declare_subscriber(keys.metrics("learner", "l0"))
        .callback(on_metrics)
        .wait()
        .unwrap();

    let mut unknown_version = TransitionBatch::new("evil", 0);
    unknown_version.push(&good_transition());
    let mut unknown_version = bus::encode(&unknown_version);
    unknown_version[0] = 7;
    let mut wrong_dims = TransitionBatch::new("evil", 1);
    wrong_dims.push(&good_transition());
    wrong_dims.obs.truncate(OBS_DIM - 1);
    wrong_dims.obs_dim = (OBS_DIM - 1) as u32;
    let mut nan = TransitionBatch::new("evil", 2);
    let mut t = good_transition();
    t.next_obs[4] = f32::NAN;
    nan.push(&t);
    let messages = [
        // This build's wire version, then bytes that are no batch (a string length past the
        // end).
        vec![bus::WIRE_VERSION as u8, 0xde, 0xad, 0xbe, 0xef],
        unknown_version,
        bus::encode(&wrong_dims),
        bus::encode(&nan),
    ];
    let publisher = session
        .declare_publisher(keys.transitions("evil"))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .wait()
        .unwrap();
    // Wait until the learner is up (its metrics flow), then send each bad message once.
    eventually(Duration::from_secs(60), "the learner's metrics", || {
        metrics.recv_timeout(Duration::from_millis(100))
    });
    for m in &messages {
        publisher.put(m.clone()).wait().unwrap();
    }
    let seen = eventually(Duration::from_secs(60), "all four rejections", || {
        let (_, bytes) = metrics.recv_timeout(Duration::from_millis(100))?;
        let m: LearnerMetrics = serde_json::from_slice(&bytes).unwrap();
        (m.rejected.total() >= 4).then_some(m)
    });
    assert_eq!(seen.rejected.garbage, 1, "{seen:?}");
    assert_eq!(seen.rejected.unknown_version, 1, "{seen:?}");
    assert_eq!(seen.rejected.wrong_dimensions, 1, "{seen:?}");
    assert_eq!(seen.rejected.bad_value, 1, "{seen:?}");
    assert_eq!(seen.batches_rejected, 4);

    // The probe's flood: 20 reliable puts of 50 MB took the learner from 150 MB to 1.2 GB
    // when its inbox was bounded by count alone. Each is over the per-message limit (a real
    // batch's size), so none is queued: the peak resident set grows by what Zenoh holds to
    // reassemble one, not by the flood.
    let peak = |pid: u32| -> u64 {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
        let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
        line.split_whitespace()
            .nth(1)
            .unwrap()
            .parse::<u64>()
            .unwrap()
            / 1024
    };
    let before = peak(train.child.id());
    let huge = vec![7u8; 50 << 20];
    for _ in 0..20 {
        publisher.put(huge.clone()).wait().unwrap();
    }
    let flooded = eventually(Duration::from_secs(60), "the flood counted", || {
        let (_, bytes) = metrics.recv_timeout(Duration::from_millis(100))?;
        let m: LearnerMetrics = serde_json::from_slice(&bytes).unwrap();
        (m.inbox_dropped >= 20).then_some(m)
    });
    let after = peak(train.child.id());
    eprintln!("learner peak RSS {before} MB before the 1 GB flood, {after} MB after");
    assert!(after < before + 400, "{before} MB -> {after} MB");
    assert_eq!(flooded.batches_rejected, 4, "{flooded:?}");
    train.signal(libc::SIGTERM);
    train.wait_success(Duration::from_secs(60));

    // Weights and every stored transition are finite.
    let policy: PolicyWeights =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("policy.json")).unwrap())
            .unwrap();
    policy.validate().unwrap();
    let replay = std::fs::read(run_dir.join("checkpoint/replay.bin")).unwrap();
    // Header: 8 magic bytes, a u32 format, five u64 sizes; then f32 columns.
    let values: Vec<f32> = replay[8 + 4 + 40..]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect();
    assert!(!values.is_empty());
    assert!(values.iter().all(|v| v.is_finite()));
}
