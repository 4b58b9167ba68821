//! The files committed under docs/results, for the tests that read every one of a kind.

use std::path::{Path, PathBuf};

/// docs/results.
pub fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results")
}

/// Every file under docs/results whose name is one of `names`, depth first.
pub fn files_named(names: &[&str]) -> Vec<PathBuf> {
    fn walk(dir: &Path, names: &[&str], found: &mut Vec<PathBuf>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(&path, names, found);
            } else if path
                .file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| names.contains(&n))
            {
                found.push(path);
            }
        }
    }
    let mut found = Vec::new();
    walk(&dir(), names, &mut found);
    found
}
