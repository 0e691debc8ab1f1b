//! `spine lcm-gen`: Rust code for a user's own .lcm files (`--rust -o DIR`), and
//! lcm-gen-compatible fingerprints (`--fingerprints`), both from the `lcmgen` crate.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{bail, Context};

/// Arguments of `spine lcm-gen`.
#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:\n  \
    spine lcm-gen --fingerprints lcmtypes/*.lcm          the same as lcm-gen's\n  \
    spine lcm-gen --fingerprints lcmtypes/joint_state_t.lcm\n  \
    spine lcm-gen --rust -o /tmp/gen lcmtypes/*.lcm      Rust types into /tmp/gen/mod.rs\n\n\
    Use the generated mod.rs with include! inside a module; the types encode and\n\
    decode byte for byte as lcm-gen's (lcmgen/README.md).")]
pub(crate) struct LcmGenArgs {
    /// Write Rust types for FILES to DIR/mod.rs (use it with `include!` inside a module).
    #[arg(long)]
    pub(crate) rust: bool,
    /// Output directory for --rust.
    #[arg(short = 'o', long = "out", value_name = "DIR")]
    pub(crate) out: Option<PathBuf>,
    /// Print one line per type: `package.type 0x<16 hex digits>`, the packed fingerprint
    /// (the first 8 bytes of every encoded message, as lcm-gen's `_get_packed_fingerprint()`).
    #[arg(long)]
    pub(crate) fingerprints: bool,
    /// The .lcm files.
    #[arg(value_name = "FILES", required = true)]
    pub(crate) files: Vec<PathBuf>,
}

/// `package.type 0x<fingerprint>` lines for every type in `files`, in declaration order.
pub(crate) fn fingerprint_lines(files: &[PathBuf]) -> anyhow::Result<String> {
    let db = spine_lcmgen::TypeDb::from_files(files)?;
    let mut s = String::new();
    for t in db.structs() {
        s.push_str(&format!("{} {:#018x}\n", t.full_name(), t.fingerprint));
    }
    Ok(s)
}

/// Runs `spine lcm-gen`.
pub(crate) fn run(args: &LcmGenArgs) -> anyhow::Result<()> {
    if !args.rust && !args.fingerprints {
        bail!("nothing to do: give --rust -o DIR or --fingerprints");
    }
    if args.files.is_empty() {
        bail!("no .lcm files given");
    }
    if args.rust {
        let Some(out) = &args.out else {
            bail!("--rust needs an output directory: -o DIR");
        };
        spine_lcmgen::generate_rust(&args.files, out)
            .with_context(|| format!("generating Rust into {}", out.display()))?;
    }
    if args.fingerprints {
        let lines = fingerprint_lines(&args.files)?;
        let mut stdout = std::io::stdout().lock();
        stdout
            .write_all(lines.as_bytes())
            .and_then(|()| stdout.flush())
            .context("writing fingerprints to stdout")?;
    }
    Ok(())
}
