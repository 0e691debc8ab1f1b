//! `spine driver sim|serial|linux`: the actuator process. A fixed-rate loop reads the
//! backend, publishes `joint_state_t` and `encoder_t`, gives the controller part of the
//! period to answer (Franka-FCI style lock-step: a command answering this state is
//! applied over this period if it arrives in time, otherwise the latest accepted one
//! is), and applies what the safety supervisor decides. The loop is the same for every
//! backend (`Box<dyn drivers::Backend>`): a simulated plant, a motor-controller board on
//! a serial port (`spine-proto`), or Linux counter/PWM/GPIO devices. Every safety
//! decision lives in `drivers::Supervisor`; this module only moves messages and time.
//! The backend's own counters (protocol faults, I/O errors) go into `status_t` too.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam_channel::RecvTimeoutError;
use drivers::link::SerialLink;
use drivers::{
    Backend, Dims, HardwareConfig, IncomingCommand, LinuxBackend, SafetyConfig, SerialBackend,
    SimBackend, Supervisor,
};
use sim::{ActuatorCommand, JointSample};

use super::secure::{self, AuthArgs, Reloader};
use super::{run_entropy, shutdown_flag, stopping, CommonArgs, Health, Heartbeat};
use crate::auth;
use crate::cli_values::{self, Real, Whole};
use crate::config::{self, Source};
use crate::msg::{encoder_t, estop_t, joint_state_t, motor_command_t};
use crate::timing::{now_utime, LoopStats, Ticker};

#[derive(clap::Subcommand, Debug, Clone)]
pub enum DriverKind {
    /// A simulated robot: plant, actuators and sensors from `sim`.
    Sim(SimDriverArgs),
    /// A motor-controller board on a serial port, speaking spine-proto (proto/README.md).
    Serial(SerialDriverArgs),
    /// Linux counter-subsystem encoders, sysfs PWM and GPIO (a board running Linux).
    Linux(LinuxDriverArgs),
}

/// Loop options every driver kind takes.
#[derive(clap::Args, Debug, Clone)]
pub struct LoopArgs {
    /// Loop rate, Hz (10 to 20000).
    #[arg(long, default_value_t = 1000.0, value_name = "HZ", value_parser = RATE_HZ.parser())]
    pub rate_hz: f64,
    /// Fraction of the period to wait for the command answering the state just published
    /// (0 to 0.95).
    #[arg(
        long,
        default_value_t = 0.6,
        value_name = "FRACTION",
        value_parser = ANSWER_WAIT.parser()
    )]
    pub answer_wait: f64,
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
pub struct SerialDriverArgs {
    /// Which robot (names the channels and the default files).
    #[arg(long)]
    pub robot: String,
    /// Serial device (a pseudo-terminal for the emulator). Default: [serial].port.
    #[arg(long, value_name = "PATH")]
    pub port: Option<String>,
    /// Baud rate (50 to 20000000). Default: [serial].baud.
    #[arg(
        long,
        value_name = "BAUD",
        value_parser = Whole::<u32>::new(50, 20_000_000, "baud").parser()
    )]
    pub baud: Option<u32>,
    /// Robot configuration folder holding safety.toml (default config/robots/<robot>).
    #[arg(long, value_name = "DIR")]
    pub config: Option<PathBuf>,
    /// Hardware description (default config/hardware/<robot>-serial.toml).
    #[arg(long, value_name = "FILE")]
    pub hw: Option<PathBuf>,
    #[command(flatten)]
    pub lp: LoopArgs,
    #[command(flatten)]
    pub auth: AuthArgs,
    #[command(flatten)]
    pub common: CommonArgs,
}

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine driver linux --robot arm2 --config config/hardware/arm2-linux.toml\n\n\
    The file's [linux] section names the counter, PWM and GPIO roots and lines;\n\
    safety.toml comes from --safety DIR (default config/robots/<robot> on the\n\
    configuration search path, spine config --help).")]
pub struct LinuxDriverArgs {
    /// Which robot.
    #[arg(long)]
    pub robot: String,
    /// Hardware description with a [linux] section.
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Robot configuration folder holding safety.toml (default config/robots/<robot>).
    #[arg(long, value_name = "DIR")]
    pub safety: Option<PathBuf>,
    #[command(flatten)]
    pub lp: LoopArgs,
    #[command(flatten)]
    pub auth: AuthArgs,
    #[command(flatten)]
    pub common: CommonArgs,
}

#[derive(clap::Args, Debug, Clone)]
#[command(after_help = "Examples:\n  \
    spine driver sim --robot balancer --q0 0,0.1,0.1,0\n  \
    spine driver sim --robot arm3 --q0=-0.88,1.34,0.33 --qd0=-0.22,0.89,-0.67\n  \
    spine driver sim --robot arm2 --rate-hz 1000 --duration-s 20")]
pub struct SimDriverArgs {
    /// Which robot: arm3, arm2 or balancer.
    #[arg(long)]
    pub robot: String,
    /// Loop rate, Hz (the period the plant is stepped by; 10 to 20000).
    #[arg(long, default_value_t = 1000.0, value_name = "HZ", value_parser = RATE_HZ.parser())]
    pub rate_hz: f64,
    /// Initial joint positions, comma-separated, in joint order (balancer: x m, theta1,
    /// theta2, psi rad). Default: all zero.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "Q",
        value_parser = cli_values::JOINT_VALUE.parser()
    )]
    pub q0: Option<Vec<f64>>,
    /// Initial joint velocities, comma-separated. Default: all zero.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "QD",
        value_parser = cli_values::JOINT_VALUE.parser()
    )]
    pub qd0: Option<Vec<f64>>,
    /// Robot configuration folder holding plant.toml and safety.toml (default
    /// config/robots/<robot> on the configuration search path, see spine config --help).
    #[arg(long, value_name = "DIR")]
    pub config: Option<PathBuf>,
    /// Fraction of the period to wait for the command answering the state just published
    /// (0 to 0.95).
    #[arg(
        long,
        default_value_t = 0.6,
        value_name = "FRACTION",
        value_parser = ANSWER_WAIT.parser()
    )]
    pub answer_wait: f64,
    /// Stop after this much simulated time has run since the first valid command, s
    /// (the run's length whatever the start-up took; --duration-s still bounds wall time).
    #[arg(long, value_name = "SECONDS", value_parser = cli_values::SECONDS.parser())]
    pub run_s: Option<f64>,
    /// Lock-step simulation: the driver runs on simulated time and waits for the answer
    /// to every state (up to --lockstep-timeout-ms of wall time), as Gazebo's lockstep
    /// mode does. Reproduces an in-process run exactly whatever the machine's load; the
    /// real-time default is what a real robot sees.
    #[arg(long)]
    pub lockstep: bool,
    /// Wall-clock limit of the lock-step wait for one answer, ms (1 to 3600000).
    #[arg(
        long,
        default_value_t = 200,
        value_name = "MS",
        value_parser = cli_values::TIMEOUT_MS.parser()
    )]
    pub lockstep_timeout_ms: u64,
    /// Let the simulated plant run before the first valid command (by default it stays
    /// frozen at its initial state, so a run starts from that state whatever order the
    /// processes start in).
    #[arg(long)]
    pub run_before_command: bool,
    #[command(flatten)]
    pub auth: AuthArgs,
    #[command(flatten)]
    pub common: CommonArgs,
}

/// Builds the simulated plant of a `plant.toml`'s text; errors name its origin once.
pub fn load_plant(src: &Source) -> anyhow::Result<Box<dyn sim::plant::SimPlant>> {
    sim::config::plant_from_toml_str(&src.text).map_err(|e| anyhow::anyhow!("{}: {e}", src.origin))
}

/// A motor command as received, stamped with the local monotonic receipt time.
struct Stamped {
    recv: Instant,
    msg: motor_command_t,
}

enum BusIn {
    Command(Stamped),
    Estop { recv: Instant, asserted: bool },
}

/// A histogram of durations in whole microseconds (1 µs bins up to `bins - 1`; longer
/// ones land in the last bin, the maximum is kept exactly), for the round-trip and
/// period-jitter figures of `status_t` (see BENCHMARKS.md).
struct UsHistogram {
    bins: Vec<u32>,
    n: u64,
    max_us: u64,
}

impl UsHistogram {
    fn new(bins: usize) -> UsHistogram {
        UsHistogram {
            bins: vec![0; bins.max(1)],
            n: 0,
            max_us: 0,
        }
    }
    fn record(&mut self, d: Duration) {
        let us = u64::try_from(d.as_micros()).unwrap_or(u64::MAX);
        let last = self.bins.len() - 1;
        let i = usize::try_from(us).map_or(last, |i| i.min(last));
        self.bins[i] = self.bins[i].saturating_add(1);
        self.n += 1;
        self.max_us = self.max_us.max(us);
    }
    /// The smallest bin value with at least a fraction `q` of the samples at or below it
    /// (0 when empty).
    fn quantile_us(&self, q: f64) -> u64 {
        if self.n == 0 {
            return 0;
        }
        let want = ((q.clamp(0.0, 1.0) * self.n as f64).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, c) in self.bins.iter().enumerate() {
            seen += u64::from(*c);
            if seen >= want {
                return (i as u64).min(self.max_us);
            }
        }
        self.max_us
    }
}

/// Round trip state → command: when each state was published (by seq, in a ring) and,
/// for the first accepted command answering it, the latency to that command's receipt.
struct RoundTrip {
    sent: [(i64, Option<Instant>); 64],
    hist: UsHistogram,
}

impl RoundTrip {
    fn new() -> RoundTrip {
        RoundTrip {
            sent: [(0, None); 64],
            hist: UsHistogram::new(20_000),
        }
    }
    fn published(&mut self, seq: i64, at: Instant) {
        self.sent[seq.rem_euclid(64) as usize] = (seq, Some(at));
    }
    fn answered(&mut self, state_seq: i64, recv: Instant) {
        let slot = &mut self.sent[state_seq.rem_euclid(64) as usize];
        if slot.0 == state_seq {
            if let Some(t) = slot.1.take() {
                self.hist.record(recv.saturating_duration_since(t));
            }
        }
    }
}

fn incoming(m: &motor_command_t) -> IncomingCommand {
    IncomingCommand {
        source_id: m.source_id,
        seq: m.seq,
        utime_us: m.utime,
        answers_state_seq: m.state_seq,
        session_id: m.session_id,
        mode: drivers::CommandMode::from_code(i32::from(m.mode)),
        values: m.value.clone(),
        k4: m.k4.clone(),
        qdd_ref: m.qdd_ref.clone(),
    }
}

/// Encoder model for the published `encoder_t`: 16384 counts/rev after x4 decoding on
/// a 32-bit counter, gear ratio 1 (the joint angle; x in metres is shown as rad/m).
const ENC_COUNTS_PER_REV: i32 = 16384;

fn fill_encoder(e: &mut encoder_t, s: &JointSample, utime: i64) {
    let n = s.position.len();
    e.utime = utime;
    e.seq += 1;
    e.sample_utime = utime;
    e.counter_bits = 32;
    e.num_channels = n as i32;
    if e.names.len() != n {
        e.names = s.names.clone();
        e.counts_per_rev = vec![ENC_COUNTS_PER_REV; n];
        e.gear_ratio = vec![1.0; n];
    }
    e.raw_count.resize(n, 0);
    e.wraps.resize(n, 0);
    for i in 0..n {
        let counts =
            (s.position[i] / std::f64::consts::TAU * f64::from(ENC_COUNTS_PER_REV)).round();
        let c = if counts.is_finite() {
            counts.clamp(-9.0e15, 9.0e15) as i64
        } else {
            0
        };
        e.raw_count[i] = c.rem_euclid(1 << 32);
        e.wraps[i] = i32::try_from(c.div_euclid(1 << 32)).unwrap_or(0);
    }
}

/// `encoder_t` from a real backend's counters. The message has one counter width for
/// all channels: when the channels share one, `raw_count`/`wraps` are that register and
/// its overflows; when they differ (the balancer: a 16-bit wheel counter, 32-bit angle
/// counters) they are given as a 32-bit register. Either way
/// `wraps · 2^bits + raw_count` is the running count.
fn fill_encoder_readings(e: &mut encoder_t, r: &[drivers::EncoderReading], utime: i64) {
    let n = r.len();
    e.utime = utime;
    e.seq += 1;
    e.sample_utime = utime;
    let bits = match r.first() {
        Some(f) if r.iter().all(|c| c.counter_bits == f.counter_bits) => f.counter_bits,
        _ => 32,
    };
    e.counter_bits = i8::try_from(bits).unwrap_or(32);
    e.num_channels = n as i32;
    if e.names.len() != n {
        e.names = r.iter().map(|c| c.joint.clone()).collect();
        e.counts_per_rev = r
            .iter()
            .map(|c| i32::try_from(c.counts_per_rev).unwrap_or(i32::MAX))
            .collect();
        e.gear_ratio = r.iter().map(|c| c.gear_ratio).collect();
    }
    e.raw_count.resize(n, 0);
    e.wraps.resize(n, 0);
    let modulus = 1i64 << bits.min(62);
    for (i, c) in r.iter().enumerate() {
        e.raw_count[i] = c.running_count.rem_euclid(modulus);
        e.wraps[i] = i32::try_from(c.running_count.div_euclid(modulus)).unwrap_or(0);
    }
}

fn fill_state(m: &mut joint_state_t, s: &JointSample, utime: i64, seq: i64, status_bits: i32) {
    let n = s.position.len();
    m.utime = utime;
    m.seq = seq;
    m.num_joints = n as i32;
    if m.names.len() != n {
        m.names = s.names.clone();
    }
    m.position.clone_from(&s.position);
    m.velocity.clone_from(&s.velocity);
    m.acceleration.clone_from(&s.acceleration);
    if s.effort.len() == n {
        m.effort.clone_from(&s.effort);
    } else {
        m.effort.clear();
        m.effort.resize(n, 0.0);
    }
    m.status.clear();
    m.status.resize(n, status_bits);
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

pub fn run(kind: &DriverKind) -> anyhow::Result<()> {
    match kind {
        DriverKind::Sim(a) => run_sim(a),
        DriverKind::Serial(a) => run_serial(a),
        DriverKind::Linux(a) => run_linux(a),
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

fn run_serial(args: &SerialDriverArgs) -> anyhow::Result<()> {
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
    let link = SerialLink::open(&port, sec.baud).map_err(|e| anyhow::anyhow!("{e}"))?;
    let backend = SerialBackend::new(hw, Box::new(link)).map_err(|e| anyhow::anyhow!("{e}"))?;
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

fn run_linux(args: &LinuxDriverArgs) -> anyhow::Result<()> {
    check_loop_args(args.lp.rate_hz, args.lp.answer_wait)?;
    let hw = load_hw(&Source::read(&args.config)?, &args.robot)?;
    let sec = hw
        .linux
        .clone()
        .ok_or_else(|| anyhow::anyhow!("{} has no [linux] section", args.config.display()))?;
    let gpio: Box<dyn drivers::gpio::Gpio> = match &sec.gpio_chip {
        #[cfg(feature = "gpio-cdev")]
        Some(chip) => {
            Box::new(drivers::gpio::CdevGpio::open(chip).map_err(|e| anyhow::anyhow!("{e}"))?)
        }
        #[cfg(not(feature = "gpio-cdev"))]
        Some(chip) => anyhow::bail!(
            "{}: gpio_chip = {} needs spine built with --features gpio-cdev; \
             remove it to use sysfs GPIO under gpio_root",
            args.config.display(),
            chip.display()
        ),
        None => Box::new(drivers::gpio::SysfsGpio::new(sec.gpio_root.clone())),
    };
    let backend = LinuxBackend::new(hw, gpio).map_err(|e| anyhow::anyhow!("{e}"))?;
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

/// What the fixed-rate loop needs besides its backend.
struct LoopSpec<'a> {
    robot: &'a str,
    /// "sim", "serial", "linux": names the process in its heartbeat.
    kind: &'a str,
    rate_hz: f64,
    answer_wait: f64,
    /// Lock-step simulated time with this wall-clock limit per answer (sim only).
    lockstep: Option<Duration>,
    /// Do not write to the backend before the first valid command (a simulated plant
    /// then stays frozen at its initial state). Real backends get the safe command.
    freeze_before_command: bool,
    /// Stop after this many stepped (unfrozen) periods.
    run_periods: Option<u64>,
    /// The driver's safety.toml.
    safety: Source,
    auth: &'a AuthArgs,
    common: &'a CommonArgs,
}

fn run_sim(args: &SimDriverArgs) -> anyhow::Result<()> {
    check_loop_args(args.rate_hz, args.answer_wait)?;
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
    let n_joints = plant.joint_names().len();
    let q0 = parse_vec(&args.q0, n_joints, "q0")?;
    let qd0 = parse_vec(&args.qd0, n_joints, "qd0")?;
    let backend: Box<dyn Backend> = Box::new(SimBackend::new(plant).with_initial_state(q0, qd0));
    run_loop(
        backend,
        &LoopSpec {
            robot: &args.robot,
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

/// The driver loop, the same for every backend.
fn run_loop(mut backend: Box<dyn Backend>, spec: &LoopSpec<'_>) -> anyhow::Result<()> {
    let name = format!("driver-{}-{}", spec.kind, spec.robot);
    eprintln!("{name}: safety limits from {}", spec.safety.origin);
    // With --keys every command and e-stop release must come in a valid signed_t from a
    // role the policy allows; rejects never reach the supervisor (they are counted), so
    // without authentic commands the watchdog keeps or puts the driver in its safe state.
    // Checked before the hardware is touched: a bad key file must not leave it enabled.
    let gate = spec
        .auth
        .verifier("motor commands and e-stop releases")?
        .map(|v| Arc::new(Mutex::new(v)));
    // ... and its joint states go out signed, so that controllers compute commands only
    // from this driver's states (a stray's fake states would otherwise steer the motors)
    let source_id = spec.common.source_id();
    let mut state_signer = spec
        .auth
        .signer("driver", source_id)
        .map_err(|e| e.context("a driver with --keys signs its joint states"))?;
    backend
        .open()
        .map_err(|e| anyhow::anyhow!("opening {}: {e}", backend.name()))?;
    let n_joints = backend.joint_names().len();
    let safety_path = &spec.safety.origin;
    let mut cfg = SafetyConfig::from_toml_str(&spec.safety.text)
        .map_err(|e| anyhow::anyhow!("{safety_path}: {e}"))?;
    let period_us = (1e6 / spec.rate_hz).round() as i64;
    cfg.period_us = period_us;
    let dims = Dims {
        actuators: backend.actuator_count(),
        joints: n_joints,
    };
    let session = drivers::safety::session_nonce(run_entropy());
    let mut sup =
        Supervisor::new(cfg, dims, session).map_err(|e| anyhow::anyhow!("{safety_path}: {e}"))?;

    let stop = shutdown_flag()?;
    let ch = spec.common.channels(spec.robot);
    let mut lcm = spec.common.open_lcm()?;
    let publisher = lcm.publisher();
    let (tx, rx) = crossbeam_channel::bounded::<BusIn>(4096);
    let tx2 = tx.clone();
    if gate.is_none() {
        eprintln!("{name}: commands are unauthenticated (no --keys): any host on the bus can command this robot");
    }
    let (cmd_sub, estop_sub) = match &gate {
        None => (
            lcm.subscribe::<motor_command_t, _>(&ch.motor_command(), move |_, msg| {
                let _ = tx.try_send(BusIn::Command(Stamped {
                    recv: Instant::now(),
                    msg,
                }));
            }),
            lcm.subscribe::<estop_t, _>(&ch.estop(), move |_, msg| {
                let _ = tx2.try_send(BusIn::Estop {
                    recv: Instant::now(),
                    asserted: msg.asserted,
                });
            }),
        ),
        Some(g) => {
            let (g1, g2) = (Arc::clone(g), Arc::clone(g));
            (
                lcm.subscribe_raw(&regex::escape(&ch.motor_command()), move |m| {
                    let Ok(mut v) = g1.lock() else { return };
                    let opened =
                        v.open_from::<motor_command_t>(m.channel, m.data, m.recv_utime, |c| {
                            c.source_id
                        });
                    drop(v);
                    // stamped once checked and decoded, as the unsigned path stamps after
                    // decoding: the round trip then includes the verification
                    let recv = Instant::now();
                    if let Ok(o) = opened {
                        let _ = tx.try_send(BusIn::Command(Stamped { recv, msg: o.msg }));
                    }
                }),
                lcm.subscribe_raw(&regex::escape(&ch.estop()), move |m| {
                    let recv = Instant::now();
                    let Ok(mut v) = g2.lock() else { return };
                    let asserted = match v.estop(m.channel, m.data, m.recv_utime) {
                        auth::EstopDecision::Assert { .. } => true,
                        auth::EstopDecision::Release { .. } => false,
                        auth::EstopDecision::Reject(_) => return,
                    };
                    drop(v);
                    let _ = tx2.try_send(BusIn::Estop { recv, asserted });
                }),
            )
        }
    };
    let cmd_sub = cmd_sub.map_err(|e| anyhow::anyhow!("{e}"))?;
    let estop_sub = estop_sub.map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut reloader = Reloader::register()?;
    let mut rejected_seen = 0u64;
    // A dispatch thread owns the Lcm; the loop below only publishes.
    let stop_d = Arc::clone(&stop);
    let dispatch = std::thread::Builder::new()
        .name("driver-lcm".into())
        .spawn(move || -> anyhow::Result<(u64, u64)> {
            while !stopping(&stop_d) {
                lcm.handle_timeout(Duration::from_millis(20))
                    .map_err(|e| anyhow::anyhow!("{e}"))?;
            }
            Ok((
                cmd_sub.stats().decode_errors() + estop_sub.stats().decode_errors(),
                cmd_sub.stats().received(),
            ))
        })?;
    // Everything that can fail before the loop has succeeded: only now power the
    // amplifiers, so an early error never leaves them enabled.
    if let Err(e) = backend.enable() {
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let _ = dispatch.join();
        anyhow::bail!("enabling: {e}");
    }

    let mut hb = Heartbeat::new(
        publisher.clone(),
        &ch,
        "driver",
        &name,
        source_id,
        spec.common.status_hz,
    );
    let period = Duration::from_micros(period_us as u64);
    let dt_s = period_us as f64 * 1e-6;
    let answer_wait = period.mul_f64(spec.answer_wait);
    let t_start = Instant::now();
    // The supervisor's clock: monotonic µs since start, or simulated time in lock-step.
    let lockstep = spec.lockstep.is_some();
    let sim_now_us = std::cell::Cell::new(0i64);
    let us_since_wall =
        |t: Instant| -> i64 { (t.saturating_duration_since(t_start)).as_micros() as i64 };
    let wall0 = now_utime();
    let mut ticker = Ticker::new(period);
    let mut stats = LoopStats::new(period_us as f64);
    let mut state_msg = joint_state_t {
        source_id,
        session_id: session,
        ..Default::default()
    };
    let mut enc_msg = encoder_t {
        source_id,
        ..Default::default()
    };
    let mut seq: i64 = 0;
    // (seq, source) of the command applied over the period the next state closes
    let mut last_applied = (0i64, 0i64);
    let mut frozen = spec.freeze_before_command;
    let mut late_answers: u64 = 0;
    let mut on_time_answers: u64 = 0;
    let mut publish_errors: u64 = 0;
    let mut backend_errors: u64 = 0;
    let mut read_fail_streak: u64 = 0;
    let mut last_reason = String::new();
    let deadline = spec.common.duration_s.map(Duration::from_secs_f64);
    let mut tick: i64 = 0;

    let us_since = |t: Instant| -> i64 {
        if lockstep {
            sim_now_us.get()
        } else {
            us_since_wall(t)
        }
    };
    let mut rtt = RoundTrip::new();
    let mut jitter = UsHistogram::new(20_000);
    let mut last_woke: Option<Instant> = None;
    let feed =
        |sup: &mut Supervisor, rtt: &mut RoundTrip, item: BusIn, answered: &mut bool, seq: i64| {
            match item {
                BusIn::Command(c) => {
                    let v = sup.on_command(&incoming(&c.msg), us_since(c.recv));
                    if v.is_accepted() {
                        rtt.answered(c.msg.state_seq, c.recv);
                        if c.msg.state_seq == seq {
                            *answered = true;
                        }
                    }
                }
                BusIn::Estop { recv, asserted } => {
                    sup.on_estop(asserted, us_since(recv));
                }
            }
        };

    let mut stepped: u64 = 0;
    while !stopping(&stop)
        && deadline.is_none_or(|d| t_start.elapsed() < d)
        && spec.run_periods.is_none_or(|n| stepped < n)
    {
        let t_tick = ticker.wait();
        // the actual wake-up (t_tick is the ideal deadline): period jitter
        let woke = Instant::now();
        if let Some(prev) = last_woke {
            let p = woke - prev;
            jitter.record(p.abs_diff(period));
        }
        last_woke = Some(woke);
        stats.cycle_start(t_tick);
        tick += 1;
        sim_now_us.set(tick * period_us);
        let work_start = Instant::now();
        let sample = match backend.read() {
            Ok(s) => {
                if read_fail_streak > 0 {
                    eprintln!("{name}: reads recovered after {read_fail_streak} failed ticks");
                }
                read_fail_streak = 0;
                Some(s)
            }
            Err(e) => {
                backend_errors += 1;
                if read_fail_streak == 0 {
                    eprintln!("{name}: read failed: {e}; applying the safe command");
                }
                read_fail_streak += 1;
                let safe = backend.safe_command();
                let _ = backend.write(&safe, dt_s);
                last_applied = (0, 0);
                None
            }
        };
        if let Some(sample) = sample {
            // 1. drain what arrived since the last tick
            let mut answered = false;
            while let Ok(item) = rx.try_recv() {
                feed(&mut sup, &mut rtt, item, &mut answered, seq);
            }
            // 2. publish the state of this tick
            seq += 1;
            let utime = wall0 + tick * period_us;
            let bits = if sup.status().mode.is_safe() { 0x08 } else { 0 };
            fill_state(&mut state_msg, &sample, utime, seq, bits);
            (state_msg.applied_seq, state_msg.applied_source_id) = last_applied;
            rtt.published(seq, Instant::now());
            if secure::publish(
                &publisher,
                state_signer.as_mut(),
                &ch.joint_state(),
                &state_msg,
            )
            .is_err()
            {
                publish_errors += 1;
            }
            sup.on_state_published(seq, us_since(Instant::now()));
            let mut busy = work_start.elapsed();
            // 3. give the controller part of the period to answer this state
            let wait_until = if let Some(limit) = spec.lockstep {
                Instant::now() + limit
            } else {
                t_tick + answer_wait
            };
            answered = false;
            while !answered {
                let left = wait_until.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    break;
                }
                match rx.recv_timeout(left) {
                    Ok(item) => feed(&mut sup, &mut rtt, item, &mut answered, seq),
                    Err(RecvTimeoutError::Timeout) => break,
                    Err(RecvTimeoutError::Disconnected) => break,
                }
            }
            if answered {
                on_time_answers += 1;
            } else {
                late_answers += 1;
            }
            // 4. decide and apply
            let decide_start = Instant::now();
            let applied = sup.tick(us_since(Instant::now()), &sample);
            let step = !(frozen && applied.mode == drivers::Mode::Startup);
            last_applied = match (step, applied.seq, applied.source_id) {
                (true, Some(q), Some(src)) => (q, src),
                _ => (0, 0),
            };
            if step {
                frozen = false;
                stepped += 1;
                if let Err(e) = backend.write(&applied.command, dt_s) {
                    backend_errors += 1;
                    if backend_errors == 1 {
                        eprintln!("{name}: write failed: {e}; applying the safe command");
                    }
                    let _ = backend.write(&ActuatorCommand::Disabled, 0.0);
                }
            }
            // 5. the raw encoder counts, after the command is applied: they are not on
            // the sensor-to-command path, so the controller never handles them first
            match backend.encoder_readings() {
                Some(r) => fill_encoder_readings(&mut enc_msg, &r, utime),
                None => fill_encoder(&mut enc_msg, &sample, utime),
            }
            if publisher.publish(&ch.encoder(), &enc_msg).is_err() {
                publish_errors += 1;
            }
            busy += decide_start.elapsed();
            stats.compute(busy);
        }
        // 6. heartbeat
        if reloader.asked() {
            let mut verifier = gate.as_ref().and_then(|g| g.lock().ok());
            reloader.reload(
                &name,
                spec.auth,
                state_signer.as_mut(),
                verifier.as_deref_mut(),
            );
        }
        let now = now_utime();
        if hb.due(now) {
            let st = sup.status();
            let auth_counters = gate
                .as_ref()
                .and_then(|g| g.lock().ok().map(|v| v.counters().clone()));
            let note = secure::status_note("commands", auth_counters.as_ref(), &mut rejected_seen);
            let reason = secure::with_note(st.reason(), note);
            if reason != last_reason {
                eprintln!("{name}: {} — {reason}", st.mode.name());
                last_reason = reason.clone();
            }
            let mut counters: Vec<(&str, i64)> = st
                .counters
                .named()
                .iter()
                .map(|(n, v)| (*n, *v as i64))
                .collect();
            counters.push(("states_published", seq));
            counters.push(("answers_on_time", on_time_answers as i64));
            counters.push(("answers_late", late_answers as i64));
            counters.push(("publish_errors", publish_errors as i64));
            counters.push(("backend_errors", backend_errors as i64));
            counters.push(("missed_ticks", ticker.missed as i64));
            counters.extend(backend.counters());
            counters.extend(secure::status_counters(auth_counters.as_ref()));
            counters.push(("states_signed", i64::from(state_signer.is_some())));
            counters.extend(reloader.counters());
            push_timing(&mut counters, &rtt.hist, &jitter);
            let report = stats.report();
            let health = Health {
                mode: i8::try_from(st.mode.code()).unwrap_or(-1),
                mode_name: st.mode.name(),
                faults: st.faults as i32,
                reason: &reason,
            };
            let _ = hb.publish(now, &health, &report, &counters);
        }
    }
    // Shut down: motors to their safe command, amplifier off.
    let safe = backend.safe_command();
    let _ = backend.write(&safe, 0.0);
    let _ = backend.disable();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let (decode_errors, received) = dispatch
        .join()
        .map_err(|_| anyhow::anyhow!("dispatch thread panicked"))??;
    let st = sup.status();
    eprintln!(
        "{name}: stopped after {seq} states; {received} commands received, {} accepted, {decode_errors} undecodable; {on_time_answers} on time, {late_answers} late; final mode {}",
        st.counters.accepted,
        st.mode.name()
    );
    if let Some(c) = gate
        .as_ref()
        .and_then(|g| g.lock().ok().map(|v| v.counters().clone()))
    {
        eprintln!("{name}: auth: {}", c.summary());
    }
    let mut timing = Vec::new();
    push_timing(&mut timing, &rtt.hist, &jitter);
    let fields: Vec<String> = timing.iter().map(|(n, v)| format!("{n}={v}")).collect();
    eprintln!("{name}: timing {}", fields.join(" "));
    Ok(())
}

/// The round-trip (state published → answering command received) and period-jitter
/// (|actual period − nominal|) figures, µs, cumulative over the run.
fn push_timing(counters: &mut Vec<(&str, i64)>, rtt: &UsHistogram, jitter: &UsHistogram) {
    let us = |v: u64| i64::try_from(v).unwrap_or(i64::MAX);
    counters.push(("rtt_samples", us(rtt.n)));
    counters.push(("rtt_p50_us", us(rtt.quantile_us(0.5))));
    counters.push(("rtt_p99_us", us(rtt.quantile_us(0.99))));
    counters.push(("rtt_max_us", us(rtt.max_us)));
    counters.push(("period_jitter_p50_us", us(jitter.quantile_us(0.5))));
    counters.push(("period_jitter_p99_us", us(jitter.quantile_us(0.99))));
    counters.push(("period_jitter_max_us", us(jitter.max_us)));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoder_message_from_hardware_counts() {
        let ch = |joint: &str, running_count: i64, counter_bits: u32| drivers::EncoderReading {
            joint: joint.into(),
            running_count,
            counter_bits,
            counts_per_rev: 2000,
            gear_ratio: 26.0,
        };
        let mut e = encoder_t::default();
        // a shared 16-bit width: the register and its wraps
        fill_encoder_readings(&mut e, &[ch("x", 3 * 65536 + 5, 16), ch("y", -1, 16)], 7);
        assert_eq!(e.counter_bits, 16);
        assert_eq!(e.raw_count, vec![5, 65535]);
        assert_eq!(e.wraps, vec![3, -1]);
        assert_eq!(e.counts_per_rev, vec![2000, 2000]);
        // mixed widths: a 32-bit register for all
        let mut e = encoder_t::default();
        fill_encoder_readings(&mut e, &[ch("x", -70_000, 16), ch("t", 1 << 33, 32)], 7);
        assert_eq!(e.counter_bits, 32);
        for (i, want) in [-70_000i64, 1 << 33].iter().enumerate() {
            assert_eq!(i64::from(e.wraps[i]) * (1 << 32) + e.raw_count[i], *want);
        }
    }

    #[test]
    fn histogram_quantiles_and_round_trip_pairing() {
        let mut h = UsHistogram::new(100);
        for us in 1..=100u64 {
            h.record(Duration::from_micros(us));
        }
        h.record(Duration::from_millis(5)); // beyond the last bin: max stays exact
        assert_eq!(h.n, 101);
        assert_eq!(h.quantile_us(0.5), 51);
        assert_eq!(h.quantile_us(0.0), 1);
        assert_eq!(h.max_us, 5000);
        assert_eq!(UsHistogram::new(10).quantile_us(0.99), 0);

        let t0 = Instant::now();
        let mut rt = RoundTrip::new();
        rt.published(7, t0);
        rt.answered(6, t0 + Duration::from_micros(50)); // answers no recorded state
        rt.answered(7, t0 + Duration::from_micros(120));
        rt.answered(7, t0 + Duration::from_micros(900)); // a second answer is not counted
        rt.published(7 + 64, t0); // the ring slot is reused
        rt.answered(7, t0 + Duration::from_micros(300)); // stale seq for that slot
        assert_eq!(rt.hist.n, 1);
        assert_eq!(rt.hist.max_us, 120);
    }
}
