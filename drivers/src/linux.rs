//! The Linux backend: encoders through the counter subsystem
//! (`<counter_root>/counterN/countM/count`), PWM through sysfs
//! (`<pwm_root>/pwmchipN/pwmM/{period,duty_cycle,enable}`), and the H-bridge direction,
//! amplifier enable and brake lines through a [`Gpio`]. All roots come from the config,
//! so tests run against a fake tree in a temp dir. Joint torque → duty uses Kt, R,
//! back-EMF and the supply, and counts → position the channel's scale (both per channel
//! through [`crate::convert`]); velocity is the low-passed difference of the unwrapped
//! counts.
//!
//! Sequences (each step is a file write, in this order):
//! - `open`: amplifier enable 0, brake 1; for each PWM: export if needed, `duty_cycle` 0,
//!   `period`, `enable` 1 (running at 0 % duty); direction lines low; every count file
//!   read once (a missing or unreadable file is an error naming it).
//! - `enable`: duty 0, brake 0, amplifier enable 1.
//! - `disable` (and any write error): duty 0, amplifier enable 0, brake 1.

use std::path::{Path, PathBuf};
use std::time::Instant;

use spine_sim::{ActuatorCommand, JointSample};

use crate::backend::{Backend, Lifecycle};
use crate::convert::{Actuators, EncoderChannels};
use crate::error::DriverError;
use crate::gpio::Gpio;
use crate::hardware::{HardwareConfig, LinuxSection};

fn read_file(p: &Path) -> Result<String, DriverError> {
    std::fs::read_to_string(p).map_err(|e| DriverError::Io(format!("reading {}: {e}", p.display())))
}

fn write_file(p: &Path, v: &str) -> Result<(), DriverError> {
    std::fs::write(p, v)
        .map_err(|e| DriverError::Io(format!("writing {} to {}: {e}", v, p.display())))
}

/// A PWM channel's sysfs directory.
struct Pwm {
    dir: PathBuf,
    chip_dir: PathBuf,
    channel: u32,
    period_ns: u64,
    dir_gpio: u32,
    invert: bool,
    last_duty_ns: Option<u64>,
    last_dir: Option<bool>,
}

/// Counters of the Linux backend.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LinuxCounters {
    /// Successful reads of every channel's count.
    pub reads: u64,
    /// Reads that failed on a count file (missing, unreadable or not a number).
    pub read_errors: u64,
    /// Writes that failed: a PWM or GPIO write error, or a command the backend cannot
    /// apply (not torque, or the wrong number of values); all outputs are then set to 0.
    pub write_errors: u64,
    /// Actuator duties that had to be limited: clamped to ±1, or zeroed for a non-finite
    /// request (counted per actuator per write).
    pub saturated: u64,
}

/// Encoders, PWM and GPIO of a Linux board (BeagleBone, Raspberry Pi, i.MX …).
pub struct LinuxBackend {
    name: String,
    hw: HardwareConfig,
    sec: LinuxSection,
    gpio: Box<dyn Gpio>,
    count_files: Vec<PathBuf>,
    pwms: Vec<Pwm>,
    channels: EncoderChannels,
    actuators: Actuators,
    lifecycle: Lifecycle,
    last: Option<(Instant, Vec<f64>)>,
    velocity: Vec<f64>,
    counters: LinuxCounters,
}

impl LinuxBackend {
    /// A backend for `hw` (which needs a `[linux]` section) driving its lines through
    /// `gpio`. Nothing is touched until `open`.
    pub fn new(hw: HardwareConfig, gpio: Box<dyn Gpio>) -> Result<Self, DriverError> {
        let sec = hw
            .linux
            .clone()
            .ok_or_else(|| DriverError::Config("hardware config has no [linux] section".into()))?;
        let channels = EncoderChannels::new(&hw)?;
        let actuators = Actuators::new(&hw)?;
        let count_files = sec
            .encoder
            .iter()
            .map(|e| {
                sec.counter_root
                    .join(format!("counter{}", e.counter))
                    .join(format!("count{}", e.count))
                    .join("count")
            })
            .collect();
        let pwms = sec
            .pwm
            .iter()
            .map(|p| {
                let chip_dir = sec.pwm_root.join(format!("pwmchip{}", p.chip));
                Pwm {
                    dir: chip_dir.join(format!("pwm{}", p.channel)),
                    chip_dir,
                    channel: p.channel,
                    period_ns: p.period_ns,
                    dir_gpio: p.dir_gpio,
                    invert: p.invert,
                    last_duty_ns: None,
                    last_dir: None,
                }
            })
            .collect();
        let n = hw.joints.len();
        Ok(LinuxBackend {
            name: format!("{}-linux", hw.robot),
            sec,
            gpio,
            count_files,
            pwms,
            channels,
            actuators,
            lifecycle: Lifecycle::Closed,
            last: None,
            velocity: vec![0.0; n],
            counters: LinuxCounters::default(),
            hw,
        })
    }

    /// What the backend has counted since it was made.
    pub fn linux_counters(&self) -> &LinuxCounters {
        &self.counters
    }

    /// Running (unwrapped) counts per channel.
    pub fn running_counts(&self) -> Vec<i64> {
        self.channels.running_counts()
    }

    fn read_count(p: &Path) -> Result<u64, DriverError> {
        let s = read_file(p)?;
        s.trim().parse::<u64>().map_err(|e| {
            DriverError::Io(format!(
                "{}: not a count ({:?}): {e}",
                p.display(),
                s.trim()
            ))
        })
    }

    fn set_duty(&mut self, i: usize, duty: f64) -> Result<(), DriverError> {
        let p = &mut self.pwms[i];
        let d = if duty.is_finite() {
            duty.clamp(-1.0, 1.0)
        } else {
            0.0
        };
        let forward = (d >= 0.0) != p.invert;
        let ns = (d.abs() * p.period_ns as f64).round() as u64;
        // direction changes only at zero duty, so the bridge never reverses under load
        if p.last_dir != Some(forward) {
            if p.last_duty_ns != Some(0) {
                write_file(&p.dir.join("duty_cycle"), "0")?;
                p.last_duty_ns = Some(0);
            }
            self.gpio.set(p.dir_gpio, forward)?;
            p.last_dir = Some(forward);
        }
        if p.last_duty_ns != Some(ns) {
            write_file(&p.dir.join("duty_cycle"), &ns.to_string())?;
            p.last_duty_ns = Some(ns);
        }
        Ok(())
    }

    fn all_off(&mut self) -> Result<(), DriverError> {
        let mut first_err = None;
        for i in 0..self.pwms.len() {
            if let Err(e) = write_file(&self.pwms[i].dir.join("duty_cycle"), "0") {
                first_err.get_or_insert(e);
            } else {
                self.pwms[i].last_duty_ns = Some(0);
            }
        }
        if let Err(e) = self.gpio.set(self.sec.enable_gpio, false) {
            first_err.get_or_insert(e);
        }
        if let Some(b) = self.sec.brake_gpio {
            if let Err(e) = self.gpio.set(b, true) {
                first_err.get_or_insert(e);
            }
        }
        first_err.map_or(Ok(()), Err)
    }
}

impl Backend for LinuxBackend {
    fn name(&self) -> &str {
        &self.name
    }

    fn joint_names(&self) -> Vec<String> {
        self.hw.joints.clone()
    }

    fn actuator_count(&self) -> usize {
        self.actuators.len()
    }

    fn lifecycle(&self) -> Lifecycle {
        self.lifecycle
    }

    fn open(&mut self) -> Result<(), DriverError> {
        self.lifecycle = Lifecycle::Closed;
        self.gpio.claim_output(self.sec.enable_gpio, false)?;
        if let Some(b) = self.sec.brake_gpio {
            self.gpio.claim_output(b, true)?;
        }
        for i in 0..self.pwms.len() {
            let p = &self.pwms[i];
            if !p.dir.exists() {
                write_file(&p.chip_dir.join("export"), &p.channel.to_string())?;
                if !p.dir.exists() {
                    return Err(DriverError::Io(format!(
                        "{} does not exist after exporting PWM {}",
                        p.dir.display(),
                        p.channel
                    )));
                }
            }
            // duty must never exceed the period: zero it before setting the period
            write_file(&p.dir.join("duty_cycle"), "0")?;
            write_file(&p.dir.join("period"), &p.period_ns.to_string())?;
            write_file(&p.dir.join("enable"), "1")?;
            let (line, fwd) = (p.dir_gpio, !p.invert);
            self.gpio.claim_output(line, fwd)?;
            let p = &mut self.pwms[i];
            p.last_duty_ns = Some(0);
            p.last_dir = Some(fwd);
        }
        self.channels.restart();
        for (i, f) in self.count_files.iter().enumerate() {
            let raw = Self::read_count(f)?;
            self.channels.update(i, raw);
        }
        self.last = Some((Instant::now(), self.channels.positions()));
        self.velocity.iter_mut().for_each(|v| *v = 0.0);
        self.lifecycle = Lifecycle::Open;
        Ok(())
    }

    fn enable(&mut self) -> Result<(), DriverError> {
        if self.lifecycle == Lifecycle::Closed {
            return Err(DriverError::NotOpen(self.name.clone()));
        }
        for i in 0..self.pwms.len() {
            self.set_duty(i, 0.0)?;
        }
        if let Some(b) = self.sec.brake_gpio {
            self.gpio.set(b, false)?;
        }
        self.gpio.set(self.sec.enable_gpio, true)?;
        self.lifecycle = Lifecycle::Enabled;
        Ok(())
    }

    fn read_into(&mut self, out: &mut JointSample) -> Result<(), DriverError> {
        if self.lifecycle == Lifecycle::Closed {
            return Err(DriverError::NotOpen(self.name.clone()));
        }
        let now = Instant::now();
        for i in 0..self.count_files.len() {
            let raw = match Self::read_count(&self.count_files[i]) {
                Ok(r) => r,
                Err(e) => {
                    self.counters.read_errors += 1;
                    return Err(e);
                }
            };
            self.channels.update(i, raw);
        }
        self.channels.positions_into(&mut out.position);
        let pos = &out.position;
        self.counters.reads += 1;
        if let Some((t0, p0)) = &self.last {
            let dt = now.saturating_duration_since(*t0).as_secs_f64();
            if dt > 0.0 {
                let a = dt / (dt + self.sec.velocity_tau_s);
                for ((v, p), q) in self.velocity.iter_mut().zip(pos).zip(p0) {
                    *v += a * ((p - q) / dt - *v);
                }
            }
        }
        match &mut self.last {
            Some((t, p)) => {
                *t = now;
                p.clone_from(pos);
            }
            None => self.last = Some((now, pos.clone())),
        }
        let n = pos.len();
        out.names.clone_from(&self.hw.joints);
        out.velocity.clone_from(&self.velocity);
        for v in [&mut out.acceleration, &mut out.effort] {
            v.clear();
            v.resize(n, 0.0);
        }
        Ok(())
    }

    fn write(&mut self, cmd: &ActuatorCommand, dt_s: f64) -> Result<(), DriverError> {
        if self.lifecycle == Lifecycle::Closed {
            return Err(DriverError::NotOpen(self.name.clone()));
        }
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Err(DriverError::InvalidDt(dt_s));
        }
        let na = self.actuators.len();
        let duties: Vec<f64> = match (self.lifecycle, cmd) {
            (Lifecycle::Enabled, ActuatorCommand::Torque(t)) if t.len() == na => {
                let d = self.actuators.torques_to_duty(t, &self.velocity);
                self.counters.saturated += d.iter().filter(|d| d.saturated).count() as u64;
                d.iter().map(|d| d.duty).collect()
            }
            (Lifecycle::Enabled, ActuatorCommand::Disabled) | (Lifecycle::Open, _) => vec![0.0; na],
            (_, other) => {
                let _ = self.all_off();
                self.counters.write_errors += 1;
                return Err(DriverError::Config(format!(
                    "the Linux PWM backend takes torque commands with {na} values, got a {} command",
                    other.kind()
                )));
            }
        };
        for (i, d) in duties.iter().enumerate() {
            if let Err(e) = self.set_duty(i, *d) {
                self.counters.write_errors += 1;
                let _ = self.all_off();
                return Err(e);
            }
        }
        Ok(())
    }

    fn disable(&mut self) -> Result<(), DriverError> {
        if self.lifecycle == Lifecycle::Closed {
            return Ok(());
        }
        self.lifecycle = Lifecycle::Open;
        self.all_off()
    }

    fn safe_command(&self) -> ActuatorCommand {
        ActuatorCommand::Disabled
    }

    fn encoder_readings_into(&self, out: &mut Vec<crate::backend::EncoderReading>) -> bool {
        self.channels.readings_into(out);
        true
    }

    fn counters(&self) -> Vec<(&'static str, i64)> {
        let v = |x: u64| i64::try_from(x).unwrap_or(i64::MAX);
        vec![
            ("linux_reads", v(self.counters.reads)),
            ("linux_read_errors", v(self.counters.read_errors)),
            ("linux_write_errors", v(self.counters.write_errors)),
            ("linux_saturated", v(self.counters.saturated)),
        ]
    }
}
