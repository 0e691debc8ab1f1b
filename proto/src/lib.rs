//! spine-proto: the wire protocol between the spine host (`spine driver serial`) and a
//! motor-controller board (the seed robot's DSP + servo amplifier), as one `no_std`
//! codec that the board firmware can link unchanged. No allocation: every buffer is a
//! fixed-size array.
//!
//! A frame on the wire is `COBS(kind, seq, body…, crc_lo, crc_hi) 0x00`: the payload and
//! its CRC-16/CCITT-FALSE (little-endian) are COBS-stuffed, so `0x00` only ever appears as
//! the delimiter, and a receiver resynchronises after garbage at the next `0x00`. See
//! `proto/README.md` for the frame layouts and the handshake.
#![no_std]
#![forbid(unsafe_code)]

pub mod cobs;
pub mod crc;
pub mod msg;

pub use cobs::CobsError;
pub use msg::{
    fault, flags, kind, mode, result, Ack, BodyError, Hello, HelloAck, Limits, Msg, Setpoint,
    Telemetry, MAX_ACTUATORS, MAX_CHANNELS,
};

/// Protocol version of this codec (HELLO/HELLO_ACK). A board answers a HELLO of another
/// version with its own version and the host refuses to go on.
pub const PROTO_VERSION: u16 = 1;
/// The largest payload (kind + seq + body + CRC), bytes.
pub const MAX_PAYLOAD: usize = 128;
/// The largest COBS-encoded frame without its delimiter, bytes.
pub const MAX_ENCODED: usize = cobs::max_encoded_len(MAX_PAYLOAD);
/// The largest frame on the wire, delimiter included, bytes.
pub const MAX_WIRE: usize = MAX_ENCODED + 1;

/// One message with its sequence number. Each side numbers the frames it sends
/// (wrapping at 256); gaps tell the receiver that frames were lost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// The sender's frame counter: +1 per frame sent, wrapping 255 → 0.
    pub seq: u8,
    /// The message the frame carries.
    pub msg: Msg,
}

/// Why bytes between two delimiters are not a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// The COBS stuffing is broken.
    Cobs(CobsError),
    /// Fewer than 4 payload bytes (kind, seq, CRC).
    TooShort(usize),
    /// More than [`MAX_ENCODED`] bytes before a delimiter: discarded up to the next one.
    TooLong,
    /// The CRC does not match.
    Crc {
        /// The CRC the frame carries.
        got: u16,
        /// The CRC of the frame's kind, seq and body.
        computed: u16,
    },
    /// The CRC matches but the body does not fit the layout of its kind.
    Body(BodyError),
}

/// Encodes `frame` into `out` (delimiter included). Returns the number of bytes to send.
pub fn encode(frame: &Frame, out: &mut [u8; MAX_WIRE]) -> usize {
    let mut raw = [0u8; MAX_PAYLOAD];
    let mut w = msg::W::new(&mut raw);
    w.u8(frame.msg.kind());
    w.u8(frame.seq);
    msg::write_body(&frame.msg, &mut w);
    // Every message's layout fits MAX_PAYLOAD by construction (counts are capped at
    // MAX_CHANNELS/MAX_ACTUATORS), so `overflow` cannot be set; stay total regardless.
    let len = w.at.min(MAX_PAYLOAD - 2);
    let crc = crc::crc16(&raw[..len]);
    raw[len..len + 2].copy_from_slice(&crc.to_le_bytes());
    match cobs::encode(&raw[..len + 2], &mut out[..MAX_ENCODED]) {
        Ok(n) => {
            out[n] = 0;
            n + 1
        }
        Err(_) => 0,
    }
}

/// Decodes one COBS block (without its delimiter) into a frame.
pub fn decode(block: &[u8]) -> Result<Frame, FrameError> {
    if block.len() > MAX_ENCODED {
        return Err(FrameError::TooLong);
    }
    let mut raw = [0u8; MAX_PAYLOAD + 2];
    let n = cobs::decode(block, &mut raw).map_err(FrameError::Cobs)?;
    if n < 4 {
        return Err(FrameError::TooShort(n));
    }
    let got = u16::from_le_bytes([raw[n - 2], raw[n - 1]]);
    let computed = crc::crc16(&raw[..n - 2]);
    if got != computed {
        return Err(FrameError::Crc { got, computed });
    }
    let m = msg::read_body(raw[0], &raw[2..n - 2]).map_err(FrameError::Body)?;
    Ok(Frame {
        seq: raw[1],
        msg: m,
    })
}

/// A streaming frame reader: feed it bytes as they arrive; it returns a frame (or why the
/// bytes before a delimiter were not one) at each `0x00`. Garbage, truncated and overlong
/// frames cost at most the bytes up to the next delimiter.
#[derive(Clone, Debug)]
pub struct FrameReader {
    buf: [u8; MAX_ENCODED],
    len: usize,
    overflow: bool,
}

impl Default for FrameReader {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameReader {
    /// A reader holding no partial frame.
    pub const fn new() -> Self {
        FrameReader {
            buf: [0; MAX_ENCODED],
            len: 0,
            overflow: false,
        }
    }

    /// Drops any partial frame (e.g. after a port re-open).
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflow = false;
    }

    /// Bytes of a partial frame held.
    pub fn pending(&self) -> usize {
        self.len
    }

    /// Feeds one byte. Returns `Some` at a delimiter that closed a non-empty block.
    pub fn push(&mut self, byte: u8) -> Option<Result<Frame, FrameError>> {
        if byte == 0 {
            let out = if self.overflow {
                Some(Err(FrameError::TooLong))
            } else if self.len == 0 {
                None
            } else {
                Some(decode(&self.buf[..self.len]))
            };
            self.reset();
            return out;
        }
        if self.overflow {
            return None;
        }
        if self.len >= MAX_ENCODED {
            self.overflow = true;
            return None;
        }
        self.buf[self.len] = byte;
        self.len += 1;
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn telemetry() -> Msg {
        let mut t = Telemetry {
            board_time_us: 0xDEAD_BEEF,
            boot_id: 7,
            faults: fault::CLAMPED | fault::SEQ_GAP,
            mode: mode::ACCELERATION,
            flags: flags::ENABLED,
            last_host_seq: 255,
            n_channels: MAX_CHANNELS as u8,
            n_actuators: MAX_ACTUATORS as u8,
            ..Telemetry::default()
        };
        for i in 0..MAX_CHANNELS {
            t.counts[i] = u32::MAX - i as u32;
            t.rates[i] = -(i as i32) * 1000;
            t.current_ma[i] = i16::MIN + i as i16;
        }
        Msg::Telemetry(t)
    }

    #[test]
    fn largest_frame_fits_and_round_trips() {
        let f = Frame {
            seq: 200,
            msg: telemetry(),
        };
        let mut wire = [0u8; MAX_WIRE];
        let n = encode(&f, &mut wire);
        assert!(n > 90 && n <= MAX_WIRE, "n = {n}");
        assert_eq!(wire[n - 1], 0);
        assert!(wire[..n - 1].iter().all(|&b| b != 0));
        assert_eq!(decode(&wire[..n - 1]), Ok(f));
    }

    #[test]
    fn reader_resyncs_after_garbage_and_reports_bad_frames() {
        let f = Frame {
            seq: 3,
            msg: Msg::Ping { nonce: 42 },
        };
        let mut wire = [0u8; MAX_WIRE];
        let n = encode(&f, &mut wire);
        let mut r = FrameReader::new();
        let mut got = [None; 8];
        let mut k = 0;
        // garbage, a delimiter, a good frame, a corrupted copy, an overlong run, a good one
        let mut stream = [0u8; 600];
        let mut s = 0;
        for b in [9u8, 200, 17] {
            stream[s] = b;
            s += 1;
        }
        stream[s] = 0;
        s += 1;
        stream[s..s + n].copy_from_slice(&wire[..n]);
        s += n;
        stream[s..s + n].copy_from_slice(&wire[..n]);
        stream[s + 2] ^= 0x40;
        s += n;
        for _ in 0..300 {
            stream[s] = 0x55;
            s += 1;
        }
        stream[s] = 0;
        s += 1;
        stream[s..s + n].copy_from_slice(&wire[..n]);
        s += n;
        for &b in &stream[..s] {
            if let Some(x) = r.push(b) {
                got[k] = Some(x);
                k += 1;
            }
        }
        assert_eq!(k, 5);
        assert!(matches!(got[0], Some(Err(_))));
        assert_eq!(got[1], Some(Ok(f)));
        assert!(matches!(got[2], Some(Err(FrameError::Crc { .. }))));
        assert_eq!(got[3], Some(Err(FrameError::TooLong)));
        assert_eq!(got[4], Some(Ok(f)));
    }

    #[test]
    fn wrong_lengths_and_counts_are_body_errors() {
        // a PING with a 5-byte body
        let mut raw = [kind::PING, 1, 1, 2, 3, 4, 5, 0, 0];
        let c = crc::crc16(&raw[..7]).to_le_bytes();
        raw[7] = c[0];
        raw[8] = c[1];
        let mut enc = [0u8; 32];
        let n = cobs::encode(&raw, &mut enc).unwrap();
        assert_eq!(
            decode(&enc[..n]),
            Err(FrameError::Body(BodyError::Length {
                kind: kind::PING,
                got: 5
            }))
        );
        // a SETPOINT claiming 9 values
        let mut raw = [kind::SETPOINT, 1, mode::CURRENT, 9, 0, 0];
        let c = crc::crc16(&raw[..4]).to_le_bytes();
        raw[4] = c[0];
        raw[5] = c[1];
        let n = cobs::encode(&raw, &mut enc).unwrap();
        assert!(matches!(
            decode(&enc[..n]),
            Err(FrameError::Body(BodyError::Count { n: 9, .. }))
        ));
        // unknown kind
        let mut raw = [0x7E, 1, 0, 0];
        let c = crc::crc16(&raw[..2]).to_le_bytes();
        raw[2] = c[0];
        raw[3] = c[1];
        let n = cobs::encode(&raw, &mut enc).unwrap();
        assert_eq!(
            decode(&enc[..n]),
            Err(FrameError::Body(BodyError::UnknownKind(0x7E)))
        );
        assert_eq!(decode(&[0x02, 0x05]), Err(FrameError::TooShort(1)));
    }
}
