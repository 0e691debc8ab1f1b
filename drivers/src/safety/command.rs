//! The command as the supervisor sees it: a plain struct the driver fills from an incoming
//! `motor_command_t`, with the local receipt time passed alongside.

/// What the values of a command mean. The numeric codes are the ones `motor_command_t`'s
/// `mode` field must carry; any other code is [`CommandMode::Unknown`] and is rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CommandMode {
    /// Code 0: motors off; `values` may be empty.
    Disabled,
    /// Code 1: joint torques, N·m.
    Torque,
    /// Code 2: motor currents, A. Not supported by the simulated backends: rejected.
    Current,
    /// Code 3: motor voltages, V. Not supported by the simulated backends: rejected.
    Voltage,
    /// Code 4: velocities, rad/s (m/s for wheels).
    Velocity,
    /// Code 5: accelerations, rad/s² (m/s² for wheels).
    Acceleration,
    /// Code 6: the acceleration inner loop: `values` = u0 (N·m), plus `k4` and `qdd_ref`.
    AccelLoop,
    /// Any other code.
    Unknown(i32),
}

impl CommandMode {
    /// `motor_command_t.mode` code of [`CommandMode::Disabled`].
    pub const DISABLED: i32 = 0;
    /// `motor_command_t.mode` code of [`CommandMode::Torque`].
    pub const TORQUE: i32 = 1;
    /// `motor_command_t.mode` code of [`CommandMode::Current`].
    pub const CURRENT: i32 = 2;
    /// `motor_command_t.mode` code of [`CommandMode::Voltage`].
    pub const VOLTAGE: i32 = 3;
    /// `motor_command_t.mode` code of [`CommandMode::Velocity`].
    pub const VELOCITY: i32 = 4;
    /// `motor_command_t.mode` code of [`CommandMode::Acceleration`].
    pub const ACCELERATION: i32 = 5;
    /// `motor_command_t.mode` code of [`CommandMode::AccelLoop`].
    pub const ACCEL_LOOP: i32 = 6;

    /// Total: unknown codes map to `Unknown(code)`.
    pub fn from_code(code: i32) -> Self {
        match code {
            Self::DISABLED => Self::Disabled,
            Self::TORQUE => Self::Torque,
            Self::CURRENT => Self::Current,
            Self::VOLTAGE => Self::Voltage,
            Self::VELOCITY => Self::Velocity,
            Self::ACCELERATION => Self::Acceleration,
            Self::ACCEL_LOOP => Self::AccelLoop,
            other => Self::Unknown(other),
        }
    }

    /// The wire code.
    pub fn code(self) -> i32 {
        match self {
            Self::Disabled => Self::DISABLED,
            Self::Torque => Self::TORQUE,
            Self::Current => Self::CURRENT,
            Self::Voltage => Self::VOLTAGE,
            Self::Velocity => Self::VELOCITY,
            Self::Acceleration => Self::ACCELERATION,
            Self::AccelLoop => Self::ACCEL_LOOP,
            Self::Unknown(c) => c,
        }
    }
}

/// One incoming motor command, decoded but not yet trusted.
#[derive(Clone, Debug, PartialEq)]
pub struct IncomingCommand {
    /// The sending controller's id.
    pub source_id: i64,
    /// The sender's sequence number; must increase per source.
    pub seq: i64,
    /// The sender's own time stamp, µs. Recorded only: the watchdog uses the LOCAL
    /// receipt time, because the sender's clock may be on another machine.
    pub utime_us: i64,
    /// The sequence number of the driver state this command answers.
    pub answers_state_seq: i64,
    /// The driver run (session) id the sender read from the driver's state.
    pub session_id: i64,
    /// What `values` mean.
    pub mode: CommandMode,
    /// One value per actuator (may be empty in `Disabled` mode).
    pub values: Vec<f64>,
    /// Accel-loop gain per actuator (kg·m²); empty or ignored in other modes.
    pub k4: Vec<f64>,
    /// Accel-loop reference q̈* per actuator (rad/s²); empty or ignored in other modes.
    pub qdd_ref: Vec<f64>,
}

impl IncomingCommand {
    /// True if every floating-point field is finite.
    pub fn all_finite(&self) -> bool {
        self.values
            .iter()
            .chain(&self.k4)
            .chain(&self.qdd_ref)
            .all(|x| x.is_finite())
    }
}

/// A per-run nonce for `session_id` from some entropy (e.g. boot time in ns XOR the pid):
/// a SplitMix64 mix, forced positive and never 0, so that a sender that leaves the field
/// at 0 can never match a live session.
pub fn session_nonce(entropy: u64) -> i64 {
    let mut z = entropy.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    let positive = (z >> 1) as i64; // < 2^63, so the cast is exact and ≥ 0
    if positive == 0 {
        1
    } else {
        positive
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_codes_round_trip() {
        for code in -3..10 {
            assert_eq!(CommandMode::from_code(code).code(), code);
        }
        assert_eq!(CommandMode::from_code(6), CommandMode::AccelLoop);
        assert_eq!(CommandMode::from_code(99), CommandMode::Unknown(99));
    }

    #[test]
    fn nonce_is_positive_and_differs() {
        let a = session_nonce(0);
        let b = session_nonce(1);
        assert!(a > 0 && b > 0);
        assert_ne!(a, b);
        assert!((0..1000).map(session_nonce).all(|n| n > 0));
    }
}
