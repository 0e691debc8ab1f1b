//! `spine experiment <name>|all [--out DIR]`: run the seed papers' scenarios in-process
//! (deterministic, no LCM) and write CSV, PNG figures and markdown summaries.

use anyhow::Result;
use clap::Args;
use spine::progress::Steps;
use std::path::PathBuf;

/// Arguments of `spine experiment`.
#[derive(Args, Debug)]
#[command(after_help = "Examples:\n  \
    spine experiment seed001                 the balancer's LQR runs into results/seed001/\n  \
    spine experiment seed000 --out /tmp/exp  PCT on the 3-DOF arm\n  \
    spine experiment all --out out/          every paper's runs (minutes)\n\n\
    Each writes CSV tables, PNG figures and a markdown summary (also printed);\n\
    what the runs show is in experiments/README.md.")]
pub(crate) struct ExperimentArgs {
    /// Experiment: seed000 (PCT, 3-DOF arm), seed001 (balancer LQR), seed002 (NPD+, 2-DOF
    /// arm), or all.
    pub(crate) name: String,
    /// Output folder (a subfolder per experiment is created).
    #[arg(long, default_value = "results")]
    pub(crate) out: PathBuf,
}

/// Entry point of `spine experiment`.
pub(crate) fn run(args: &ExperimentArgs) -> Result<()> {
    // progress on stderr: a numbered line per experiment, then one per run inside it
    let total = if args.name == "all" {
        spine_experiments::NAMES.len()
    } else {
        1
    };
    let mut steps = Steps::new("experiment", total);
    let mut current = String::new();
    let mut progress = |msg: &str| {
        let exp = msg.split(':').next().unwrap_or(msg);
        if exp != current {
            current = exp.to_owned();
            steps.step(exp);
        }
        eprintln!("experiment: {msg}");
    };
    let summary = spine_experiments::run(&args.name, &args.out, &mut progress)?;
    steps.finish();
    spine::outln!("{}", summary.markdown)?;
    eprintln!(
        "experiment: wrote {} files under {}",
        summary.files.len(),
        args.out.display()
    );
    Ok(())
}
