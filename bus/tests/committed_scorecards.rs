//! Every scorecard an evaluator wrote into a committed run folder (`scorecards/*.json`, the
//! learning curve a sweep's results and plots are built from) reads as the typed message the
//! bus carries: the sweep reads them with it, and a file it could not read would drop a point
//! from a committed result without a word.

use std::path::{Path, PathBuf};

use armprior_bus::ScorecardMessage;

fn scorecards(dir: &Path, found: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            scorecards(&path, found);
        } else if path.extension().is_some_and(|e| e == "json")
            && path
                .parent()
                .and_then(Path::file_name)
                .is_some_and(|d| d == "scorecards")
        {
            found.push(path);
        }
    }
}

#[test]
fn every_committed_scorecard_reads_as_a_scorecard_message() {
    let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results");
    let mut found = Vec::new();
    scorecards(&results, &mut found);
    // 2206 when this test was written; more as results are committed.
    assert!(
        found.len() >= 2000,
        "{} scorecards under {}",
        found.len(),
        results.display()
    );
    for path in &found {
        let card = ScorecardMessage::from_json(&std::fs::read(path).unwrap());
        assert!(
            card.is_some(),
            "{} is not a scorecard message",
            path.display()
        );
    }
}
