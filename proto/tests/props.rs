//! Property tests of the codec: arbitrary bytes never panic the reader and whatever it
//! accepts re-encodes canonically; every message round-trips bit for bit. CI runs 10⁵
//! random inputs; the `#[ignore]`d variant runs 10⁶ (`cargo test -p spine-proto --release
//! -- --ignored`).

use proptest::prelude::*;
use spine_proto::{
    decode, encode, flags, Ack, Frame, FrameReader, Hello, HelloAck, Limits, Msg, Setpoint,
    Telemetry, MAX_ACTUATORS, MAX_CHANNELS, MAX_WIRE,
};

fn wire(f: &Frame) -> Vec<u8> {
    let mut out = [0u8; MAX_WIRE];
    let n = encode(f, &mut out);
    out[..n].to_vec()
}

/// Feeds `bytes` through a reader; every accepted frame must re-encode to bytes that
/// decode to a frame that encodes to the same bytes (canonical form), and the number of
/// results can never exceed the number of delimiters.
fn check_stream(bytes: &[u8]) -> Result<(), TestCaseError> {
    let mut r = FrameReader::new();
    let mut results = 0usize;
    for &b in bytes {
        if let Some(res) = r.push(b) {
            results += 1;
            if let Ok(f) = res {
                let w1 = wire(&f);
                let f2 = decode(&w1[..w1.len() - 1]);
                prop_assert!(f2.is_ok(), "re-encoded frame does not decode");
                if let Ok(f2) = f2 {
                    prop_assert_eq!(wire(&f2), w1);
                }
            }
        }
    }
    prop_assert!(results <= bytes.iter().filter(|&&b| b == 0).count());
    Ok(())
}

fn arb_f32() -> impl Strategy<Value = f32> {
    prop_oneof![any::<f32>(), -100.0f32..100.0]
}

fn arb_msg() -> impl Strategy<Value = Msg> {
    let setpoint = (
        any::<u8>(),
        0u8..=MAX_ACTUATORS as u8,
        proptest::array::uniform8(arb_f32()),
    )
        .prop_map(|(mode, n, mut values)| {
            for v in values.iter_mut().skip(usize::from(n)) {
                *v = 0.0;
            }
            Msg::Setpoint(Setpoint { mode, n, values })
        });
    let limits = (
        any::<u8>(),
        any::<u16>(),
        0u8..=MAX_ACTUATORS as u8,
        proptest::array::uniform8(arb_f32()),
    )
        .prop_map(|(mode, watchdog_ms, n, mut max_abs)| {
            for v in max_abs.iter_mut().skip(usize::from(n)) {
                *v = 0.0;
            }
            Msg::Limits(Limits {
                mode,
                watchdog_ms,
                n,
                max_abs,
            })
        });
    let hello_ack = (
        any::<(u16, u16, u16, u32, u8)>(),
        0u8..=MAX_CHANNELS as u8,
        proptest::array::uniform8(any::<u8>()),
    )
        .prop_map(|((pv, fw, boot, period, na), n, mut bits)| {
            for b in bits.iter_mut().skip(usize::from(n)) {
                *b = 0;
            }
            Msg::HelloAck(HelloAck {
                proto_version: pv,
                fw_version: fw,
                boot_id: boot,
                n_channels: n,
                n_actuators: na,
                period_us: period,
                counter_bits: bits,
            })
        });
    let telemetry = (
        any::<(u32, u16, u16, u8, u8, u8)>(),
        0u8..=MAX_CHANNELS as u8,
        proptest::array::uniform8(any::<(u32, i32)>()),
        0u8..=MAX_ACTUATORS as u8,
        proptest::array::uniform8(any::<i16>()),
    )
        .prop_map(|((t, boot, faults, mode, fl, last), n, ch, na, cur)| {
            let mut tm = Telemetry {
                board_time_us: t,
                boot_id: boot,
                faults,
                mode,
                flags: fl & flags::ENABLED,
                last_host_seq: last,
                n_channels: n,
                n_actuators: na,
                ..Telemetry::default()
            };
            for (i, (c, r)) in ch.iter().enumerate().take(usize::from(n)) {
                tm.counts[i] = *c;
                tm.rates[i] = *r;
            }
            tm.current_ma[..usize::from(na)].copy_from_slice(&cur[..usize::from(na)]);
            Msg::Telemetry(tm)
        });
    prop_oneof![
        any::<u16>().prop_map(|v| Msg::Hello(Hello { proto_version: v })),
        any::<u32>().prop_map(|nonce| Msg::Ping { nonce }),
        any::<bool>().prop_map(|on| Msg::Enable { on }),
        any::<u8>().prop_map(|mode| Msg::Mode { mode }),
        setpoint,
        limits,
        hello_ack,
        any::<(u32, u32)>().prop_map(|(nonce, t)| Msg::Pong {
            nonce,
            board_time_us: t
        }),
        any::<(u8, u8, u8)>().prop_map(|(k, s, r)| Msg::Ack(Ack {
            acked_kind: k,
            acked_seq: s,
            result: r
        })),
        telemetry,
    ]
}

/// Random streams: pure noise, noise with many delimiters, and valid frames spliced
/// with noise and bit flips.
fn arb_stream() -> impl Strategy<Value = Vec<u8>> {
    let noise = proptest::collection::vec(any::<u8>(), 0..400);
    let delimited = proptest::collection::vec(prop_oneof![Just(0u8), any::<u8>()], 0..400);
    let spliced = (
        proptest::collection::vec((any::<u8>(), arb_msg()), 1..4),
        proptest::collection::vec(any::<u8>(), 0..20),
        proptest::collection::vec((any::<usize>(), any::<u8>()), 0..4),
    )
        .prop_map(|(frames, junk, flips)| {
            let mut s = Vec::new();
            for (seq, m) in frames {
                s.extend_from_slice(&junk);
                s.extend(wire(&Frame { seq, msg: m }));
            }
            let len = s.len();
            for (at, x) in flips {
                s[at % len] ^= x;
            }
            s
        });
    prop_oneof![noise, delimited, spliced]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 60_000, ..ProptestConfig::default() })]

    #[test]
    fn reader_never_panics_on_random_streams(s in arb_stream()) {
        check_stream(&s)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40_000, ..ProptestConfig::default() })]

    #[test]
    fn every_message_round_trips(seq in any::<u8>(), m in arb_msg()) {
        let f = Frame { seq, msg: m };
        let w = wire(&f);
        prop_assert!(w.len() <= MAX_WIRE);
        prop_assert_eq!(*w.last().unwrap_or(&1), 0u8);
        prop_assert!(w[..w.len() - 1].iter().all(|&b| b != 0));
        let back = decode(&w[..w.len() - 1]);
        prop_assert!(back.is_ok(), "decode failed: {:?}", back);
        if let Ok(back) = back {
            prop_assert_eq!(back.seq, seq);
            prop_assert_eq!(wire(&back), w);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1_000_000, ..ProptestConfig::default() })]

    /// 10⁶ random streams; run once with `--ignored` (see proto/README.md).
    #[test]
    #[ignore]
    fn reader_never_panics_on_a_million_streams(s in arb_stream()) {
        check_stream(&s)?;
    }
}
