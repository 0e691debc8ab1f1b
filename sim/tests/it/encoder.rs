//! Acceptance test 6: encoder counts unwrap correctly across ≥ 3 counter wraps in each
//! direction, for 16- and 32-bit counters; plus quantisation, noise and missed counts.

use spine_sim::encoder::{CounterBits, EncoderParams, QuadEncoder, Unwrapper};
use std::f64::consts::TAU;

fn params(lines: u32, bits: u32) -> EncoderParams {
    EncoderParams {
        lines_per_rev: lines,
        x4: true,
        counter_bits: bits,
        shaft_ratio: 1.0,
        noise_counts: 0.0,
        missed_count_prob: 0.0,
        seed: 0,
    }
}

/// Drives the encoder forward by `wraps` counter ranges and back to −`wraps` ranges, checking
/// the unwrapped count against floor(angle · counts/rad) at every reading.
fn sweep(bits: u32, lines: u32, wraps: f64, readings: usize) {
    let mut enc = QuadEncoder::new(params(lines, bits)).expect("valid");
    let cb = CounterBits::from_bits(bits).expect("16 or 32");
    let mut un = Unwrapper::new(cb);
    let range_rad = cb.modulus() as f64 / enc.counts_per_rad();
    let peak = wraps * range_rad;
    // forward to +peak, back to −peak, forward to 0 (triangle)
    let mut max_total: i64 = 0;
    let mut min_total: i64 = 0;
    for k in 0..=readings {
        let s = k as f64 / readings as f64;
        let angle = if s < 0.25 {
            4.0 * s * peak
        } else if s < 0.75 {
            peak - 4.0 * (s - 0.25) * peak
        } else {
            -peak + 4.0 * (s - 0.75) * peak
        };
        let raw = enc.read(angle).expect("finite");
        assert!((raw as i64) < cb.modulus());
        let total = un.update(raw);
        let want = (angle * enc.counts_per_rad()).floor() as i64;
        assert_eq!(total, want, "bits {bits} at angle {angle}");
        max_total = max_total.max(total);
        min_total = min_total.min(total);
    }
    assert!(max_total as f64 >= 3.0 * cb.modulus() as f64);
    assert!(-(min_total as f64) >= 3.0 * cb.modulus() as f64);
}

#[test]
fn unwrap_16_bit_three_wraps_each_way() {
    // 1024 lines ×4 = 4096 counts/rev: 16 turns per wrap; 3.5 wraps = 56 turns
    sweep(16, 1024, 3.5, 20_000);
}

#[test]
fn unwrap_32_bit_three_wraps_each_way() {
    // needs a very fine encoder to wrap 32 bits: 2^30 lines ×4 = 2^32 counts/rev (1 turn per
    // wrap); readings every ≤ 0.35 wrap keep the counter within half a range between reads
    sweep(32, 1 << 30, 3.2, 200);
}

#[test]
fn unwrapper_first_reading_is_signed_and_wraps_raw() {
    let mut u = Unwrapper::new(CounterBits::B16);
    assert_eq!(u.update(65535), -1);
    assert_eq!(u.update(2), 2);
    assert_eq!(u.update(65534), -2);
    let mut u = Unwrapper::new(CounterBits::B32);
    assert_eq!(u.update(u32::MAX), -1);
    assert_eq!(u.update(5), 5);
}

#[test]
fn quantisation_and_x1_decoding() {
    let mut p = params(500, 32);
    let enc = QuadEncoder::new(p.clone()).expect("valid");
    assert_eq!(enc.counts_per_rad() * TAU, 2000.0);
    p.x4 = false;
    let mut enc = QuadEncoder::new(p).expect("valid");
    let step = TAU / 500.0;
    assert_eq!(enc.read(0.99 * step).expect("finite"), 0);
    assert_eq!(enc.read(1.01 * step).expect("finite"), 1);
    assert!(enc.read(f64::NAN).is_err());
}

#[test]
fn bad_params_are_rejected() {
    assert!(QuadEncoder::new(params(0, 16)).is_err());
    assert!(QuadEncoder::new(params(100, 24)).is_err());
    let mut p = params(100, 16);
    p.missed_count_prob = 2.0;
    assert!(QuadEncoder::new(p).is_err());
}

#[test]
fn missed_counts_accumulate_and_noise_is_seeded() {
    let mut p = params(1000, 32);
    p.missed_count_prob = 0.01;
    p.seed = 9;
    let mut enc = QuadEncoder::new(p.clone()).expect("valid");
    let mut un = Unwrapper::new(CounterBits::B32);
    let n = 10_000;
    for k in 0..=n {
        un.update(enc.read(k as f64 * TAU / n as f64).expect("finite"));
    }
    let lost = enc.missed_counts();
    assert!(lost > 10 && lost < 80, "lost {lost} of 4000"); // expectation 40
    assert_eq!(un.total(), 4000 - lost);
    // noise: same seed, same readings
    p.missed_count_prob = 0.0;
    p.noise_counts = 2.0;
    let mut a = QuadEncoder::new(p.clone()).expect("valid");
    let mut b = QuadEncoder::new(p).expect("valid");
    let ra: Vec<u32> = (0..100).map(|_| a.read(1.0).expect("finite")).collect();
    let rb: Vec<u32> = (0..100).map(|_| b.read(1.0).expect("finite")).collect();
    assert_eq!(ra, rb);
    assert!(ra.iter().any(|&r| r != ra[0]), "noise had no effect");
}
