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
    #[error("unknown robot {0:?} (expected arm3, arm2 or balancer)")]
    UnknownRobot(String),
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot parse plant config: {0}")]
    Parse(#[from] toml::de::Error),
    #[error("invalid plant config: {0}")]
    Invalid(String),
    #[error("invalid plant config: {0}")]
    Params(#[from] crate::params::ParamError),
    #[error("invalid plant config: motor {index}: {source}")]
    Motor {
        index: usize,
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
    pub plant: P,
    #[serde(default)]
    pub sim: SimOptions,
    /// One motor per actuator, in actuator order.
    #[serde(default)]
    pub motor: Vec<DcMotorParams>,
    pub encoder: EncoderParams,
    /// Tilt sensor (balancer only).
    #[serde(default)]
    pub imu: Option<TiltSensorParams>,
}

pub type Arm3Config = RobotConfig<Arm3Params>;
pub type Arm2Config = RobotConfig<Arm2Params>;
pub type BalancerConfig = RobotConfig<BalancerParams>;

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
    pub fn from_toml_str(s: &str) -> Result<Self, ConfigError> {
        let c: Self = toml::from_str(s)?;
        c.check_common("arm3", 3)?;
        c.plant.validate()?;
        Ok(c)
    }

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
    pub fn from_toml_str(s: &str) -> Result<Self, ConfigError> {
        let c: Self = toml::from_str(s)?;
        c.check_common("arm2", 2)?;
        c.plant.validate()?;
        Ok(c)
    }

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
    pub fn from_toml_str(s: &str) -> Result<Self, ConfigError> {
        let c: Self = toml::from_str(s)?;
        c.check_common("balancer", 2)?;
        c.plant.validate()?;
        Ok(c)
    }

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
