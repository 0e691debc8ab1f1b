//! A fixed-base kinematic tree of 1-DOF joints (revolute, prismatic) and the frames fixed
//! to its bodies: what the dynamics algorithms read. Built once (from a URDF by
//! `spine-urdf`, or by hand); immutable afterwards.
//!
//! Body `i` is moved by joint `i` (`q[i]`, `v[i]`) and its parent has a smaller index, so
//! one forward sweep visits parents before children. Joint `i`'s frame sits at
//! `placement[i]` in its parent body's frame (the URDF joint `<origin>`); the body frame is
//! the joint frame after the joint's motion.

use super::spatial::{axis_angle, RigidInertia, Transform};
use nalgebra::{Matrix3, Vector3};

/// The motion of one joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum JointKind {
    /// Rotation about a unit axis (in the joint frame) by `q` rad.
    Revolute {
        /// Unit axis in the joint frame.
        axis: Vector3<f64>,
    },
    /// Translation along a unit axis (in the joint frame) by `q` m.
    Prismatic {
        /// Unit axis in the joint frame.
        axis: Vector3<f64>,
    },
}

impl JointKind {
    /// The joint's transform `X_J(q)` from the joint frame to the body frame.
    #[inline]
    pub fn transform(&self, q: f64) -> Transform {
        match self {
            JointKind::Revolute { axis } => Transform {
                // R(a, −q) = R(a, q)ᵀ
                rot: axis_angle(axis, -q),
                trans: Vector3::zeros(),
            },
            JointKind::Prismatic { axis } => Transform {
                rot: Matrix3::identity(),
                trans: axis * q,
            },
        }
    }

    /// The unit axis, in the joint (and body) frame.
    pub fn axis(&self) -> &Vector3<f64> {
        match self {
            JointKind::Revolute { axis } | JointKind::Prismatic { axis } => axis,
        }
    }

    /// True for a revolute joint.
    pub fn is_revolute(&self) -> bool {
        matches!(self, JointKind::Revolute { .. })
    }
}

/// Limits and friction of one joint, in the joint's units (rad or m).
#[derive(Clone, Debug, PartialEq)]
pub struct JointInfo {
    /// The joint's name (URDF `<joint name>`).
    pub name: String,
    /// Lower position limit, rad or m (−∞ for a continuous joint).
    pub lower: f64,
    /// Upper position limit, rad or m (+∞ for a continuous joint).
    pub upper: f64,
    /// Velocity limit, rad/s or m/s (+∞ when the URDF gives none).
    pub velocity: f64,
    /// Effort limit, N·m or N (+∞ when the URDF gives none).
    pub effort: f64,
    /// Viscous friction coefficient, N·m·s/rad or N·s/m (URDF `<dynamics damping>`).
    pub damping: f64,
    /// Coulomb friction level, N·m or N (URDF `<dynamics friction>`).
    pub friction: f64,
    /// True for a URDF `continuous` joint (no position limits; `q` is a plain angle).
    pub continuous: bool,
}

/// A named frame rigidly attached to a body (or to the fixed base): every URDF link has one.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// The link's name.
    pub name: String,
    /// The body the frame is fixed to (`None`: the fixed base).
    pub body: Option<usize>,
    /// `frameX_body`: the frame's placement in that body's frame.
    pub placement: Transform,
}

/// Errors building a [`Model`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A body named a parent index that is not an earlier body.
    #[error("body {body}: parent {parent} is not an earlier body")]
    BadParent {
        /// The body being added.
        body: usize,
        /// The parent index it named.
        parent: usize,
    },
    /// A joint axis that is zero or not finite.
    #[error("joint {joint:?}: the axis must be a non-zero finite vector")]
    BadAxis {
        /// The joint's name.
        joint: String,
    },
    /// An inertia that is not finite or has negative mass.
    #[error("body of joint {joint:?}: {why}")]
    BadInertia {
        /// The joint moving the body.
        joint: String,
        /// What is wrong with it.
        why: String,
    },
}

/// The kinematic tree.
#[derive(Clone, Debug, PartialEq)]
pub struct Model {
    /// The robot's name (URDF `<robot name>`).
    pub name: String,
    /// `parent[i]`: the parent body of body `i` (`None`: the fixed base).
    pub parent: Vec<Option<usize>>,
    /// `placement[i]`: `jointX_parent`, joint `i`'s frame in its parent body's frame.
    pub placement: Vec<Transform>,
    /// `kind[i]`: joint `i`'s motion.
    pub kind: Vec<JointKind>,
    /// `inertia[i]`: body `i`'s inertia in its own frame (fixed children merged in).
    pub inertia: Vec<RigidInertia>,
    /// `joint[i]`: joint `i`'s name, limits and friction.
    pub joint: Vec<JointInfo>,
    /// `armature[i]`: rotor inertia reflected to joint i (N² J_rotor), kg·m² or kg, added to
    /// M's diagonal by every algorithm (pinocchio's `armature`); 0 from a URDF, set by the
    /// simulated plant's motor models.
    pub armature: Vec<f64>,
    /// Every link's frame (for forward kinematics), in URDF order.
    pub frames: Vec<Frame>,
    /// Gravity in the base frame, m/s² (default `[0, 0, −9.81]`).
    pub gravity_mps2: Vector3<f64>,
}

impl Model {
    /// An empty tree named `name` (standard gravity along −z).
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            parent: Vec::new(),
            placement: Vec::new(),
            kind: Vec::new(),
            inertia: Vec::new(),
            joint: Vec::new(),
            armature: Vec::new(),
            frames: Vec::new(),
            gravity_mps2: Vector3::new(0.0, 0.0, -9.81),
        }
    }

    /// The number of joints (= bodies = entries of q, v and τ).
    pub fn dof(&self) -> usize {
        self.kind.len()
    }

    /// Adds a body moved by a joint; returns its index. The axis is normalised; the
    /// inertia must be finite with non-negative mass.
    pub fn add_body(
        &mut self,
        parent: Option<usize>,
        placement: Transform,
        kind: JointKind,
        inertia: RigidInertia,
        joint: JointInfo,
    ) -> Result<usize, ModelError> {
        let body = self.dof();
        if let Some(p) = parent {
            if p >= body {
                return Err(ModelError::BadParent { body, parent: p });
            }
        }
        let axis = kind.axis();
        let norm = axis.norm();
        if !(norm.is_finite() && norm > 1e-12) {
            return Err(ModelError::BadAxis { joint: joint.name });
        }
        let kind = match kind {
            JointKind::Revolute { axis } => JointKind::Revolute { axis: axis / norm },
            JointKind::Prismatic { axis } => JointKind::Prismatic { axis: axis / norm },
        };
        check_inertia(&inertia).map_err(|why| ModelError::BadInertia {
            joint: joint.name.clone(),
            why,
        })?;
        self.parent.push(parent);
        self.placement.push(placement);
        self.kind.push(kind);
        self.inertia.push(inertia);
        self.joint.push(joint);
        self.armature.push(0.0);
        Ok(body)
    }

    /// The index of the joint named `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joint.iter().position(|j| j.name == name)
    }

    /// True if body `ancestor` is `body` or on its path to the base.
    pub fn supports(&self, ancestor: usize, body: usize) -> bool {
        let mut b = Some(body);
        while let Some(i) = b {
            if i == ancestor {
                return true;
            }
            if i < ancestor {
                return false;
            }
            b = self.parent[i];
        }
        false
    }
}

/// Checks that an inertia is finite with non-negative mass; the error says why not.
fn check_inertia(i: &RigidInertia) -> Result<(), String> {
    let finite = i.mass_kg.is_finite() && i.h.iter().chain(i.i_o.iter()).all(|v| v.is_finite());
    if !finite {
        return Err("the inertia is not finite".into());
    }
    if i.mass_kg < 0.0 {
        return Err(format!("negative mass {} kg", i.mass_kg));
    }
    // a rotational inertia that is not positive semi-definite is not physical, but real
    // robots' files have them (tiago's) and pinocchio takes them as given: the URDF loader
    // reports them, the model keeps them
    Ok(())
}
