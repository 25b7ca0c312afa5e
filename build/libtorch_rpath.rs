//! The build script of every crate whose binaries link libtorch (the trainer
//! and `tandem`; the serving crates do not link it): an rpath to libtorch so
//! the binaries and their tests start without LD_LIBRARY_PATH (tch sets one
//! only for its own targets). The crate needs `torch-sys` as a direct
//! dependency for cargo to pass `DEP_TCH_LIBTORCH_LIB` here.
fn main() {
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
}
