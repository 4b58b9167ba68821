//! Build script shared by every package that links libtorch: torch-sys puts no rpath in the
//! final binary, so point the dynamic loader at `$LIBTORCH/lib` (set by .cargo/config.toml
//! to the folder scripts/setup.sh fills).
fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    if let Ok(libtorch) = std::env::var("LIBTORCH") {
        let lib = std::path::Path::new(&libtorch).join("lib");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
