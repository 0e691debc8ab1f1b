//! The robot in 3D: from a robot description and a joint state, every link's frame as
//! Foxglove's `foxglove.FrameTransforms` (one parent → child transform per URDF joint,
//! parent link to child link, as Foxglove's URDF layer names them), its JSON form and JSON
//! Schema, and the URDF text for the 3D panel. Shared by `spine log export --mcap` and the
//! Foxglove bridge.
//!
//! Robots ([`FrameModel`]):
//! - a URDF ([`FrameModel::from_urdf`]): forward kinematics through
//!   `spine_sim::rbd` (the model `spine-urdf` builds, every movable joint in file order
//!   unless the joint state names them);
//! - the built-in arms `arm2`, `arm3`: their URDFs (`config/robots/arm2/arm2.urdf`,
//!   `arm3/arm3.urdf`), built into the binary;
//! - the built-in `balancer` (joint state `[x, theta1, theta2, psi]`, MODELS.md C):
//!   `world → base_link` is the axle at `(x, 0, r_wheel)` (x along the world x axis, the
//!   wheel radius 0.08 m of `spine_sim::balancer`) turned by the heading ψ about z and
//!   tilted by θ1 about the body's y axis (θ > 0 leans +z towards +x);
//!   `base_link → upper_body` is the lumbar hinge `l1` = 0.05 m up, tilted by θ2 − θ1
//!   (θ2 is measured from the vertical). Its URDF (for the 3D panel) is made here.
//!
//! Which robot a log is from: the channel prefix of its `<PREFIX>/JOINT_STATE` channel
//! (`ARM2`, `ARM3`, `BALANCER` are the built-ins; a URDF robot's prefix is its robot id
//! in upper case, [`crate::urdf_robot::robot_id`]), see [`FrameModel::for_prefix`].

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3 as NVector3};
use serde::Serialize;
use serde_json::{json, Value as Json};
use spine_sim::rbd::algo::{forward_kinematics, frame_pose, Data};
use spine_sim::rbd::Model;

/// The Foxglove schema name of [`FrameTransforms`].
pub const FRAME_TRANSFORMS_SCHEMA: &str = "foxglove.FrameTransforms";

/// arm2's URDF (config/robots/arm2/arm2.urdf).
pub const ARM2_URDF: &str = include_str!("../config/robots/arm2/arm2.urdf");
/// arm3's URDF (config/robots/arm3/arm3.urdf).
pub const ARM3_URDF: &str = include_str!("../config/robots/arm3/arm3.urdf");

/// The balancer's wheel radius, m (`spine_sim::balancer`'s assumption).
pub const BALANCER_WHEEL_RADIUS_M: f64 = 0.08;
/// The balancer's lower-body length l1 to the lumbar hinge, m (MODELS.md C).
pub const BALANCER_L1_M: f64 = 0.05;
/// The balancer's upper-body length l2, m (MODELS.md C).
pub const BALANCER_L2_M: f64 = 0.3;

/// A time as Foxglove's JSON schemas have it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Timestamp {
    /// Whole seconds since the UNIX epoch.
    pub sec: u32,
    /// Nanoseconds, 0..1e9.
    pub nsec: u32,
}

impl Timestamp {
    /// From nanoseconds since the UNIX epoch (seconds saturate at `u32::MAX`, year 2106).
    pub fn from_ns(ns: u64) -> Timestamp {
        Timestamp {
            sec: u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX),
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// A translation, m.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Vector3 {
    /// x, m.
    pub x: f64,
    /// y, m.
    pub y: f64,
    /// z, m.
    pub z: f64,
}

/// A rotation as a unit quaternion.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w (1 for no rotation).
    pub w: f64,
}

/// `foxglove.FrameTransform`: the pose of `child_frame_id` in `parent_frame_id`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameTransform {
    /// When the pose holds.
    pub timestamp: Timestamp,
    /// The parent frame (link).
    pub parent_frame_id: String,
    /// The child frame (link).
    pub child_frame_id: String,
    /// The child's origin in the parent frame, m.
    pub translation: Vector3,
    /// The child's orientation in the parent frame.
    pub rotation: Quaternion,
}

/// `foxglove.FrameTransforms`: several transforms at once.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameTransforms {
    /// The transforms.
    pub transforms: Vec<FrameTransform>,
}

impl FrameTransforms {
    /// The JSON form (Foxglove's JSON encoding of `foxglove.FrameTransforms`).
    pub fn to_json(&self) -> Json {
        serde_json::to_value(self).unwrap_or(Json::Null)
    }
}

/// The JSON Schema of `foxglove.FrameTransforms` as Foxglove publishes it for JSON
/// messages (timestamp `{sec, nsec}`, translation `{x, y, z}`, rotation `{x, y, z, w}`).
pub fn frame_transforms_schema() -> Json {
    let num = |d: &str| json!({ "type": "number", "description": d });
    let transform = json!({
        "title": "foxglove.FrameTransform",
        "description": "A transform between two reference frames in 3D space",
        "type": "object",
        "properties": {
            "timestamp": {
                "type": "object",
                "title": "time",
                "properties": {
                    "sec": { "type": "integer", "minimum": 0 },
                    "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 }
                },
                "description": "Timestamp of transform"
            },
            "parent_frame_id": { "type": "string", "description": "Name of the parent frame" },
            "child_frame_id": { "type": "string", "description": "Name of the child frame" },
            "translation": {
                "title": "foxglove.Vector3",
                "type": "object",
                "properties": { "x": num("x coordinate length"), "y": num("y coordinate length"), "z": num("z coordinate length") },
                "description": "Translation component of the transform"
            },
            "rotation": {
                "title": "foxglove.Quaternion",
                "type": "object",
                "properties": { "x": num("x value"), "y": num("y value"), "z": num("z value"), "w": num("w value") },
                "description": "Rotation component of the transform"
            }
        }
    });
    json!({
        "$schema": spine_lcmgen::json_schema::DRAFT_2020_12,
        "title": FRAME_TRANSFORMS_SCHEMA,
        "description": "An array of FrameTransform messages",
        "type": "object",
        "properties": {
            "transforms": { "type": "array", "items": transform, "description": "Array of transforms" }
        }
    })
}

/// Errors of [`FrameModel`].
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The URDF could not be read or built.
    #[error("{0}")]
    Urdf(#[from] spine_urdf::UrdfError),
    /// No built-in robot of that name.
    #[error("no built-in robot `{0}` (built in: arm2, arm3, balancer)")]
    UnknownRobot(String),
    /// The joint state does not fit the robot.
    #[error("{0}")]
    State(String),
}

/// How the link poses are computed.
#[derive(Clone, Debug)]
enum Kinematics {
    /// A URDF tree: `order[k]` the body of joint k; one (parent frame, child frame) pair
    /// of `model.frames` indices per URDF joint.
    Tree {
        model: Box<Model>,
        order: Vec<usize>,
        edges: Vec<(usize, usize)>,
    },
    /// The balancer (module comment).
    Balancer,
}

/// A robot whose link frames can be computed from its joint positions.
#[derive(Clone, Debug)]
pub struct FrameModel {
    name: String,
    joint_names: Vec<String>,
    urdf: String,
    kin: Kinematics,
}

impl FrameModel {
    /// From URDF text: every movable joint in file order; fixed joints keep their frames.
    pub fn from_urdf(text: &str) -> Result<FrameModel, FrameError> {
        let robot = spine_urdf::Robot::parse(text, &spine_urdf::Selection::default())?;
        let dynamics = robot.dynamics();
        let order: Vec<usize> = (0..dynamics.dof()).map(|k| dynamics.body_of(k)).collect();
        let model = Box::new(robot.model.clone());
        let frame_of = |link: &str| model.frames.iter().position(|f| f.name == link);
        let edges = spine_urdf::link_edges(text)?
            .iter()
            .filter_map(|e| Some((frame_of(&e.parent)?, frame_of(&e.child)?)))
            .collect();
        Ok(FrameModel {
            name: robot.name().to_owned(),
            joint_names: robot.joint_names(),
            urdf: text.to_owned(),
            kin: Kinematics::Tree {
                model,
                order,
                edges,
            },
        })
    }

    /// Reads a URDF file ([`FrameModel::from_urdf`]); errors name the file.
    pub fn load_urdf(path: &std::path::Path) -> Result<FrameModel, FrameError> {
        let cannot = |why: String| FrameError::State(format!("{}: {why}", path.display()));
        let len = std::fs::metadata(path)
            .map_err(|e| cannot(format!("cannot read: {e}")))?
            .len();
        if len > spine_urdf::MAX_URDF_BYTES {
            return Err(cannot(format!("{len} bytes is too large for a URDF")));
        }
        let text =
            std::fs::read_to_string(path).map_err(|e| cannot(format!("cannot read: {e}")))?;
        FrameModel::from_urdf(&text).map_err(|e| match e {
            FrameError::Urdf(u) => FrameError::Urdf(u.with_path(path)),
            other => other,
        })
    }

    /// A built-in robot by name: `arm2`, `arm3` or `balancer` (any case).
    pub fn builtin(name: &str) -> Result<FrameModel, FrameError> {
        match name.to_ascii_lowercase().as_str() {
            "arm2" => FrameModel::from_urdf(ARM2_URDF),
            "arm3" => FrameModel::from_urdf(ARM3_URDF),
            "balancer" => Ok(FrameModel {
                name: "balancer".into(),
                joint_names: ["x", "theta1", "theta2", "psi"].map(String::from).to_vec(),
                urdf: balancer_urdf(),
                kin: Kinematics::Balancer,
            }),
            _ => Err(FrameError::UnknownRobot(name.to_owned())),
        }
    }

    /// The built-in robot whose channels have `prefix` (`ARM2`, `ARM3`, `BALANCER`).
    pub fn for_prefix(prefix: &str) -> Option<FrameModel> {
        match prefix {
            "ARM2" | "ARM3" | "BALANCER" => FrameModel::builtin(prefix).ok(),
            _ => None,
        }
    }

    /// The robot's name (URDF `<robot name>`, or `balancer`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The channel prefix of the robot's messages: its robot id in upper case.
    pub fn prefix(&self) -> String {
        crate::urdf_robot::robot_id(&self.name).to_ascii_uppercase()
    }

    /// The joints, in the order [`FrameModel::transforms`] takes positions.
    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }

    /// URDF text for the 3D panel (the balancer's is made here).
    pub fn urdf(&self) -> &str {
        &self.urdf
    }

    /// The link frames at `joint_positions` (rad or m, in [`FrameModel::joint_names`]
    /// order), stamped `stamp_ns` (ns since the UNIX epoch). Wrong length or a non-finite
    /// position is an error.
    pub fn transforms(
        &self,
        joint_positions: &[f64],
        stamp_ns: u64,
    ) -> Result<FrameTransforms, FrameError> {
        if joint_positions.len() != self.joint_names.len() {
            return Err(FrameError::State(format!(
                "{} joint positions for {}'s {} joints",
                joint_positions.len(),
                self.name,
                self.joint_names.len()
            )));
        }
        if let Some(k) = joint_positions.iter().position(|q| !q.is_finite()) {
            return Err(FrameError::State(format!(
                "joint {} ({}) position is {}",
                k, self.joint_names[k], joint_positions[k]
            )));
        }
        let timestamp = Timestamp::from_ns(stamp_ns);
        let poses = match &self.kin {
            Kinematics::Tree {
                model,
                order,
                edges,
            } => tree_poses(model, order, edges, joint_positions)?,
            Kinematics::Balancer => balancer_poses(joint_positions),
        };
        Ok(FrameTransforms {
            transforms: poses
                .into_iter()
                .map(|(parent, child, r, p)| FrameTransform {
                    timestamp,
                    parent_frame_id: parent,
                    child_frame_id: child,
                    translation: Vector3 {
                        x: p.x,
                        y: p.y,
                        z: p.z,
                    },
                    rotation: quaternion(&r),
                })
                .collect(),
        })
    }

    /// [`FrameModel::transforms`] from a joint state's `names` and `position`: positions
    /// are matched by name (every joint of the robot must be there); without names, by
    /// order.
    pub fn transforms_for_state(
        &self,
        names: &[String],
        positions: &[f64],
        stamp_ns: u64,
    ) -> Result<FrameTransforms, FrameError> {
        if names.is_empty() || names == self.joint_names {
            return self.transforms(positions, stamp_ns);
        }
        if names.len() != positions.len() {
            return Err(FrameError::State(format!(
                "{} names for {} positions",
                names.len(),
                positions.len()
            )));
        }
        let q: Result<Vec<f64>, FrameError> = self
            .joint_names
            .iter()
            .map(|j| {
                names
                    .iter()
                    .position(|n| n == j)
                    .map(|i| positions[i])
                    .ok_or_else(|| {
                        FrameError::State(format!(
                            "the joint state has no joint `{j}` of {} (it has {})",
                            self.name,
                            names.join(", ")
                        ))
                    })
            })
            .collect();
        self.transforms(&q?, stamp_ns)
    }

    /// [`FrameModel::transforms_for_state`] from a `spine.joint_state_t` JSON body (its
    /// `names` and `position`, as [`crate::export::json::message_json`] makes it): the
    /// one reading of a joint state for the export and the live bridge. A position that
    /// is not a number is an error, as NaN is.
    pub fn transforms_for_body(
        &self,
        joint_state: &Json,
        stamp_ns: u64,
    ) -> Result<FrameTransforms, FrameError> {
        let names: Vec<String> = joint_state["names"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|n| n.as_str().map(String::from))
                    .collect()
            })
            .unwrap_or_default();
        let q: Vec<f64> = joint_state["position"]
            .as_array()
            .ok_or_else(|| FrameError::State("the joint state has no position array".into()))?
            .iter()
            .map(|x| x.as_f64().unwrap_or(f64::NAN))
            .collect();
        self.transforms_for_state(&names, &q, stamp_ns)
    }
}

/// (parent, child, R, p) of one link transform.
type Pose = (String, String, Matrix3<f64>, NVector3<f64>);

fn tree_poses(
    model: &Model,
    order: &[usize],
    edges: &[(usize, usize)],
    q: &[f64],
) -> Result<Vec<Pose>, FrameError> {
    let mut qm = vec![0.0; model.dof()];
    for (k, &b) in order.iter().enumerate() {
        if let (Some(slot), Some(v)) = (qm.get_mut(b), q.get(k)) {
            *slot = *v;
        }
    }
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &qm).map_err(|e| FrameError::State(e.to_string()))?;
    Ok(edges
        .iter()
        .map(|&(pf, cf)| {
            let (rp, pp) = frame_pose(model, &data, pf);
            let (rc, pc) = frame_pose(model, &data, cf);
            (
                model.frames[pf].name.clone(),
                model.frames[cf].name.clone(),
                rp.transpose() * rc,
                rp.transpose() * (pc - pp),
            )
        })
        .collect())
}

fn balancer_poses(q: &[f64]) -> Vec<Pose> {
    let (x, th1, th2, psi) = (q[0], q[1], q[2], q[3]);
    let rz = Rotation3::from_axis_angle(&NVector3::z_axis(), psi);
    let ry = |a: f64| Rotation3::from_axis_angle(&NVector3::y_axis(), a);
    vec![
        (
            "world".into(),
            "base_link".into(),
            (rz * ry(th1)).into_inner(),
            NVector3::new(x, 0.0, BALANCER_WHEEL_RADIUS_M),
        ),
        (
            "base_link".into(),
            "upper_body".into(),
            ry(th2 - th1).into_inner(),
            NVector3::new(0.0, 0.0, BALANCER_L1_M),
        ),
    ]
}

fn quaternion(r: &Matrix3<f64>) -> Quaternion {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

/// The balancer's URDF for the 3D panel: boxes for the bodies, cylinders for the wheels.
fn balancer_urdf() -> String {
    let r = BALANCER_WHEEL_RADIUS_M;
    let (l1, l2) = (BALANCER_L1_M, BALANCER_L2_M);
    let half_track = 0.18;
    format!(
        r#"<?xml version="1.0"?>
<!-- spine's built-in balancer (MODELS.md C) for display: frames world -> base_link (axle)
     -> upper_body (lumbar hinge); the poses come from joint_state_t [x, theta1, theta2, psi]. -->
<robot name="balancer">
  <material name="body"><color rgba="0.2 0.5 0.8 1"/></material>
  <material name="wheel"><color rgba="0.15 0.15 0.15 1"/></material>
  <link name="world"/>
  <link name="base_link">
    <visual><origin xyz="0 0 {hl1}"/><geometry><box size="0.1 0.3 {l1}"/></geometry><material name="body"/></visual>
    <visual><origin xyz="0 {half_track} 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="{r}" length="0.03"/></geometry><material name="wheel"/></visual>
    <visual><origin xyz="0 -{half_track} 0" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="{r}" length="0.03"/></geometry><material name="wheel"/></visual>
  </link>
  <link name="upper_body">
    <visual><origin xyz="0 0 {hl2}"/><geometry><box size="0.12 0.28 {l2}"/></geometry><material name="body"/></visual>
  </link>
  <joint name="axle" type="floating">
    <parent link="world"/><child link="base_link"/><origin xyz="0 0 {r}"/>
  </joint>
  <joint name="lumbar" type="revolute">
    <parent link="base_link"/><child link="upper_body"/><origin xyz="0 0 {l1}"/>
    <axis xyz="0 1 0"/><limit lower="-3.2" upper="3.2" effort="0" velocity="0"/>
  </joint>
</robot>
"#,
        hl1 = l1 / 2.0,
        hl2 = l2 / 2.0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn arm3_links_follow_the_joints() {
        let m = FrameModel::builtin("arm3").expect("arm3");
        assert_eq!(m.joint_names(), ["q1", "q2", "q3"]);
        assert_eq!(m.prefix(), "ARM3");
        let t = m.transforms(&[0.0, 0.0, 0.0], 1_500_000_000).expect("fk");
        let names: Vec<(&str, &str)> = t
            .transforms
            .iter()
            .map(|f| (f.parent_frame_id.as_str(), f.child_frame_id.as_str()))
            .collect();
        assert_eq!(
            names,
            [
                ("base", "link1"),
                ("link1", "link2"),
                ("link2", "link3"),
                ("link3", "hand")
            ]
        );
        assert_eq!(
            t.transforms[0].timestamp,
            Timestamp {
                sec: 1,
                nsec: 500_000_000
            }
        );
        assert!(close(t.transforms[1].translation.x, 0.43));
        // q2 = 90°: link2 turns about -y, so +x of link2 goes to +z of link1
        let t = m
            .transforms(&[0.0, std::f64::consts::FRAC_PI_2, 0.0], 0)
            .expect("fk");
        let r = &t.transforms[1].rotation;
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(r.w, r.x, r.y, r.z));
        let x_in_parent = q * NVector3::x();
        assert!(close(x_in_parent.z, 1.0), "{x_in_parent}");
        // the joint's origin does not move with the joint
        assert!(close(t.transforms[1].translation.x, 0.43));
        assert!(m.transforms(&[0.0, 0.0], 0).is_err());
        assert!(m.transforms(&[0.0, f64::NAN, 0.0], 0).is_err());
    }

    #[test]
    fn state_names_pick_the_positions() {
        let m = FrameModel::builtin("arm2").expect("arm2");
        let names = vec!["q2".to_string(), "q1".to_string()];
        let a = m
            .transforms_for_state(&names, &[0.5, -0.25], 0)
            .expect("by name");
        let b = m.transforms(&[-0.25, 0.5], 0).expect("in order");
        assert_eq!(a, b);
        let wrong = vec!["q1".to_string(), "zz".to_string()];
        assert!(m.transforms_for_state(&wrong, &[0.0, 0.0], 0).is_err());
    }

    #[test]
    fn a_joint_state_body_reads_as_its_typed_form() {
        let m = FrameModel::builtin("arm2").expect("arm2");
        let body = json!({"utime": 5, "names": ["q2", "q1"], "position": [0.5, -0.25]});
        let want = m.transforms(&[-0.25, 0.5], 7).expect("in order");
        assert_eq!(m.transforms_for_body(&body, 7).expect("body"), want);
        let unnamed = json!({"position": [-0.25, 0.5]});
        assert_eq!(m.transforms_for_body(&unnamed, 7).expect("by order"), want);
        for bad in [
            json!({"names": ["q1", "q2"]}),
            json!({"position": "0.5"}),
            json!({"position": [0.5, "x"]}),
            json!({"position": [0.5]}),
            json!(null),
        ] {
            assert!(m.transforms_for_body(&bad, 0).is_err(), "{bad}");
        }
    }

    #[test]
    fn balancer_body_from_x_theta_psi() {
        let m = FrameModel::for_prefix("BALANCER").expect("balancer");
        let t = m.transforms(&[1.5, 0.1, 0.3, 0.7], 0).expect("poses");
        let base = &t.transforms[0];
        assert_eq!(
            (base.parent_frame_id.as_str(), base.child_frame_id.as_str()),
            ("world", "base_link")
        );
        assert!(close(base.translation.x, 1.5));
        assert!(close(base.translation.z, BALANCER_WHEEL_RADIUS_M));
        let r = &base.rotation;
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(r.w, r.x, r.y, r.z));
        let (roll, pitch, yaw) = q.euler_angles();
        assert!(close(roll, 0.0) && close(pitch, 0.1) && close(yaw, 0.7));
        let upper = &t.transforms[1];
        let r = &upper.rotation;
        assert!(close(2.0 * r.y.atan2(r.w), 0.2));
        assert!(m.urdf().contains("<robot name=\"balancer\">"));
    }

    #[test]
    fn json_matches_the_foxglove_shape() {
        let m = FrameModel::builtin("arm2").expect("arm2");
        let j = m
            .transforms(&[0.1, 0.2], 2_000_000_001)
            .expect("fk")
            .to_json();
        let f = &j["transforms"][0];
        assert_eq!(f["timestamp"], json!({"sec": 2, "nsec": 1}));
        assert!(f["rotation"]["w"].is_number());
        let s = frame_transforms_schema();
        assert_eq!(s["title"], FRAME_TRANSFORMS_SCHEMA);
        let props = &s["properties"]["transforms"]["items"]["properties"];
        for k in f.as_object().expect("object").keys() {
            assert!(props.get(k).is_some(), "{k} in the schema");
        }
        assert!(FrameModel::builtin("arm9").is_err());
        assert!(FrameModel::from_urdf("<robot").is_err());
    }
}
