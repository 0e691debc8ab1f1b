//! The per-channel and per-actuator unit conversions of a [`HardwareConfig`], shared by
//! the real backends ([`crate::serial`], [`crate::linux`]) and the emulated board
//! ([`crate::board`]) so that each is written once:
//!
//! - [`EncoderChannels`]: raw counter readings → running counts → joint position (rad
//!   or m) and count rates → joint velocity, one [`ChannelState`] per `[[channel]]`;
//! - [`Actuators`]: one [`MotorSpec`] per `[[actuator]]` and the joint it drives, for
//!   joint torque → motor current or PWM duty (with that joint's back-EMF) and motor
//!   current → joint effort.
//!
//! The formulas live in [`crate::units`]; this module only applies them channel by
//! channel. Slices given here are in channel (= joint) or actuator order; a value past
//! the end of the shorter side is ignored and a missing joint velocity counts as 0.

use crate::backend::EncoderReading;
use crate::error::DriverError;
use crate::hardware::{ChannelState, HardwareConfig};
use crate::units::{Duty, MotorSpec};

/// The encoder channels of a hardware config, in joint order.
#[derive(Clone, Debug)]
pub struct EncoderChannels {
    channels: Vec<ChannelState>,
}

impl EncoderChannels {
    /// One channel per `[[channel]]` of `hw`; a bad channel is a config error naming it.
    pub fn new(hw: &HardwareConfig) -> Result<Self, DriverError> {
        let channels = hw
            .channels
            .iter()
            .map(ChannelState::new)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| DriverError::Config(e.to_string()))?;
        Ok(EncoderChannels { channels })
    }

    /// Number of channels.
    pub fn len(&self) -> usize {
        self.channels.len()
    }

    /// True if there are no channels.
    pub fn is_empty(&self) -> bool {
        self.channels.is_empty()
    }

    /// The channels, in joint order.
    pub fn iter(&self) -> std::slice::Iter<'_, ChannelState> {
        self.channels.iter()
    }

    /// Forgets every channel's counter history (at `open`).
    pub fn restart(&mut self) {
        self.channels.iter_mut().for_each(ChannelState::restart);
    }

    /// Every counter was reset under us (board reboot): positions continue from here.
    pub fn rebase(&mut self) {
        self.channels.iter_mut().for_each(ChannelState::rebase);
    }

    /// Feeds one raw counter reading to `channel`; its running count, `None` if there is
    /// no such channel.
    pub fn update(&mut self, channel: usize, raw: u64) -> Option<i64> {
        self.channels.get_mut(channel).map(|c| c.update(raw))
    }

    /// Running (unwrapped) counts per channel.
    pub fn running_counts(&self) -> Vec<i64> {
        self.channels.iter().map(ChannelState::total).collect()
    }

    /// Joint positions, rad (or m), per channel.
    pub fn positions(&self) -> Vec<f64> {
        let mut v = Vec::new();
        self.positions_into(&mut v);
        v
    }

    /// [`Self::positions`] into a reused buffer (no allocation once it is big enough).
    pub fn positions_into(&self, out: &mut Vec<f64>) {
        out.clear();
        out.extend(self.channels.iter().map(ChannelState::position));
    }

    /// Joint velocities, rad/s (or m/s), for count rates in counts/s, per channel.
    pub fn velocities(&self, counts_per_s: &[f64]) -> Vec<f64> {
        let mut v = Vec::new();
        self.velocities_into(counts_per_s, &mut v);
        v
    }

    /// [`Self::velocities`] into a reused buffer.
    pub fn velocities_into(&self, counts_per_s: &[f64], out: &mut Vec<f64>) {
        out.clear();
        out.extend(
            self.channels
                .iter()
                .zip(counts_per_s)
                .map(|(c, r)| c.velocity(*r)),
        );
    }

    /// Every channel as an [`EncoderReading`].
    pub fn readings(&self) -> Vec<EncoderReading> {
        self.channels.iter().map(ChannelState::reading).collect()
    }

    /// [`Self::readings`] into a reused buffer (no allocation once it holds every channel
    /// with its joint name).
    pub fn readings_into(&self, out: &mut Vec<EncoderReading>) {
        out.truncate(self.channels.len());
        for (i, c) in self.channels.iter().enumerate() {
            match out.get_mut(i) {
                Some(r) => c.reading_into(r),
                None => out.push(c.reading()),
            }
        }
    }
}

/// The actuators of a hardware config: motor models and the joint each drives.
#[derive(Clone, Debug)]
pub struct Actuators {
    motors: Vec<MotorSpec>,
    /// Joint index driven by each actuator, if it drives one directly.
    joint: Vec<Option<usize>>,
}

impl Actuators {
    /// One motor per `[[actuator]]` of `hw`; a bad actuator is a config error naming it.
    pub fn new(hw: &HardwareConfig) -> Result<Self, DriverError> {
        let motors = hw
            .actuators
            .iter()
            .map(|a| a.motor())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| DriverError::Config(e.to_string()))?;
        let joint = hw
            .actuators
            .iter()
            .map(|a| a.joint.as_ref().and_then(|j| hw.joint_index(j)))
            .collect();
        Ok(Actuators { motors, joint })
    }

    /// Number of actuators.
    pub fn len(&self) -> usize {
        self.motors.len()
    }

    /// True if there are no actuators.
    pub fn is_empty(&self) -> bool {
        self.motors.is_empty()
    }

    /// The motor models, in actuator order.
    pub fn motors(&self) -> &[MotorSpec] {
        &self.motors
    }

    /// The velocity of the joint `actuator` drives, from joint velocities in rad/s
    /// (0 if it drives none).
    pub fn joint_velocity_rad_s(&self, actuator: usize, joint_velocity_rad_s: &[f64]) -> f64 {
        self.joint
            .get(actuator)
            .copied()
            .flatten()
            .and_then(|j| joint_velocity_rad_s.get(j).copied())
            .unwrap_or(0.0)
    }

    /// Motor currents, A, for joint torques in N·m, per actuator.
    pub fn torques_to_current_a(&self, torque_nm: &[f64]) -> Vec<f64> {
        torque_nm
            .iter()
            .zip(&self.motors)
            .map(|(tau, m)| m.joint_torque_to_current_a(*tau))
            .collect()
    }

    /// PWM duties for joint torques in N·m, each with the back-EMF of the joint its
    /// actuator drives (`joint_velocity_rad_s` in joint order), per actuator.
    pub fn torques_to_duty(&self, torque_nm: &[f64], joint_velocity_rad_s: &[f64]) -> Vec<Duty> {
        torque_nm
            .iter()
            .zip(&self.motors)
            .enumerate()
            .map(|(i, (tau, m))| {
                m.joint_torque_to_duty(*tau, self.joint_velocity_rad_s(i, joint_velocity_rad_s))
            })
            .collect()
    }

    /// Joint efforts, N·m, of `n_joints` joints from motor currents in A (per actuator);
    /// a joint no actuator drives has 0, and where two drive one joint the later wins.
    pub fn joint_efforts_nm(&self, current_a: &[f64], n_joints: usize) -> Vec<f64> {
        let mut effort = Vec::new();
        self.joint_efforts_nm_into(current_a, n_joints, &mut effort);
        effort
    }

    /// [`Self::joint_efforts_nm`] into a reused buffer.
    pub fn joint_efforts_nm_into(&self, current_a: &[f64], n_joints: usize, out: &mut Vec<f64>) {
        out.clear();
        out.resize(n_joints, 0.0);
        for ((m, j), i) in self.motors.iter().zip(&self.joint).zip(current_a) {
            if let Some(e) = j.and_then(|j| out.get_mut(j)) {
                *e = m.current_to_joint_torque_nm(*i);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hw() -> HardwareConfig {
        HardwareConfig::from_toml_str(
            r#"
robot = "r"
joints = ["a", "b"]
[[channel]]
joint = "a"
counts_per_rev = 4000
counter_bits = 16
offset_rad = 0.25
[[channel]]
joint = "b"
counts_per_rev = 1000
gear_ratio = -2.0
counter_bits = 32
metres_per_rad = 0.1
[[actuator]]
name = "ma"
joint = "b"
kt_nm_per_a = 0.05
resistance_ohm = 1.2
gear_ratio = 30.0
gear_efficiency = 0.8
supply_v = 24.0
limit = 5.0
[[actuator]]
name = "free"
kt_nm_per_a = 0.1
resistance_ohm = 2.0
gear_ratio = 10.0
supply_v = 12.0
limit = 5.0
"#,
        )
        .unwrap()
    }

    #[test]
    fn channels_convert_counts_to_joint_units() {
        let mut ch = EncoderChannels::new(&hw()).unwrap();
        assert_eq!(ch.len(), 2);
        assert_eq!(ch.update(0, 1000), Some(1000));
        assert_eq!(ch.update(1, 500), Some(500));
        assert_eq!(ch.update(2, 1), None);
        assert_eq!(ch.running_counts(), vec![1000, 500]);
        let q = ch.positions();
        let tau = std::f64::consts::TAU;
        assert!((q[0] - (0.25 + tau / 4.0)).abs() < 1e-12, "{q:?}");
        // reversed 2:1 gear and a 0.1 m wheel: half a shaft turn is −π/2 · 0.1 m
        assert!((q[1] + tau / 4.0 * 0.1).abs() < 1e-12, "{q:?}");
        let v = ch.velocities(&[4000.0, 1000.0]);
        assert!((v[0] - tau).abs() < 1e-12 && (v[1] + tau / 2.0 * 0.1).abs() < 1e-12);
        ch.restart();
        assert_eq!(ch.running_counts(), vec![0, 0]);
        assert_eq!(ch.readings()[1].joint, "b");
    }

    #[test]
    fn actuators_use_their_own_joint_for_back_emf_and_effort() {
        let h = hw();
        let act = Actuators::new(&h).unwrap();
        let m = act.motors()[0];
        assert_eq!(act.joint_velocity_rad_s(0, &[5.0, 2.0]), 2.0);
        assert_eq!(act.joint_velocity_rad_s(1, &[5.0, 2.0]), 0.0);
        assert_eq!(act.joint_velocity_rad_s(0, &[5.0]), 0.0);
        let d = act.torques_to_duty(&[1.2, 0.5], &[5.0, 2.0]);
        assert_eq!(d[0], m.joint_torque_to_duty(1.2, 2.0));
        assert_eq!(d[1], act.motors()[1].joint_torque_to_duty(0.5, 0.0));
        assert_ne!(d[0], m.joint_torque_to_duty(1.2, 0.0));
        let i = act.torques_to_current_a(&[1.2, 0.5]);
        assert!((i[0] - 1.0).abs() < 1e-12);
        let e = act.joint_efforts_nm(&[1.0, 3.0], 2);
        assert_eq!(e[0], 0.0);
        assert!((e[1] - 1.2).abs() < 1e-12, "{e:?}");
    }

    #[test]
    fn bad_sections_are_config_errors() {
        let mut h = hw();
        h.actuators[1].supply_v = -1.0;
        let e = Actuators::new(&h).unwrap_err();
        assert!(e.to_string().contains("actuator free"), "{e}");
        let mut h = hw();
        h.channels[0].counts_per_rev = 0;
        let e = EncoderChannels::new(&h).unwrap_err();
        assert!(e.to_string().contains("channel a"), "{e}");
    }
}
