//! A client nobody here wrote: the Python `eclipse-zenoh` package, installed with pip into a
//! venv this test makes, subscribes to `armprior/<run>/**` of a running
//! `armprior train --listen ...` and parses its live metrics and a scorecard as JSON.

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use support::{free_port, write_tiny, Proc};

/// The eclipse-zenoh release that speaks the protocol of the Rust zenoh 1.10 library.
const ECLIPSE_ZENOH: &str = "eclipse-zenoh==1.10.2";

fn venv_python() -> PathBuf {
    let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join("py-zenoh");
    let python = venv.join("bin/python");
    let ready = venv.join("installed");
    if std::fs::read_to_string(&ready).ok().as_deref() != Some(ECLIPSE_ZENOH) {
        let made = Command::new("python3")
            .args(["-m", "venv", "--clear"])
            .arg(&venv)
            .status()
            .expect("python3 runs");
        assert!(made.success(), "python3 -m venv failed");
        let pip = Command::new(&python)
            .args(["-m", "pip", "install", "--quiet", ECLIPSE_ZENOH])
            .output()
            .unwrap();
        assert!(
            pip.status.success(),
            "pip install {ECLIPSE_ZENOH}: {}",
            String::from_utf8_lossy(&pip.stderr)
        );
        std::fs::write(&ready, ECLIPSE_ZENOH).unwrap();
    }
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
            "--steps",
            "2400",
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
    train.wait_success(Duration::from_secs(240));
}
