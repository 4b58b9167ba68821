//! A stop that saves: SIGTERM (what `docker compose stop` and `kill` send) makes `armprior
//! train` take the updates it owes, write its curve's row, checkpoint and exit 0; `--resume`
//! then trains no step again and the learning curve continues.

mod support;

use std::time::{Duration, Instant};

use serde_json::Value;

#[test]
fn sigterm_checkpoints_ends_the_curve_there_and_resume_trains_no_step_twice() {
    let dir = tempfile::tempdir().unwrap();
    // No periodic checkpoint before the signal: the only one can come from the stop.
    let config = dir.path().join("tiny.toml");
    std::fs::write(
        &config,
        support::TINY.replace("checkpoint_period = 400", "checkpoint_period = 1000000"),
    )
    .unwrap();
    let config = config.to_str().unwrap();
    let run = dir.path().join("run");
    let run_arg = run.to_str().unwrap();
    let mut first = support::Proc::spawn(
        "first",
        dir.path(),
        &[
            "train", "--config", config, "--steps", "1000000", "--out", run_arg,
        ],
    );
    let curve = run.join("metrics.csv");
    support::eventually(Duration::from_secs(120), "1000 steps on the curve", || {
        let text = std::fs::read_to_string(&curve).ok()?;
        let last = text
            .lines()
            .last()?
            .split(',')
            .next()?
            .parse::<u64>()
            .ok()?;
        (last >= 1000).then_some(())
    });
    let counters = run.join("checkpoint/counters.json");
    assert!(!counters.exists(), "a checkpoint before the signal");

    let signalled = Instant::now();
    first.signal(libc::SIGTERM);
    first.wait_success(Duration::from_secs(30));
    let stopped_in = signalled.elapsed();
    assert!(first.log().contains("stopped at"), "{}", first.log());
    let saved: Value = serde_json::from_str(&std::fs::read_to_string(&counters).unwrap()).unwrap();
    let at = saved["env_steps"].as_u64().unwrap();
    assert!(at >= 1000, "{saved}");
    // Every update the data owed is in the checkpoint: UTD 1 after 400 learning-start steps.
    assert_eq!(saved["updates"].as_u64(), Some(at - 400), "{saved}");
    // The curve ends where the checkpoint does, whether or not a row was due: a stop at the
    // budget used to lose its row for good (role.rs, `stop_row`).
    assert_eq!(support::curve_steps(&run).last(), Some(&at));
    assert!(stopped_in < Duration::from_secs(20), "{stopped_in:?}");

    // Exactly one update per step past learning_starts over both parts: no step trained
    // twice, none skipped; one curve.
    let steps = support::resume_600_more_and_check(&run, at);
    // The rows of the first part (one per 200 steps up to the signal), then the resumed ones.
    assert!(steps.iter().filter(|&&s| s <= at).count() >= 4, "{steps:?}");
}

#[test]
fn a_second_signal_exits_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let config = support::write_tiny(dir.path());
    let run = dir.path().join("run");
    let mut train = support::Proc::spawn(
        "train",
        dir.path(),
        &[
            "train",
            "--config",
            &config,
            "--steps",
            "1000000",
            "--out",
            run.to_str().unwrap(),
        ],
    );
    // Running (its curve has a row) before the signals, so the handlers are in place.
    support::eventually(Duration::from_secs(120), "a curve row", || {
        let text = std::fs::read_to_string(run.join("metrics.csv")).ok()?;
        (text.lines().count() >= 2).then_some(())
    });
    for _ in 0..2 {
        train.signal(libc::SIGTERM);
        // Apart, or the kernel merges two pending SIGTERMs into one.
        std::thread::sleep(Duration::from_millis(50));
    }
    let status = support::eventually(Duration::from_secs(10), "the exit", || {
        train.child.try_wait().unwrap()
    });
    // 130: the second signal's immediate exit, not the first one's clean stop (0).
    assert_eq!(status.code(), Some(130), "{}", train.log());
}
