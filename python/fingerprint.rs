// The source fingerprint of the Python package: a CRC-64 over the files its wheel is built
// from, in a fixed order. `python/build.rs` bakes it into the wheel
// (`armprior.SOURCE_FINGERPRINT`) and `tests/python.rs` recomputes it over the tree, so a
// wheel in the test venv older than the source is named as stale instead of tested. Both
// `include!` this file, so they cannot disagree on what the wheel is made of.

/// What the wheel is built from, relative to the workspace root: folders (every file in
/// them, but Python's caches) and single files.
const FINGERPRINT_SOURCES: [&str; 7] = [
    "common/src",
    "common/Cargo.toml",
    "python/src",
    "python/armprior",
    "python/Cargo.toml",
    "python/pyproject.toml",
    "Cargo.lock",
];

/// The files of [`FINGERPRINT_SOURCES`] under `root`, sorted by their path relative to it.
fn fingerprint_files(root: &std::path::Path) -> std::io::Result<Vec<std::path::PathBuf>> {
    fn walk(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) -> std::io::Result<()> {
        for entry in std::fs::read_dir(dir)? {
            let path = entry?.path();
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if name == "__pycache__" || name.ends_with(".pyc") || name.ends_with(".so") {
                continue;
            }
            if path.is_dir() {
                walk(&path, out)?;
            } else {
                out.push(path);
            }
        }
        Ok(())
    }
    let mut files = Vec::new();
    for source in FINGERPRINT_SOURCES {
        let path = root.join(source);
        if path.is_dir() {
            walk(&path, &mut files)?;
        } else {
            files.push(path);
        }
    }
    files.sort();
    Ok(files)
}

/// CRC-64 (ECMA-182) over each file's path relative to `root` and its bytes, as 16 hex
/// digits. A staleness check, not a security one.
fn source_fingerprint(root: &std::path::Path) -> std::io::Result<String> {
    let crc = crc::Crc::<u64>::new(&crc::CRC_64_ECMA_182);
    let mut digest = crc.digest();
    for path in fingerprint_files(root)? {
        let relative = path.strip_prefix(root).unwrap_or(&path);
        digest.update(relative.to_string_lossy().as_bytes());
        digest.update(&[0]);
        digest.update(&std::fs::read(&path)?);
        digest.update(&[0]);
    }
    Ok(format!("{:016x}", digest.finalize()))
}
