//! Every learning curve committed under docs/results reads with the one reader and writes
//! back byte for byte with the one writer: a resume that cuts a curve back rewrites the rows
//! it keeps, so the pair must lose nothing of what older versions wrote.

use armprior_common::curve::{Curve, CurveFile};

mod results;

#[test]
fn every_committed_curve_reads_and_writes_back_byte_for_byte() {
    let found = results::files_named(&["metrics.csv"]);
    // The reproduction alone commits 60 finished SAC runs.
    assert!(
        found.len() >= 60,
        "{} curves under {}",
        found.len(),
        results::dir().display()
    );
    let out = tempfile::tempdir().unwrap();
    let copy = out.path().join("metrics.csv");
    for path in &found {
        let curve = Curve::read(path).unwrap_or_else(|e| panic!("{e}"));
        drop(CurveFile::create(&copy, &curve.stat_names, &curve.rows).unwrap());
        let (old, new) = (
            std::fs::read_to_string(path).unwrap(),
            std::fs::read_to_string(&copy).unwrap(),
        );
        assert!(
            old == new,
            "{} does not write back as it was",
            path.display()
        );
    }
}
