//! Build script: bindgen over liblcm's C API (<lcm/lcm.h>, which includes <lcm/eventlog.h>),
//! linked through pkg-config, and the Rust message types generated from `lcmtypes/*.lcm`
//! (and the interop test corpus in `tests/corpus/`) into OUT_DIR, the way prost-build works.

use std::env;
use std::path::{Path, PathBuf};

fn lcm_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = match std::fs::read_dir(dir) {
        Ok(rd) => rd
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
            .collect(),
        Err(_) => Vec::new(),
    };
    files.sort();
    files
}

fn main() {
    let out_dir = PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR"));

    // 1. liblcm through pkg-config (lcm.pc requires glib-2.0's .pc as well).
    let lcm = pkg_config::Config::new()
        .atleast_version("1.3")
        .probe("lcm")
        .unwrap_or_else(|e| {
            panic!(
                "liblcm not found through pkg-config ({e}).\n\
                 Install it with: apt-get install liblcm-dev libglib2.0-dev pkg-config"
            )
        });

    // 2. bindgen over the C API, lcm_* only.
    let mut builder = bindgen::Builder::default()
        .header_contents(
            "spine_lcm.h",
            "#include <lcm/lcm.h>\n#include <lcm/eventlog.h>\n",
        )
        .allowlist_function("lcm_.*")
        .allowlist_type("lcm_.*")
        .allowlist_var("LCM_.*")
        .derive_debug(true)
        .layout_tests(false)
        .parse_callbacks(Box::new(bindgen::CargoCallbacks::new()));
    for inc in &lcm.include_paths {
        builder = builder.clang_arg(format!("-I{}", inc.display()));
    }
    let bindings = builder.generate().unwrap_or_else(|e| {
        panic!("bindgen failed over <lcm/lcm.h> ({e}); is libclang-dev installed?")
    });
    bindings
        .write_to_file(out_dir.join("lcm_bindings.rs"))
        .expect("write lcm_bindings.rs to OUT_DIR");

    // 3. Rust types from the .lcm files.
    let manifest = PathBuf::from(env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    for (src, dst) in [("lcmtypes", "lcmtypes"), ("tests/corpus", "corpus")] {
        let dir = manifest.join(src);
        println!("cargo:rerun-if-changed={}", dir.display());
        let files = lcm_files(&dir);
        for f in &files {
            println!("cargo:rerun-if-changed={}", f.display());
        }
        if let Err(e) = spine_lcmgen::generate_rust(&files, &out_dir.join(dst)) {
            panic!("generating Rust from {src}/*.lcm failed:\n{e}");
        }
    }
    println!("cargo:rerun-if-changed=build.rs");
}
