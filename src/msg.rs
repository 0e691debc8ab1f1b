//! The robot's message types, generated at build time from `lcmtypes/*.lcm` into
//! OUT_DIR by `lcmgen` (never checked in), plus channel naming.

#[allow(non_camel_case_types, non_snake_case, clippy::all)]
pub mod lcmtypes {
    include!(concat!(env!("OUT_DIR"), "/lcmtypes/mod.rs"));
}

pub use lcmgen::runtime::Message;
pub use lcmtypes::spine::{
    deputy_info_t, deputy_orders_t, deputy_proc_info_t, deputy_proc_order_t, encoder_t, estop_t,
    joint_state_t, motor_command_t, setpoint_t, status_t,
};

/// The `.lcm` sources of spine's own message types, built in so that tools work anywhere
/// (`spine log`, `spine spy`, the fuzz targets).
pub const LCM_SOURCES: &[(&str, &str)] = &[
    (
        "lcmtypes/joint_state_t.lcm",
        include_str!("../lcmtypes/joint_state_t.lcm"),
    ),
    (
        "lcmtypes/motor_command_t.lcm",
        include_str!("../lcmtypes/motor_command_t.lcm"),
    ),
    (
        "lcmtypes/setpoint_t.lcm",
        include_str!("../lcmtypes/setpoint_t.lcm"),
    ),
    (
        "lcmtypes/status_t.lcm",
        include_str!("../lcmtypes/status_t.lcm"),
    ),
    (
        "lcmtypes/encoder_t.lcm",
        include_str!("../lcmtypes/encoder_t.lcm"),
    ),
    (
        "lcmtypes/estop_t.lcm",
        include_str!("../lcmtypes/estop_t.lcm"),
    ),
    (
        "lcmtypes/deputy_t.lcm",
        include_str!("../lcmtypes/deputy_t.lcm"),
    ),
    (
        "lcmtypes/signed_t.lcm",
        include_str!("../lcmtypes/signed_t.lcm"),
    ),
];

/// Channel names for one robot: `<PREFIX>/JOINT_STATE` etc., with the prefix being the
/// robot name in upper case unless overridden.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Channels {
    pub prefix: String,
}

impl Channels {
    pub fn for_robot(robot: &str) -> Channels {
        Channels {
            prefix: robot.to_ascii_uppercase(),
        }
    }
    pub fn joint_state(&self) -> String {
        format!("{}/JOINT_STATE", self.prefix)
    }
    pub fn encoder(&self) -> String {
        format!("{}/ENCODER", self.prefix)
    }
    pub fn motor_command(&self) -> String {
        format!("{}/MOTOR_COMMAND", self.prefix)
    }
    pub fn setpoint(&self) -> String {
        format!("{}/SETPOINT", self.prefix)
    }
    pub fn estop(&self) -> String {
        format!("{}/ESTOP", self.prefix)
    }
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
    #[test]
    fn lcm_sources_cover_every_lcm_file() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("lcmtypes");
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
