//! Build script shared by every package that links libtorch: torch-sys puts no rpath in the
//! final binary, so point the dynamic loader first at `$ORIGIN/../lib` (a bundle's own lib/
//! beside its bin/, deploy/bundle.sh) and then at `$LIBTORCH/lib` (set by .cargo/config.toml
//! to the folder scripts/setup.sh fills). A folder that does not exist is skipped, so a
//! binary in target/ loads the checkout's libtorch and a bundled one its own copy.
fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    // `$ORIGIN` reaches the linker as written: Command passes arguments without a shell.
    println!("cargo:rustc-link-arg=-Wl,-rpath,$ORIGIN/../lib");
    if let Ok(libtorch) = std::env::var("LIBTORCH") {
        let lib = std::path::Path::new(&libtorch).join("lib");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
