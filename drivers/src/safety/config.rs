//! The supervisor's configuration (deserialised from TOML) and its validation against the
//! driver's dimensions.
//!
//! ```toml
//! period_us = 1000            # optional: driver period, µs (`spine driver` sets it from --rate-hz)
//! watchdog_periods = 20       # N: no fresh accepted command within N periods → safe mode
//! safe_mode = "hold"          # or "zero_torque"
//! effort_limit = [250.0, 150.0, 50.0]  # N·m per ACTUATOR (clamped, see README)
//! velocity_limit = [6.0, 6.0, 8.0]     # rad/s per JOINT (measured; exceeded → SafeLimit)
//! position_min = [-3.5, -3.5, -3.5]    # rad per JOINT (measured; `-inf` = unbounded)
//! position_max = [3.5, 3.5, 3.5]
//! hold_kp = [600.0, 400.0, 100.0]      # N·m/rad, required for safe_mode = "hold"
//! hold_kd = [60.0, 40.0, 10.0]         # N·m·s/rad
//! # optional:
//! accept_sources = [7]                 # only these controller ids may command
//! conflict_latch_us = 500000           # how long a two-source conflict holds safe mode
//! max_answer_lag = 20                  # states; default = watchdog_periods
//! acceleration_limit = [50.0, 50.0, 50.0]    # per actuator; enables acceleration & accel-loop modes
//! velocity_command_limit = [5.0, 5.0, 5.0]   # per actuator; enables velocity mode
//! k4_max = [40.0, 40.0, 20.0]                # per actuator; enables (with acceleration_limit) accel-loop mode
//! ```
//!
//! Actuator and joint counts can differ: the balancer has 2 wheel actuators and 4 measured
//! joints (x, θ1, θ2, ψ). Effort, acceleration, velocity-command and K4 limits are per
//! actuator; velocity and position limits apply to the measured joints.

use serde::{Deserialize, Serialize};

/// What the driver applies whenever it is not applying a controller's command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SafeMode {
    /// Motors unpowered: `ActuatorCommand::Disabled`.
    ZeroTorque,
    /// A PD hold at the position latched on entering safe mode (clamped into the position
    /// window), `τ = Kp (q_hold − q) − Kd q̇`, clamped to the effort limits. No gravity
    /// compensation: the joints sag by about g(q)/Kp. Needs actuators == joints.
    Hold,
}

/// Actuator and measured-joint counts of the driven robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Dims {
    /// Inputs a command carries (`values.len()`).
    pub actuators: usize,
    /// Joints in the measured state (`JointSample::position.len()`).
    pub joints: usize,
}

/// Default conflict latch: 0.5 s.
pub const DEFAULT_CONFLICT_LATCH_US: i64 = 500_000;

fn default_conflict_latch_us() -> i64 {
    DEFAULT_CONFLICT_LATCH_US
}

fn default_period_us() -> i64 {
    1000
}

/// The supervisor's settings. See the module docs for a TOML example.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    /// Driver period, µs (> 0). Optional in the file (default 1000): `spine driver`
    /// replaces it with its own period, 1e6 / `--rate-hz`; code that runs a
    /// [`super::Supervisor`] directly sets it.
    #[serde(default = "default_period_us")]
    pub period_us: i64,
    /// Watchdog length N in periods (≥ 1).
    pub watchdog_periods: u32,
    /// Zero torque or hold.
    pub safe_mode: SafeMode,
    /// Largest |torque| per actuator, N·m (finite, > 0). Commands are clamped to it.
    pub effort_limit: Vec<f64>,
    /// Largest measured |q̇| per joint, rad/s (or m/s) (> 0, `inf` allowed).
    pub velocity_limit: Vec<f64>,
    /// Measured position window per joint, rad (or m): its lower end; `-inf` allowed,
    /// below `position_max`. Leaving the window latches [`SafeLimit`](super::Mode::SafeLimit).
    pub position_min: Vec<f64>,
    /// The window's upper end per joint, rad (or m); `inf` allowed.
    pub position_max: Vec<f64>,
    /// If given, commands from any other source id are rejected.
    #[serde(default)]
    pub accept_sources: Option<Vec<i64>>,
    /// How long a conflict (two sources commanding within the watchdog window) keeps
    /// the driver in safe mode after the last command that still saw two live sources,
    /// µs (≥ 0). After it, a fresh command is needed.
    #[serde(default = "default_conflict_latch_us")]
    pub conflict_latch_us: i64,
    /// Largest lag, in published states, between the newest state and the state a command
    /// answers; older answers are stale. 0 ..= `watchdog_periods`; default `watchdog_periods`.
    #[serde(default)]
    pub max_answer_lag: Option<i64>,
    /// Largest |acceleration| per actuator (rad/s², m/s² for wheels): bounds
    /// acceleration-mode values and accel-loop q̈*. Without it those modes are rejected.
    #[serde(default)]
    pub acceleration_limit: Option<Vec<f64>>,
    /// Largest |commanded velocity| per actuator. Without it velocity mode is rejected.
    #[serde(default)]
    pub velocity_command_limit: Option<Vec<f64>>,
    /// Largest inner-loop gain K4 per actuator (kg·m²). Without it accel-loop mode is rejected.
    #[serde(default)]
    pub k4_max: Option<Vec<f64>>,
    /// Hold-mode stiffness per joint, N·m/rad (finite, ≥ 0).
    #[serde(default)]
    pub hold_kp: Option<Vec<f64>>,
    /// Hold-mode damping per joint, N·m·s/rad (finite, ≥ 0).
    #[serde(default)]
    pub hold_kd: Option<Vec<f64>>,
}

/// A configuration that cannot be parsed or does not fit the robot.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConfigError {
    /// The text is not TOML of [`SafetyConfig`]'s shape; the payload is the parser's message.
    #[error("safety config is not valid TOML for SafetyConfig: {0}")]
    Parse(String),
    /// A value is out of range or does not fit the robot's [`Dims`] (or, from
    /// [`Supervisor::new`](super::Supervisor::new), the session id is 0).
    #[error("safety config field `{field}`: {reason}")]
    Invalid {
        /// The field at fault, as the config file names it (or `session_id`).
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
}

fn invalid(field: &'static str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid {
        field,
        reason: reason.into(),
    }
}

fn check_len(field: &'static str, v: &[f64], n: usize) -> Result<(), ConfigError> {
    if v.len() == n {
        Ok(())
    } else {
        Err(invalid(field, format!("needs {n} values, has {}", v.len())))
    }
}

fn check_each(
    field: &'static str,
    v: &[f64],
    ok: impl Fn(f64) -> bool,
    what: &str,
) -> Result<(), ConfigError> {
    match v.iter().position(|x| !ok(*x)) {
        None => Ok(()),
        Some(i) => Err(invalid(
            field,
            format!("value {i} ({}) must be {what}", v[i]),
        )),
    }
}

fn finite_positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

fn finite_non_negative(x: f64) -> bool {
    x.is_finite() && x >= 0.0
}

impl SafetyConfig {
    /// Parse from TOML text (not yet validated against the robot: see [`Self::validate`]).
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))
    }

    /// Watchdog length in µs, N · period (validated not to overflow).
    pub fn watchdog_timeout_us(&self) -> Option<i64> {
        self.period_us.checked_mul(i64::from(self.watchdog_periods))
    }

    /// Check every field and its length against the robot's dimensions.
    pub fn validate(&self, dims: Dims) -> Result<(), ConfigError> {
        if self.period_us <= 0 {
            return Err(invalid("period_us", "must be > 0"));
        }
        if self.watchdog_periods == 0 {
            return Err(invalid("watchdog_periods", "must be ≥ 1"));
        }
        if self.watchdog_timeout_us().is_none() {
            return Err(invalid(
                "watchdog_periods",
                "period_us · watchdog_periods overflows",
            ));
        }
        if dims.actuators == 0 || dims.joints == 0 {
            return Err(invalid(
                "effort_limit",
                "robot has no actuators or no joints",
            ));
        }
        check_len("effort_limit", &self.effort_limit, dims.actuators)?;
        check_each(
            "effort_limit",
            &self.effort_limit,
            finite_positive,
            "finite and > 0",
        )?;
        check_len("velocity_limit", &self.velocity_limit, dims.joints)?;
        check_each(
            "velocity_limit",
            &self.velocity_limit,
            |x| x > 0.0,
            "> 0 (inf allowed)",
        )?;
        check_len("position_min", &self.position_min, dims.joints)?;
        check_len("position_max", &self.position_max, dims.joints)?;
        for (i, (lo, hi)) in self.position_min.iter().zip(&self.position_max).enumerate() {
            // `lo < hi` is false for NaN, so this also rejects NaN.
            let ordered = lo < hi;
            if !ordered || *lo == f64::INFINITY || *hi == f64::NEG_INFINITY {
                return Err(invalid(
                    "position_min",
                    format!("joint {i}: need position_min < position_max, got {lo} .. {hi}"),
                ));
            }
        }
        if let Some(s) = &self.accept_sources {
            if s.is_empty() {
                return Err(invalid(
                    "accept_sources",
                    "empty list would reject everything",
                ));
            }
        }
        if self.conflict_latch_us < 0 {
            return Err(invalid("conflict_latch_us", "must be ≥ 0"));
        }
        if let Some(lag) = self.max_answer_lag {
            // Above N, a packet delayed past the watchdog could pass as a restarted
            // source's first command (see README, "Sequence numbers").
            if lag < 0 || lag > i64::from(self.watchdog_periods) {
                return Err(invalid(
                    "max_answer_lag",
                    "must be in 0 ..= watchdog_periods",
                ));
            }
        }
        if let Some(a) = &self.acceleration_limit {
            check_len("acceleration_limit", a, dims.actuators)?;
            check_each("acceleration_limit", a, finite_positive, "finite and > 0")?;
        }
        if let Some(v) = &self.velocity_command_limit {
            check_len("velocity_command_limit", v, dims.actuators)?;
            check_each(
                "velocity_command_limit",
                v,
                finite_positive,
                "finite and > 0",
            )?;
        }
        if let Some(k) = &self.k4_max {
            check_len("k4_max", k, dims.actuators)?;
            check_each("k4_max", k, finite_non_negative, "finite and ≥ 0")?;
        }
        for (field, g) in [("hold_kp", &self.hold_kp), ("hold_kd", &self.hold_kd)] {
            if let Some(g) = g {
                check_len(field, g, dims.joints)?;
                check_each(field, g, finite_non_negative, "finite and ≥ 0")?;
            }
        }
        if self.safe_mode == SafeMode::Hold {
            if dims.actuators != dims.joints {
                return Err(invalid(
                    "safe_mode",
                    format!(
                        "hold needs one actuator per joint ({} actuators, {} joints)",
                        dims.actuators, dims.joints
                    ),
                ));
            }
            if self.hold_kp.is_none() || self.hold_kd.is_none() {
                return Err(invalid(
                    "hold_kp",
                    "safe_mode = \"hold\" needs hold_kp and hold_kd",
                ));
            }
        }
        Ok(())
    }

    /// The answer-lag bound in effect.
    pub fn effective_max_answer_lag(&self) -> i64 {
        self.max_answer_lag
            .unwrap_or(i64::from(self.watchdog_periods))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ARM: &str = r#"
        period_us = 1000
        watchdog_periods = 20
        safe_mode = "hold"
        effort_limit = [250.0, 150.0, 50.0]
        velocity_limit = [6.0, 6.0, inf]
        position_min = [-3.5, -3.5, -inf]
        position_max = [3.5, 3.5, inf]
        hold_kp = [600.0, 400.0, 100.0]
        hold_kd = [60.0, 40.0, 10.0]
        accept_sources = [7, 8]
    "#;

    fn arm_dims() -> Dims {
        Dims {
            actuators: 3,
            joints: 3,
        }
    }

    #[test]
    fn parses_and_validates_an_arm_config() {
        let c = SafetyConfig::from_toml_str(ARM).unwrap();
        assert_eq!(c.safe_mode, SafeMode::Hold);
        assert_eq!(c.accept_sources, Some(vec![7, 8]));
        assert_eq!(c.conflict_latch_us, DEFAULT_CONFLICT_LATCH_US);
        assert_eq!(c.effective_max_answer_lag(), 20);
        assert_eq!(c.watchdog_timeout_us(), Some(20_000));
        assert_eq!(c.velocity_limit[2], f64::INFINITY);
        c.validate(arm_dims()).unwrap();
    }

    #[test]
    fn unknown_fields_and_bad_modes_are_parse_errors() {
        let typo = format!("{ARM}\nwatchdog_period = 3\n");
        assert!(matches!(
            SafetyConfig::from_toml_str(&typo),
            Err(ConfigError::Parse(_))
        ));
        let bad_mode = ARM.replace("\"hold\"", "\"freeze\"");
        assert!(matches!(
            SafetyConfig::from_toml_str(&bad_mode),
            Err(ConfigError::Parse(_))
        ));
        assert!(matches!(
            SafetyConfig::from_toml_str("not toml ["),
            Err(ConfigError::Parse(_))
        ));
    }

    #[test]
    fn validation_catches_each_bad_field() {
        let base = SafetyConfig::from_toml_str(ARM).unwrap();
        type Mutation = Box<dyn Fn(&mut SafetyConfig)>;
        let cases: Vec<(&str, Mutation)> = vec![
            ("period_us", Box::new(|c| c.period_us = 0)),
            ("watchdog_periods", Box::new(|c| c.watchdog_periods = 0)),
            ("watchdog_periods", Box::new(|c| c.period_us = i64::MAX)),
            (
                "effort_limit",
                Box::new(|c| {
                    c.effort_limit.pop();
                }),
            ),
            (
                "effort_limit",
                Box::new(|c| c.effort_limit[0] = f64::INFINITY),
            ),
            ("effort_limit", Box::new(|c| c.effort_limit[1] = f64::NAN)),
            ("velocity_limit", Box::new(|c| c.velocity_limit[0] = 0.0)),
            ("position_min", Box::new(|c| c.position_min[0] = 4.0)),
            ("position_min", Box::new(|c| c.position_max[1] = f64::NAN)),
            (
                "accept_sources",
                Box::new(|c| c.accept_sources = Some(vec![])),
            ),
            ("conflict_latch_us", Box::new(|c| c.conflict_latch_us = -1)),
            ("max_answer_lag", Box::new(|c| c.max_answer_lag = Some(-1))),
            ("max_answer_lag", Box::new(|c| c.max_answer_lag = Some(21))),
            (
                "acceleration_limit",
                Box::new(|c| c.acceleration_limit = Some(vec![1.0])),
            ),
            (
                "velocity_command_limit",
                Box::new(|c| c.velocity_command_limit = Some(vec![1.0, 1.0, -1.0])),
            ),
            (
                "k4_max",
                Box::new(|c| c.k4_max = Some(vec![1.0, f64::NAN, 1.0])),
            ),
            ("hold_kp", Box::new(|c| c.hold_kp = None)),
            (
                "hold_kd",
                Box::new(|c| c.hold_kd = Some(vec![1.0, -1.0, 1.0])),
            ),
        ];
        for (field, mutate) in cases {
            let mut c = base.clone();
            mutate(&mut c);
            match c.validate(arm_dims()) {
                Err(ConfigError::Invalid { field: f, .. }) => assert_eq!(f, field),
                other => panic!("expected an error on {field}, got {other:?}"),
            }
        }
    }

    #[test]
    fn hold_needs_one_actuator_per_joint() {
        let mut c = SafetyConfig::from_toml_str(ARM).unwrap();
        c.effort_limit = vec![10.0, 10.0];
        let dims = Dims {
            actuators: 2,
            joints: 3,
        };
        match c.validate(dims) {
            Err(ConfigError::Invalid { field, .. }) => assert_eq!(field, "safe_mode"),
            other => panic!("expected a safe_mode error, got {other:?}"),
        }
        c.safe_mode = SafeMode::ZeroTorque;
        c.validate(dims).unwrap();
    }
}
