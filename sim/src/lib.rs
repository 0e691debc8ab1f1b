//! sim: plant models, actuators, sensors and integrators. Pure; knows nothing of LCM.
pub mod arm2;
pub mod arm3;
pub mod balancer;
pub mod linalg;
pub mod model;
pub mod plant;
pub use model::Manipulator;
pub use plant::{ActuatorCommand, JointSample, PlantError, SimPlant};
