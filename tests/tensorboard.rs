//! Every run writes its learning curve as TensorBoard scalars (`tb/`), under the names of
//! `metrics.csv`: read back here by TensorBoard's own event reader (the `tensorboard` Python
//! package in the venv `scripts/setup.sh` makes), value for value.

mod support;

use std::path::Path;
use std::process::Command;

use support::{armprior_ok, write_tiny};

#[test]
fn tensorboards_event_reader_reads_the_learning_curve_of_metrics_csv() {
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".deps/venv/bin/python");
    assert!(
        python.is_file(),
        "{} is missing: run ./scripts/setup.sh, which makes the test venv",
        python.display()
    );
    let dir = tempfile::tempdir().unwrap();
    let config = write_tiny(dir.path());
    let run = dir.path().join("run");
    armprior_ok(&[
        "train",
        "--config",
        &config,
        "--steps",
        "1000",
        "--out",
        run.to_str().unwrap(),
    ]);
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/read_tensorboard.py");
    let out = Command::new(&python)
        .arg(&script)
        .arg(run.join("tb"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let scalars: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();

    let mut csv = csv::Reader::from_path(run.join("metrics.csv")).unwrap();
    let header = csv.headers().unwrap().clone();
    let rows: Vec<csv::StringRecord> = csv.records().map(Result::unwrap).collect();
    // The tiny config logs every 200 steps: 200, 400, ..., 1000.
    assert_eq!(rows.len(), 5);
    for (column, name) in header.iter().enumerate().skip(1) {
        let expected: Vec<(u64, f64)> = rows
            .iter()
            .filter_map(|r| Some((r[0].parse().ok()?, r[column].parse().ok()?)))
            .collect();
        let got: Vec<(u64, f64)> = scalars[name]
            .as_array()
            .map(|points| {
                points
                    .iter()
                    .map(|p| (p[0].as_u64().unwrap(), p[1].as_f64().unwrap()))
                    .collect()
            })
            .unwrap_or_default();
        assert_eq!(got.len(), expected.len(), "{name}: {got:?} vs {expected:?}");
        for ((gs, gv), (es, ev)) in got.iter().zip(&expected) {
            assert_eq!(gs, es, "{name}");
            // Stored as f32: equal to the CSV's value to f32 precision.
            assert!(
                (gv - ev).abs() <= 1e-6 * ev.abs().max(1.0),
                "{name} at {gs}: {gv} vs {ev}"
            );
        }
    }
    for name in [
        "train/success_rate",
        "eval/success_rate",
        "updates",
        "updates_per_second",
    ] {
        assert!(scalars.get(name).is_some(), "{name} missing: {scalars}");
    }
}
