//! Developer tool: `cargo run -p lcmgen --example gen_rust -- OUT_DIR FILE.lcm...` writes
//! `OUT_DIR/mod.rs`, or with `--fingerprints FILE.lcm...` prints each type's fingerprint.

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.split_first() {
        Some((flag, files)) if flag == "--fingerprints" => {
            let files: Vec<PathBuf> = files.iter().map(PathBuf::from).collect();
            spine_lcmgen::TypeDb::from_files(&files).map(|db| {
                for s in db.structs() {
                    println!("{} {:#018x}", s.full_name(), s.fingerprint);
                }
            })
        }
        Some((out, files)) => {
            let files: Vec<PathBuf> = files.iter().map(PathBuf::from).collect();
            spine_lcmgen::generate_rust(&files, &PathBuf::from(out))
        }
        None => {
            eprintln!("usage: gen_rust OUT_DIR FILE.lcm... | --fingerprints FILE.lcm...");
            return ExitCode::FAILURE;
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
