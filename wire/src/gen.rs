//! A grammar of hostile LCM datagrams, for the datagram fuzzer (`spine chaos datagrams`)
//! and the filter's tests: every header field at its boundaries, channel names of 0–300
//! bytes with and without NUL, fragments out of order, duplicated, overlapping, missing,
//! oversized and undersized, stale-buffer set-ups (a long datagram, then a short one whose
//! channel runs to its end), and random bytes. Channels are drawn from the ones the target
//! subscribes to, so that what passes reaches real handlers.

use rand::seq::SliceRandom;
use rand::Rng;

use crate::udpm::{
    fragment_datagram, short_datagram, MAGIC_LONG, MAGIC_SHORT, MAX_FRAGMENT_DATA, MAX_MESSAGE_SIZE,
};

/// The boundary values every 32-bit header field is drawn from (besides random ones).
pub const EDGES_U32: [u32; 10] = [
    0,
    1,
    2,
    MAX_MESSAGE_SIZE - 1,
    MAX_MESSAGE_SIZE,
    MAX_MESSAGE_SIZE + 1,
    1 << 31,
    u32::MAX - 16,
    u32::MAX - 1,
    u32::MAX,
];
/// The same for 16-bit fields.
pub const EDGES_U16: [u16; 7] = [0, 1, 2, 3, 0x7FFF, u16::MAX - 1, u16::MAX];

/// The largest UDP payload over IPv4, bytes.
pub const MAX_UDP_PAYLOAD: usize = 65_507;

/// What a burst of the grammar aims at.
#[derive(Clone, Debug)]
pub struct Grammar {
    channels: Vec<String>,
}

impl Grammar {
    /// A grammar aimed at `channels` (the target's subscriptions).
    pub fn new(channels: &[&str]) -> Grammar {
        Grammar {
            channels: channels.iter().map(|c| (*c).to_owned()).collect(),
        }
    }

    fn channel(&self, rng: &mut impl Rng) -> Vec<u8> {
        match rng.gen_range(0..10) {
            0 => Vec::new(),
            1 => (0..rng.gen_range(60..=300)).map(|_| b'A').collect(),
            2 => (0..rng.gen_range(1..40)).map(|_| rng.gen()).collect(),
            _ => self
                .channels
                .choose(rng)
                .map_or_else(|| b"X".to_vec(), |c| c.as_bytes().to_vec()),
        }
    }

    fn u32_field(rng: &mut impl Rng) -> u32 {
        if rng.gen_bool(0.7) {
            EDGES_U32[rng.gen_range(0..EDGES_U32.len())]
        } else {
            rng.gen()
        }
    }

    fn u16_field(rng: &mut impl Rng) -> u16 {
        if rng.gen_bool(0.7) {
            EDGES_U16[rng.gen_range(0..EDGES_U16.len())]
        } else {
            rng.gen()
        }
    }

    fn bytes(rng: &mut impl Rng, max: usize) -> Vec<u8> {
        let n = match rng.gen_range(0..4) {
            0 => 0,
            1 => rng.gen_range(0..16),
            2 => rng.gen_range(0..=max.min(1500)),
            _ => rng.gen_range(0..=max),
        };
        let mut v = vec![0u8; n];
        if rng.gen_bool(0.5) {
            rng.fill(&mut v[..]);
        } else {
            // a large array length near the front, as in the stale-buffer attack
            for chunk in v.chunks_mut(4) {
                let b = 50_000_000u32.to_be_bytes();
                let n = chunk.len();
                chunk.copy_from_slice(&b[..n]);
            }
        }
        v
    }

    /// One burst of datagrams (1 to a few dozen), in the order to send them, each at
    /// most the 65 507 bytes of an IPv4 UDP payload.
    pub fn burst(&self, rng: &mut impl Rng) -> Vec<Vec<u8>> {
        let mut out = self.burst_any(rng);
        for d in &mut out {
            d.truncate(MAX_UDP_PAYLOAD);
        }
        out
    }

    fn burst_any(&self, rng: &mut impl Rng) -> Vec<Vec<u8>> {
        match rng.gen_range(0..8) {
            0 => vec![self.short(rng)],
            1 => self.stale_buffer(rng),
            2 => vec![self.fragment(rng)],
            3 => self.bad_message(rng),
            4 => {
                // random bytes, sometimes behind a valid magic
                let mut d = Self::bytes(rng, 2000);
                if rng.gen_bool(0.6) && d.len() >= 4 {
                    let m = if rng.gen_bool(0.5) {
                        MAGIC_SHORT
                    } else {
                        MAGIC_LONG
                    };
                    d[..4].copy_from_slice(&m.to_be_bytes());
                }
                vec![d]
            }
            5 => {
                // truncated headers
                let mut d = self.fragment(rng);
                d.truncate(rng.gen_range(0..=20));
                vec![d]
            }
            _ => self.valid_looking(rng),
        }
    }

    /// An LC02 datagram with a random channel, NUL or not.
    fn short(&self, rng: &mut impl Rng) -> Vec<u8> {
        let mut d = MAGIC_SHORT.to_be_bytes().to_vec();
        d.extend_from_slice(&Self::u32_field(rng).to_be_bytes());
        d.extend_from_slice(&self.channel(rng));
        if rng.gen_bool(0.5) {
            d.push(0);
            d.extend_from_slice(&Self::bytes(rng, 65_000));
        }
        d
    }

    /// A long well-formed datagram, then short ones whose channel has no NUL.
    fn stale_buffer(&self, rng: &mut impl Rng) -> Vec<Vec<u8>> {
        let ch = self.channel(rng);
        let mut first = MAGIC_SHORT.to_be_bytes().to_vec();
        first.extend_from_slice(&rng.gen::<u32>().to_be_bytes());
        first.extend_from_slice(&ch);
        first.push(0);
        first.extend_from_slice(&Self::bytes(rng, 4000));
        let mut out = vec![first];
        for _ in 0..rng.gen_range(1..4) {
            let mut d = MAGIC_SHORT.to_be_bytes().to_vec();
            d.extend_from_slice(&rng.gen::<u32>().to_be_bytes());
            d.extend_from_slice(&ch);
            out.push(d);
        }
        out
    }

    /// One LC03 datagram with every header field drawn from the edges.
    fn fragment(&self, rng: &mut impl Rng) -> Vec<u8> {
        let no = Self::u16_field(rng);
        let mut body = Vec::new();
        if no == 0 || rng.gen_bool(0.2) {
            body.extend_from_slice(&self.channel(rng));
            if rng.gen_bool(0.7) {
                body.push(0);
            }
        }
        body.extend_from_slice(&Self::bytes(rng, 65_000));
        fragment_datagram(
            Self::u32_field(rng),
            Self::u32_field(rng),
            Self::u32_field(rng),
            no,
            Self::u16_field(rng),
            &body,
        )
    }

    /// The fragments of one plausible message, then damaged: reordered, duplicated,
    /// overlapping, missing, oversized or undersized.
    fn bad_message(&self, rng: &mut impl Rng) -> Vec<Vec<u8>> {
        let size: u32 = rng.gen_range(70_000..400_000);
        let frag = rng.gen_range(1000..MAX_FRAGMENT_DATA);
        let count = u16::try_from(size.div_ceil(frag) + 1).unwrap_or(u16::MAX);
        let seq = rng.gen();
        let ch = self.channel(rng);
        let mut out = Vec::new();
        let mut offset = 0u32;
        let mut no = 0u16;
        while offset < size && no < count {
            let mut body = Vec::new();
            if no == 0 {
                body.extend_from_slice(&ch);
                body.push(0);
            }
            let mut len = frag.min(size - offset);
            match rng.gen_range(0..12) {
                0 => len += rng.gen_range(1..100),                    // oversized
                1 => len = len.saturating_sub(rng.gen_range(1..100)), // undersized
                _ => {}
            }
            body.resize(body.len() + len as usize, 0xA5);
            let off = match rng.gen_range(0..12) {
                0 => offset.saturating_sub(rng.gen_range(1..500)), // overlapping
                1 => Self::u32_field(rng),
                _ => offset,
            };
            out.push(fragment_datagram(seq, size, off, no, count, &body));
            offset += frag;
            no += 1;
        }
        match rng.gen_range(0..4) {
            0 => out.shuffle(rng),
            1 => {
                if let Some(d) = out.choose(rng).cloned() {
                    out.push(d);
                }
            }
            2 => {
                if !out.is_empty() {
                    out.remove(rng.gen_range(0..out.len()));
                }
            }
            _ => out.reverse(),
        }
        out
    }

    /// Well-formed datagrams with hostile payloads (huge array lengths, random bytes).
    fn valid_looking(&self, rng: &mut impl Rng) -> Vec<Vec<u8>> {
        let ch = self
            .channels
            .choose(rng)
            .cloned()
            .unwrap_or_else(|| "X".into());
        let mut payload = vec![0u8; rng.gen_range(0..200)];
        rng.fill(&mut payload[..]);
        if payload.len() >= 12 && rng.gen_bool(0.5) {
            let at = rng.gen_range(8..payload.len() - 3);
            payload[at..at + 4].copy_from_slice(&i32::MAX.to_be_bytes());
        }
        vec![short_datagram(rng.gen(), &ch, &payload)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::udpm::{classify, Reject};
    use rand::SeedableRng;
    use std::collections::HashSet;

    #[test]
    fn every_reject_reason_and_valid_datagrams_occur() {
        let g = Grammar::new(&["ARM3/JOINT_STATE"]);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut seen = HashSet::new();
        let mut valid = 0;
        for _ in 0..5000 {
            for d in g.burst(&mut rng) {
                assert!(d.len() <= MAX_UDP_PAYLOAD, "fits a UDP datagram");
                match classify(&d) {
                    Ok(_) => valid += 1,
                    Err(r) => {
                        seen.insert(r);
                    }
                }
            }
        }
        for r in Reject::ALL {
            assert!(seen.contains(&r), "the grammar never makes {r}");
        }
        assert!(valid > 500, "{valid} valid");
    }
}
