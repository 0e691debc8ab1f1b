//! The LCM UDP multicast (`udpm`) datagram format, and which datagrams are *well formed*:
//! those that liblcm's receive path (`lcm_udpm.c`, 1.3.1 through master) can parse without
//! trusting anything beyond the datagram.
//!
//! Two kinds of datagram exist (all integers big-endian):
//!
//! * **LC02, a whole message**: `magic "LC02" (u32) | seqno (u32) | channel NUL | payload`.
//! * **LC03, one fragment of a larger message**: `magic "LC03" | msg_seqno (u32) |
//!   msg_size (u32) | fragment_offset (u32) | fragment_no (u16) | fragments_in_msg (u16) |
//!   data`, where fragment 0's data starts with `channel NUL`.
//!
//! What liblcm trusts, and so what [`classify`] checks (each a [`Reject`] reason):
//! * `_recv_short_message` runs `strlen` on the channel with no bound but a zero byte at
//!   offset 65 536 of its receive buffer. Without a NUL inside the datagram it reads stale
//!   bytes of an earlier datagram, computes `data_size = sz - data_offset` below zero and
//!   hands the handler 4 294 967 295 bytes.
//! * `_recv_message_fragment` computes `frag_size = sz - 20` (below zero for a datagram
//!   shorter than its header), `strlen`s fragment 0's channel the same way, and checks
//!   `fragment_offset + frag_size > msg_size` in 32 bits, which wraps for an offset near
//!   2³²: `memcpy` then writes attacker bytes outside the heap buffer (lcm-proj/lcm#628).
//! * Both accept at most [`MAX_CHANNEL_LEN`] channel bytes and messages of at most
//!   [`MAX_MESSAGE_SIZE`] bytes.

/// "LC02": a message in one datagram.
pub const MAGIC_SHORT: u32 = 0x4C43_3032;
/// "LC03": one fragment of a message.
pub const MAGIC_LONG: u32 = 0x4C43_3033;
/// Bytes of an LC02 header (magic, seqno).
pub const SHORT_HEADER_LEN: usize = 8;
/// Bytes of an LC03 header (magic, seqno, size, offset, number, count).
pub const LONG_HEADER_LEN: usize = 20;
/// liblcm's `LCM_MAX_CHANNEL_NAME_LENGTH`: channel bytes, NUL not counted.
pub const MAX_CHANNEL_LEN: usize = 63;
/// liblcm's `LCM_MAX_MESSAGE_SIZE` (1 << 28 bytes).
pub const MAX_MESSAGE_SIZE: u32 = 1 << 28;
/// The most data one fragment can carry: an IPv4 UDP payload (65 507 bytes) less the
/// LC03 header. liblcm's own `LCM_FRAGMENT_MAX_PAYLOAD` equals it on Linux; other
/// senders use smaller fragments, never larger ones.
pub const MAX_FRAGMENT_DATA: u32 = 65_507 - LONG_HEADER_LEN as u32;

/// Why a datagram is not well formed. The names are the `status_t` counter suffixes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Reject {
    /// Shorter than the 8 bytes of any LCM header.
    TooShort,
    /// Neither "LC02" nor "LC03".
    BadMagic,
    /// The channel name has no NUL inside the datagram.
    UnterminatedChannel,
    /// The channel name is longer than 63 bytes.
    ChannelTooLong,
    /// An LC03 datagram shorter than its 20-byte header.
    FragmentHeaderTooShort,
    /// An LC03 message size above liblcm's 256 MiB limit.
    MessageTooLarge,
    /// A fragment offset beyond the message size.
    OffsetBeyondMessage,
    /// A fragment whose data runs past the end of its message.
    FragmentOverrunsMessage,
    /// A fragment number not below the fragment count.
    FragmentNumberOutOfRange,
    /// A fragment count of 0, or too small to carry the message size.
    ImpossibleFragmentCount,
}

impl Reject {
    /// Every reason, in a stable order (for counters).
    pub const ALL: [Reject; 10] = [
        Reject::TooShort,
        Reject::BadMagic,
        Reject::UnterminatedChannel,
        Reject::ChannelTooLong,
        Reject::FragmentHeaderTooShort,
        Reject::MessageTooLarge,
        Reject::OffsetBeyondMessage,
        Reject::FragmentOverrunsMessage,
        Reject::FragmentNumberOutOfRange,
        Reject::ImpossibleFragmentCount,
    ];

    /// A short snake_case name, e.g. `unterminated_channel`.
    pub fn name(self) -> &'static str {
        match self {
            Reject::TooShort => "too_short",
            Reject::BadMagic => "bad_magic",
            Reject::UnterminatedChannel => "unterminated_channel",
            Reject::ChannelTooLong => "channel_too_long",
            Reject::FragmentHeaderTooShort => "fragment_header_too_short",
            Reject::MessageTooLarge => "message_too_large",
            Reject::OffsetBeyondMessage => "offset_beyond_message",
            Reject::FragmentOverrunsMessage => "fragment_overruns_message",
            Reject::FragmentNumberOutOfRange => "fragment_number_out_of_range",
            Reject::ImpossibleFragmentCount => "impossible_fragment_count",
        }
    }

    /// Position of this reason in [`Reject::ALL`].
    pub fn index(self) -> usize {
        Reject::ALL.iter().position(|r| *r == self).unwrap_or(0)
    }
}

impl std::fmt::Display for Reject {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A well-formed datagram, borrowed from its bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Datagram<'a> {
    /// LC02: a whole message.
    Short {
        /// The sender's sequence number.
        seqno: u32,
        /// The channel name, without its NUL.
        channel: &'a [u8],
        /// The message bytes after the channel's NUL.
        payload: &'a [u8],
    },
    /// LC03: one fragment; `channel` is `Some` for fragment 0.
    Fragment {
        /// The sender's sequence number of the whole message.
        msg_seqno: u32,
        /// Size of the whole message's payload (channel not counted), in bytes.
        msg_size: u32,
        /// Where this fragment's `data` starts within the payload.
        offset: u32,
        /// This fragment's number, from 0.
        fragment_no: u16,
        /// How many fragments the message has.
        fragments_in_msg: u16,
        /// Fragment 0's channel name, without its NUL; `None` for the other fragments.
        channel: Option<&'a [u8]>,
        /// This fragment's share of the payload (after the channel's NUL in fragment 0).
        data: &'a [u8],
    },
}

fn be32(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn be16(b: &[u8], at: usize) -> u16 {
    u16::from_be_bytes([b[at], b[at + 1]])
}

/// The channel at the start of `rest` and what follows its NUL.
fn channel(rest: &[u8]) -> Result<(&[u8], &[u8]), Reject> {
    match rest.iter().take(MAX_CHANNEL_LEN + 1).position(|&b| b == 0) {
        Some(n) => Ok((&rest[..n], &rest[n + 1..])),
        None if rest.len() <= MAX_CHANNEL_LEN => Err(Reject::UnterminatedChannel),
        None => Err(Reject::ChannelTooLong),
    }
}

/// Classifies one UDP payload. `Ok` exactly when liblcm can parse it safely; the kernel
/// filter of [`crate::filter`] accepts exactly these datagrams.
pub fn classify(d: &[u8]) -> Result<Datagram<'_>, Reject> {
    if d.len() < SHORT_HEADER_LEN {
        return Err(Reject::TooShort);
    }
    match be32(d, 0) {
        MAGIC_SHORT => {
            let (channel, payload) = channel(&d[SHORT_HEADER_LEN..])?;
            Ok(Datagram::Short {
                seqno: be32(d, 4),
                channel,
                payload,
            })
        }
        MAGIC_LONG => {
            if d.len() < LONG_HEADER_LEN {
                return Err(Reject::FragmentHeaderTooShort);
            }
            let msg_size = be32(d, 8);
            let offset = be32(d, 12);
            let fragment_no = be16(d, 16);
            let fragments_in_msg = be16(d, 18);
            if msg_size > MAX_MESSAGE_SIZE {
                return Err(Reject::MessageTooLarge);
            }
            if offset > msg_size {
                return Err(Reject::OffsetBeyondMessage);
            }
            if fragments_in_msg == 0
                || u64::from(fragments_in_msg) * u64::from(MAX_FRAGMENT_DATA) < u64::from(msg_size)
            {
                return Err(Reject::ImpossibleFragmentCount);
            }
            if fragment_no >= fragments_in_msg {
                return Err(Reject::FragmentNumberOutOfRange);
            }
            let rest = &d[LONG_HEADER_LEN..];
            let (channel, data) = if fragment_no == 0 {
                let (c, data) = channel(rest)?;
                (Some(c), data)
            } else {
                (None, rest)
            };
            if data.len() as u64 > u64::from(msg_size - offset) {
                return Err(Reject::FragmentOverrunsMessage);
            }
            Ok(Datagram::Fragment {
                msg_seqno: be32(d, 4),
                msg_size,
                offset,
                fragment_no,
                fragments_in_msg,
                channel,
                data,
            })
        }
        _ => Err(Reject::BadMagic),
    }
}

/// An LC02 datagram, as liblcm's `lcm_publish` writes it.
pub fn short_datagram(seqno: u32, channel: &str, payload: &[u8]) -> Vec<u8> {
    let mut d = Vec::with_capacity(SHORT_HEADER_LEN + channel.len() + 1 + payload.len());
    d.extend_from_slice(&MAGIC_SHORT.to_be_bytes());
    d.extend_from_slice(&seqno.to_be_bytes());
    d.extend_from_slice(channel.as_bytes());
    d.push(0);
    d.extend_from_slice(payload);
    d
}

/// An LC03 header followed by `body` (fragment 0's body starts with `channel NUL`).
pub fn fragment_datagram(
    msg_seqno: u32,
    msg_size: u32,
    offset: u32,
    fragment_no: u16,
    fragments_in_msg: u16,
    body: &[u8],
) -> Vec<u8> {
    let mut d = Vec::with_capacity(LONG_HEADER_LEN + body.len());
    d.extend_from_slice(&MAGIC_LONG.to_be_bytes());
    d.extend_from_slice(&msg_seqno.to_be_bytes());
    d.extend_from_slice(&msg_size.to_be_bytes());
    d.extend_from_slice(&offset.to_be_bytes());
    d.extend_from_slice(&fragment_no.to_be_bytes());
    d.extend_from_slice(&fragments_in_msg.to_be_bytes());
    d.extend_from_slice(body);
    d
}

/// The datagrams liblcm's `lcm_publish` sends for one message: one LC02 when it fits,
/// else LC03 fragments of at most `fragment_data` bytes (channel included in fragment 0),
/// as `lcm_udpm.c` splits them.
pub fn datagrams_for(
    seqno: u32,
    channel: &str,
    payload: &[u8],
    fragment_data: usize,
) -> Vec<Vec<u8>> {
    const SHORT_MAX: usize = 65_499; // liblcm's LCM_SHORT_MESSAGE_MAX_SIZE on Linux
    let total = channel.len() + 1 + payload.len();
    if total <= SHORT_MAX {
        return vec![short_datagram(seqno, channel, payload)];
    }
    let frag = fragment_data.max(channel.len() + 2);
    let count = total.div_ceil(frag);
    let size = payload.len() as u32;
    let mut out = Vec::with_capacity(count);
    let first = frag - channel.len() - 1;
    let mut body = Vec::with_capacity(frag);
    body.extend_from_slice(channel.as_bytes());
    body.push(0);
    body.extend_from_slice(&payload[..first.min(payload.len())]);
    out.push(fragment_datagram(seqno, size, 0, 0, count as u16, &body));
    let mut offset = first;
    let mut no = 1u16;
    while offset < payload.len() {
        let end = (offset + frag).min(payload.len());
        out.push(fragment_datagram(
            seqno,
            size,
            offset as u32,
            no,
            count as u16,
            &payload[offset..end],
        ));
        offset = end;
        no += 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_published_message_is_well_formed() {
        let d = short_datagram(7, "ARM3/JOINT_STATE", &[1, 2, 3]);
        assert_eq!(
            classify(&d),
            Ok(Datagram::Short {
                seqno: 7,
                channel: b"ARM3/JOINT_STATE",
                payload: &[1, 2, 3]
            })
        );
        // empty channel and empty payload are legal
        assert!(classify(&short_datagram(0, "", &[])).is_ok());
    }

    #[test]
    fn the_issue_14_reproductions_are_rejected() {
        // LC02 whose channel runs to the end of the datagram
        let mut d = MAGIC_SHORT.to_be_bytes().to_vec();
        d.extend_from_slice(&1u32.to_be_bytes());
        d.extend_from_slice(b"BALANCER/MOTOR_COMMAND");
        assert_eq!(classify(&d), Err(Reject::UnterminatedChannel));
        // LC03 fragment 1 at offset 0xFFFF_FFF0 of a 100 000-byte message
        let f = fragment_datagram(5, 100_000, 0xFFFF_FFF0, 1, 3, &[0x41; 64]);
        assert_eq!(classify(&f), Err(Reject::OffsetBeyondMessage));
    }

    #[test]
    fn channel_length_limits() {
        let c63 = "c".repeat(63);
        assert!(classify(&short_datagram(0, &c63, b"x")).is_ok());
        let c64 = "c".repeat(64);
        assert_eq!(
            classify(&short_datagram(0, &c64, b"x")),
            Err(Reject::ChannelTooLong)
        );
        // 63 bytes and the datagram ends: unterminated, not too long
        let mut d = short_datagram(0, &c63, b"");
        d.pop();
        assert_eq!(classify(&d), Err(Reject::UnterminatedChannel));
    }

    #[test]
    fn fragment_rules() {
        let body = |n: usize| vec![0u8; n];
        let size = 100_000;
        assert_eq!(
            classify(&fragment_datagram(1, size, 0, 1, 2, &body(100))).map(|_| ()),
            Ok(())
        );
        assert_eq!(
            classify(&fragment_datagram(1, size, size - 10, 1, 2, &body(11))),
            Err(Reject::FragmentOverrunsMessage)
        );
        assert!(classify(&fragment_datagram(1, size, size - 10, 1, 2, &body(10))).is_ok());
        assert_eq!(
            classify(&fragment_datagram(1, size, 0, 2, 2, &body(1))),
            Err(Reject::FragmentNumberOutOfRange)
        );
        assert_eq!(
            classify(&fragment_datagram(1, size, 0, 0, 0, &body(1))),
            Err(Reject::ImpossibleFragmentCount)
        );
        assert_eq!(
            classify(&fragment_datagram(1, size, 0, 0, 1, &body(1))),
            Err(Reject::ImpossibleFragmentCount)
        );
        assert_eq!(
            classify(&fragment_datagram(
                1,
                MAX_MESSAGE_SIZE + 1,
                0,
                1,
                65535,
                &body(1)
            )),
            Err(Reject::MessageTooLarge)
        );
        assert_eq!(
            classify(&fragment_datagram(1, size, 0, 0, 2, b"CHAN")),
            Err(Reject::UnterminatedChannel)
        );
        let mut short = fragment_datagram(1, size, 0, 1, 2, &[]);
        short.truncate(19);
        assert_eq!(classify(&short), Err(Reject::FragmentHeaderTooShort));
        assert_eq!(classify(b"LC0"), Err(Reject::TooShort));
        assert_eq!(classify(b"LC04\0\0\0\0x\0"), Err(Reject::BadMagic));
    }

    #[test]
    fn what_liblcm_sends_for_large_messages_is_well_formed() {
        for len in [65_400usize, 65_499, 65_500, 200_000, 1 << 20] {
            let payload: Vec<u8> = (0..len).map(|i| (i % 251) as u8).collect();
            for frag in [MAX_FRAGMENT_DATA as usize, 1423, 64_000] {
                let ds = datagrams_for(9, "BIG/CHANNEL", &payload, frag);
                let mut back = vec![0u8; len];
                let mut got = 0;
                for d in &ds {
                    match classify(d) {
                        Ok(Datagram::Short { payload: p, .. }) => {
                            back[..p.len()].copy_from_slice(p);
                            got += p.len();
                        }
                        Ok(Datagram::Fragment { offset, data, .. }) => {
                            let o = offset as usize;
                            back[o..o + data.len()].copy_from_slice(data);
                            got += data.len();
                        }
                        Err(e) => panic!("len {len} frag {frag}: {e}"),
                    }
                }
                assert_eq!(got, len);
                assert_eq!(back, payload);
            }
        }
    }

    #[test]
    fn reject_names_are_distinct() {
        let names: std::collections::HashSet<_> = Reject::ALL.iter().map(|r| r.name()).collect();
        assert_eq!(names.len(), Reject::ALL.len());
        for (i, r) in Reject::ALL.iter().enumerate() {
            assert_eq!(r.index(), i);
        }
    }
}
