//! Test binaries of this crate link libtorch: give them an rpath to it so they
//! start without LD_LIBRARY_PATH (tch sets one only for its own targets).
fn main() {
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
}
