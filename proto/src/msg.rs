//! The messages of protocol version [`crate::PROTO_VERSION`] and their little-endian body
//! layouts (see proto/README.md for the tables). Everything is `Copy` with fixed-size
//! arrays: no allocation.

/// Most encoder channels a telemetry frame carries.
pub const MAX_CHANNELS: usize = 8;
/// Most actuators a setpoint, limits or telemetry frame carries.
pub const MAX_ACTUATORS: usize = 8;

/// Message type codes (first payload byte). Host → board are 0x01..0x7F, board → host
/// 0x80..0xFF.
pub mod kind {
    /// Host → board: open a session ([`Hello`](super::Hello)); answered by `HELLO_ACK`.
    pub const HELLO: u8 = 0x01;
    /// Host → board: a liveness probe carrying a nonce; answered by `PONG`.
    pub const PING: u8 = 0x02;
    /// Host → board: switch the outputs on or off; answered by `ACK`.
    pub const ENABLE: u8 = 0x03;
    /// Host → board: select the control mode; answered by `ACK`.
    pub const MODE: u8 = 0x04;
    /// Host → board: one value per actuator ([`Setpoint`](super::Setpoint)); answered
    /// only when refused, by an `ACK` with an error.
    pub const SETPOINT: u8 = 0x05;
    /// Host → board: setpoint bounds and the board watchdog ([`Limits`](super::Limits));
    /// answered by `ACK`.
    pub const LIMITS: u8 = 0x06;
    /// Board → host: the answer to `HELLO` ([`HelloAck`](super::HelloAck)).
    pub const HELLO_ACK: u8 = 0x81;
    /// Board → host: the answer to `PING`, echoing its nonce with the board time.
    pub const PONG: u8 = 0x82;
    /// Board → host: the result of a command ([`Ack`](super::Ack)).
    pub const ACK: u8 = 0x84;
    /// Board → host: one sample, every board period ([`Telemetry`](super::Telemetry)).
    pub const TELEMETRY: u8 = 0x90;
}

/// Board control modes (`MODE`, `SETPOINT`, `TELEMETRY`). The unit of a setpoint value
/// depends on the mode.
pub mod mode {
    /// Outputs off (zero current); setpoints are ignored.
    pub const OFF: u8 = 0;
    /// Motor current, A (the board's current loop).
    pub const CURRENT: u8 = 1;
    /// PWM duty, −1…1.
    pub const DUTY: u8 = 2;
    /// Joint velocity, rad/s (m/s for a wheel's ground speed).
    pub const VELOCITY: u8 = 3;
    /// Joint acceleration, rad/s² (m/s² for a wheel), the board's acceleration loop.
    pub const ACCELERATION: u8 = 4;
    /// The largest valid mode code.
    pub const MAX: u8 = 4;
}

/// `ACK.result` codes.
pub mod result {
    /// The command was applied.
    pub const OK: u8 = 0;
    /// Unknown or unsupported mode.
    pub const BAD_MODE: u8 = 1;
    /// Wrong number of values for this board.
    pub const BAD_COUNT: u8 = 2;
    /// A value is not finite or out of range.
    pub const BAD_VALUE: u8 = 3;
    /// Setpoint before ENABLE, or its mode differs from the active one.
    pub const REFUSED: u8 = 4;
    /// Protocol major version not supported (in HELLO_ACK's flow).
    pub const VERSION: u8 = 5;
}

/// Board fault bits (`TELEMETRY.faults`).
pub mod fault {
    /// No valid setpoint for longer than the board watchdog: outputs are off.
    pub const WATCHDOG: u16 = 0x0001;
    /// A setpoint was refused (not enabled, mode mismatch, bad count/value).
    pub const REFUSED: u16 = 0x0002;
    /// A setpoint was clamped to the limits.
    pub const CLAMPED: u16 = 0x0004;
    /// A frame with a bad CRC or bad COBS reached the board since the last telemetry.
    pub const BAD_FRAME: u16 = 0x0008;
    /// The host sequence number skipped (frames lost) since the last telemetry.
    pub const SEQ_GAP: u16 = 0x0010;
    /// The plant/amplifier reported an error (unsupported mode, over-current, …).
    pub const AMPLIFIER: u16 = 0x0020;
    /// The board booted and has not seen a HELLO since.
    pub const BOOTED: u16 = 0x0040;
}

/// `TELEMETRY.flags` bits.
pub mod flags {
    /// Outputs enabled.
    pub const ENABLED: u8 = 0x01;
}

/// HELLO: the host opens a session and states its protocol version.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hello {
    /// The host's protocol version ([`crate::PROTO_VERSION`]).
    pub proto_version: u16,
}

/// HELLO_ACK: the board's protocol and firmware versions, boot id and shape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HelloAck {
    /// The board's protocol version; the host refuses to go on unless it is its own.
    pub proto_version: u16,
    /// The board's firmware version.
    pub fw_version: u16,
    /// Changes at every boot (a reset is visible as a new boot id).
    pub boot_id: u16,
    /// Encoder channels the board counts (at most [`MAX_CHANNELS`]).
    pub n_channels: u8,
    /// Actuators the board drives (at most [`MAX_ACTUATORS`]).
    pub n_actuators: u8,
    /// Control period of the board, µs.
    pub period_us: u32,
    /// Width of each channel's hardware counter, bits (16 or 32); the first
    /// `n_channels` entries are meaningful.
    pub counter_bits: [u8; MAX_CHANNELS],
}

/// SETPOINT: one value per actuator in the unit of `mode`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setpoint {
    /// The [`mode`] the values are meant for; unless it is OFF, the board refuses them
    /// when it is not the active mode.
    pub mode: u8,
    /// Number of values carried (at most [`MAX_ACTUATORS`]).
    pub n: u8,
    /// One value per actuator, in the unit of `mode`; the first `n` are meaningful
    /// (see [`Setpoint::values`]).
    pub values: [f32; MAX_ACTUATORS],
}

impl Setpoint {
    /// The values actually carried.
    pub fn values(&self) -> &[f32] {
        &self.values[..usize::from(self.n).min(MAX_ACTUATORS)]
    }
}

/// LIMITS: per-actuator |setpoint| bounds in the unit of `mode`, and the board watchdog.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// The [`mode`] whose unit `max_abs` is in.
    pub mode: u8,
    /// Board watchdog: outputs off after this long without a valid setpoint, ms (0 = off).
    pub watchdog_ms: u16,
    /// Number of bounds carried (at most [`MAX_ACTUATORS`]).
    pub n: u8,
    /// Largest |setpoint| per actuator; the first `n` are meaningful.
    pub max_abs: [f32; MAX_ACTUATORS],
}

/// ACK: the result of a HELLO-less command (ENABLE, MODE, SETPOINT refused, LIMITS).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ack {
    /// The [`kind`] of the host frame answered.
    pub acked_kind: u8,
    /// The `seq` of the host frame answered.
    pub acked_seq: u8,
    /// A [`result`] code.
    pub result: u8,
}

/// TELEMETRY: one sample of the board, sent every board period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Telemetry {
    /// Board clock, µs since its boot (wraps at 2^32).
    pub board_time_us: u32,
    /// Changes at every boot, as in [`HelloAck::boot_id`].
    pub boot_id: u16,
    /// [`fault`] bits.
    pub faults: u16,
    /// The active [`mode`].
    pub mode: u8,
    /// [`flags`] bits.
    pub flags: u8,
    /// Sequence number of the last host frame the board accepted.
    pub last_host_seq: u8,
    /// Channels carried in `counts` and `rates` (at most [`MAX_CHANNELS`]).
    pub n_channels: u8,
    /// Raw hardware counters (the low `counter_bits` bits are meaningful).
    pub counts: [u32; MAX_CHANNELS],
    /// The board's velocity estimate per channel, counts/s.
    pub rates: [i32; MAX_CHANNELS],
    /// Actuators carried in `current_ma` (at most [`MAX_ACTUATORS`]).
    pub n_actuators: u8,
    /// Measured motor currents, mA.
    pub current_ma: [i16; MAX_ACTUATORS],
}

impl Default for Telemetry {
    fn default() -> Self {
        Telemetry {
            board_time_us: 0,
            boot_id: 0,
            faults: 0,
            mode: mode::OFF,
            flags: 0,
            last_host_seq: 0,
            n_channels: 0,
            counts: [0; MAX_CHANNELS],
            rates: [0; MAX_CHANNELS],
            n_actuators: 0,
            current_ma: [0; MAX_ACTUATORS],
        }
    }
}

/// Every message of the protocol.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Msg {
    /// [`kind::HELLO`].
    Hello(Hello),
    /// [`kind::PING`].
    Ping {
        /// Any value; the board echoes it in its `PONG`.
        nonce: u32,
    },
    /// [`kind::ENABLE`].
    Enable {
        /// Whether the outputs are to be on.
        on: bool,
    },
    /// [`kind::MODE`].
    Mode {
        /// The [`mode`] to make active.
        mode: u8,
    },
    /// [`kind::SETPOINT`].
    Setpoint(Setpoint),
    /// [`kind::LIMITS`].
    Limits(Limits),
    /// [`kind::HELLO_ACK`].
    HelloAck(HelloAck),
    /// [`kind::PONG`].
    Pong {
        /// The nonce of the `PING` answered.
        nonce: u32,
        /// Board clock when it answered, µs since its boot (wraps at 2^32).
        board_time_us: u32,
    },
    /// [`kind::ACK`].
    Ack(Ack),
    /// [`kind::TELEMETRY`].
    Telemetry(Telemetry),
}

impl Msg {
    /// The type code of this message.
    pub fn kind(&self) -> u8 {
        match self {
            Msg::Hello(_) => kind::HELLO,
            Msg::Ping { .. } => kind::PING,
            Msg::Enable { .. } => kind::ENABLE,
            Msg::Mode { .. } => kind::MODE,
            Msg::Setpoint(_) => kind::SETPOINT,
            Msg::Limits(_) => kind::LIMITS,
            Msg::HelloAck(_) => kind::HELLO_ACK,
            Msg::Pong { .. } => kind::PONG,
            Msg::Ack(_) => kind::ACK,
            Msg::Telemetry(_) => kind::TELEMETRY,
        }
    }
}

/// Why a body could not be parsed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyError {
    /// The type code (the payload) is not one of [`kind`].
    UnknownKind(u8),
    /// The body is shorter or longer than its layout.
    Length {
        /// The message type code.
        kind: u8,
        /// The body's length, bytes.
        got: usize,
    },
    /// A count field exceeds the fixed maximum.
    Count {
        /// The message type code.
        kind: u8,
        /// The count the body claims.
        n: u8,
    },
}

/// A little-endian writer into a fixed buffer; reports overflow instead of panicking.
pub(crate) struct W<'a> {
    buf: &'a mut [u8],
    pub(crate) at: usize,
    pub(crate) overflow: bool,
}

impl<'a> W<'a> {
    pub(crate) fn new(buf: &'a mut [u8]) -> Self {
        W {
            buf,
            at: 0,
            overflow: false,
        }
    }
    pub(crate) fn bytes(&mut self, b: &[u8]) {
        match self.buf.get_mut(self.at..self.at + b.len()) {
            Some(dst) => {
                dst.copy_from_slice(b);
                self.at += b.len();
            }
            None => self.overflow = true,
        }
    }
    pub(crate) fn u8(&mut self, v: u8) {
        self.bytes(&[v]);
    }
    fn u16(&mut self, v: u16) {
        self.bytes(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.bytes(&v.to_le_bytes());
    }
    fn i16(&mut self, v: i16) {
        self.bytes(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.bytes(&v.to_le_bytes());
    }
}

struct R<'a> {
    buf: &'a [u8],
    at: usize,
    short: bool,
}

impl<'a> R<'a> {
    fn new(buf: &'a [u8]) -> Self {
        R {
            buf,
            at: 0,
            short: false,
        }
    }
    fn take<const K: usize>(&mut self) -> [u8; K] {
        let mut out = [0u8; K];
        match self.buf.get(self.at..self.at + K) {
            Some(s) => {
                out.copy_from_slice(s);
                self.at += K;
            }
            None => self.short = true,
        }
        out
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.take())
    }
    fn i16(&mut self) -> i16 {
        i16::from_le_bytes(self.take())
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take())
    }
    fn done(&self) -> bool {
        !self.short && self.at == self.buf.len()
    }
}

fn count(kind: u8, n: u8, max: usize) -> Result<usize, BodyError> {
    let k = usize::from(n);
    if k > max {
        Err(BodyError::Count { kind, n })
    } else {
        Ok(k)
    }
}

/// Writes the body of `m` (everything after type and seq).
pub(crate) fn write_body(m: &Msg, w: &mut W<'_>) {
    match m {
        Msg::Hello(h) => w.u16(h.proto_version),
        Msg::Ping { nonce } => w.u32(*nonce),
        Msg::Enable { on } => w.u8(u8::from(*on)),
        Msg::Mode { mode } => w.u8(*mode),
        Msg::Setpoint(s) => {
            w.u8(s.mode);
            let n = usize::from(s.n).min(MAX_ACTUATORS);
            w.u8(n as u8);
            for v in &s.values[..n] {
                w.f32(*v);
            }
        }
        Msg::Limits(l) => {
            w.u8(l.mode);
            w.u16(l.watchdog_ms);
            let n = usize::from(l.n).min(MAX_ACTUATORS);
            w.u8(n as u8);
            for v in &l.max_abs[..n] {
                w.f32(*v);
            }
        }
        Msg::HelloAck(h) => {
            w.u16(h.proto_version);
            w.u16(h.fw_version);
            w.u16(h.boot_id);
            w.u32(h.period_us);
            let n = usize::from(h.n_channels).min(MAX_CHANNELS);
            w.u8(n as u8);
            w.u8(h.n_actuators);
            for b in &h.counter_bits[..n] {
                w.u8(*b);
            }
        }
        Msg::Pong {
            nonce,
            board_time_us,
        } => {
            w.u32(*nonce);
            w.u32(*board_time_us);
        }
        Msg::Ack(a) => {
            w.u8(a.acked_kind);
            w.u8(a.acked_seq);
            w.u8(a.result);
        }
        Msg::Telemetry(t) => {
            w.u32(t.board_time_us);
            w.u16(t.boot_id);
            w.u16(t.faults);
            w.u8(t.mode);
            w.u8(t.flags);
            w.u8(t.last_host_seq);
            let n = usize::from(t.n_channels).min(MAX_CHANNELS);
            w.u8(n as u8);
            for i in 0..n {
                w.u32(t.counts[i]);
                w.i32(t.rates[i]);
            }
            let a = usize::from(t.n_actuators).min(MAX_ACTUATORS);
            w.u8(a as u8);
            for c in &t.current_ma[..a] {
                w.i16(*c);
            }
        }
    }
}

/// Parses a body of type `kind`.
pub(crate) fn read_body(kind: u8, body: &[u8]) -> Result<Msg, BodyError> {
    let mut r = R::new(body);
    let m = match kind {
        kind::HELLO => Msg::Hello(Hello {
            proto_version: r.u16(),
        }),
        kind::PING => Msg::Ping { nonce: r.u32() },
        kind::ENABLE => Msg::Enable { on: r.u8() != 0 },
        kind::MODE => Msg::Mode { mode: r.u8() },
        kind::SETPOINT => {
            let mode = r.u8();
            let n8 = r.u8();
            let n = count(kind, n8, MAX_ACTUATORS)?;
            let mut values = [0f32; MAX_ACTUATORS];
            for v in values.iter_mut().take(n) {
                *v = r.f32();
            }
            Msg::Setpoint(Setpoint {
                mode,
                n: n8,
                values,
            })
        }
        kind::LIMITS => {
            let mode = r.u8();
            let watchdog_ms = r.u16();
            let n8 = r.u8();
            let n = count(kind, n8, MAX_ACTUATORS)?;
            let mut max_abs = [0f32; MAX_ACTUATORS];
            for v in max_abs.iter_mut().take(n) {
                *v = r.f32();
            }
            Msg::Limits(Limits {
                mode,
                watchdog_ms,
                n: n8,
                max_abs,
            })
        }
        kind::HELLO_ACK => {
            let proto_version = r.u16();
            let fw_version = r.u16();
            let boot_id = r.u16();
            let period_us = r.u32();
            let n8 = r.u8();
            let n_actuators = r.u8();
            let n = count(kind, n8, MAX_CHANNELS)?;
            let mut counter_bits = [0u8; MAX_CHANNELS];
            for b in counter_bits.iter_mut().take(n) {
                *b = r.u8();
            }
            Msg::HelloAck(HelloAck {
                proto_version,
                fw_version,
                boot_id,
                n_channels: n8,
                n_actuators,
                period_us,
                counter_bits,
            })
        }
        kind::PONG => Msg::Pong {
            nonce: r.u32(),
            board_time_us: r.u32(),
        },
        kind::ACK => Msg::Ack(Ack {
            acked_kind: r.u8(),
            acked_seq: r.u8(),
            result: r.u8(),
        }),
        kind::TELEMETRY => {
            let mut t = Telemetry {
                board_time_us: r.u32(),
                boot_id: r.u16(),
                faults: r.u16(),
                mode: r.u8(),
                flags: r.u8(),
                last_host_seq: r.u8(),
                ..Telemetry::default()
            };
            t.n_channels = r.u8();
            let n = count(kind, t.n_channels, MAX_CHANNELS)?;
            for i in 0..n {
                t.counts[i] = r.u32();
                t.rates[i] = r.i32();
            }
            t.n_actuators = r.u8();
            let a = count(kind, t.n_actuators, MAX_ACTUATORS)?;
            for c in t.current_ma.iter_mut().take(a) {
                *c = r.i16();
            }
            Msg::Telemetry(t)
        }
        other => return Err(BodyError::UnknownKind(other)),
    };
    if r.done() {
        Ok(m)
    } else {
        Err(BodyError::Length {
            kind,
            got: body.len(),
        })
    }
}
