//! A client nobody here wrote: the Python `eclipse-zenoh` package, in the venv
//! `scripts/setup.sh` makes (`.deps/venv`), subscribes to `armprior/<run>/**` of a running
//! `armprior train --listen ...` and parses its live metrics and a scorecard as JSON.

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use support::{free_port, write_tiny, Proc};

/// The venv `scripts/setup.sh` makes with the `eclipse-zenoh` release that speaks the
/// protocol of the Rust zenoh 1.10 library.
fn venv_python() -> PathBuf {
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".deps/venv/bin/python");
    assert!(
        python.is_file(),
        "{} is missing: run ./scripts/setup.sh, which makes the test venv",
        python.display()
    );
    python
}

#[test]
fn python_eclipse_zenoh_reads_metrics_and_scorecards_as_json() {
    let python = venv_python();
    let dir = tempfile::tempdir().unwrap();
    let config = write_tiny(dir.path());
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run_dir = dir.path().join("run");
    let mut train = Proc::spawn(
        "train",
        dir.path(),
        &[
            "train",
            "--config",
            &config,
            // Never reached: the run goes on until the client has read it, then stops on
            // SIGINT. A 2400-step run could end on a fast machine before the client had
            // subscribed.
            "--steps",
            "1000000",
            "--run",
            "py",
            "--listen",
            &endpoint,
            "--out",
            run_dir.to_str().unwrap(),
        ],
    );
    support::wait_for_port(port, Duration::from_secs(60));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/subscribe.py");
    let out = Command::new(&python)
        .arg(&script)
        .args([&endpoint, "py"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "subscribe.py: {}\ntrain log:\n{}",
        String::from_utf8_lossy(&out.stderr),
        train.log()
    );
    let seen: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(seen["metrics_role"], "learner");
    assert!(seen["updates"].as_u64().unwrap() > 0, "{seen}");
    assert!(seen["alpha"].as_f64().unwrap() > 0.0, "{seen}");
    let agents: Vec<&str> = seen["agents"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap())
        .collect();
    assert_eq!(agents[0], "human");
    assert!(agents[1].starts_with("sac ("), "{agents:?}");
    train.signal(libc::SIGINT);
    train.wait_success(Duration::from_secs(240));
}
