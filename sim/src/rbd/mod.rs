//! Rigid-body dynamics of any fixed-base tree of revolute and prismatic joints, generic over
//! the number of joints: spatial algebra ([`spatial`]), the tree ([`model`]) and
//! Featherstone's algorithms ([`algo`]: RNEA, CRBA, ABA, forward kinematics, Jacobians).
//!
//! The papers' arms keep their closed forms (`arm2`, `arm3`); these algorithms serve robots
//! described by URDF (crate `spine-urdf`), and the tests check one against the other.

pub mod algo;
pub mod dynamics;
pub mod model;
pub mod spatial;
#[cfg(test)]
mod tests;

pub use algo::{
    aba, bias, crba, forward_kinematics, frame_jacobian, gravity, rnea, Data, DimensionError,
};
pub use dynamics::Dynamics;
pub use model::{Frame, JointInfo, JointKind, Model, ModelError};
pub use spatial::{Force, Motion, RigidInertia, Transform};
