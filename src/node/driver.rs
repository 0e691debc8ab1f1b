//! `spine driver sim|serial|linux`: the actuator process. A fixed-rate loop reads the
//! backend, publishes `joint_state_t` and `encoder_t`, gives the controller part of the
//! period to answer (Franka-FCI style lock-step: a command answering this state is
//! applied over this period if it arrives in time, otherwise the latest accepted one
//! is), and applies what the safety supervisor decides. The loop is the same for every
//! backend (`Box<dyn spine_drivers::Backend>`): a simulated plant, a motor-controller board on
//! a serial port (`spine-proto`), or Linux counter/PWM/GPIO devices. Every safety
//! decision lives in `spine_drivers::Supervisor`, and the per-tick bookkeeping around it (seqs,
//! the answer window, the counters, the messages) in [`super::driver_core::DriverCore`];
//! `driver_loop` moves messages between LCM, the backend and the core, and keeps
//! the wall clock, the heartbeat and shutdown. This module holds the driver's options and
//! builds the backend. The backend's own counters (protocol faults, I/O errors) go into
//! `status_t` too.

use std::path::PathBuf;
use std::time::Duration;

use spine_drivers::link::SerialLink;
use spine_drivers::{Backend, HardwareConfig, LinuxBackend, SerialBackend, SimBackend};

use super::driver_loop::{run_loop, LoopSpec};
use super::secure::AuthOptions;
use super::CommonOptions;
use crate::config::{self, Source};

/// Which driver to run, with its options.
#[derive(Debug, Clone)]
pub enum DriverOptions {
    /// A simulated robot: plant, actuators and sensors from `sim`.
    Sim(SimDriverOptions),
    /// A motor-controller board on a serial port, speaking spine-proto (proto/README.md).
    Serial(SerialDriverOptions),
    /// Linux counter-subsystem encoders, sysfs PWM and GPIO (a board running Linux).
    Linux(LinuxDriverOptions),
}

/// Loop options every driver kind takes.
#[derive(Debug, Clone)]
pub struct LoopOptions {
    /// Loop rate, Hz (10 to 20000).
    pub rate_hz: f64,
    /// Fraction of the period to wait for the command answering the state just published
    /// (0 to 0.95).
    pub answer_wait: f64,
}

/// `spine driver serial`: a motor-controller board on a serial port.
#[derive(Debug, Clone)]
pub struct SerialDriverOptions {
    /// Which robot (names the channels and the default files).
    pub robot: String,
    /// Serial device (a pseudo-terminal for the emulator). Default: `[serial].port`.
    pub port: Option<String>,
    /// Baud rate (50 to 20000000). Default: `[serial].baud`.
    pub baud: Option<u32>,
    /// Robot configuration folder holding safety.toml (default `config/robots/<robot>`).
    pub config: Option<PathBuf>,
    /// Hardware description (default `config/hardware/<robot>-serial.toml`).
    pub hw: Option<PathBuf>,
    /// Loop rate and answer window.
    pub lp: LoopOptions,
    /// Keys and policy.
    pub auth: AuthOptions,
    /// Bus, prefix, source id, run length and heartbeat.
    pub common: CommonOptions,
}

/// `spine driver linux`: counter, PWM and GPIO devices of a board running Linux.
#[derive(Debug, Clone)]
pub struct LinuxDriverOptions {
    /// Which robot.
    pub robot: String,
    /// Hardware description with a `[linux]` section.
    pub config: PathBuf,
    /// Robot configuration folder holding safety.toml (default `config/robots/<robot>`).
    pub safety: Option<PathBuf>,
    /// Loop rate and answer window.
    pub lp: LoopOptions,
    /// Keys and policy.
    pub auth: AuthOptions,
    /// Bus, prefix, source id, run length and heartbeat.
    pub common: CommonOptions,
}

/// `spine driver sim`: a simulated plant.
#[derive(Debug, Clone)]
pub struct SimDriverOptions {
    /// Which robot: arm3, arm2 or balancer (ignored with `urdf`).
    pub robot: String,
    /// A URDF robot instead (`crate::urdf_robot`).
    pub urdf: Option<crate::urdf_robot::UrdfSpec>,
    /// With `urdf`: a TOML file of `[[motor]]` tables, one per actuated joint.
    pub motors: Option<PathBuf>,
    /// Loop rate, Hz (the period the plant is stepped by; 10 to 20000).
    pub rate_hz: f64,
    /// Initial joint positions, comma-separated, in joint order (balancer: x m, theta1,
    /// theta2, psi rad). Default: all zero.
    pub q0: Option<Vec<f64>>,
    /// Initial joint velocities, comma-separated. Default: all zero.
    pub qd0: Option<Vec<f64>>,
    /// Robot configuration folder holding plant.toml and safety.toml (default
    /// `config/robots/<robot>` on the configuration search path, see spine config --help).
    pub config: Option<PathBuf>,
    /// Fraction of the period to wait for the command answering the state just published
    /// (0 to 0.95).
    pub answer_wait: f64,
    /// Stop after this much simulated time has run since the first valid command, s
    /// (the run's length whatever the start-up took; --duration-s still bounds wall time).
    pub run_s: Option<f64>,
    /// Lock-step simulation: the driver runs on simulated time and waits for the answer
    /// to every state (up to --lockstep-timeout-ms of wall time), as Gazebo's lockstep
    /// mode does. Reproduces an in-process run exactly whatever the machine's load; the
    /// real-time default is what a real robot sees.
    pub lockstep: bool,
    /// Wall-clock limit of the lock-step wait for one answer, ms (1 to 3600000).
    pub lockstep_timeout_ms: u64,
    /// Let the simulated plant run before the first valid command (by default it stays
    /// frozen at its initial state, so a run starts from that state whatever order the
    /// processes start in).
    pub run_before_command: bool,
    /// Keys and policy.
    pub auth: AuthOptions,
    /// Bus, prefix, source id, run length and heartbeat.
    pub common: CommonOptions,
}

/// Builds the simulated plant of a `plant.toml`'s text; errors name its origin once.
pub fn load_plant(src: &Source) -> anyhow::Result<Box<dyn spine_sim::plant::SimPlant>> {
    spine_sim::config::plant_from_toml_str(&src.text)
        .map_err(|e| anyhow::anyhow!("{}: {e}", src.origin))
}

fn parse_vec(v: &Option<Vec<f64>>, n: usize, what: &str) -> anyhow::Result<Vec<f64>> {
    match v {
        None => Ok(vec![0.0; n]),
        Some(x) if x.len() != n => anyhow::bail!("--{what} needs {n} values, got {}", x.len()),
        Some(x) if x.iter().any(|a| !a.is_finite()) => {
            anyhow::bail!("--{what} values must be finite numbers")
        }
        Some(x) => Ok(x.clone()),
    }
}

/// `spine driver`: runs the driver loop on the chosen backend until stopped.
pub fn run(kind: &DriverOptions) -> anyhow::Result<()> {
    match kind {
        DriverOptions::Sim(a) => run_sim(a),
        DriverOptions::Serial(a) => run_serial(a),
        DriverOptions::Linux(a) => run_linux(a),
    }
}

fn check_loop_args(rate_hz: f64, answer_wait: f64) -> anyhow::Result<()> {
    if !(rate_hz.is_finite() && (10.0..=20_000.0).contains(&rate_hz)) {
        anyhow::bail!("--rate-hz must be between 10 and 20000, got {rate_hz}");
    }
    if !(0.0..=0.95).contains(&answer_wait) {
        anyhow::bail!("--answer-wait must be a fraction in [0, 0.95]");
    }
    Ok(())
}

/// Parses a hardware description and checks it is `robot`'s; errors name its origin.
pub fn load_hw(src: &Source, robot: &str) -> anyhow::Result<HardwareConfig> {
    let hw = HardwareConfig::from_toml_str(&src.text)
        .map_err(|e| anyhow::anyhow!("{}: {e}", src.origin))?;
    if hw.robot != robot {
        anyhow::bail!(
            "{} describes robot {:?}, not {robot:?}",
            src.origin,
            hw.robot
        );
    }
    Ok(hw)
}

fn run_serial(args: &SerialDriverOptions) -> anyhow::Result<()> {
    check_loop_args(args.lp.rate_hz, args.lp.answer_wait)?;
    let safety = config::robot_file(&args.robot, args.config.as_deref(), "safety.toml")?;
    let hw_src = config::hardware_file(&args.robot, "serial", args.hw.as_deref())?;
    let mut hw = load_hw(&hw_src, &args.robot)?;
    let sec = hw
        .serial
        .as_mut()
        .ok_or_else(|| anyhow::anyhow!("{} has no [serial] section", hw_src.origin))?;
    if let Some(b) = args.baud {
        sec.baud = b;
    }
    let port = args
        .port
        .clone()
        .or_else(|| sec.port.clone())
        .ok_or_else(|| anyhow::anyhow!("no --port given and no [serial].port in the config"))?;
    let link = SerialLink::open(&port, sec.baud)?;
    let backend = SerialBackend::new(hw, Box::new(link))?;
    run_loop(
        Box::new(backend),
        &LoopSpec {
            robot: &args.robot,
            kind: "serial",
            rate_hz: args.lp.rate_hz,
            answer_wait: args.lp.answer_wait,
            lockstep: None,
            freeze_before_command: false,
            run_periods: None,
            safety,
            auth: &args.auth,
            common: &args.common,
        },
    )
}

fn run_linux(args: &LinuxDriverOptions) -> anyhow::Result<()> {
    check_loop_args(args.lp.rate_hz, args.lp.answer_wait)?;
    let hw = load_hw(&Source::read(&args.config)?, &args.robot)?;
    let sec = hw
        .linux
        .clone()
        .ok_or_else(|| anyhow::anyhow!("{} has no [linux] section", args.config.display()))?;
    let gpio: Box<dyn spine_drivers::gpio::Gpio> = match &sec.gpio_chip {
        #[cfg(feature = "gpio-cdev")]
        Some(chip) => Box::new(spine_drivers::gpio::CdevGpio::open(chip)?),
        #[cfg(not(feature = "gpio-cdev"))]
        Some(chip) => anyhow::bail!(
            "{}: gpio_chip = {} needs spine built with --features gpio-cdev; \
             remove it to use sysfs GPIO under gpio_root",
            args.config.display(),
            chip.display()
        ),
        None => Box::new(spine_drivers::gpio::SysfsGpio::new(sec.gpio_root.clone())),
    };
    let backend = LinuxBackend::new(hw, gpio)?;
    let safety = config::robot_file(&args.robot, args.safety.as_deref(), "safety.toml")?;
    run_loop(
        Box::new(backend),
        &LoopSpec {
            robot: &args.robot,
            kind: "linux",
            rate_hz: args.lp.rate_hz,
            answer_wait: args.lp.answer_wait,
            lockstep: None,
            freeze_before_command: false,
            run_periods: None,
            safety,
            auth: &args.auth,
            common: &args.common,
        },
    )
}

fn run_sim(args: &SimDriverOptions) -> anyhow::Result<()> {
    check_loop_args(args.rate_hz, args.answer_wait)?;
    if let Some(spec) = &args.urdf {
        let robot = spec.load()?;
        let plant = robot.plant(args.motors.as_deref())?;
        eprintln!(
            "driver-sim-{}: plant from {} ({} joints)",
            robot.id,
            robot.path.display(),
            robot.robot.dof()
        );
        let safety = match &args.config {
            Some(dir) => config::robot_file(&robot.id, Some(dir), "safety.toml")?,
            None => robot.safety_source()?,
        };
        return run_sim_plant(args, &robot.id, Box::new(plant), safety);
    }
    let plant_src = config::robot_file(&args.robot, args.config.as_deref(), "plant.toml")?;
    let safety = config::robot_file(&args.robot, args.config.as_deref(), "safety.toml")?;
    let plant = load_plant(&plant_src)?;
    eprintln!("driver-sim-{}: plant from {}", args.robot, plant_src.origin);
    if plant.name() != args.robot {
        anyhow::bail!(
            "{} describes robot {:?}, not {:?}",
            plant_src.origin,
            plant.name(),
            args.robot
        );
    }
    run_sim_plant(args, &args.robot, plant, safety)
}

/// Runs the simulated driver loop of `plant` for robot `robot`.
fn run_sim_plant(
    args: &SimDriverOptions,
    robot: &str,
    plant: Box<dyn spine_sim::SimPlant>,
    safety: config::Source,
) -> anyhow::Result<()> {
    let n_joints = plant.joint_names().len();
    let q0 = parse_vec(&args.q0, n_joints, "q0")?;
    let qd0 = parse_vec(&args.qd0, n_joints, "qd0")?;
    let backend: Box<dyn Backend> = Box::new(SimBackend::new(plant).with_initial_state(q0, qd0));
    run_loop(
        backend,
        &LoopSpec {
            robot,
            kind: "sim",
            rate_hz: args.rate_hz,
            answer_wait: args.answer_wait,
            lockstep: args
                .lockstep
                .then(|| Duration::from_millis(args.lockstep_timeout_ms)),
            freeze_before_command: !args.run_before_command,
            run_periods: match args.run_s {
                Some(t) if t.is_finite() && t > 0.0 => Some((t * args.rate_hz).round() as u64),
                Some(t) => anyhow::bail!("--run-s must be a positive number of seconds, got {t}"),
                None => None,
            },
            safety,
            auth: &args.auth,
            common: &args.common,
        },
    )
}
