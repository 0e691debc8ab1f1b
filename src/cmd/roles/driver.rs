//! `spine driver sim|serial|linux`'s command line.

use std::path::PathBuf;

use spine::cli_values::{self, Real, Whole};
use spine::node::driver::{
    DriverOptions, LinuxDriverOptions, LoopOptions, SerialDriverOptions, SimDriverOptions,
};

use super::{AuthArgs, CommonArgs};

#[derive(clap::Subcommand, Debug, Clone)]
pub(crate) enum DriverKind {
    /// A simulated robot: plant, actuators and sensors from `sim`.
    Sim(SimDriverArgs),
    /// A motor-controller board on a serial port, speaking spine-proto (proto/README.md).
    Serial(SerialDriverArgs),
    /// Linux counter-subsystem encoders, sysfs PWM and GPIO (a board running Linux).
    Linux(LinuxDriverArgs),
}

impl From<&DriverKind> for DriverOptions {
    fn from(k: &DriverKind) -> DriverOptions {
        match k {
            DriverKind::Sim(a) => DriverOptions::Sim(a.into()),
            DriverKind::Serial(a) => DriverOptions::Serial(a.into()),
            DriverKind::Linux(a) => DriverOptions::Linux(a.into()),
        }
    }
}

/// Loop options every driver kind takes.
#[derive(clap::Args, Debug, Clone)]
pub(crate) struct LoopArgs {
    /// Loop rate, Hz (10 to 20000).
    #[arg(long, default_value_t = 1000.0, value_name = "HZ", value_parser = RATE_HZ.parser())]
    pub(crate) rate_hz: f64,
    /// Fraction of the period to wait for the command answering the state just published
    /// (0 to 0.95).
    #[arg(
        long,
        default_value_t = 0.6,
        value_name = "FRACTION",
        value_parser = ANSWER_WAIT.parser()
    )]
    pub(crate) answer_wait: f64,
}

/// The loop rates a driver runs at, Hz.
const RATE_HZ: Real = Real::closed(10.0, 20_000.0, "Hz");
/// The fraction of a period a driver waits for its answer.
const ANSWER_WAIT: Real = Real::closed(0.0, 0.95, "");

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine driver serial --robot balancer --port /dev/ttyACM0\n  \
    spine board-emulator --pty --robot balancer --link /tmp/board &\n  \
    spine driver serial --robot balancer --port /tmp/board\n\n\
    The hardware description (channels, actuators, [serial]) is read from --hw, default\n\
    config/hardware/<robot>-serial.toml; safety.toml from --config DIR. Both defaults are\n\
    found on the configuration search path (spine config --help).")]
pub(crate) struct SerialDriverArgs {
    /// Which robot (names the channels and the default files).
    #[arg(long)]
    pub(crate) robot: String,
    /// Serial device (a pseudo-terminal for the emulator). Default: [serial].port.
    #[arg(long, value_name = "PATH")]
    pub(crate) port: Option<String>,
    /// Baud rate (50 to 20000000). Default: [serial].baud.
    #[arg(
        long,
        value_name = "BAUD",
        value_parser = Whole::<u32>::new(50, 20_000_000, "baud").parser()
    )]
    pub(crate) baud: Option<u32>,
    /// Robot configuration folder holding safety.toml (default config/robots/<robot>).
    #[arg(long, value_name = "DIR")]
    pub(crate) config: Option<PathBuf>,
    /// Hardware description (default config/hardware/<robot>-serial.toml).
    #[arg(long, value_name = "FILE")]
    pub(crate) hw: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) lp: LoopArgs,
    #[command(flatten)]
    pub(crate) auth: AuthArgs,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine driver linux --robot arm2 --config config/hardware/arm2-linux.toml\n\n\
    The file's [linux] section names the counter, PWM and GPIO roots and lines;\n\
    safety.toml comes from --safety DIR (default config/robots/<robot> on the\n\
    configuration search path, spine config --help).")]
pub(crate) struct LinuxDriverArgs {
    /// Which robot.
    #[arg(long)]
    pub(crate) robot: String,
    /// Hardware description with a [linux] section.
    #[arg(long, value_name = "FILE")]
    pub(crate) config: PathBuf,
    /// Robot configuration folder holding safety.toml (default config/robots/<robot>).
    #[arg(long, value_name = "DIR")]
    pub(crate) safety: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) lp: LoopArgs,
    #[command(flatten)]
    pub(crate) auth: AuthArgs,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine driver sim --robot balancer --q0 0,0.1,0.1,0\n  \
    spine driver sim --robot arm3 --q0=-0.88,1.34,0.33 --qd0=-0.22,0.89,-0.67\n  \
    spine driver sim --robot arm2 --rate-hz 1000 --duration-s 20\n  \
    spine driver sim --urdf config/robots/ur5e/ur5e.urdf --q0=0,-1.2,1,0,0,0 --lockstep")]
pub(crate) struct SimDriverArgs {
    /// Which robot: arm3, arm2 or balancer (or --urdf).
    #[arg(long, required_unless_present = "urdf", conflicts_with = "urdf")]
    pub(crate) robot: Option<String>,
    /// A URDF robot instead of --robot: the rigid-body plant of the file, its joint
    /// friction and effort limits, and safety defaults from its limits.
    #[command(flatten)]
    pub(crate) urdf: super::UrdfArgs,
    /// With --urdf: DC motors, one `[[motor]]` table per actuated joint (plant.toml's
    /// fields): their rotor inertia and peak torque (default: ideal torque sources).
    #[arg(long, value_name = "FILE", requires = "urdf")]
    pub(crate) motors: Option<PathBuf>,
    /// Loop rate, Hz (the period the plant is stepped by; 10 to 20000).
    #[arg(long, default_value_t = 1000.0, value_name = "HZ", value_parser = RATE_HZ.parser())]
    pub(crate) rate_hz: f64,
    /// Initial joint positions, comma-separated, in joint order (balancer: x m, theta1,
    /// theta2, psi rad). Default: all zero.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "Q",
        value_parser = cli_values::JOINT_VALUE.parser()
    )]
    pub(crate) q0: Option<Vec<f64>>,
    /// Initial joint velocities, comma-separated. Default: all zero.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "QD",
        value_parser = cli_values::JOINT_VALUE.parser()
    )]
    pub(crate) qd0: Option<Vec<f64>>,
    /// Robot configuration folder holding plant.toml and safety.toml (default
    /// config/robots/<robot> on the configuration search path, see spine config --help).
    #[arg(long, value_name = "DIR")]
    pub(crate) config: Option<PathBuf>,
    /// Fraction of the period to wait for the command answering the state just published
    /// (0 to 0.95).
    #[arg(
        long,
        default_value_t = 0.6,
        value_name = "FRACTION",
        value_parser = ANSWER_WAIT.parser()
    )]
    pub(crate) answer_wait: f64,
    /// Stop after this much simulated time has run since the first valid command, s
    /// (the run's length whatever the start-up took; --duration-s still bounds wall time).
    #[arg(long, value_name = "SECONDS", value_parser = cli_values::SECONDS.parser())]
    pub(crate) run_s: Option<f64>,
    /// Lock-step simulation: the driver runs on simulated time and waits for the answer
    /// to every state (up to --lockstep-timeout-ms of wall time), as Gazebo's lockstep
    /// mode does. Reproduces an in-process run exactly whatever the machine's load; the
    /// real-time default is what a real robot sees.
    #[arg(long)]
    pub(crate) lockstep: bool,
    /// Wall-clock limit of the lock-step wait for one answer, ms (1 to 3600000).
    #[arg(
        long,
        default_value_t = 200,
        value_name = "MS",
        value_parser = cli_values::TIMEOUT_MS.parser()
    )]
    pub(crate) lockstep_timeout_ms: u64,
    /// Let the simulated plant run before the first valid command (by default it stays
    /// frozen at its initial state, so a run starts from that state whatever order the
    /// processes start in).
    #[arg(long)]
    pub(crate) run_before_command: bool,
    #[command(flatten)]
    pub(crate) auth: AuthArgs,
    #[command(flatten)]
    pub(crate) common: CommonArgs,
}

impl From<&LoopArgs> for LoopOptions {
    fn from(a: &LoopArgs) -> LoopOptions {
        LoopOptions {
            rate_hz: a.rate_hz,
            answer_wait: a.answer_wait,
        }
    }
}

impl From<&SerialDriverArgs> for SerialDriverOptions {
    fn from(a: &SerialDriverArgs) -> SerialDriverOptions {
        SerialDriverOptions {
            robot: a.robot.clone(),
            port: a.port.clone(),
            baud: a.baud,
            config: a.config.clone(),
            hw: a.hw.clone(),
            lp: (&a.lp).into(),
            auth: (&a.auth).into(),
            common: (&a.common).into(),
        }
    }
}

impl From<&LinuxDriverArgs> for LinuxDriverOptions {
    fn from(a: &LinuxDriverArgs) -> LinuxDriverOptions {
        LinuxDriverOptions {
            robot: a.robot.clone(),
            config: a.config.clone(),
            safety: a.safety.clone(),
            lp: (&a.lp).into(),
            auth: (&a.auth).into(),
            common: (&a.common).into(),
        }
    }
}

impl From<&SimDriverArgs> for SimDriverOptions {
    fn from(a: &SimDriverArgs) -> SimDriverOptions {
        SimDriverOptions {
            robot: a.robot.clone().unwrap_or_default(),
            urdf: a.urdf.spec(),
            motors: a.motors.clone(),
            rate_hz: a.rate_hz,
            q0: a.q0.clone(),
            qd0: a.qd0.clone(),
            config: a.config.clone(),
            answer_wait: a.answer_wait,
            run_s: a.run_s,
            lockstep: a.lockstep,
            lockstep_timeout_ms: a.lockstep_timeout_ms,
            run_before_command: a.run_before_command,
            auth: (&a.auth).into(),
            common: (&a.common).into(),
        }
    }
}
