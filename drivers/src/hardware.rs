//! The hardware description shared by the real backends (serial board, Linux sysfs) and
//! the board emulator: encoder channels (counts → joint units), actuators (torque →
//! current → duty), and the per-backend sections. Loaded from TOML, e.g.
//! `config/hardware/balancer-serial.toml`; every number is validated with a clear error.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::units::{wrapped_count_delta, EncoderSpec, MotorSpec};

/// A hardware description that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum HwConfigError {
    /// The hardware config file could not be read.
    #[error("reading {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// What the operating system reported.
        source: std::io::Error,
    },
    /// The text is not TOML of the hardware config's shape (unknown keys included).
    #[error("parsing the hardware config{}: {source}", .path.as_ref().map_or(String::new(), |p| format!(" {p}")))]
    Toml {
        /// The file, when the text came from one.
        path: Option<String>,
        /// What the TOML parser reported.
        source: toml::de::Error,
    },
    /// The config parses but a value is out of range or inconsistent (the message names
    /// the section, the item and the rule).
    #[error("hardware config: {0}")]
    Invalid(String),
}

/// One encoder channel: a hardware counter measuring one joint.
///
/// `q = offset_rad + sign · 2π · counts / (counts_per_rev · gear_ratio) · metres_per_rad`
/// where `counts` is the running (unwrapped) count since the reference; `metres_per_rad`
/// turns a wheel angle into ground travel (a linear joint, e.g. the balancer's x).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ChannelConfig {
    /// Joint this channel measures (must be one of the robot's joints).
    pub joint: String,
    /// Counts per encoder-shaft revolution after decoding (a 500-line encoder read ×4: 2000).
    pub counts_per_rev: u32,
    /// Encoder-shaft revolutions per joint revolution (a motor-side encoder behind a 26:1
    /// gear: 26). Negative: the joint turns the other way.
    #[serde(default = "one")]
    pub gear_ratio: f64,
    /// Width of the hardware counter: 16 or 32 bits (it wraps).
    pub counter_bits: u32,
    /// Position of the reference count, rad (or m): the absolute offset / calibration.
    #[serde(default)]
    pub offset_rad: f64,
    /// Ground travel per joint radian for a wheel (its radius, m); 1 for a rotary joint.
    #[serde(default = "one")]
    pub metres_per_rad: f64,
    /// Homing: take the first reading after `open` as the reference (`offset_rad` there)
    /// instead of treating the counter value as absolute.
    #[serde(default)]
    pub zero_at_open: bool,
}

fn one() -> f64 {
    1.0
}

/// One actuator: a DC motor behind a gear and an amplifier.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ActuatorConfig {
    /// Name of the actuator, for errors and logs (e.g. `shoulder`).
    pub name: String,
    /// The joint it drives (for effort and back-EMF), if it drives one directly.
    #[serde(default)]
    pub joint: Option<String>,
    /// Motor torque constant, N·m/A (also the back-EMF constant, V·s/rad); > 0.
    pub kt_nm_per_a: f64,
    /// Winding resistance, Ω; > 0.
    pub resistance_ohm: f64,
    /// Motor revolutions per joint revolution; non-zero, negative when the joint turns the
    /// other way from the motor.
    pub gear_ratio: f64,
    /// Gear efficiency in (0, 1] (default 1), applied as if the motor always drives.
    #[serde(default = "one")]
    pub gear_efficiency: f64,
    /// Amplifier supply voltage, V (duty 1 applies it); > 0.
    pub supply_v: f64,
    /// |setpoint| limit applied by the board/amplifier, in the unit of the board mode.
    pub limit: f64,
}

impl ActuatorConfig {
    /// The motor model for the torque → current → duty chain.
    pub fn motor(&self) -> Result<MotorSpec, HwConfigError> {
        MotorSpec::new(
            self.kt_nm_per_a,
            self.resistance_ohm,
            self.gear_ratio,
            self.gear_efficiency,
            self.supply_v,
        )
        .map_err(|e| HwConfigError::Invalid(format!("actuator {}: {e}", self.name)))
    }
}

/// Which quantity the board (or the PWM chain) is commanded in.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum BoardMode {
    /// Motor current, A (from joint torque via Kt).
    Current,
    /// PWM duty (from joint torque via Kt, R, back-EMF and the supply).
    Duty,
    /// Joint velocity.
    Velocity,
    /// Joint acceleration (the board's acceleration loop; the balancer's ẍ).
    Acceleration,
}

impl BoardMode {
    /// The mode as a config file writes it (`board_mode = "acceleration"`).
    pub fn name(self) -> &'static str {
        match self {
            BoardMode::Current => "current",
            BoardMode::Duty => "duty",
            BoardMode::Velocity => "velocity",
            BoardMode::Acceleration => "acceleration",
        }
    }

    /// The protocol's mode code.
    pub fn code(self) -> u8 {
        match self {
            BoardMode::Current => spine_proto::mode::CURRENT,
            BoardMode::Duty => spine_proto::mode::DUTY,
            BoardMode::Velocity => spine_proto::mode::VELOCITY,
            BoardMode::Acceleration => spine_proto::mode::ACCELERATION,
        }
    }
}

/// `[serial]`: the motor-controller board on a serial port.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SerialSection {
    /// Device path, e.g. /dev/ttyACM0 (overridden by `--port`).
    #[serde(default)]
    pub port: Option<String>,
    /// Line speed, bit/s (default 1 000 000); > 0.
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// Newest telemetry older than this → the backend reports an I/O error, ms.
    #[serde(default = "default_timeout_ms")]
    pub timeout_ms: u64,
    /// Wait for each handshake answer, ms (3 tries).
    #[serde(default = "default_handshake_ms")]
    pub handshake_timeout_ms: u64,
    /// The board's own watchdog, ms (outputs off without a setpoint for this long).
    #[serde(default = "default_board_watchdog_ms")]
    pub board_watchdog_ms: u16,
    /// The quantity the board is commanded in; the driver's commands are converted to it.
    pub board_mode: BoardMode,
}

fn default_baud() -> u32 {
    1_000_000
}
fn default_timeout_ms() -> u64 {
    50
}
fn default_handshake_ms() -> u64 {
    200
}
fn default_board_watchdog_ms() -> u16 {
    20
}

/// `[[linux.encoder]]`: `<counter_root>/counter<counter>/count<count>/count`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LinuxEncoder {
    /// Counter device number N of `counterN`.
    pub counter: u32,
    /// Count number M of `countM` within that device (default 0).
    #[serde(default)]
    pub count: u32,
}

/// `[[linux.pwm]]`: `<pwm_root>/pwmchip<chip>/pwm<channel>/…` and its direction GPIO.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LinuxPwm {
    /// PWM chip number N of `pwmchipN`.
    pub chip: u32,
    /// Channel number M of `pwmM` on that chip (exported at `open` if needed).
    pub channel: u32,
    /// PWM period, ns (duty 1 = `period_ns` high time); > 0.
    pub period_ns: u64,
    /// GPIO line for the H-bridge direction (1 = positive duty).
    pub dir_gpio: u32,
    /// Invert the direction line.
    #[serde(default)]
    pub invert: bool,
}

/// `[linux]`: Linux counter subsystem, PWM sysfs and GPIO.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LinuxSection {
    /// Counter subsystem root (default `/sys/bus/counter/devices`).
    #[serde(default = "default_counter_root")]
    pub counter_root: PathBuf,
    /// PWM sysfs root (default `/sys/class/pwm`).
    #[serde(default = "default_pwm_root")]
    pub pwm_root: PathBuf,
    /// sysfs GPIO root (value files), used unless `gpio_chip` selects the char device.
    #[serde(default = "default_gpio_root")]
    pub gpio_root: PathBuf,
    /// GPIO character device, e.g. /dev/gpiochip0 (needs the `gpio-cdev` feature).
    #[serde(default)]
    pub gpio_chip: Option<PathBuf>,
    /// Amplifier enable line (1 = enabled).
    pub enable_gpio: u32,
    /// Brake line (1 = brake applied), if fitted.
    #[serde(default)]
    pub brake_gpio: Option<u32>,
    /// One per channel, in `[[channel]]` order.
    pub encoder: Vec<LinuxEncoder>,
    /// One per actuator, in `[[actuator]]` order.
    pub pwm: Vec<LinuxPwm>,
    /// Velocity filter: first-order low-pass time constant of the differentiated counts, s.
    #[serde(default = "default_vel_tau")]
    pub velocity_tau_s: f64,
}

fn default_counter_root() -> PathBuf {
    PathBuf::from("/sys/bus/counter/devices")
}
fn default_pwm_root() -> PathBuf {
    PathBuf::from("/sys/class/pwm")
}
fn default_gpio_root() -> PathBuf {
    PathBuf::from("/sys/class/gpio")
}
fn default_vel_tau() -> f64 {
    0.002
}

/// A robot's hardware: joints measured by channels, actuators, and backend sections.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HardwareConfig {
    /// The robot this file describes; the driver refuses a file of another robot.
    pub robot: String,
    /// Joint names in state order (the plant's `joint_names()` for the emulator).
    pub joints: Vec<String>,
    /// `[[channel]]`: one encoder channel per joint, in joint order (at most
    /// [`spine_proto::MAX_CHANNELS`]).
    #[serde(rename = "channel")]
    pub channels: Vec<ChannelConfig>,
    /// `[[actuator]]`: at least one, at most [`spine_proto::MAX_ACTUATORS`].
    #[serde(rename = "actuator")]
    pub actuators: Vec<ActuatorConfig>,
    /// The serial board backend's settings, if the file describes one.
    #[serde(default)]
    pub serial: Option<SerialSection>,
    /// The Linux sysfs backend's settings, if the file describes one.
    #[serde(default)]
    pub linux: Option<LinuxSection>,
}

impl HardwareConfig {
    /// Parses and validates a hardware config; errors are [`HwConfigError::Toml`] (with
    /// no path) or [`HwConfigError::Invalid`].
    pub fn from_toml_str(s: &str) -> Result<Self, HwConfigError> {
        let c: HardwareConfig =
            toml::from_str(s).map_err(|source| HwConfigError::Toml { path: None, source })?;
        c.validate()?;
        Ok(c)
    }

    /// Reads, parses and validates a hardware config file; errors name the file.
    pub fn from_file(path: &Path) -> Result<Self, HwConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| HwConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml_str(&text).map_err(|e| match e {
            HwConfigError::Toml { source, .. } => HwConfigError::Toml {
                path: Some(path.display().to_string()),
                source,
            },
            HwConfigError::Invalid(m) => HwConfigError::Invalid(format!("{}: {m}", path.display())),
            other => other,
        })
    }

    /// Index of a joint by name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j == name)
    }

    fn validate(&self) -> Result<(), HwConfigError> {
        let bad = |m: String| Err(HwConfigError::Invalid(m));
        if self.joints.is_empty() {
            return bad("joints must not be empty".into());
        }
        if self.channels.len() != self.joints.len() {
            return bad(format!(
                "one [[channel]] per joint: {} joints, {} channels",
                self.joints.len(),
                self.channels.len()
            ));
        }
        if self.channels.len() > spine_proto::MAX_CHANNELS
            || self.actuators.len() > spine_proto::MAX_ACTUATORS
        {
            return bad(format!(
                "at most {} channels and {} actuators",
                spine_proto::MAX_CHANNELS,
                spine_proto::MAX_ACTUATORS
            ));
        }
        if self.actuators.is_empty() {
            return bad("at least one [[actuator]]".into());
        }
        for (i, c) in self.channels.iter().enumerate() {
            if self.joints[i] != c.joint {
                return bad(format!(
                    "channel {i} measures {:?} but joint {i} is {:?} (channels follow the joint order)",
                    c.joint, self.joints[i]
                ));
            }
            if c.counter_bits != 16 && c.counter_bits != 32 {
                return bad(format!(
                    "channel {}: counter_bits must be 16 or 32, got {}",
                    c.joint, c.counter_bits
                ));
            }
            EncoderSpec::new(c.counts_per_rev, c.gear_ratio)
                .map_err(|e| HwConfigError::Invalid(format!("channel {}: {e}", c.joint)))?;
            if !(c.offset_rad.is_finite()
                && c.metres_per_rad.is_finite()
                && c.metres_per_rad != 0.0)
            {
                return bad(format!(
                    "channel {}: offset_rad must be finite and metres_per_rad finite and non-zero",
                    c.joint
                ));
            }
        }
        for a in &self.actuators {
            a.motor()?;
            if !(a.limit.is_finite() && a.limit > 0.0) {
                return bad(format!("actuator {}: limit must be finite and > 0", a.name));
            }
            if let Some(j) = &a.joint {
                if self.joint_index(j).is_none() {
                    return bad(format!("actuator {}: unknown joint {j:?}", a.name));
                }
            }
        }
        if let Some(s) = &self.serial {
            if s.baud == 0 || s.timeout_ms == 0 || s.handshake_timeout_ms == 0 {
                return bad("serial: baud, timeout_ms and handshake_timeout_ms must be > 0".into());
            }
        }
        if let Some(l) = &self.linux {
            if l.encoder.len() != self.channels.len() || l.pwm.len() != self.actuators.len() {
                return bad(format!(
                    "linux: one [[linux.encoder]] per channel ({}) and one [[linux.pwm]] per actuator ({})",
                    self.channels.len(),
                    self.actuators.len()
                ));
            }
            if l.pwm.iter().any(|p| p.period_ns == 0) {
                return bad("linux.pwm: period_ns must be > 0".into());
            }
            if !(l.velocity_tau_s.is_finite() && l.velocity_tau_s >= 0.0) {
                return bad("linux: velocity_tau_s must be finite and ≥ 0".into());
            }
        }
        Ok(())
    }
}

/// A channel's running count and its conversion to joint units: unwraps the raw
/// counter (16 or 32 bits, the short way round) into a 64-bit count, and keeps
/// positions continuous across a counter re-base (a board reset).
#[derive(Clone, Debug)]
pub struct ChannelState {
    cfg: ChannelConfig,
    scale: f64,
    last_raw: Option<u64>,
    /// Running count since the reference.
    total: i64,
    /// Count that maps to `offset_rad`.
    reference: i64,
    rebase_pending: bool,
}

impl ChannelState {
    /// A channel with no reading yet; fails if the counts per revolution or the gear
    /// ratio are invalid.
    pub fn new(cfg: &ChannelConfig) -> Result<Self, HwConfigError> {
        let enc = EncoderSpec::new(cfg.counts_per_rev, cfg.gear_ratio)
            .map_err(|e| HwConfigError::Invalid(format!("channel {}: {e}", cfg.joint)))?;
        Ok(ChannelState {
            scale: enc.rad_per_count() * cfg.metres_per_rad,
            cfg: cfg.clone(),
            last_raw: None,
            total: 0,
            reference: 0,
            rebase_pending: false,
        })
    }

    /// Joint units (rad or m) per count.
    pub fn units_per_count(&self) -> f64 {
        self.scale
    }

    /// The channel's configuration.
    pub fn config(&self) -> &ChannelConfig {
        &self.cfg
    }

    /// Forget the counter history: the next reading is a fresh start (at `open`).
    pub fn restart(&mut self) {
        self.last_raw = None;
        self.total = 0;
        self.reference = 0;
        self.rebase_pending = false;
    }

    /// The counter was reset under us (board reboot): the next reading continues from
    /// the current running count instead of jumping.
    pub fn rebase(&mut self) {
        self.rebase_pending = true;
    }

    /// Feeds one raw counter reading; returns the running count.
    pub fn update(&mut self, raw: u64) -> i64 {
        let bits = self.cfg.counter_bits;
        let mask = (1u64 << bits) - 1;
        let raw = raw & mask;
        match self.last_raw {
            None => {
                // First reading: two's complement of the counter's width (a counter that
                // started at 0 and went backwards reads negative).
                let half = 1u64 << (bits - 1);
                self.total = if raw >= half {
                    raw as i64 - (1i64 << bits)
                } else {
                    raw as i64
                };
                if self.cfg.zero_at_open {
                    self.reference = self.total;
                }
            }
            Some(prev) if self.rebase_pending => {
                // continue where we were: the new counter origin is this reading
                let _ = prev;
                self.rebase_pending = false;
            }
            Some(prev) => {
                self.total += wrapped_count_delta(prev, raw, bits).unwrap_or(0);
            }
        }
        self.last_raw = Some(raw);
        self.total
    }

    /// Running count since the last `restart`.
    pub fn total(&self) -> i64 {
        self.total
    }

    /// This channel as an [`crate::backend::EncoderReading`].
    pub fn reading(&self) -> crate::backend::EncoderReading {
        crate::backend::EncoderReading {
            joint: self.cfg.joint.clone(),
            running_count: self.total,
            counter_bits: self.cfg.counter_bits,
            counts_per_rev: self.cfg.counts_per_rev,
            gear_ratio: self.cfg.gear_ratio,
        }
    }

    /// [`Self::reading`] into an existing reading, keeping its `joint` buffer.
    pub fn reading_into(&self, r: &mut crate::backend::EncoderReading) {
        r.joint.clone_from(&self.cfg.joint);
        r.running_count = self.total;
        r.counter_bits = self.cfg.counter_bits;
        r.counts_per_rev = self.cfg.counts_per_rev;
        r.gear_ratio = self.cfg.gear_ratio;
    }

    /// Joint position for the current running count, rad (or m).
    pub fn position(&self) -> f64 {
        self.cfg.offset_rad + (self.total - self.reference) as f64 * self.scale
    }

    /// Joint velocity for a count rate, rad/s (or m/s).
    pub fn velocity(&self, counts_per_s: f64) -> f64 {
        counts_per_s * self.scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ch(bits: u32) -> ChannelConfig {
        ChannelConfig {
            joint: "j".into(),
            counts_per_rev: 2000,
            gear_ratio: 26.0,
            counter_bits: bits,
            offset_rad: 0.5,
            metres_per_rad: 1.0,
            zero_at_open: false,
        }
    }

    /// Counts driven through ≥3 wraps of the counter in both directions, in steps just
    /// under half the range: the running count is exact throughout.
    #[test]
    fn running_count_survives_wraps_both_ways() {
        for bits in [16u32, 32] {
            let mut st = ChannelState::new(&ch(bits)).unwrap();
            let modulus = 1i64 << bits;
            let step = modulus / 2 - 7;
            let mut truth: i64 = 3;
            st.update(truth as u64);
            let n = 8; // 8 × (half range) = 4 wraps each way
            for dir in [1i64, -1, -1, 1] {
                for _ in 0..n {
                    truth += dir * step;
                    let raw = truth.rem_euclid(modulus) as u64;
                    assert_eq!(st.update(raw), truth, "bits {bits}");
                }
            }
            assert_eq!(st.total(), 3);
            assert!((st.position() - (0.5 + 3.0 * st.units_per_count())).abs() < 1e-12);
        }
    }

    #[test]
    fn rebase_keeps_position_continuous_and_homing_zeroes() {
        let mut st = ChannelState::new(&ch(16)).unwrap();
        st.update(1000);
        st.update(1500);
        let before = st.position();
        st.rebase();
        st.update(0); // board rebooted, counter restarted at 0
        assert_eq!(st.position(), before);
        st.update(10);
        assert_eq!(st.total(), 1510);

        let mut homed = ch(32);
        homed.zero_at_open = true;
        let mut st = ChannelState::new(&homed).unwrap();
        st.update(123_456);
        assert_eq!(st.position(), 0.5);
        st.update(123_456 + 52_000);
        assert!((st.position() - (0.5 + std::f64::consts::TAU)).abs() < 1e-12);
    }

    #[test]
    fn bad_configs_say_what_is_wrong() {
        let base = r#"
robot = "r"
joints = ["a"]
[[channel]]
joint = "a"
counts_per_rev = 4096
counter_bits = 24
[[actuator]]
name = "m"
kt_nm_per_a = 0.05
resistance_ohm = 1.0
gear_ratio = 10.0
supply_v = 24.0
limit = 5.0
"#;
        let e = HardwareConfig::from_toml_str(base).unwrap_err();
        assert!(
            e.to_string().contains("counter_bits must be 16 or 32"),
            "{e}"
        );
        let ok = base.replace("counter_bits = 24", "counter_bits = 16");
        assert!(HardwareConfig::from_toml_str(&ok).is_ok());
        let e = HardwareConfig::from_toml_str(&ok.replace("joint = \"a\"", "joint = \"b\""))
            .unwrap_err();
        assert!(e.to_string().contains("measures \"b\""), "{e}");
        let e = HardwareConfig::from_toml_str(&ok.replace("supply_v = 24.0", "supply_v = -1"))
            .unwrap_err();
        assert!(e.to_string().contains("supply_v"), "{e}");
        let e = HardwareConfig::from_file(Path::new("/nonexistent/hw.toml")).unwrap_err();
        assert!(matches!(e, HwConfigError::Read { .. }));
        assert!(HardwareConfig::from_toml_str("robot = 3").is_err());
    }
}
