//! Build script: bindgen over liblcm's C API (<lcm/lcm.h>), linked through pkg-config.
//! This crate is the only one of the workspace that needs liblcm, glib and libclang.

use std::env;
use std::path::PathBuf;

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
        .header_contents("spine_lcm.h", "#include <lcm/lcm.h>\n")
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
    println!("cargo:rerun-if-changed=build.rs");
}
