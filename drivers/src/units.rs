//! Pure unit conversions between raw actuator/sensor quantities and SI joint quantities.
//!
//! **Encoder → joint angle.** An incremental encoder on the *motor* shaft gives
//! `counts_per_rev` counts per motor revolution (after quadrature decoding: a 1024-line
//! encoder read ×4 gives 4096). A gearbox of ratio `N` (motor revolutions per joint
//! revolution) sits between motor and joint, so
//!
//! ```text
//! q [rad] = 2π · counts / (counts_per_rev · N)        q̇ = 2π · (counts/s) / (counts_per_rev · N)
//! ```
//!
//! A negative `N` describes a joint that turns the other way from its motor. Hardware
//! counters are narrow and wrap; [`wrapped_count_delta`] recovers the signed increment
//! between two raw readings, so the driver can keep a 64-bit running count.
//!
//! **Joint torque → current → voltage → PWM.** With motor torque constant `Kt` (N·m/A;
//! in SI units it is also the back-EMF constant, V·s/rad), winding resistance `R`, gear
//! ratio `N` and gear efficiency `η`:
//!
//! ```text
//! i = τ_joint / (N · η · Kt)                      (motor torque τ_m = τ_joint / (N η))
//! V = R · i + Kt · N · q̇                          (steady state: inductance neglected)
//! duty = V / V_supply, clamped to [−1, 1]
//! ```
//!
//! `η` is applied as if the motor always drives the load (the usual simplification; a
//! back-driven gearbox loses power the other way). Non-finite inputs never produce a
//! non-finite duty: [`MotorSpec::voltage_to_duty`] maps them to 0 (motor off) and
//! reports saturation.

use std::f64::consts::TAU;

/// A parameter given to a constructor here is out of range.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum UnitsError {
    /// The named parameter must be finite and strictly positive.
    #[error("{name} must be finite and > 0, got {value}")]
    NotPositive {
        /// The parameter, e.g. `resistance_ohm`.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// The named parameter must be finite and non-zero.
    #[error("{name} must be finite and non-zero, got {value}")]
    ZeroOrNonFinite {
        /// The parameter, e.g. `gear_ratio`.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// The efficiency must lie in (0, 1].
    #[error("gear efficiency must be in (0, 1], got {0}")]
    Efficiency(f64),
}

fn positive(name: &'static str, value: f64) -> Result<f64, UnitsError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(UnitsError::NotPositive { name, value })
    }
}

fn nonzero(name: &'static str, value: f64) -> Result<f64, UnitsError> {
    if value.is_finite() && value != 0.0 {
        Ok(value)
    } else {
        Err(UnitsError::ZeroOrNonFinite { name, value })
    }
}

/// An incremental encoder on a motor shaft behind a gearbox (validated on construction).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EncoderSpec {
    counts_per_rev: f64,
    gear_ratio: f64,
}

impl EncoderSpec {
    /// `counts_per_rev`: counts per motor revolution after decoding (> 0).
    /// `gear_ratio`: motor revolutions per joint revolution (non-zero; negative = reversed).
    pub fn new(counts_per_rev: u32, gear_ratio: f64) -> Result<Self, UnitsError> {
        positive("counts_per_rev", f64::from(counts_per_rev))?;
        nonzero("gear_ratio", gear_ratio)?;
        Ok(Self {
            counts_per_rev: f64::from(counts_per_rev),
            gear_ratio,
        })
    }

    /// Joint angle of one count, rad (signed by the gear ratio's sign).
    pub fn rad_per_count(&self) -> f64 {
        TAU / (self.counts_per_rev * self.gear_ratio)
    }

    /// Joint angle in rad for a running count.
    pub fn counts_to_rad(&self, counts: i64) -> f64 {
        counts as f64 * self.rad_per_count()
    }

    /// Joint velocity in rad/s for a count rate in counts/s.
    pub fn count_rate_to_rad_per_s(&self, counts_per_s: f64) -> f64 {
        counts_per_s * self.rad_per_count()
    }

    /// The nearest count for a joint angle; `None` if the angle is not finite or the count
    /// would not fit in an `i64`.
    pub fn rad_to_counts(&self, q_rad: f64) -> Option<i64> {
        let c = (q_rad / self.rad_per_count()).round();
        // i64::MAX as f64 rounds up to 2^63, so the bound is exclusive.
        if c.is_finite() && c >= -(2f64.powi(63)) && c < 2f64.powi(63) {
            Some(c as i64)
        } else {
            None
        }
    }
}

/// The signed increment between two readings of a wrapping hardware counter that is `bits`
/// wide (1..=63), taking the shorter way round: the result lies in [−2^(bits−1), 2^(bits−1)).
/// Returns `None` for a width out of range. Bits above `bits` in the readings are ignored.
pub fn wrapped_count_delta(previous_raw: u64, current_raw: u64, bits: u32) -> Option<i64> {
    if !(1..=63).contains(&bits) {
        return None;
    }
    let modulus: u64 = 1u64 << bits;
    let mask = modulus - 1;
    let d = (current_raw.wrapping_sub(previous_raw)) & mask;
    let half = modulus >> 1;
    // In i128 so that 2^63 (bits = 63) is representable; the result lies in
    // [−2^(bits−1), 2^(bits−1)) and so fits an i64.
    let signed = if d >= half {
        i128::from(d) - i128::from(modulus)
    } else {
        i128::from(d)
    };
    i64::try_from(signed).ok()
}

/// A DC motor with gearbox and a PWM amplifier on a fixed supply (validated on construction).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorSpec {
    kt_nm_per_a: f64,
    resistance_ohm: f64,
    gear_ratio: f64,
    gear_efficiency: f64,
    supply_v: f64,
}

/// A PWM duty cycle in [−1, 1] and whether the request had to be limited to get it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Duty {
    /// The duty cycle, −1…1 (sign = direction); 0 for a non-finite request.
    pub duty: f64,
    /// The requested duty was outside −1…1 (or not finite) and was limited.
    pub saturated: bool,
}

impl MotorSpec {
    /// `kt_nm_per_a` > 0, `resistance_ohm` > 0, `gear_ratio` non-zero (motor rad per joint
    /// rad), `gear_efficiency` in (0, 1], `supply_v` > 0.
    pub fn new(
        kt_nm_per_a: f64,
        resistance_ohm: f64,
        gear_ratio: f64,
        gear_efficiency: f64,
        supply_v: f64,
    ) -> Result<Self, UnitsError> {
        positive("kt_nm_per_a", kt_nm_per_a)?;
        positive("resistance_ohm", resistance_ohm)?;
        nonzero("gear_ratio", gear_ratio)?;
        if !(gear_efficiency.is_finite() && gear_efficiency > 0.0 && gear_efficiency <= 1.0) {
            return Err(UnitsError::Efficiency(gear_efficiency));
        }
        positive("supply_v", supply_v)?;
        Ok(Self {
            kt_nm_per_a,
            resistance_ohm,
            gear_ratio,
            gear_efficiency,
            supply_v,
        })
    }

    /// Motor current in A that produces `torque_nm` at the joint.
    pub fn joint_torque_to_current_a(&self, torque_nm: f64) -> f64 {
        torque_nm / (self.gear_ratio * self.gear_efficiency * self.kt_nm_per_a)
    }

    /// Joint torque in N·m produced by a motor current in A.
    pub fn current_to_joint_torque_nm(&self, current_a: f64) -> f64 {
        current_a * self.kt_nm_per_a * self.gear_ratio * self.gear_efficiency
    }

    /// Terminal voltage in V that drives `current_a` while the joint turns at
    /// `joint_velocity_rad_s` (resistive drop plus back-EMF at motor speed N·q̇).
    pub fn current_to_voltage_v(&self, current_a: f64, joint_velocity_rad_s: f64) -> f64 {
        self.resistance_ohm * current_a + self.kt_nm_per_a * self.gear_ratio * joint_velocity_rad_s
    }

    /// PWM duty for a terminal voltage: `V / V_supply` limited to [−1, 1]. A non-finite
    /// voltage gives duty 0 (motor off) and `saturated = true`.
    pub fn voltage_to_duty(&self, voltage_v: f64) -> Duty {
        if !voltage_v.is_finite() {
            return Duty {
                duty: 0.0,
                saturated: true,
            };
        }
        let d = voltage_v / self.supply_v;
        Duty {
            duty: d.clamp(-1.0, 1.0),
            saturated: d.abs() > 1.0,
        }
    }

    /// Average terminal voltage in V for a duty cycle (duty limited to [−1, 1]; NaN → 0).
    pub fn duty_to_voltage_v(&self, duty: f64) -> f64 {
        if duty.is_nan() {
            0.0
        } else {
            duty.clamp(-1.0, 1.0) * self.supply_v
        }
    }

    /// The whole chain: joint torque and velocity → current → voltage → duty.
    pub fn joint_torque_to_duty(&self, torque_nm: f64, joint_velocity_rad_s: f64) -> Duty {
        let i = self.joint_torque_to_current_a(torque_nm);
        self.voltage_to_duty(self.current_to_voltage_v(i, joint_velocity_rad_s))
    }

    /// Supply voltage, V.
    pub fn supply_v(&self) -> f64 {
        self.supply_v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn one_joint_revolution_is_cpr_times_gear_counts() {
        let enc = EncoderSpec::new(4096, 50.0).unwrap();
        let counts_per_joint_rev = 4096 * 50;
        assert!(close(enc.counts_to_rad(counts_per_joint_rev), TAU));
        assert!(close(
            enc.counts_to_rad(-counts_per_joint_rev / 4),
            -TAU / 4.0
        ));
        assert!(close(enc.rad_per_count(), TAU / 204_800.0));
    }

    #[test]
    fn reversed_gear_flips_sign() {
        let fwd = EncoderSpec::new(2000, 10.0).unwrap();
        let rev = EncoderSpec::new(2000, -10.0).unwrap();
        assert!(close(fwd.counts_to_rad(1234), -rev.counts_to_rad(1234)));
        assert_eq!(rev.rad_to_counts(rev.counts_to_rad(-77)), Some(-77));
    }

    #[test]
    fn counts_round_trip_and_quantisation() {
        let enc = EncoderSpec::new(1024, 3.5).unwrap();
        for c in [-1_000_000i64, -3, 0, 1, 17, 999_999] {
            assert_eq!(enc.rad_to_counts(enc.counts_to_rad(c)), Some(c));
        }
        // An angle between two counts rounds to the nearer one: the error is ≤ half a count.
        let q = 0.123_456_7;
        let c = enc.rad_to_counts(q).unwrap();
        assert!((enc.counts_to_rad(c) - q).abs() <= 0.5 * enc.rad_per_count() + 1e-15);
        assert_eq!(enc.rad_to_counts(f64::NAN), None);
        assert_eq!(enc.rad_to_counts(f64::INFINITY), None);
        assert_eq!(enc.rad_to_counts(1e300), None);
    }

    #[test]
    fn velocity_scales_like_position() {
        let enc = EncoderSpec::new(4000, 20.0).unwrap();
        assert!(close(enc.count_rate_to_rad_per_s(80_000.0), TAU));
    }

    #[test]
    fn bad_encoder_parameters_are_errors() {
        assert!(EncoderSpec::new(0, 1.0).is_err());
        assert!(EncoderSpec::new(100, 0.0).is_err());
        assert!(EncoderSpec::new(100, f64::NAN).is_err());
    }

    #[test]
    fn wrap_delta_takes_the_short_way() {
        assert_eq!(wrapped_count_delta(65_535, 2, 16), Some(3));
        assert_eq!(wrapped_count_delta(2, 65_535, 16), Some(-3));
        assert_eq!(wrapped_count_delta(100, 150, 16), Some(50));
        assert_eq!(wrapped_count_delta(0, 32_768, 16), Some(-32_768));
        assert_eq!(wrapped_count_delta(0, 32_767, 16), Some(32_767));
        // Upper garbage bits are ignored.
        assert_eq!(wrapped_count_delta(0x1_0000 + 5, 0xF_0000 + 9, 16), Some(4));
        assert_eq!(wrapped_count_delta(u32::MAX as u64, 0, 32), Some(1));
        assert_eq!(wrapped_count_delta(0, 1, 0), None);
        assert_eq!(wrapped_count_delta(0, 1, 64), None);
        assert_eq!(wrapped_count_delta(0, u64::MAX, 63), Some(-1));
    }

    fn motor() -> MotorSpec {
        MotorSpec::new(0.05, 1.2, 30.0, 0.8, 24.0).unwrap()
    }

    #[test]
    fn torque_current_round_trip() {
        let m = motor();
        for tau in [-40.0, -1.0, 0.0, 0.5, 12.0] {
            let i = m.joint_torque_to_current_a(tau);
            assert!(close(m.current_to_joint_torque_nm(i), tau));
        }
        // 1.2 N·m at the joint through 30:1 at 80 % is 0.05 N·m at the motor → 1 A.
        assert!(close(
            m.joint_torque_to_current_a(1.2),
            1.2 / (30.0 * 0.8 * 0.05)
        ));
        assert!(close(m.joint_torque_to_current_a(1.2), 1.0));
    }

    #[test]
    fn voltage_adds_back_emf() {
        let m = motor();
        let stalled = m.current_to_voltage_v(2.0, 0.0);
        assert!(close(stalled, 2.0 * 1.2));
        // At 1 rad/s joint speed the motor turns 30 rad/s: back-EMF 30 · 0.05 = 1.5 V.
        assert!(close(
            m.current_to_voltage_v(2.0, 1.0) - stalled,
            30.0 * 0.05
        ));
    }

    #[test]
    fn duty_saturates_and_never_goes_non_finite() {
        let m = motor();
        assert_eq!(
            m.voltage_to_duty(12.0),
            Duty {
                duty: 0.5,
                saturated: false
            }
        );
        let sat = m.voltage_to_duty(-100.0);
        assert_eq!(sat.duty, -1.0);
        assert!(sat.saturated);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let d = m.voltage_to_duty(bad);
            assert_eq!(d.duty, 0.0);
            assert!(d.saturated);
        }
        let chain = m.joint_torque_to_duty(1.2, 0.0);
        assert!(close(chain.duty, 1.2 / 24.0));
        assert!(close(m.duty_to_voltage_v(chain.duty), 1.2));
        assert_eq!(m.duty_to_voltage_v(f64::NAN), 0.0);
        assert_eq!(m.duty_to_voltage_v(3.0), m.supply_v());
    }

    #[test]
    fn bad_motor_parameters_are_errors() {
        assert!(MotorSpec::new(0.0, 1.0, 1.0, 1.0, 12.0).is_err());
        assert!(MotorSpec::new(0.1, -1.0, 1.0, 1.0, 12.0).is_err());
        assert!(MotorSpec::new(0.1, 1.0, 0.0, 1.0, 12.0).is_err());
        assert!(MotorSpec::new(0.1, 1.0, 1.0, 1.5, 12.0).is_err());
        assert!(MotorSpec::new(0.1, 1.0, 1.0, 1.0, f64::INFINITY).is_err());
    }
}
