//! The Python package (`python/`): its pytest suite, run against the wheel the set-up script
//! installed into the test venv, after checking that the wheel was built from this tree
//! (python/fingerprint.rs), so a stale build is named instead of tested. The suite drives the
//! binary under test (`ARMPRIOR_BIN`) for the files the package must agree with.

use std::path::Path;
use std::process::Command;

include!("../python/fingerprint.rs");

#[test]
fn the_python_package_built_from_this_source_passes_its_tests() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python = root.join(".deps/venv/bin/python");
    assert!(
        python.is_file(),
        "{} is missing: run ./scripts/setup.sh, which makes the test venv and installs the \
         package into it",
        python.display()
    );
    let installed = Command::new(&python)
        .args(["-c", "import armprior; print(armprior.SOURCE_FINGERPRINT)"])
        .output()
        .expect("running the test venv's python");
    assert!(
        installed.status.success(),
        "armprior does not import in the test venv: run ./scripts/setup.sh\n{}",
        String::from_utf8_lossy(&installed.stderr)
    );
    let installed = String::from_utf8_lossy(&installed.stdout).trim().to_owned();
    let source = source_fingerprint(root).expect("reading the package's sources");
    assert_eq!(
        installed, source,
        "the armprior wheel in the test venv was built from other sources than this tree's \
         (fingerprint {installed}, the tree's {source}): run ./scripts/setup.sh to rebuild it"
    );
    let run = Command::new(&python)
        .args([
            "-m",
            "pytest",
            "python/tests",
            "-q",
            "-p",
            "no:cacheprovider",
        ])
        .current_dir(root)
        .env("ARMPRIOR_BIN", env!("CARGO_BIN_EXE_armprior"))
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .expect("running pytest in the test venv");
    let stdout = String::from_utf8_lossy(&run.stdout);
    println!("{stdout}");
    assert!(
        run.status.success(),
        "the Python package's tests failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
}
