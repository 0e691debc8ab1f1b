//! Loading plant, motor, encoder and sensor parameters from `config/robots/<robot>/plant.toml`
//! and building plants from them. Every value is validated; bad files give a `ConfigError`.

use crate::arm2::{Arm2, Arm2Params, StickModel};
use crate::arm3::{Arm3, Arm3Params};
use crate::balancer::{Balancer, BalancerParams};
use crate::encoder::EncoderParams;
use crate::imu::TiltSensorParams;
use crate::motor::DcMotorParams;
use crate::plant::SimPlant;
use crate::plants::{Arm2Plant, Arm3Plant, BalancerPlant, DEFAULT_SUBSTEPS};
use nalgebra::{Vector2, Vector3};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Errors while loading a robot configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file's `robot` key names no plant this crate has.
    #[error("unknown robot {0:?} (expected arm3, arm2 or balancer)")]
    UnknownRobot(String),
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file that could not be read.
        path: PathBuf,
        /// Why it could not be read.
        source: std::io::Error,
    },
    /// The text is not TOML of the expected shape (unknown keys included).
    #[error("cannot parse plant config: {0}")]
    Parse(#[from] toml::de::Error),
    /// A value out of range or inconsistent with the robot (in words).
    #[error("invalid plant config: {0}")]
    Invalid(String),
    /// Plant, encoder or sensor parameters that fail their validation.
    #[error("invalid plant config: {0}")]
    Params(#[from] crate::params::ParamError),
    /// A `[[motor]]` table that fails its validation.
    #[error("invalid plant config: motor {index}: {source}")]
    Motor {
        /// The table's index, 0-based, in actuator order.
        index: usize,
        /// What is wrong with it.
        source: crate::params::ParamError,
    },
}

/// Simulation options of a plant.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimOptions {
    /// RK4 substeps per control period.
    #[serde(default = "default_substeps")]
    pub substeps: usize,
    /// Saturate torque commands at the motors' peak torque (N · Kt · I_max).
    #[serde(default)]
    pub apply_torque_limits: bool,
    /// arm2 only: Coulomb friction on (Karnopp stick model) or off.
    #[serde(default = "yes")]
    pub coulomb_friction: bool,
    /// arm2 only: Karnopp stick model.
    #[serde(default)]
    pub stick: StickModel,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            substeps: DEFAULT_SUBSTEPS,
            apply_torque_limits: false,
            coulomb_friction: true,
            stick: StickModel::default(),
        }
    }
}

fn default_substeps() -> usize {
    DEFAULT_SUBSTEPS
}
fn yes() -> bool {
    true
}

/// One robot's `plant.toml`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig<P> {
    /// "arm3", "arm2" or "balancer".
    pub robot: String,
    /// The `[plant]` table: the model's physical parameters.
    pub plant: P,
    /// The `[sim]` table: how the plant is simulated (defaults when absent).
    #[serde(default)]
    pub sim: SimOptions,
    /// One motor per actuator, in actuator order.
    #[serde(default)]
    pub motor: Vec<DcMotorParams>,
    /// The `[encoder]` table: the joints' quadrature encoders.
    pub encoder: EncoderParams,
    /// Tilt sensor (balancer only).
    #[serde(default)]
    pub imu: Option<TiltSensorParams>,
}

/// `config/robots/arm3/plant.toml`.
pub type Arm3Config = RobotConfig<Arm3Params>;
/// `config/robots/arm2/plant.toml`.
pub type Arm2Config = RobotConfig<Arm2Params>;
/// `config/robots/balancer/plant.toml`.
pub type BalancerConfig = RobotConfig<BalancerParams>;

impl<P: serde::de::DeserializeOwned> RobotConfig<P> {
    /// Parses the text of a `plant.toml` for robot `robot` with `actuators` motors and
    /// checks it: the parts all robots have, then the plant's parameters (`validate`).
    fn parse(
        s: &str,
        robot: &str,
        actuators: usize,
        validate: impl FnOnce(&P) -> Result<(), crate::params::ParamError>,
    ) -> Result<Self, ConfigError> {
        let c: Self = toml::from_str(s)?;
        c.check_common(robot, actuators)?;
        validate(&c.plant)?;
        Ok(c)
    }
}

impl<P> RobotConfig<P> {
    fn check_common(&self, robot: &str, actuators: usize) -> Result<(), ConfigError> {
        if self.robot != robot {
            return Err(ConfigError::Invalid(format!(
                "file is for robot {:?}, expected {robot:?}",
                self.robot
            )));
        }
        if self.sim.substeps == 0 || self.sim.substeps > 1000 {
            return Err(ConfigError::Invalid(
                "sim.substeps must be in 1..=1000".into(),
            ));
        }
        let st = &self.sim.stick;
        if !(st.band_radps.is_finite()
            && st.band_radps > 0.0
            && st.stick_time_s.is_finite()
            && st.stick_time_s > 0.0)
        {
            return Err(ConfigError::Invalid("sim.stick values must be > 0".into()));
        }
        if self.motor.len() != actuators {
            return Err(ConfigError::Invalid(format!(
                "{robot} needs {actuators} [[motor]] tables, found {}",
                self.motor.len()
            )));
        }
        for (i, m) in self.motor.iter().enumerate() {
            m.validate()
                .map_err(|source| ConfigError::Motor { index: i, source })?;
        }
        self.encoder.validate()?;
        if let Some(imu) = &self.imu {
            imu.validate()?;
        }
        Ok(())
    }

    fn peak_torques(&self) -> Vec<f64> {
        self.motor
            .iter()
            .map(|m| m.peak_joint_torque_nm())
            .collect()
    }
}

impl Arm3Config {
    /// Parses and validates the text of the arm3's `plant.toml`.
    pub fn from_toml_str(s: &str) -> Result<Self, ConfigError> {
        Self::parse(s, "arm3", 3, Arm3Params::validate)
    }

    /// The plant this file describes (torque limits from the motors if `sim` asks).
    pub fn build(&self) -> Arm3Plant {
        let lim = self
            .sim
            .apply_torque_limits
            .then(|| Vector3::from_column_slice(&self.peak_torques()));
        Arm3Plant::new(Arm3::new(self.plant.clone()))
            .with_substeps(self.sim.substeps)
            .with_torque_limit(lim)
    }
}

impl Arm2Config {
    /// Parses and validates the text of the arm2's `plant.toml`.
    pub fn from_toml_str(s: &str) -> Result<Self, ConfigError> {
        Self::parse(s, "arm2", 2, Arm2Params::validate)
    }

    /// The plant this file describes (torque limits from the motors and the Coulomb
    /// friction stick model if `sim` asks).
    pub fn build(&self) -> Arm2Plant {
        let lim = self
            .sim
            .apply_torque_limits
            .then(|| Vector2::from_column_slice(&self.peak_torques()));
        Arm2Plant::new(Arm2::new(self.plant.clone()))
            .with_substeps(self.sim.substeps)
            .with_stick(self.sim.coulomb_friction.then(|| self.sim.stick.clone()))
            .with_torque_limit(lim)
    }
}

impl BalancerConfig {
    /// Parses and validates the text of the balancer's `plant.toml` (two wheel motors).
    pub fn from_toml_str(s: &str) -> Result<Self, ConfigError> {
        Self::parse(s, "balancer", 2, BalancerParams::validate)
    }

    /// The plant this file describes.
    pub fn build(&self) -> BalancerPlant {
        BalancerPlant::new(Balancer::new(self.plant.clone())).with_substeps(self.sim.substeps)
    }
}

/// Only the `robot` key, to dispatch on.
#[derive(Deserialize)]
struct RobotTag {
    robot: String,
}

/// Reads a file to a string with a clear error.
pub fn read_file(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Builds a plant from the text of a `plant.toml` (dispatching on its `robot` key).
pub fn plant_from_toml_str(s: &str) -> Result<Box<dyn SimPlant>, ConfigError> {
    let tag: RobotTag = toml::from_str(s)?;
    match tag.robot.as_str() {
        "arm3" => Ok(Box::new(Arm3Config::from_toml_str(s)?.build())),
        "arm2" => Ok(Box::new(Arm2Config::from_toml_str(s)?.build())),
        "balancer" => Ok(Box::new(BalancerConfig::from_toml_str(s)?.build())),
        other => Err(ConfigError::UnknownRobot(other.to_string())),
    }
}

/// Builds a plant from a `plant.toml` file.
pub fn plant_from_file(path: &Path) -> Result<Box<dyn SimPlant>, ConfigError> {
    plant_from_toml_str(&read_file(path)?)
}

/// `config/robots/<robot>/plant.toml` under `root` (the repository root).
pub fn plant_toml_path(root: &Path, robot: &str) -> PathBuf {
    root.join("config")
        .join("robots")
        .join(robot)
        .join("plant.toml")
}
