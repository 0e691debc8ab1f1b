//! Build script: the Rust message types generated from `../lcmtypes/*.lcm` into OUT_DIR
//! by spine-lcmgen, the way prost-build works. No liblcm, no bindgen.

use std::env;
use std::path::PathBuf;

fn main() {
    let out_dir = PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    let manifest = PathBuf::from(env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let dir = manifest.join("../lcmtypes");
    println!("cargo:rerun-if-changed={}", dir.display());
    let files = spine_lcmgen::lcm_files(&dir).unwrap_or_else(|e| panic!("{e}"));
    for f in &files {
        println!("cargo:rerun-if-changed={}", f.display());
    }
    if let Err(e) = spine_lcmgen::generate_rust(&files, &out_dir.join("lcmtypes")) {
        panic!("generating Rust from lcmtypes/*.lcm failed:\n{e}");
    }
    println!("cargo:rerun-if-changed=build.rs");
}
