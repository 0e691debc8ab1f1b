//! An emulated motor-controller board: the firmware side of `spine-proto` on top of
//! `sim`'s models (a `SimPlant` for the mechanics and actuators, a `QuadEncoder` with a
//! 16- or 32-bit wrapping counter per channel). `spine board-emulator` runs it on a
//! pseudo-terminal in real time; tests run it on a socket pair. It also injects the
//! faults the host must survive ([`FaultPlan`]): dropped bytes, corrupted frames,
//! garbage, a board reset and silence.
//!
//! Behaviour, as a DSP board would do it:
//! - frames are answered as described in proto/README.md; bad frames set BAD_FRAME,
//!   host sequence gaps set SEQ_GAP (both reported in the next telemetry);
//! - outputs are off until ENABLE, and whenever no valid setpoint arrived for the
//!   LIMITS watchdog (fault WATCHDOG); setpoints are clamped to the LIMITS (CLAMPED);
//! - the plant is frozen at its initial state until the first non-OFF setpoint (as the
//!   simulated driver does), unless `run_before_command`;
//! - a reset restarts the board: new boot id, outputs off, limits and mode forgotten,
//!   encoder counters restart at 0 — the plant (the robot) keeps moving.

use spine_proto::{
    fault, flags, mode, result, Ack, Frame, FrameReader, HelloAck, Msg, Telemetry, MAX_ACTUATORS,
    MAX_CHANNELS, MAX_WIRE, PROTO_VERSION,
};
use spine_sim::encoder::{EncoderParams, QuadEncoder};
use spine_sim::{ActuatorCommand, SimPlant};

use crate::convert::Actuators;
use crate::error::DriverError;
use crate::hardware::HardwareConfig;

/// Firmware version the emulator reports.
pub const FW_VERSION: u16 = 0x0100;

/// Faults to inject into the board's output stream (board → host). Counts are in
/// frames sent; `None`/0 = off.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FaultPlan {
    /// Drop one byte from every Nth frame.
    pub drop_every: Option<u64>,
    /// Flip one bit in every Nth frame (the CRC must catch it).
    pub corrupt_every: Option<u64>,
    /// Insert a burst of garbage bytes (with no delimiter) before every Nth frame.
    pub garbage_every: Option<u64>,
    /// Drop every Nth whole frame (a sequence gap).
    pub lose_every: Option<u64>,
}

/// What the emulator has counted (for its own log line and for tests).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct BoardCounters {
    /// Valid frames received from the host.
    pub frames_rx: u64,
    /// Blocks from the host that were not valid frames (COBS, length, CRC or body), plus
    /// valid frames of a board → host kind.
    pub bad_frames_rx: u64,
    /// Host frames whose sequence number did not follow the previous one's.
    pub host_seq_gaps: u64,
    /// Setpoints applied (clamped ones included).
    pub setpoints: u64,
    /// Setpoints refused (not enabled, mode mismatch, before HELLO, bad count or value).
    pub refused: u64,
    /// Applied setpoints of which at least one value was clamped to the LIMITS.
    pub clamped: u64,
    /// Times the board watchdog switched the outputs off for lack of a valid setpoint.
    pub watchdog_trips: u64,
    /// Board resets ([`EmulatedBoard::reset`]).
    pub resets: u64,
    /// Frames the board produced, before the fault plan and silence removed any.
    pub frames_tx: u64,
    /// Frames sent with one byte dropped ([`FaultPlan::drop_every`]).
    pub injected_drops: u64,
    /// Frames sent with one bit flipped ([`FaultPlan::corrupt_every`]).
    pub injected_corruptions: u64,
    /// Garbage bursts sent ([`FaultPlan::garbage_every`]).
    pub injected_garbage: u64,
    /// Whole frames not sent ([`FaultPlan::lose_every`]).
    pub injected_losses: u64,
    /// Frames not sent because the board was silenced ([`EmulatedBoard::silence_ms`]).
    pub silenced_frames: u64,
    /// Plant steps that failed (reported as fault `AMPLIFIER`); the plant was then
    /// stepped with outputs off.
    pub plant_errors: u64,
}

struct Channel {
    joint: usize,
    /// joint units → encoder input angle (rad)
    angle_per_unit: f64,
    /// counts per joint unit (for the velocity estimate)
    counts_per_unit: f64,
    enc: QuadEncoder,
    modulus: u64,
    /// counter value at the last reset (subtracted: the counter restarts at 0)
    origin: u64,
    bits: u8,
}

/// The emulated board.
pub struct EmulatedBoard {
    plant: Box<dyn SimPlant>,
    channels: Vec<Channel>,
    actuators: Actuators,
    period_us: u32,
    reader: FrameReader,
    out: Vec<u8>,
    tx_seq: u8,
    boot_id: u16,
    time_us: u64,
    booted: bool,
    enabled: bool,
    mode: u8,
    limits: [f32; MAX_ACTUATORS],
    watchdog_us: u64,
    setpoint: Option<[f32; MAX_ACTUATORS]>,
    last_setpoint_us: u64,
    watchdog_latched: bool,
    running: bool,
    run_before_command: bool,
    pending_faults: u16,
    last_host_seq: Option<u8>,
    currents_ma: [i16; MAX_ACTUATORS],
    plan: FaultPlan,
    silent_until_us: u64,
    garbage_state: u32,
    counters: BoardCounters,
}

impl EmulatedBoard {
    /// A board for `plant`, with the channels and actuators of `hw`, started in `q0`,
    /// `qd0` (the plant's joint order), running its loop every `period_us`.
    pub fn new(
        mut plant: Box<dyn SimPlant>,
        hw: &HardwareConfig,
        q0: &[f64],
        qd0: &[f64],
        period_us: u32,
    ) -> Result<Self, DriverError> {
        if plant.joint_names() != hw.joints {
            return Err(DriverError::Config(format!(
                "hardware config joints {:?} differ from the plant's {:?}",
                hw.joints,
                plant.joint_names()
            )));
        }
        if plant.actuator_count() != hw.actuators.len() {
            return Err(DriverError::Config(format!(
                "plant has {} actuators, hardware config {}",
                plant.actuator_count(),
                hw.actuators.len()
            )));
        }
        if !(100..=100_000).contains(&period_us) {
            return Err(DriverError::Config(format!(
                "board period must be 100…100000 µs, got {period_us}"
            )));
        }
        plant.reset(q0, qd0)?;
        let mut channels = Vec::new();
        for (i, c) in hw.channels.iter().enumerate() {
            let (lines, x4) = if c.counts_per_rev % 4 == 0 {
                (c.counts_per_rev / 4, true)
            } else {
                (c.counts_per_rev, false)
            };
            let params = EncoderParams {
                lines_per_rev: lines,
                x4,
                counter_bits: c.counter_bits,
                shaft_ratio: c.gear_ratio.abs(),
                noise_counts: 0.0,
                missed_count_prob: 0.0,
                seed: i as u64,
            };
            let enc = QuadEncoder::new(params)
                .map_err(|e| DriverError::Config(format!("channel {}: {e}", c.joint)))?;
            let angle_per_unit = c.gear_ratio.signum() / c.metres_per_rad;
            channels.push(Channel {
                joint: i,
                angle_per_unit,
                counts_per_unit: enc.counts_per_rad() * angle_per_unit,
                enc,
                modulus: 1u64 << c.counter_bits,
                origin: 0,
                bits: c.counter_bits as u8,
            });
        }
        let actuators = Actuators::new(hw)?;
        let mut b = EmulatedBoard {
            plant,
            channels,
            actuators,
            period_us,
            reader: FrameReader::new(),
            out: Vec::new(),
            tx_seq: 0,
            boot_id: 0x5A00,
            time_us: 0,
            booted: true,
            enabled: false,
            mode: mode::OFF,
            limits: [0.0; MAX_ACTUATORS],
            watchdog_us: 0,
            setpoint: None,
            last_setpoint_us: 0,
            watchdog_latched: false,
            running: false,
            run_before_command: false,
            pending_faults: 0,
            last_host_seq: None,
            currents_ma: [0; MAX_ACTUATORS],
            plan: FaultPlan::default(),
            silent_until_us: 0,
            garbage_state: 0x1234_5678,
            counters: BoardCounters::default(),
        };
        b.power_on_defaults();
        Ok(b)
    }

    /// Let the plant move before the first setpoint (default: frozen until then).
    pub fn set_run_before_command(&mut self, yes: bool) {
        self.run_before_command = yes;
    }

    /// Replace the output fault plan.
    pub fn set_faults(&mut self, plan: FaultPlan) {
        self.plan = plan;
    }

    /// Send nothing for `ms` milliseconds of board time (a hung transmitter). A huge
    /// `ms` (from a control file) silences the board for good rather than overflowing.
    pub fn silence_ms(&mut self, ms: u64) {
        self.silent_until_us = self.time_us.saturating_add(ms.saturating_mul(1000));
    }

    /// What the board has counted since it was made (resets do not clear it).
    pub fn counters(&self) -> &BoardCounters {
        &self.counters
    }

    /// The current boot id: 0x5A00 at power-on, +1 (wrapping) at every
    /// [`EmulatedBoard::reset`].
    pub fn boot_id(&self) -> u16 {
        self.boot_id
    }

    /// Whether the outputs are enabled (the last ENABLE said on, and no reset since).
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// The plant, e.g. to read the true state in tests.
    pub fn plant(&self) -> &dyn SimPlant {
        self.plant.as_ref()
    }

    /// Board clock, µs since start (not since the last reset).
    pub fn time_us(&self) -> u64 {
        self.time_us
    }

    fn power_on_defaults(&mut self) {
        self.booted = true;
        self.enabled = false;
        self.mode = mode::OFF;
        self.limits = [0.0; MAX_ACTUATORS];
        self.watchdog_us = 20_000;
        self.setpoint = None;
        self.watchdog_latched = false;
        self.last_host_seq = None;
        self.reader.reset();
        self.tx_seq = 0;
    }

    /// A board reset (brown-out, firmware watchdog): outputs off, limits and mode
    /// forgotten, a new boot id, encoder counters restart at 0. The plant keeps moving.
    pub fn reset(&mut self) {
        self.counters.resets += 1;
        self.boot_id = self.boot_id.wrapping_add(1);
        self.power_on_defaults();
        for c in &mut self.channels {
            let q = self.plant.sample().position[c.joint];
            if let Ok(raw) = c.enc.read(q * c.angle_per_unit) {
                c.origin = u64::from(raw);
            }
        }
    }

    /// Feeds bytes received from the host.
    pub fn receive(&mut self, bytes: &[u8]) {
        for &b in bytes {
            if let Some(r) = self.reader.push(b) {
                match r {
                    Ok(f) => self.on_frame(f),
                    Err(_) => {
                        self.counters.bad_frames_rx += 1;
                        self.pending_faults |= fault::BAD_FRAME;
                    }
                }
            }
        }
    }

    fn reply(&mut self, m: Msg) {
        let seq = self.tx_seq;
        self.tx_seq = self.tx_seq.wrapping_add(1);
        let mut buf = [0u8; MAX_WIRE];
        let n = spine_proto::encode(&Frame { seq, msg: m }, &mut buf);
        self.emit(&buf[..n]);
    }

    /// Queues one encoded frame, applying the fault plan.
    fn emit(&mut self, frame: &[u8]) {
        self.counters.frames_tx += 1;
        let k = self.counters.frames_tx;
        let hit = |every: Option<u64>| every.is_some_and(|e| k.checked_rem(e) == Some(0));
        if self.time_us < self.silent_until_us {
            self.counters.silenced_frames += 1;
            return;
        }
        if hit(self.plan.lose_every) {
            self.counters.injected_losses += 1;
            return;
        }
        if hit(self.plan.garbage_every) {
            self.counters.injected_garbage += 1;
            for _ in 0..17 {
                // xorshift32: garbage without 0x00, so it merges with the next frame
                let mut x = self.garbage_state;
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                self.garbage_state = x;
                self.out.push((x as u8) | 1);
            }
        }
        let mut f = frame.to_vec();
        let body = f.len().saturating_sub(1); // never touch the delimiter
        if hit(self.plan.corrupt_every) && body > 2 {
            self.counters.injected_corruptions += 1;
            let i = 1 + (k as usize % (body - 1));
            // flip a bit without creating a 0x00 (that would be a drop, not a corruption)
            f[i] ^= if f[i] == 0x01 { 0x02 } else { 0x01 };
        }
        if hit(self.plan.drop_every) && body > 1 {
            self.counters.injected_drops += 1;
            let i = k as usize % body;
            f.remove(i);
        }
        self.out.extend_from_slice(&f);
    }

    fn ack(&mut self, kind: u8, seq: u8, res: u8) {
        self.reply(Msg::Ack(Ack {
            acked_kind: kind,
            acked_seq: seq,
            result: res,
        }));
    }

    fn on_frame(&mut self, f: Frame) {
        self.counters.frames_rx += 1;
        if let Some(prev) = self.last_host_seq {
            if f.seq != prev.wrapping_add(1) {
                self.counters.host_seq_gaps += 1;
                self.pending_faults |= fault::SEQ_GAP;
            }
        }
        self.last_host_seq = Some(f.seq);
        let na = self.actuators.len();
        match f.msg {
            Msg::Hello(h) => {
                if h.proto_version == PROTO_VERSION {
                    self.booted = false;
                }
                let mut counter_bits = [0u8; MAX_CHANNELS];
                for (b, c) in counter_bits.iter_mut().zip(&self.channels) {
                    *b = c.bits;
                }
                self.reply(Msg::HelloAck(HelloAck {
                    proto_version: PROTO_VERSION,
                    fw_version: FW_VERSION,
                    boot_id: self.boot_id,
                    n_channels: self.channels.len() as u8,
                    n_actuators: na as u8,
                    period_us: self.period_us,
                    counter_bits,
                }));
            }
            Msg::Ping { nonce } => self.reply(Msg::Pong {
                nonce,
                board_time_us: self.time_us as u32,
            }),
            Msg::Enable { on } => {
                self.enabled = on;
                self.setpoint = None;
                self.watchdog_latched = false;
                self.last_setpoint_us = self.time_us;
                self.ack(f.msg.kind(), f.seq, result::OK);
            }
            Msg::Mode { mode: m } => {
                if m > mode::MAX {
                    self.ack(f.msg.kind(), f.seq, result::BAD_MODE);
                } else {
                    self.mode = m;
                    self.setpoint = None;
                    self.ack(f.msg.kind(), f.seq, result::OK);
                }
            }
            Msg::Limits(l) => {
                let res = if usize::from(l.n) != na {
                    result::BAD_COUNT
                } else if l.max_abs[..na]
                    .iter()
                    .any(|v| !(v.is_finite() && *v >= 0.0))
                {
                    result::BAD_VALUE
                } else {
                    self.limits = l.max_abs;
                    self.watchdog_us = u64::from(l.watchdog_ms) * 1000;
                    result::OK
                };
                self.ack(f.msg.kind(), f.seq, res);
            }
            Msg::Setpoint(s) => {
                let res = if s.mode == mode::OFF {
                    self.setpoint = None;
                    self.last_setpoint_us = self.time_us;
                    self.watchdog_latched = false;
                    result::OK
                } else if !self.enabled || s.mode != self.mode || self.booted {
                    result::REFUSED
                } else if usize::from(s.n) != na {
                    result::BAD_COUNT
                } else if s.values().iter().any(|v| !v.is_finite()) {
                    result::BAD_VALUE
                } else {
                    let mut v = s.values;
                    let mut clamped = false;
                    for (x, lim) in v.iter_mut().zip(&self.limits).take(na) {
                        let c = x.clamp(-*lim, *lim);
                        clamped |= c != *x;
                        *x = c;
                    }
                    if clamped {
                        self.counters.clamped += 1;
                        self.pending_faults |= fault::CLAMPED;
                    }
                    self.counters.setpoints += 1;
                    self.setpoint = Some(v);
                    self.last_setpoint_us = self.time_us;
                    self.watchdog_latched = false;
                    self.running = true;
                    result::OK
                };
                if res != result::OK {
                    self.counters.refused += 1;
                    self.pending_faults |= fault::REFUSED;
                    self.ack(f.msg.kind(), f.seq, res);
                }
            }
            // board → host kinds arriving here are line garbage
            _ => {
                self.counters.bad_frames_rx += 1;
                self.pending_faults |= fault::BAD_FRAME;
            }
        }
    }

    fn command(&mut self) -> ActuatorCommand {
        let na = self.actuators.len();
        let Some(sp) = self
            .setpoint
            .filter(|_| self.enabled && !self.watchdog_latched)
        else {
            self.currents_ma = [0; MAX_ACTUATORS];
            return ActuatorCommand::Disabled;
        };
        let v: Vec<f64> = sp[..na].iter().map(|x| f64::from(*x)).collect();
        let s = self.plant.sample();
        let mut cur = [0i16; MAX_ACTUATORS];
        let cmd = match self.mode {
            mode::CURRENT => {
                for (c, i) in cur.iter_mut().zip(&v) {
                    *c = (i * 1000.0).clamp(-32_767.0, 32_767.0) as i16;
                }
                ActuatorCommand::Torque(
                    v.iter()
                        .zip(self.actuators.motors())
                        .map(|(i, m)| m.current_to_joint_torque_nm(*i))
                        .collect(),
                )
            }
            mode::DUTY => {
                let tau: Vec<f64> = (0..na)
                    .map(|i| {
                        let m = &self.actuators.motors()[i];
                        let volts = m.duty_to_voltage_v(v[i]);
                        // steady state: i = (V − back-EMF) / R
                        let omega = self.actuators.joint_velocity_rad_s(i, &s.velocity);
                        let back = m.current_to_voltage_v(0.0, omega);
                        let amps = (volts - back) / (m.current_to_voltage_v(1.0, 0.0));
                        cur[i] = (amps * 1000.0).clamp(-32_767.0, 32_767.0) as i16;
                        m.current_to_joint_torque_nm(amps)
                    })
                    .collect();
                ActuatorCommand::Torque(tau)
            }
            mode::VELOCITY => ActuatorCommand::Velocity(v),
            mode::ACCELERATION => ActuatorCommand::Acceleration(v),
            _ => ActuatorCommand::Disabled,
        };
        self.currents_ma = cur;
        cmd
    }

    /// Advances the board by one period: watchdog, plant step, telemetry.
    pub fn step(&mut self) {
        let dt_us = u64::from(self.period_us);
        self.time_us += dt_us;
        if self.enabled
            && self.watchdog_us > 0
            && self.running
            && !self.watchdog_latched
            && self.time_us.saturating_sub(self.last_setpoint_us) > self.watchdog_us
        {
            self.watchdog_latched = true;
            self.counters.watchdog_trips += 1;
        }
        let cmd = self.command();
        if self.running || self.run_before_command {
            let dt_s = dt_us as f64 * 1e-6;
            if let Err(_e) = self.plant.step(&cmd, dt_s) {
                self.counters.plant_errors += 1;
                self.pending_faults |= fault::AMPLIFIER;
                let _ = self.plant.step(&ActuatorCommand::Disabled, dt_s);
            }
        }
        self.telemetry();
    }

    fn telemetry(&mut self) {
        let s = self.plant.sample();
        let mut t = Telemetry {
            board_time_us: self.time_us as u32,
            boot_id: self.boot_id,
            faults: self.pending_faults,
            mode: self.mode,
            flags: if self.enabled { flags::ENABLED } else { 0 },
            last_host_seq: self.last_host_seq.unwrap_or(0),
            n_channels: self.channels.len() as u8,
            n_actuators: self.actuators.len() as u8,
            ..Telemetry::default()
        };
        if self.watchdog_latched {
            t.faults |= fault::WATCHDOG;
        }
        if self.booted {
            t.faults |= fault::BOOTED;
        }
        self.pending_faults = 0;
        for (i, c) in self.channels.iter_mut().enumerate() {
            let q = s.position[c.joint];
            let raw = c.enc.read(q * c.angle_per_unit).map_or(0, u64::from);
            t.counts[i] = ((raw + c.modulus - c.origin % c.modulus) % c.modulus) as u32;
            let rate = (s.velocity[c.joint] * c.counts_per_unit).round();
            t.rates[i] = if rate.is_finite() {
                rate.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
            } else {
                0
            };
        }
        t.current_ma = self.currents_ma;
        self.reply(Msg::Telemetry(t));
    }

    /// Takes the bytes queued for the host.
    pub fn take_output(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.out)
    }
}
