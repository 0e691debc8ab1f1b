//! The serial backend: a motor-controller board speaking `spine-proto` over a [`Link`].
//!
//! `open` runs the version handshake (HELLO → HELLO_ACK, checked against the hardware
//! config), sends LIMITS and MODE; `enable`/`disable` switch the board's outputs;
//! `write` turns the supervisor's command into one SETPOINT in the board's unit (joint
//! torque → motor current via Kt, gear and efficiency, or → duty with R, back-EMF and
//! the supply); `read` drains the link and converts the newest TELEMETRY (raw counters
//! unwrapped to 64 bits, counts → rad or m). Every protocol fault is counted
//! ([`SerialCounters`], published in the driver's `status_t`): bad CRC, bad stuffing,
//! overlong and malformed frames, lost frames (sequence gaps), telemetry timeouts, board
//! resets (new boot id → re-handshake, counts re-based so positions do not jump), and
//! the board's own fault bits. None of them panics; a timeout is an error so that the
//! driver applies its safe command, and telemetry resuming is recovery.

use std::time::{Duration, Instant};

use spine_proto::{
    fault, mode, result, Frame, FrameError, FrameReader, Hello, Limits, Msg, Setpoint, Telemetry,
    MAX_ACTUATORS, MAX_WIRE, PROTO_VERSION,
};
use spine_sim::{ActuatorCommand, JointSample};

use crate::backend::{Backend, Lifecycle};
use crate::convert::{Actuators, EncoderChannels};
use crate::error::DriverError;
use crate::hardware::{BoardMode, HardwareConfig, SerialSection};
use crate::link::Link;

/// Everything the serial backend counts. All monotonic over the backend's life.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct SerialCounters {
    /// Valid frames received.
    pub frames_rx: u64,
    /// Frames sent.
    pub frames_tx: u64,
    /// Telemetry frames received.
    pub telemetry: u64,
    /// Frames whose CRC did not match.
    pub crc_errors: u64,
    /// Blocks with broken COBS stuffing or shorter than a frame.
    pub framing_errors: u64,
    /// Blocks longer than a frame (garbage without a delimiter).
    pub overlong: u64,
    /// Frames with a good CRC but a body that does not fit its kind.
    pub body_errors: u64,
    /// Board frames lost, from gaps in the board's sequence numbers.
    pub seq_gaps: u64,
    /// Episodes of no telemetry for longer than `timeout_ms`.
    pub timeouts: u64,
    /// Board resets seen (new boot id), each followed by a re-handshake.
    pub board_resets: u64,
    /// Re-handshakes or handshakes that failed.
    pub handshake_failures: u64,
    /// Telemetry frames with the board's WATCHDOG bit set (rising edges).
    pub board_watchdog: u64,
    /// Board reports of bad frames received (host → board corruption).
    pub board_bad_frames: u64,
    /// Board reports of gaps in the host's sequence numbers (host → board losses).
    pub board_seq_gaps: u64,
    /// Setpoints or commands the board refused (REFUSED bit or an error ACK).
    pub board_refused: u64,
    /// Telemetry frames with the AMPLIFIER fault bit (rising edges).
    pub board_amplifier: u64,
    /// Send errors on the link.
    pub tx_errors: u64,
}

impl SerialCounters {
    /// (name, value) pairs for `status_t`, names prefixed `serial_`.
    pub fn named(&self) -> Vec<(&'static str, i64)> {
        let v = |x: u64| i64::try_from(x).unwrap_or(i64::MAX);
        vec![
            ("serial_frames_rx", v(self.frames_rx)),
            ("serial_frames_tx", v(self.frames_tx)),
            ("serial_telemetry", v(self.telemetry)),
            ("serial_crc_errors", v(self.crc_errors)),
            ("serial_framing_errors", v(self.framing_errors)),
            ("serial_overlong", v(self.overlong)),
            ("serial_body_errors", v(self.body_errors)),
            ("serial_seq_gaps", v(self.seq_gaps)),
            ("serial_timeouts", v(self.timeouts)),
            ("serial_board_resets", v(self.board_resets)),
            ("serial_handshake_failures", v(self.handshake_failures)),
            ("serial_board_watchdog", v(self.board_watchdog)),
            ("serial_board_bad_frames", v(self.board_bad_frames)),
            ("serial_board_seq_gaps", v(self.board_seq_gaps)),
            ("serial_board_refused", v(self.board_refused)),
            ("serial_board_amplifier", v(self.board_amplifier)),
            ("serial_tx_errors", v(self.tx_errors)),
        ]
    }
}

/// What the board answered in its HELLO_ACK.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BoardInfo {
    /// The board's protocol version (equal to [`spine_proto::PROTO_VERSION`], or the
    /// handshake would have failed).
    pub proto_version: u16,
    /// The board's firmware version.
    pub fw_version: u16,
    /// The board's boot id at the handshake (a new one in telemetry means it reset).
    pub boot_id: u16,
    /// The board's control and telemetry period, µs.
    pub period_us: u32,
}

/// A motor-controller board on a serial link.
pub struct SerialBackend {
    name: String,
    hw: HardwareConfig,
    sec: SerialSection,
    link: Box<dyn Link>,
    reader: FrameReader,
    tx_seq: u8,
    lifecycle: Lifecycle,
    channels: EncoderChannels,
    actuators: Actuators,
    info: Option<BoardInfo>,
    hello_ack: Option<spine_proto::HelloAck>,
    acks: Vec<spine_proto::Ack>,
    pong: Option<(u32, Instant)>,
    last_telemetry: Option<(Instant, Telemetry)>,
    rates: Vec<f64>,
    currents_a: Vec<f64>,
    last_board_seq: Option<u8>,
    last_faults: u16,
    reset_seen: bool,
    in_timeout: bool,
    last_velocity: Vec<f64>,
    counters: SerialCounters,
}

impl SerialBackend {
    /// A backend over `link` for the robot described by `hw` (which needs a `[serial]`
    /// section). Nothing is sent until `open`.
    pub fn new(hw: HardwareConfig, link: Box<dyn Link>) -> Result<Self, DriverError> {
        let sec = hw
            .serial
            .clone()
            .ok_or_else(|| DriverError::Config("hardware config has no [serial] section".into()))?;
        let channels = EncoderChannels::new(&hw)?;
        let actuators = Actuators::new(&hw)?;
        let n = hw.joints.len();
        let na = hw.actuators.len();
        Ok(SerialBackend {
            name: format!("{}-serial", hw.robot),
            sec,
            link,
            reader: FrameReader::new(),
            tx_seq: 0,
            lifecycle: Lifecycle::Closed,
            channels,
            actuators,
            info: None,
            hello_ack: None,
            acks: Vec::new(),
            pong: None,
            last_telemetry: None,
            rates: vec![0.0; n],
            currents_a: vec![0.0; na],
            last_board_seq: None,
            last_faults: 0,
            reset_seen: false,
            in_timeout: false,
            last_velocity: vec![0.0; n],
            counters: SerialCounters::default(),
            hw,
        })
    }

    /// The protocol counters.
    pub fn serial_counters(&self) -> &SerialCounters {
        &self.counters
    }

    /// The board's identity from the last handshake.
    pub fn board_info(&self) -> Option<BoardInfo> {
        self.info
    }

    /// The newest telemetry and when it arrived.
    pub fn last_telemetry(&self) -> Option<&Telemetry> {
        self.last_telemetry.as_ref().map(|(_, t)| t)
    }

    /// Running (unwrapped) counts per channel.
    pub fn running_counts(&self) -> Vec<i64> {
        self.channels.running_counts()
    }

    fn send(&mut self, m: Msg) -> Result<u8, DriverError> {
        let seq = self.tx_seq;
        self.tx_seq = self.tx_seq.wrapping_add(1);
        let mut buf = [0u8; MAX_WIRE];
        let n = spine_proto::encode(&Frame { seq, msg: m }, &mut buf);
        match self.link.send(&buf[..n]) {
            Ok(()) => {
                self.counters.frames_tx += 1;
                Ok(seq)
            }
            Err(e) => {
                self.counters.tx_errors += 1;
                Err(DriverError::Io(format!("serial send: {e}")))
            }
        }
    }

    /// Reads what has arrived (waiting at most `timeout` for the first byte) and handles
    /// every complete frame.
    fn poll(&mut self, timeout: Duration) -> Result<(), DriverError> {
        let mut buf = [0u8; 4096];
        let mut wait = timeout;
        loop {
            let n = self
                .link
                .recv(&mut buf, wait)
                .map_err(|e| DriverError::Io(format!("serial receive: {e}")))?;
            if n == 0 {
                return Ok(());
            }
            for &b in &buf[..n] {
                if let Some(r) = self.reader.push(b) {
                    self.handle(r);
                }
            }
            if n < buf.len() {
                return Ok(());
            }
            wait = Duration::ZERO;
        }
    }

    fn handle(&mut self, r: Result<Frame, FrameError>) {
        let f = match r {
            Ok(f) => f,
            Err(FrameError::Crc { .. }) => {
                self.counters.crc_errors += 1;
                return;
            }
            Err(FrameError::Cobs(_)) | Err(FrameError::TooShort(_)) => {
                self.counters.framing_errors += 1;
                return;
            }
            Err(FrameError::TooLong) => {
                self.counters.overlong += 1;
                return;
            }
            Err(FrameError::Body(_)) => {
                self.counters.body_errors += 1;
                return;
            }
        };
        self.counters.frames_rx += 1;
        // a board that rebooted restarts its numbering: no gap to count across that
        let renumbered = match (&f.msg, self.info) {
            (Msg::Telemetry(t), Some(i)) => t.boot_id != i.boot_id,
            (_, None) => true,
            _ => false,
        };
        if renumbered {
            self.last_board_seq = None;
        }
        if let Some(prev) = self.last_board_seq {
            let gap = f.seq.wrapping_sub(prev).wrapping_sub(1);
            // a huge "gap" is a restart of the board's numbering (reset), not 255 losses
            if gap != 0 && gap < 128 {
                self.counters.seq_gaps += u64::from(gap);
            }
        }
        self.last_board_seq = Some(f.seq);
        match f.msg {
            Msg::Telemetry(t) => self.on_telemetry(t),
            Msg::HelloAck(h) => self.hello_ack = Some(h),
            Msg::Ack(a) => {
                if a.result != result::OK {
                    self.counters.board_refused += 1;
                }
                if self.acks.len() >= 32 {
                    self.acks.remove(0);
                }
                self.acks.push(a);
            }
            Msg::Pong { nonce, .. } => self.pong = Some((nonce, Instant::now())),
            // host → board messages coming back: garbage on the line, ignore
            _ => self.counters.body_errors += 1,
        }
    }

    fn on_telemetry(&mut self, t: Telemetry) {
        let n = self.channels.len();
        if usize::from(t.n_channels) != n || usize::from(t.n_actuators) != self.actuators.len() {
            self.counters.body_errors += 1;
            return;
        }
        self.counters.telemetry += 1;
        if let Some(info) = self.info {
            if t.boot_id != info.boot_id {
                if !self.reset_seen {
                    self.counters.board_resets += 1;
                    self.channels.rebase();
                }
                self.reset_seen = true;
            }
        }
        let rising = t.faults & !self.last_faults;
        if rising & fault::WATCHDOG != 0 {
            self.counters.board_watchdog += 1;
        }
        if rising & fault::AMPLIFIER != 0 {
            self.counters.board_amplifier += 1;
        }
        // these bits report events since the previous telemetry: count each report
        if t.faults & fault::BAD_FRAME != 0 {
            self.counters.board_bad_frames += 1;
        }
        if t.faults & fault::SEQ_GAP != 0 {
            self.counters.board_seq_gaps += 1;
        }
        if t.faults & fault::REFUSED != 0 {
            self.counters.board_refused += 1;
        }
        self.last_faults = t.faults;
        for i in 0..n {
            self.channels.update(i, u64::from(t.counts[i]));
            self.rates[i] = f64::from(t.rates[i]);
        }
        for (i, c) in self.currents_a.iter_mut().enumerate() {
            *c = f64::from(t.current_ma[i]) * 1e-3;
        }
        self.last_telemetry = Some((Instant::now(), t));
    }

    fn wait_until<F: Fn(&Self) -> bool>(
        &mut self,
        timeout: Duration,
        done: F,
    ) -> Result<bool, DriverError> {
        let until = Instant::now() + timeout;
        loop {
            if done(self) {
                return Ok(true);
            }
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Ok(false);
            }
            self.poll(left.min(Duration::from_millis(5)))?;
        }
    }

    fn acked(&self, k: u8, seq: u8) -> Option<u8> {
        self.acks
            .iter()
            .rev()
            .find(|a| a.acked_kind == k && a.acked_seq == seq)
            .map(|a| a.result)
    }

    /// Sends `m` and waits for its ACK (3 tries).
    fn command(&mut self, m: Msg) -> Result<(), DriverError> {
        let k = m.kind();
        let wait = Duration::from_millis(self.sec.handshake_timeout_ms);
        for _ in 0..3 {
            let seq = self.send(m)?;
            if self.wait_until(wait, |s| s.acked(k, seq).is_some())? {
                return match self.acked(k, seq) {
                    Some(result::OK) => Ok(()),
                    Some(r) => Err(DriverError::Io(format!(
                        "board refused command 0x{k:02x} (result {r})"
                    ))),
                    None => Err(DriverError::Io("lost ACK".into())),
                };
            }
        }
        Err(DriverError::Io(format!(
            "board did not acknowledge command 0x{k:02x} within 3 × {} ms",
            self.sec.handshake_timeout_ms
        )))
    }

    /// HELLO → HELLO_ACK (checked), then LIMITS and MODE.
    fn handshake(&mut self) -> Result<(), DriverError> {
        self.hello_ack = None;
        self.info = None;
        let wait = Duration::from_millis(self.sec.handshake_timeout_ms);
        let mut got = None;
        for _ in 0..3 {
            self.send(Msg::Hello(Hello {
                proto_version: PROTO_VERSION,
            }))?;
            if self.wait_until(wait, |s| s.hello_ack.is_some())? {
                got = self.hello_ack;
                break;
            }
        }
        let h = got.ok_or_else(|| {
            DriverError::Io(format!(
                "no HELLO_ACK from the board within 3 × {} ms (wrong port or baud, or the board is off)",
                self.sec.handshake_timeout_ms
            ))
        })?;
        if h.proto_version != PROTO_VERSION {
            return Err(DriverError::Config(format!(
                "board speaks protocol version {}, this host {PROTO_VERSION}",
                h.proto_version
            )));
        }
        if usize::from(h.n_channels) != self.channels.len()
            || usize::from(h.n_actuators) != self.actuators.len()
        {
            return Err(DriverError::Config(format!(
                "board has {} channels and {} actuators, the config {} and {}",
                h.n_channels,
                h.n_actuators,
                self.channels.len(),
                self.actuators.len()
            )));
        }
        for (i, c) in self.channels.iter().enumerate() {
            if u32::from(h.counter_bits[i]) != c.config().counter_bits {
                return Err(DriverError::Config(format!(
                    "channel {} ({}): board counter is {} bits, the config says {}",
                    i,
                    c.config().joint,
                    h.counter_bits[i],
                    c.config().counter_bits
                )));
            }
        }
        self.info = Some(BoardInfo {
            proto_version: h.proto_version,
            fw_version: h.fw_version,
            boot_id: h.boot_id,
            period_us: h.period_us,
        });
        let mut max_abs = [0f32; MAX_ACTUATORS];
        for (m, a) in max_abs.iter_mut().zip(&self.hw.actuators) {
            *m = a.limit as f32;
        }
        let board_mode = self.sec.board_mode.code();
        self.command(Msg::Limits(Limits {
            mode: board_mode,
            watchdog_ms: self.sec.board_watchdog_ms,
            n: self.actuators.len() as u8,
            max_abs,
        }))?;
        self.command(Msg::Mode { mode: board_mode })?;
        Ok(())
    }

    /// Round trip of a PING, for diagnostics.
    pub fn ping(&mut self) -> Result<Duration, DriverError> {
        let nonce = (self.counters.frames_tx as u32).wrapping_mul(2_654_435_761);
        let t0 = Instant::now();
        self.send(Msg::Ping { nonce })?;
        let wait = Duration::from_millis(self.sec.handshake_timeout_ms);
        if self.wait_until(wait, |s| s.pong.is_some_and(|(n, _)| n == nonce))? {
            Ok(t0.elapsed())
        } else {
            Err(DriverError::Io("no PONG".into()))
        }
    }

    fn recover_from_reset(&mut self) -> Result<(), DriverError> {
        let was_enabled = self.lifecycle == Lifecycle::Enabled;
        self.reset_seen = false;
        if let Err(e) = self.handshake() {
            self.counters.handshake_failures += 1;
            self.reset_seen = true;
            return Err(e);
        }
        if was_enabled {
            self.command(Msg::Enable { on: true })?;
        }
        Ok(())
    }

    fn setpoint_for(&self, cmd: &ActuatorCommand) -> Result<Setpoint, DriverError> {
        let na = self.actuators.len();
        let mut sp = Setpoint {
            mode: mode::OFF,
            n: 0,
            values: [0.0; MAX_ACTUATORS],
        };
        if self.lifecycle != Lifecycle::Enabled {
            return Ok(sp);
        }
        let bm = self.sec.board_mode;
        let (vals, want): (Vec<f64>, BoardMode) = match cmd {
            ActuatorCommand::Disabled => return Ok(sp),
            ActuatorCommand::Torque(t) => {
                if t.len() != na {
                    return Err(DriverError::Config(format!(
                        "torque command has {} values, {na} actuators",
                        t.len()
                    )));
                }
                match bm {
                    BoardMode::Current => (self.actuators.torques_to_current_a(t), bm),
                    BoardMode::Duty => (
                        self.actuators
                            .torques_to_duty(t, &self.last_velocity)
                            .iter()
                            .map(|d| d.duty)
                            .collect(),
                        bm,
                    ),
                    _ => {
                        return Err(DriverError::Config(format!(
                            "torque commands need board_mode current or duty, the board runs {}",
                            bm.name()
                        )))
                    }
                }
            }
            ActuatorCommand::Acceleration(a) => (a.clone(), BoardMode::Acceleration),
            ActuatorCommand::Velocity(v) => (v.clone(), BoardMode::Velocity),
            ActuatorCommand::AccelLoop { .. } => {
                return Err(DriverError::Config(
                    "the serial board has no accel-loop mode".into(),
                ))
            }
        };
        if want != bm {
            return Err(DriverError::Config(format!(
                "a {} command, but the board runs in {} mode",
                want.name(),
                bm.name()
            )));
        }
        if vals.len() != na || vals.iter().any(|v| !v.is_finite()) {
            return Err(DriverError::Config(format!(
                "command needs {na} finite values, got {}: {}",
                vals.len(),
                vals.iter()
                    .map(f64::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        sp.mode = bm.code();
        sp.n = na as u8;
        for (d, v) in sp.values.iter_mut().zip(&vals) {
            *d = *v as f32;
        }
        Ok(sp)
    }
}

impl Backend for SerialBackend {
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
        self.reader.reset();
        self.last_telemetry = None;
        self.last_board_seq = None;
        self.info = None;
        self.reset_seen = false;
        self.channels.restart();
        // drop whatever was buffered before we came
        self.poll(Duration::ZERO)?;
        self.last_telemetry = None;
        self.channels.restart();
        if let Err(e) = self.handshake() {
            self.counters.handshake_failures += 1;
            return Err(e);
        }
        // outputs stay off; wait for one telemetry frame of this session
        let wait = Duration::from_millis(self.sec.timeout_ms.max(self.sec.handshake_timeout_ms));
        if !self.wait_until(wait, |s| s.last_telemetry.is_some())? {
            return Err(DriverError::Io(format!(
                "the board answered the handshake but sent no telemetry within {} ms",
                wait.as_millis()
            )));
        }
        self.lifecycle = Lifecycle::Open;
        Ok(())
    }

    fn enable(&mut self) -> Result<(), DriverError> {
        if self.lifecycle == Lifecycle::Closed {
            return Err(DriverError::NotOpen(self.name.clone()));
        }
        self.command(Msg::Enable { on: true })?;
        self.lifecycle = Lifecycle::Enabled;
        Ok(())
    }

    fn read_into(&mut self, out: &mut JointSample) -> Result<(), DriverError> {
        if self.lifecycle == Lifecycle::Closed {
            return Err(DriverError::NotOpen(self.name.clone()));
        }
        self.poll(Duration::ZERO)?;
        if self.reset_seen {
            self.recover_from_reset()?;
        }
        let timeout = Duration::from_millis(self.sec.timeout_ms);
        let age = self
            .last_telemetry
            .as_ref()
            .map(|(at, _)| at.elapsed())
            .unwrap_or(Duration::MAX);
        if age > timeout {
            if !self.in_timeout {
                self.counters.timeouts += 1;
                self.in_timeout = true;
            }
            return Err(DriverError::Io(format!(
                "no telemetry from the board for more than {} ms",
                self.sec.timeout_ms
            )));
        }
        self.in_timeout = false;
        let n = self.channels.len();
        out.names.clone_from(&self.hw.joints);
        self.channels.positions_into(&mut out.position);
        self.channels
            .velocities_into(&self.rates, &mut out.velocity);
        self.actuators
            .joint_efforts_nm_into(&self.currents_a, n, &mut out.effort);
        out.acceleration.clear();
        out.acceleration.resize(n, 0.0);
        self.last_velocity.clone_from(&out.velocity);
        Ok(())
    }

    fn write(&mut self, cmd: &ActuatorCommand, dt_s: f64) -> Result<(), DriverError> {
        if self.lifecycle == Lifecycle::Closed {
            return Err(DriverError::NotOpen(self.name.clone()));
        }
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Err(DriverError::InvalidDt(dt_s));
        }
        let sp = match self.setpoint_for(cmd) {
            Ok(sp) => sp,
            Err(e) => {
                // never leave the last setpoint standing: outputs off, then report
                let _ = self.send(Msg::Setpoint(Setpoint {
                    mode: mode::OFF,
                    n: 0,
                    values: [0.0; MAX_ACTUATORS],
                }));
                return Err(e);
            }
        };
        self.send(Msg::Setpoint(sp))?;
        Ok(())
    }

    fn disable(&mut self) -> Result<(), DriverError> {
        if self.lifecycle == Lifecycle::Enabled {
            self.lifecycle = Lifecycle::Open;
            self.command(Msg::Enable { on: false })?;
        }
        Ok(())
    }

    fn safe_command(&self) -> ActuatorCommand {
        ActuatorCommand::Disabled
    }

    fn encoder_readings_into(&self, out: &mut Vec<crate::backend::EncoderReading>) -> bool {
        self.channels.readings_into(out);
        true
    }

    fn counters(&self) -> Vec<(&'static str, i64)> {
        self.counters.named()
    }
}
