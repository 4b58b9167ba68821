//! Bakes the source fingerprint (fingerprint.rs) into the extension, so the installed wheel
//! can say which source it was built from.

include!("fingerprint.rs");

fn main() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("python/ sits in the workspace root")
        .to_path_buf();
    for source in FINGERPRINT_SOURCES {
        println!("cargo:rerun-if-changed={}", root.join(source).display());
    }
    let fingerprint = source_fingerprint(&root).expect("reading the package's sources");
    println!("cargo:rustc-env=ARMPRIOR_SOURCE_FINGERPRINT={fingerprint}");
}
