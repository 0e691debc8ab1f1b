//! spine-urdf: a robot described by URDF, as a `spine_sim::rbd::Model` with its joint
//! limits (the safety defaults) and friction (the simulated plant's), ready for the
//! rigid-body algorithms of `spine_sim::rbd`.
//!
//! - Joints: `revolute`, `continuous` (a plain angle, no position limits), `prismatic` and
//!   `fixed` (the child merged into its parent body; its frame kept for kinematics). Any
//!   axis; inertial frames with `rpy` offsets.
//! - A [`Selection`] may name the actuated joints (their order is the order of every vector);
//!   the other movable joints are locked at given positions (default 0, or the nearest
//!   limit), and locked `mimic` joints follow their locked master.
//! - Rejected with the element and line: floating and planar joints, moving mimic joints,
//!   loops and several roots, a moving link without `<inertial>`, xacro, malformed XML
//!   (a truncated file), non-finite numbers, a zero axis.
//!
//! Units: SI (m, rad, kg, kg·m², N·m, N); gravity is −9.81 m/s² along the base's z.
//! The XML parser is `roxmltree` (not `urdf-rs`): it keeps byte positions, so every error
//! can name its line.

#![forbid(unsafe_code)]

mod error;
mod parse;
mod tree;

pub use error::{UrdfError, What};
use spine_sim::rbd::{JointInfo, Model};
use std::path::Path;

/// Which joints move; see the crate comment.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Selection {
    /// The actuated joints, in the order of q, v and τ (`None`: every movable joint, in
    /// the file's order).
    pub joints: Option<Vec<String>>,
    /// Positions (rad or m) of movable joints left out of `joints`.
    pub locked: Vec<(String, f64)>,
}

/// A loaded robot.
#[derive(Debug, Clone)]
pub struct Robot {
    /// The tree, bodies ordered parents first (which may differ from the joint order).
    pub model: Model,
    /// `order[k]`: the model body moved by the k-th actuated joint.
    order: Vec<usize>,
    /// Movable joints that are locked, with their positions.
    pub locked: Vec<(String, f64)>,
    /// Problems accepted as pinocchio accepts them (a non-physical inertia), each
    /// `line N: element: what`, for the caller to show.
    pub warnings: Vec<String>,
}

/// One URDF joint as the link tree sees it: `parent` link to `child` link.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkEdge {
    /// The joint's name.
    pub joint: String,
    /// The parent link's name.
    pub parent: String,
    /// The child link's name.
    pub child: String,
}

/// The URDF's joints as parent → child link pairs, in file order (every joint, fixed
/// ones included): the frame tree a viewer draws the robot in.
pub fn link_edges(text: &str) -> Result<Vec<LinkEdge>, UrdfError> {
    Ok(parse::parse(text)?
        .joints
        .into_iter()
        .map(|j| LinkEdge {
            joint: j.name,
            parent: j.parent,
            child: j.child,
        })
        .collect())
}

/// The largest URDF read, bytes: far above any real robot's, small enough to refuse a
/// wrong file (a mesh, a log) at once.
pub const MAX_URDF_BYTES: u64 = 64 << 20;

impl Robot {
    fn new(
        model: Model,
        order: Vec<usize>,
        locked: Vec<(String, f64)>,
        warnings: Vec<String>,
    ) -> Self {
        Self {
            model,
            order,
            locked,
            warnings,
        }
    }

    /// Parses URDF text.
    pub fn parse(text: &str, sel: &Selection) -> Result<Robot, UrdfError> {
        tree::build(&parse::parse(text)?, sel)
    }

    /// Reads and parses a URDF file; errors name the file.
    pub fn load(path: &Path, sel: &Selection) -> Result<Robot, UrdfError> {
        let fail = |what, message: String, source| UrdfError {
            path: Some(path.to_path_buf()),
            line: None,
            element: None,
            what,
            message,
            source,
        };
        let len = std::fs::metadata(path)
            .map_err(|e| fail(What::Io, format!("cannot read: {e}"), Some(e)))?
            .len();
        if len > MAX_URDF_BYTES {
            return Err(fail(
                What::Io,
                format!("{len} bytes is too large for a URDF (limit {MAX_URDF_BYTES})"),
                None,
            ));
        }
        let bytes = std::fs::read(path)
            .map_err(|e| fail(What::Io, format!("cannot read: {e}"), Some(e)))?;
        let text = String::from_utf8(bytes).map_err(|e| {
            fail(
                What::Xml,
                format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
                None,
            )
        })?;
        Self::parse(&text, sel).map_err(|e| e.with_path(path))
    }

    /// The robot's name (`<robot name>`).
    pub fn name(&self) -> &str {
        &self.model.name
    }

    /// The model with a workspace, taking and giving vectors in joint order (for plants
    /// and laws).
    pub fn dynamics(&self) -> spine_sim::rbd::Dynamics {
        match spine_sim::rbd::Dynamics::new(self.model.clone(), self.order.clone()) {
            Ok(d) => d,
            // `order` maps the actuated joints one-to-one onto the bodies (tree::build)
            Err(_) => spine_sim::rbd::Dynamics::in_model_order(self.model.clone()),
        }
    }

    /// The number of actuated joints.
    pub fn dof(&self) -> usize {
        self.order.len()
    }

    /// The actuated joints, in vector order.
    pub fn joints(&self) -> impl Iterator<Item = &JointInfo> + '_ {
        self.order.iter().map(|&b| &self.model.joint[b])
    }

    /// The actuated joints' names, in vector order.
    pub fn joint_names(&self) -> Vec<String> {
        self.joints().map(|j| j.name.clone()).collect()
    }

    /// True when the joint order is the model's body order (no permutation needed).
    pub fn is_model_order(&self) -> bool {
        self.order.iter().enumerate().all(|(k, &b)| k == b)
    }
}
