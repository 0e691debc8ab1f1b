//! `spine logger`'s command line.

use std::path::PathBuf;

use spine::cli_values::{self, Real, Whole};
use spine::node::logger::LoggerOptions;

use super::CommonArgs;

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine logger --out run.lcmlog\n  \
    spine logger --out logs/arm.lcmlog --channels 'ARM3/.*' --split-mb 100\n  \
    spine logger --out quiet.lcmlog --channels '.*/STATUS/.*' --invert")]
pub(crate) struct LoggerArgs {
    /// Output file. With --split-mb or --rotate-s, files are OUT.000, OUT.001, …
    #[arg(long, short, value_name = "FILE")]
    pub(crate) out: PathBuf,
    /// Append to OUT if it exists (a respawned logger continues its run's log).
    #[arg(long, conflicts_with = "force")]
    pub(crate) append: bool,
    /// Overwrite OUT if it exists. Without --append or --force an existing OUT is kept
    /// and the log goes to the first free OUT.1, OUT.2, … (as lcm-logger's --increment).
    #[arg(long)]
    pub(crate) force: bool,
    /// Record only channels matching this regex (matched against the whole name).
    #[arg(long, default_value = ".*", value_name = "REGEX")]
    pub(crate) channels: String,
    /// Record the channels that do NOT match --channels.
    #[arg(long)]
    pub(crate) invert: bool,
    /// Start a new file after this many MiB (> 0 and ≤ 1048576, i.e. 1 TiB).
    #[arg(
        long,
        value_name = "MIB",
        value_parser = Real::above(0.0, 1_048_576.0, "MiB").parser()
    )]
    pub(crate) split_mb: Option<f64>,
    /// Start a new file after this many seconds.
    #[arg(long, value_name = "SECONDS", value_parser = cli_values::SECONDS.parser())]
    pub(crate) rotate_s: Option<f64>,
    /// Flush to the OS at least this often, ms (bounds what a kill -9 can lose; 1 to
    /// 3600000).
    #[arg(
        long,
        default_value_t = 100,
        value_name = "MS",
        value_parser = cli_values::TIMEOUT_MS.parser()
    )]
    pub(crate) flush_ms: u64,
    /// Messages buffered between the bus and the disk before drops are counted (1 to
    /// 10000000).
    #[arg(
        long,
        default_value_t = 200_000,
        value_name = "MESSAGES",
        value_parser = Whole::<usize>::new(1, 10_000_000, "messages").parser()
    )]
    pub(crate) queue: usize,
    /// Robot name, for the status channel prefix.
    #[arg(long, default_value = "spine")]
    pub(crate) robot: String,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

impl From<&LoggerArgs> for LoggerOptions {
    fn from(a: &LoggerArgs) -> LoggerOptions {
        LoggerOptions {
            out: a.out.clone(),
            append: a.append,
            force: a.force,
            channels: a.channels.clone(),
            invert: a.invert,
            split_mb: a.split_mb,
            rotate_s: a.rotate_s,
            flush_ms: a.flush_ms,
            queue: a.queue,
            robot: a.robot.clone(),
            common: (&a.common).into(),
        }
    }
}
