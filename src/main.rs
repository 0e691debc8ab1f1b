//! The `spine` command line: one subcommand per process role, plus the tools.

mod cmd;

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "spine",
    version,
    about = "An LCM-based, distributed hardware-abstraction stack for robots",
    long_about = "spine runs a robot as separate processes over LCM UDP multicast: drivers \
                  (actuators), one controller per control law (cerebellum), a planner (brain) \
                  and a logger. One binary serves every role on every computer of the robot.",
    after_help = "Examples:\n  \
        spine demo pubsub                       check LCM on this host\n  \
        spine lcm-gen --fingerprints lcmtypes/*.lcm\n  \
        spine lqr --model balancer-paper        the paper's LQR gain\n  \
        spine experiment all --out out/         reproduce the papers' runs in-process\n  \
        spine --config /etc/spine launch balancer   with the configuration in /etc/spine"
)]
struct Cli {
    /// Configuration folder searched first for robots/, hardware/ and auth/ files, for
    /// this command and every process it starts (see spine config --help).
    #[arg(long, value_name = "DIR")]
    config: Option<std::path::PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Small self-checks of the LCM set-up.
    #[command(
        subcommand,
        after_help = "Examples:\n  \
            spine demo pubsub                       1000 messages at 1 kHz through LCM on this host"
    )]
    Demo(DemoCmd),
    /// Run a driver process: the robot's actuators and sensors.
    #[command(
        subcommand,
        after_help = "Examples:\n  \
            spine driver sim --robot balancer --q0 0,0.1,0.1,0\n  \
            spine driver serial --robot balancer --port /dev/ttyACM0\n  \
            spine driver linux --robot arm2 --config config/hardware/arm2-linux.toml"
    )]
    Driver(cmd::roles::driver::DriverKind),
    /// Emulate a motor-controller board (sim models) on a pseudo-terminal.
    BoardEmulator(cmd::roles::board_emulator::BoardEmulatorArgs),
    /// Run a controller process: one control law, event-driven on joint states.
    Controller(cmd::roles::controller::ControllerArgs),
    /// Run the planner: stream setpoints for a scenario.
    Brain(cmd::roles::brain::BrainArgs),
    /// Run a host's deputy: starts and stops its processes on orders over LCM.
    Deputy(cmd::roles::deputy::DeputyArgs),
    /// Start, supervise and stop a whole stack from a launch file; summarise the run.
    Launch(cmd::roles::launch::LaunchArgs),
    /// LCM type tools: lcm-gen-compatible fingerprints and Rust code generation.
    LcmGen(cmd::lcm_gen::LcmGenArgs),
    /// A URDF robot's rigid-body terms at one state: M, g, bias, forward dynamics, poses.
    Dynamics(cmd::dynamics::DynamicsArgs),
    /// Design an LQR gain (CARE/DARE) and print K, eigenvalues and the residual.
    Lqr(cmd::lqr::LqrArgs),
    /// Run a paper's experiment in-process (no LCM): CSV, PNG and a summary table.
    Experiment(cmd::experiment::ExperimentArgs),
    /// Serve the bus to Foxglove over its WebSocket protocol (live plots and 3D view).
    Foxglove(cmd::foxglove::FoxgloveArgs),
    /// Record the bus to an lcm-logger-format file.
    Logger(cmd::roles::logger::LoggerArgs),
    /// Benchmarks against C and raw baselines in the same run, one JSON object per line.
    Bench(cmd::bench::BenchArgs),
    /// Live view of the bus: rates, jitter, sizes and the latest message decoded.
    Spy(cmd::spy::SpyArgs),
    /// Fault injection for test benches: malformed traffic or a faulty controller.
    Chaos(cmd::chaos::ChaosArgs),
    /// Log tools: info, dump (JSON lines / CSV), filter, plot.
    #[command(
        subcommand,
        after_help = "Examples:\n  \
            spine log info run.lcmlog\n  \
            spine log dump run.lcmlog --channel 'BALANCER/JOINT_STATE' --format csv\n  \
            spine log filter run.lcmlog part.lcmlog --start-s 1.5 --end-s 3\n  \
            spine log plot run.lcmlog --channel BALANCER/JOINT_STATE --field 'position[1]' -o tilt.png\n\n\
            Exit codes: 0 = done, intact log; 2 = done, damaged log; 1 = error (docs/logs.md)."
    )]
    Log(cmd::log::LogCmd),
    /// Play a log onto the bus, or (--offline) re-run a law on it and diff the commands.
    Replay(cmd::roles::replay::ReplayArgs),
    /// Key files for authenticated command channels: generate, fingerprint, rotate.
    #[command(
        subcommand,
        after_help = "Examples:\n  \
            spine keys generate --role controller --out controller.key\n  \
            spine keys fingerprint controller.key\n  \
            spine keys rotate --in controller.key --out controller.key.new --overlap-s 3600\n\n\
            Format, deployment and rotation: SECURITY.md."
    )]
    Keys(cmd::keys::KeysCmd),
    /// Configuration files: where each comes from (search path, built-in), show, init.
    #[command(
        subcommand,
        after_help = cmd::config::help()
    )]
    Config(cmd::config::ConfigCmd),
    /// Emergency stop: assert (no key needed) or release (signed when drivers check keys).
    Estop(cmd::estop::EstopArgs),
}

#[derive(Subcommand, Debug)]
enum DemoCmd {
    /// Publish joint_state_t at a fixed rate and receive it in the same process.
    Pubsub(cmd::roles::demo::PubSubArgs),
}

/// The command line: clap's derived tree, with negative numbers taken as option values
/// everywhere (`--duration-s -5` meets the option's range check).
fn cli_command() -> clap::Command {
    cmd::negative_numbers::as_values(Cli::command())
}

/// Prints a command-line error and exits 1, the code every spine command uses for an
/// error (`log` and `replay` give 2 its own meaning: damaged log, diverged replay); help
/// and --version exit 0 as usual.
fn usage_error(e: clap::Error) -> ExitCode {
    if !e.use_stderr() {
        let _ = e.print();
        return ExitCode::SUCCESS;
    }
    let _ = e.print();
    ExitCode::FAILURE
}

fn main() -> ExitCode {
    let cli = match cli_command()
        .try_get_matches()
        .and_then(|m| Cli::from_arg_matches(&m))
    {
        Ok(cli) => cli,
        Err(e) => return usage_error(e),
    };
    // before any thread starts: it goes into SPINE_CONFIG, which children inherit
    if let Some(dir) = &cli.config {
        if let Err(e) = spine::config::use_dir(dir) {
            eprintln!("spine: error: {e:#}");
            return ExitCode::FAILURE;
        }
    }
    let r = match &cli.command {
        Command::Demo(DemoCmd::Pubsub(a)) => spine::node::demo::pubsub(&a.into()).map(|()| 0),
        Command::Driver(k) => spine::node::driver::run(&k.into()).map(|()| 0),
        Command::BoardEmulator(a) => spine::node::board_emulator::run(&a.into()).map(|()| 0),
        Command::Controller(a) => spine::node::controller::run(&a.into()).map(|()| 0),
        Command::Brain(a) => spine::node::brain::run(&a.into()).map(|()| 0),
        Command::Deputy(a) => spine::node::deputy::run(&a.into()).map(|()| 0),
        Command::Launch(a) => spine::node::launch::run(&a.into()).map(|()| 0),
        Command::LcmGen(a) => cmd::lcm_gen::run(a).map(|()| 0),
        Command::Lqr(a) => cmd::lqr::run(a).map(|()| 0),
        Command::Dynamics(a) => cmd::dynamics::run(a).map(|()| 0),
        Command::Experiment(a) => cmd::experiment::run(a).map(|()| 0),
        Command::Logger(a) => spine::node::logger::run(&a.into()).map(|()| 0),
        Command::Bench(a) => cmd::bench::run(a).map(|()| 0),
        Command::Chaos(a) => cmd::chaos::run(a).map(|()| 0),
        Command::Spy(a) => cmd::spy::run(a).map(|()| 0),
        Command::Foxglove(a) => spine::bridge::run(&a.into()).map(|()| 0),
        // a tool's nonzero result code (e.g. damaged log, diverged replay) is the exit code
        Command::Log(c) => cmd::log::run(c),
        Command::Replay(a) => spine::node::replay::run(&a.into()),
        Command::Keys(c) => cmd::keys::run(c).map(|()| 0),
        Command::Estop(a) => cmd::estop::run(a).map(|()| 0),
        Command::Config(c) => cmd::config::run(c).map(|()| 0),
    };
    if let Some(guard) = spine::lcm::guard::exit_summary() {
        eprintln!("spine: {guard}");
    }
    match r {
        Ok(c) => ExitCode::from(u8::try_from(c).unwrap_or(1)),
        // the reader of our output has gone (`spine log dump | head`): nothing is wrong
        Err(e) if spine::stdout::is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("spine: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_tree_is_consistent() {
        cli_command().debug_assert();
    }

    #[test]
    fn negative_numbers_reach_the_range_check_in_every_role() {
        for args in [
            &[
                "spine",
                "driver",
                "sim",
                "--robot",
                "arm3",
                "--duration-s",
                "-5",
            ][..],
            &["spine", "replay", "run.lcmlog", "--speed", "-1"][..],
            &["spine", "deputy", "--host", "h", "--stop-timeout-s", "-1"][..],
        ] {
            let e = cli_command()
                .try_get_matches_from(args)
                .expect_err("a negative value is out of range");
            let text = e.to_string();
            assert_eq!(e.kind(), clap::error::ErrorKind::ValueValidation, "{text}");
            assert!(text.contains("must be"), "{text}");
            assert!(!text.contains("-- -"), "{text}");
        }
    }
}
