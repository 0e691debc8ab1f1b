//! sim: plant models, actuators, sensors and integrators. Pure; knows nothing of LCM.
//!
//! - models: [`arm3`], [`arm2`], [`balancer`] (and the [`Manipulator`] trait in [`model`]);
//! - integrators: [`integrate`] (RK4, zero-order hold, Dormand–Prince 5(4));
//! - actuators and sensors: [`motor`], [`encoder`], [`imu`];
//! - plants: [`plants`] (`SimPlant` impls, `by_name`) and [`config`] (plant.toml loading).

#![forbid(unsafe_code)]
pub mod arm2;
pub mod arm3;
pub mod balancer;
pub mod config;
pub mod encoder;
pub mod imu;
pub mod integrate;
pub mod linalg;
pub mod model;
pub mod motor;
pub mod noise;
pub mod params;
pub mod plant;
pub mod plants;
pub mod rbd;
pub mod rigid_plant;
pub mod trig;
pub use model::Manipulator;
pub use params::ParamError;
pub use plant::{ActuatorCommand, JointSample, PlantError, SimPlant};
