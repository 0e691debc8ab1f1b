//! The robot's message types, generated at build time from `lcmtypes/*.lcm` into
//! OUT_DIR by `spine-lcmgen` (never checked in), channel naming, the law inputs a
//! command names, and the clock every `utime` field is stamped with. Pure: no liblcm.

#![forbid(unsafe_code)]

/// The generated types, one module per LCM package (`lcmtypes::spine::joint_state_t`);
/// their docs come from the comments of the `.lcm` files.
#[allow(non_camel_case_types, non_snake_case, clippy::all)]
pub mod lcmtypes {
    include!(concat!(env!("OUT_DIR"), "/lcmtypes/mod.rs"));
}

pub use lcmtypes::spine::{
    deputy_info_t, deputy_orders_t, deputy_proc_info_t, deputy_proc_order_t, encoder_t, estop_t,
    joint_state_t, motor_command_t, setpoint_t, status_t,
};
pub use spine_lcmgen::runtime::Message;

/// The `.lcm` sources of spine's own message types, built in so that tools work anywhere
/// (`spine log`, `spine spy`, the fuzz targets).
pub const LCM_SOURCES: &[(&str, &str)] = &[
    (
        "lcmtypes/joint_state_t.lcm",
        include_str!("../../lcmtypes/joint_state_t.lcm"),
    ),
    (
        "lcmtypes/motor_command_t.lcm",
        include_str!("../../lcmtypes/motor_command_t.lcm"),
    ),
    (
        "lcmtypes/setpoint_t.lcm",
        include_str!("../../lcmtypes/setpoint_t.lcm"),
    ),
    (
        "lcmtypes/status_t.lcm",
        include_str!("../../lcmtypes/status_t.lcm"),
    ),
    (
        "lcmtypes/encoder_t.lcm",
        include_str!("../../lcmtypes/encoder_t.lcm"),
    ),
    (
        "lcmtypes/estop_t.lcm",
        include_str!("../../lcmtypes/estop_t.lcm"),
    ),
    (
        "lcmtypes/deputy_t.lcm",
        include_str!("../../lcmtypes/deputy_t.lcm"),
    ),
    (
        "lcmtypes/signed_t.lcm",
        include_str!("../../lcmtypes/signed_t.lcm"),
    ),
];

/// Wall-clock microseconds since the UNIX epoch: the `utime` of every message.
pub fn now_utime() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_micros()).unwrap_or(i64::MAX))
}

/// Fingerprint of the `motor_command_t` of spine before commands named their law's inputs
/// ([`LawInputs`]). This spine cannot decode those commands; the log tools and offline
/// replay name them instead of calling them unknown.
pub const PRE_INPUTS_COMMAND_FINGERPRINT: u64 = 0xd63b_3f7d_c6c9_fc05;

/// The inputs a `motor_command_t` says its law was given besides the state it answers
/// (its `reference` … `dt_s` fields): enough for offline replay to feed the law exactly
/// these, whatever order a logger saw the states and setpoints in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LawInputs {
    /// One of `motor_command_t::REF_*`.
    pub reference: i8,
    /// `source_id` of the setpoint sample used (0 when holding).
    pub setpoint_source_id: i64,
    /// `seq` of that sample, or, for `REF_HOLD`, of the joint state held.
    pub setpoint_seq: i64,
    /// `t_s` of that sample, s (NaN when holding).
    pub setpoint_t_s: f64,
    /// How far the sample was extrapolated, s.
    pub extrapolation_s: f64,
    /// Trajectory time of the answered state, s (NaN when holding).
    pub t_s: f64,
    /// Time step the law was given, s.
    pub dt_s: f64,
}

impl LawInputs {
    /// Holding the position of joint state `held_seq` (no setpoint yet).
    pub fn hold(held_seq: i64, dt_s: f64) -> LawInputs {
        LawInputs {
            reference: motor_command_t::REF_HOLD,
            setpoint_source_id: 0,
            setpoint_seq: held_seq,
            setpoint_t_s: f64::NAN,
            extrapolation_s: 0.0,
            t_s: f64::NAN,
            dt_s,
        }
    }

    /// The inputs `c` names.
    pub fn of(c: &motor_command_t) -> LawInputs {
        LawInputs {
            reference: c.reference,
            setpoint_source_id: c.setpoint_source_id,
            setpoint_seq: c.setpoint_seq,
            setpoint_t_s: c.setpoint_t_s,
            extrapolation_s: c.extrapolation_s,
            t_s: c.t_s,
            dt_s: c.dt_s,
        }
    }

    /// Writes these inputs into `c`.
    pub fn write_to(&self, c: &mut motor_command_t) {
        c.reference = self.reference;
        c.setpoint_source_id = self.setpoint_source_id;
        c.setpoint_seq = self.setpoint_seq;
        c.setpoint_t_s = self.setpoint_t_s;
        c.extrapolation_s = self.extrapolation_s;
        c.t_s = self.t_s;
        c.dt_s = self.dt_s;
    }
}

/// Channel names for one robot: `<PREFIX>/JOINT_STATE` etc., with the prefix being the
/// robot name in upper case unless overridden.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Channels {
    /// What every channel name starts with (`ARM3` in `ARM3/JOINT_STATE`).
    pub prefix: String,
}

impl Channels {
    /// The channels of robot `robot`: its name in upper case as the prefix.
    pub fn for_robot(robot: &str) -> Channels {
        Channels {
            prefix: robot.to_ascii_uppercase(),
        }
    }
    /// Driver -> controller: `joint_state_t`, once per driver period.
    pub fn joint_state(&self) -> String {
        format!("{}/JOINT_STATE", self.prefix)
    }
    /// Driver -> anyone: raw `encoder_t` readings.
    pub fn encoder(&self) -> String {
        format!("{}/ENCODER", self.prefix)
    }
    /// Controller -> driver: `motor_command_t`.
    pub fn motor_command(&self) -> String {
        format!("{}/MOTOR_COMMAND", self.prefix)
    }
    /// Brain -> controller: `setpoint_t`.
    pub fn setpoint(&self) -> String {
        format!("{}/SETPOINT", self.prefix)
    }
    /// Anyone -> all drivers: `estop_t`.
    pub fn estop(&self) -> String {
        format!("{}/ESTOP", self.prefix)
    }
    /// Every process -> anyone: the `status_t` heartbeat of the process of role `role`
    /// (`driver`, `controller`, ...).
    pub fn status(&self, role: &str) -> String {
        format!("{}/STATUS/{}", self.prefix, role)
    }
    /// Sheriff -> deputies (prefix SPINE by default).
    pub fn deputy_orders(&self) -> String {
        format!("{}/DEPUTY/ORDERS", self.prefix)
    }
    /// Deputies -> sheriff.
    pub fn deputy_info(&self) -> String {
        format!("{}/DEPUTY/INFO", self.prefix)
    }
    /// Regex matching every channel of this robot.
    pub fn all(&self) -> String {
        format!("{}/.*", regex::escape(&self.prefix))
    }
}

#[cfg(test)]
mod tests {
    use super::{joint_state_t, motor_command_t, Message};

    #[test]
    fn encode_checks_every_length_before_writing_and_then_appends() {
        // the last array is one short: refused, the buffer's bytes stay as they were
        let mut c = motor_command_t {
            num_joints: 2,
            value: vec![1.0, 2.0],
            num_inner: 2,
            k4: vec![3.0, 4.0],
            qdd_ref: vec![5.0],
            ..Default::default()
        };
        let mut buf = vec![9, 9];
        let e = c.encode_into(&mut buf).expect_err("qdd_ref is short");
        assert!(
            e.to_string().contains("spine.motor_command_t.qdd_ref"),
            "{e}"
        );
        assert_eq!(buf, [9, 9]);
        c.qdd_ref.push(6.0);
        c.encode_into(&mut buf).expect("consistent now");
        assert_eq!(buf[..2], [9, 9]);
        assert_eq!(buf.len(), 2 + c.encoded_size());
        assert_eq!(motor_command_t::decode(&buf[2..]), Ok(c));

        let mut s = joint_state_t {
            num_joints: 1,
            names: vec!["j".into()],
            position: vec![0.5],
            velocity: vec![0.0],
            acceleration: vec![0.0],
            effort: vec![1.0],
            status: vec![],
            ..Default::default()
        };
        let mut out = [7u8; 128];
        assert!(s.encode_to_slice(&mut out).is_err(), "status is short");
        assert!(out.iter().all(|&b| b == 7), "nothing written");
        s.status.push(joint_state_t::STATUS_OK);
        let n = s.encode_to_slice(&mut out).expect("fits");
        assert_eq!(out[..n], s.encode().expect("encode")[..]);
        assert!(out[n..].iter().all(|&b| b == 7), "the rest untouched");
    }

    #[test]
    fn lcm_sources_cover_every_lcm_file() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../lcmtypes");
        for e in std::fs::read_dir(&dir).expect("lcmtypes/") {
            let name = format!(
                "lcmtypes/{}",
                e.expect("entry").file_name().to_string_lossy()
            );
            if name.ends_with(".lcm") {
                assert!(
                    super::LCM_SOURCES.iter().any(|(n, _)| *n == name),
                    "{name} is missing from LCM_SOURCES"
                );
            }
        }
    }
}
