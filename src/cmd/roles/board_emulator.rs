//! `spine board-emulator`'s command line.

use std::path::PathBuf;

use spine::cli_values::{self, Whole};
use spine::node::board_emulator::BoardEmulatorOptions;

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine board-emulator --pty --robot balancer --link /tmp/board --q0 0,0.1,0.1,0\n  \
    spine driver serial --robot balancer --port /tmp/board\n  \
    spine board-emulator --pty --robot balancer --corrupt-every 50 --reset-at-s 5\n  \
    echo 'silence 200' > /tmp/board.ctl    # with --control /tmp/board.ctl")]
pub(crate) struct BoardEmulatorArgs {
    /// Create a pseudo-terminal pair and serve on its master side (the only transport).
    #[arg(long)]
    pub(crate) pty: bool,
    /// Which robot's plant to emulate.
    #[arg(long, default_value = "balancer")]
    pub(crate) robot: String,
    /// Make a symlink at PATH to the slave device (replacing an old symlink).
    #[arg(long, value_name = "PATH")]
    pub(crate) link: Option<PathBuf>,
    /// Robot configuration folder holding plant.toml (default config/robots/<robot>).
    #[arg(long, value_name = "DIR")]
    pub(crate) config: Option<PathBuf>,
    /// Hardware description (default config/hardware/<robot>-serial.toml).
    #[arg(long, value_name = "FILE")]
    pub(crate) hw: Option<PathBuf>,
    /// Initial joint positions (plant order). Default: zero.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "Q",
        value_parser = cli_values::JOINT_VALUE.parser()
    )]
    pub(crate) q0: Option<Vec<f64>>,
    /// Initial joint velocities. Default: zero.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "QD",
        value_parser = cli_values::JOINT_VALUE.parser()
    )]
    pub(crate) qd0: Option<Vec<f64>>,
    /// Board control period, µs (100 to 100000).
    #[arg(
        long,
        default_value_t = 1000,
        value_name = "US",
        value_parser = Whole::<u32>::new(100, 100_000, "µs").parser()
    )]
    pub(crate) period_us: u32,
    /// Let the plant move before the first setpoint (default: frozen until then).
    #[arg(long)]
    pub(crate) run_before_command: bool,
    /// Drop one byte from every Nth frame sent.
    #[arg(long, value_name = "N", value_parser = cli_values::EVERY_N.parser())]
    pub(crate) drop_every: Option<u64>,
    /// Flip a bit in every Nth frame sent.
    #[arg(long, value_name = "N", value_parser = cli_values::EVERY_N.parser())]
    pub(crate) corrupt_every: Option<u64>,
    /// Send a burst of garbage before every Nth frame.
    #[arg(long, value_name = "N", value_parser = cli_values::EVERY_N.parser())]
    pub(crate) garbage_every: Option<u64>,
    /// Lose every Nth whole frame.
    #[arg(long, value_name = "N", value_parser = cli_values::EVERY_N.parser())]
    pub(crate) lose_every: Option<u64>,
    /// Reset the board this many seconds after the first setpoint.
    #[arg(long, value_name = "S", value_parser = cli_values::OFFSET_S.parser())]
    pub(crate) reset_at_s: Option<f64>,
    /// Go silent this many seconds after the first setpoint …
    #[arg(long, value_name = "S", value_parser = cli_values::OFFSET_S.parser())]
    pub(crate) silence_at_s: Option<f64>,
    /// … for this long, ms (1 to 3600000).
    #[arg(
        long,
        default_value_t = 200,
        value_name = "MS",
        value_parser = cli_values::TIMEOUT_MS.parser()
    )]
    pub(crate) silence_ms: u64,
    /// Control file polled every 50 ms for fault commands (see the module doc).
    #[arg(long, value_name = "FILE")]
    pub(crate) control: Option<PathBuf>,
    /// Stop after this many seconds.
    #[arg(long, value_name = "SECONDS", value_parser = cli_values::SECONDS.parser())]
    pub(crate) duration_s: Option<f64>,
}

impl From<&BoardEmulatorArgs> for BoardEmulatorOptions {
    fn from(a: &BoardEmulatorArgs) -> BoardEmulatorOptions {
        BoardEmulatorOptions {
            pty: a.pty,
            robot: a.robot.clone(),
            link: a.link.clone(),
            config: a.config.clone(),
            hw: a.hw.clone(),
            q0: a.q0.clone(),
            qd0: a.qd0.clone(),
            period_us: a.period_us,
            run_before_command: a.run_before_command,
            drop_every: a.drop_every,
            corrupt_every: a.corrupt_every,
            garbage_every: a.garbage_every,
            lose_every: a.lose_every,
            reset_at_s: a.reset_at_s,
            silence_at_s: a.silence_at_s,
            silence_ms: a.silence_ms,
            control: a.control.clone(),
            duration_s: a.duration_s,
        }
    }
}
