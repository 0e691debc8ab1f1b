//! Quadrature encoder model: lines per revolution, ×4 (or ×1) decoding, quantisation, a 16- or
//! 32-bit hardware counter that wraps, optional Gaussian position noise and randomly missed
//! counts (seeded); and the [`Unwrapper`] that turns raw counter readings back into
//! continuous counts.

use crate::noise::Gaussian;
use serde::{Deserialize, Serialize};

/// Width of the hardware counter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CounterBits {
    /// A 16-bit counter (wraps every 65 536 counts).
    B16,
    /// A 32-bit counter.
    B32,
}

impl CounterBits {
    /// Counter modulus 2^bits.
    pub fn modulus(self) -> i64 {
        match self {
            CounterBits::B16 => 1 << 16,
            CounterBits::B32 => 1 << 32,
        }
    }

    /// From a bit count (16 or 32).
    pub fn from_bits(bits: u32) -> Option<Self> {
        match bits {
            16 => Some(CounterBits::B16),
            32 => Some(CounterBits::B32),
            _ => None,
        }
    }
}

/// Encoder parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderParams {
    /// Optical lines (cycles) per revolution of the encoder shaft.
    pub lines_per_rev: u32,
    /// ×4 quadrature decoding (count every edge of A and B); false = ×1.
    #[serde(default = "yes")]
    pub x4: bool,
    /// Counter width in bits: 16 or 32.
    pub counter_bits: u32,
    /// Encoder-shaft turns per joint turn (1 when mounted on the joint; the gear ratio when
    /// mounted on the motor).
    #[serde(default = "one")]
    pub shaft_ratio: f64,
    /// Standard deviation of position noise before quantisation, counts (0 = none).
    #[serde(default)]
    pub noise_counts: f64,
    /// Probability that any single count transition is missed (0 = none).
    #[serde(default)]
    pub missed_count_prob: f64,
    /// Seed of the noise generator.
    #[serde(default)]
    pub seed: u64,
}

fn yes() -> bool {
    true
}
fn one() -> f64 {
    1.0
}

impl EncoderParams {
    /// Counts per joint revolution after decoding.
    pub fn counts_per_rev(&self) -> f64 {
        let per_line = if self.x4 { 4.0 } else { 1.0 };
        self.lines_per_rev as f64 * per_line * self.shaft_ratio
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), crate::params::ParamError> {
        if self.lines_per_rev == 0 || !(self.shaft_ratio.is_finite() && self.shaft_ratio > 0.0) {
            return Err(crate::params::ParamError::new(
                "encoder",
                "lines_per_rev and shaft_ratio must be > 0",
            ));
        }
        if CounterBits::from_bits(self.counter_bits).is_none() {
            return Err(crate::params::ParamError::new(
                "encoder",
                format!("counter_bits must be 16 or 32, got {}", self.counter_bits),
            ));
        }
        if !(self.noise_counts.is_finite() && self.noise_counts >= 0.0) {
            return Err(crate::params::ParamError::new(
                "encoder",
                "noise_counts must be finite and >= 0",
            ));
        }
        if !(0.0..=1.0).contains(&self.missed_count_prob) {
            return Err(crate::params::ParamError::new(
                "encoder",
                "missed_count_prob must be in [0, 1]",
            ));
        }
        Ok(())
    }
}

/// Errors of the encoder model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncoderError {
    /// The parameters fail their validation (or the counter width is not 16 or 32).
    #[error("invalid encoder parameters: {0}")]
    Params(#[source] crate::params::ParamError),
    /// The joint angle to read is NaN or infinite.
    #[error("encoder input angle is not finite")]
    NonFinite,
}

/// A quadrature encoder with its hardware counter.
#[derive(Clone, Debug)]
pub struct QuadEncoder {
    params: EncoderParams,
    bits: CounterBits,
    counts_per_rad: f64,
    /// Ideal (continuous) count at the last reading.
    last_true: Option<i64>,
    /// Net counts lost so far (signed, in the direction of motion).
    missed: i64,
    noise: Gaussian,
}

impl QuadEncoder {
    /// An encoder with `params` and no counts missed yet; `Params` when they are invalid.
    pub fn new(params: EncoderParams) -> Result<Self, EncoderError> {
        params.validate().map_err(EncoderError::Params)?;
        let bits = CounterBits::from_bits(params.counter_bits).ok_or_else(|| {
            EncoderError::Params(crate::ParamError::new(
                "encoder",
                "counter_bits must be 16 or 32",
            ))
        })?;
        Ok(Self {
            counts_per_rad: params.counts_per_rev() / std::f64::consts::TAU,
            bits,
            last_true: None,
            missed: 0,
            noise: Gaussian::new(params.seed),
            params,
        })
    }

    /// The parameters it was built with.
    pub fn params(&self) -> &EncoderParams {
        &self.params
    }

    /// Counts per radian of joint motion.
    pub fn counts_per_rad(&self) -> f64 {
        self.counts_per_rad
    }

    /// Joint angle (rad) of a continuous count.
    pub fn counts_to_rad(&self, counts: i64) -> f64 {
        counts as f64 / self.counts_per_rad
    }

    /// Net counts missed so far.
    pub fn missed_counts(&self) -> i64 {
        self.missed
    }

    /// Raw counter value (0..2^bits) for the joint at `angle_rad`. Readings must be taken often
    /// enough that the counter moves less than half its range between them for unwrapping.
    pub fn read(&mut self, angle_rad: f64) -> Result<u32, EncoderError> {
        if !angle_rad.is_finite() {
            return Err(EncoderError::NonFinite);
        }
        let ideal = angle_rad * self.counts_per_rad + self.noise.sample(self.params.noise_counts);
        let ideal = ideal.clamp(-9.0e15, 9.0e15).floor() as i64;
        if let Some(prev) = self.last_true {
            let p = self.params.missed_count_prob;
            let d = ideal - prev;
            if p > 0.0 && d != 0 {
                let n = d.unsigned_abs();
                let lost = if n <= 4096 {
                    (0..n).filter(|_| self.noise.uniform() < p).count() as i64
                } else {
                    (n as f64 * p).round() as i64
                };
                self.missed += lost * d.signum();
            }
        }
        self.last_true = Some(ideal);
        let counter = ideal - self.missed;
        Ok(counter.rem_euclid(self.bits.modulus()) as u32)
    }
}

/// Unwraps raw counter readings (16- or 32-bit) into continuous counts, assuming the counter
/// moves by less than half its range between readings. The first reading is taken as signed
/// (two's complement), so a counter starting at 0 and going backwards reads negative.
#[derive(Clone, Debug, PartialEq)]
pub struct Unwrapper {
    bits: CounterBits,
    last: Option<u32>,
    total: i64,
}

impl Unwrapper {
    /// An unwrapper for a counter of width `bits` that has seen no reading yet.
    pub fn new(bits: CounterBits) -> Self {
        Self {
            bits,
            last: None,
            total: 0,
        }
    }

    /// Feeds one raw reading; returns the continuous count.
    pub fn update(&mut self, raw: u32) -> i64 {
        let m = self.bits.modulus();
        let raw = (raw as i64).rem_euclid(m);
        let half = m / 2;
        let signed = |v: i64| if v >= half { v - m } else { v };
        match self.last {
            None => self.total = signed(raw),
            Some(prev) => {
                let d = (raw - prev as i64).rem_euclid(m);
                self.total += signed(d);
            }
        }
        self.last = Some(raw as u32);
        self.total
    }

    /// The continuous count after the last update.
    pub fn total(&self) -> i64 {
        self.total
    }
}
