//! Parsed URDF into a `spine_sim::rbd::Model`: checks that the links form one tree, picks
//! the actuated joints, folds fixed and locked joints into their parent bodies (inertia
//! merged, a frame kept for every link) and orders the bodies parents-first.

use crate::error::{UrdfError, What};
use crate::parse::{RawJoint, RawKind, RawLink, RawRobot};
use crate::{Robot, Selection};
use nalgebra::{Matrix3, Vector3};
use spine_sim::rbd::spatial::{axis_angle, rpy};
use spine_sim::rbd::{Frame, JointInfo, JointKind, Model, RigidInertia, Transform};
use std::collections::HashMap;

/// A pose `(R, p)` of a frame in a body: its axes and origin in body coordinates.
type Pose = (Matrix3<f64>, Vector3<f64>);

fn compose(a: &Pose, b: &Pose) -> Pose {
    (a.0 * b.0, a.1 + a.0 * b.1)
}

fn origin_pose(j: &RawJoint) -> Pose {
    (rpy(j.rpy.x, j.rpy.y, j.rpy.z), j.xyz)
}

/// The link's inertia in its own frame.
fn link_inertia(link: &RawLink) -> Option<RigidInertia> {
    let i = link.inertial.as_ref()?;
    let [ixx, ixy, ixz, iyy, iyz, izz] = i.inertia;
    let local = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
    let r = rpy(i.rpy.x, i.rpy.y, i.rpy.z);
    Some(RigidInertia::from_com(
        i.mass_kg,
        &i.xyz,
        &(r * local * r.transpose()),
    ))
}

/// Indexes of links and joints by name, with duplicate and dangling-name checks.
struct Index<'a> {
    raw: &'a RawRobot,
    link: HashMap<&'a str, usize>,
    /// `parent_joint[link]`: the joint whose child the link is.
    parent_joint: Vec<Option<usize>>,
    /// `child_joints[link]`: the joints whose parent the link is, in file order.
    child_joints: Vec<Vec<usize>>,
    joint: HashMap<&'a str, usize>,
}

impl<'a> Index<'a> {
    fn new(raw: &'a RawRobot) -> Result<Self, UrdfError> {
        let mut link = HashMap::new();
        for (i, l) in raw.links.iter().enumerate() {
            if link.insert(l.name.as_str(), i).is_some() {
                return Err(UrdfError::at(
                    l.line,
                    format!("<link name=\"{}\">", l.name),
                    What::Duplicate,
                    "a second link with this name",
                ));
            }
        }
        let mut joint = HashMap::new();
        let mut parent_joint: Vec<Option<usize>> = vec![None; raw.links.len()];
        let mut child_joints = vec![Vec::new(); raw.links.len()];
        for (k, j) in raw.joints.iter().enumerate() {
            let label = format!("<joint name=\"{}\">", j.name);
            if joint.insert(j.name.as_str(), k).is_some() {
                return Err(UrdfError::at(
                    j.line,
                    label,
                    What::Duplicate,
                    "a second joint with this name",
                ));
            }
            let find = |name: &str, role: &str| {
                link.get(name).copied().ok_or_else(|| {
                    UrdfError::at(
                        j.line,
                        label.clone(),
                        What::UnknownLink,
                        format!("its {role} link `{name}` is not defined"),
                    )
                })
            };
            let p = find(&j.parent, "parent")?;
            let c = find(&j.child, "child")?;
            if let Some(other) = parent_joint[c] {
                let o = &raw.joints[other];
                return Err(UrdfError::at(
                    j.line,
                    label,
                    What::NotATree,
                    format!(
                        "link `{}` is already the child of joint `{}` (line {}): a link has one parent, \
                         and closed loops are not supported",
                        j.child, o.name, o.line
                    ),
                ));
            }
            parent_joint[c] = Some(k);
            child_joints[p].push(k);
        }
        Ok(Self {
            raw,
            link,
            parent_joint,
            child_joints,
            joint,
        })
    }

    /// The one root link; every link must hang from it.
    fn root(&self) -> Result<usize, UrdfError> {
        let roots: Vec<usize> = (0..self.raw.links.len())
            .filter(|&l| self.parent_joint[l].is_none())
            .collect();
        let root = match roots.as_slice() {
            [r] => *r,
            [] => {
                return Err(UrdfError::general(
                    What::NotATree,
                    "every link is the child of a joint, so the joints form a loop (a URDF is a tree with one root link)",
                ))
            }
            many => {
                let names: Vec<String> = many
                    .iter()
                    .map(|&l| format!("`{}` (line {})", self.raw.links[l].name, self.raw.links[l].line))
                    .collect();
                return Err(UrdfError::general(
                    What::NotATree,
                    format!("several root links: {} (a URDF is one tree)", names.join(", ")),
                ));
            }
        };
        let mut seen = vec![false; self.raw.links.len()];
        let mut stack = vec![root];
        while let Some(l) = stack.pop() {
            seen[l] = true;
            stack.extend(
                self.child_joints[l]
                    .iter()
                    .map(|&k| self.link[self.raw.joints[k].child.as_str()]),
            );
        }
        if let Some(l) = seen.iter().position(|s| !s) {
            let link = &self.raw.links[l];
            return Err(UrdfError::at(
                link.line,
                format!("<link name=\"{}\">", link.name),
                What::NotATree,
                format!(
                    "the link is not connected to the root link `{}`: its joints form a loop",
                    self.raw.links[root].name
                ),
            ));
        }
        Ok(root)
    }
}

/// Which joints move and where the others are locked.
struct Plan {
    /// Actuated joints (indexes into `raw.joints`), in the caller's order.
    actuated: Vec<usize>,
    /// `lock[k]`: the position of joint k when it is locked (movable but not actuated).
    lock: Vec<Option<f64>>,
}

fn plan(raw: &RawRobot, index: &Index, sel: &Selection) -> Result<Plan, UrdfError> {
    let movable: Vec<usize> = (0..raw.joints.len())
        .filter(|&k| raw.joints[k].kind != RawKind::Fixed)
        .collect();
    let movable_names = || -> String {
        movable
            .iter()
            .map(|&k| raw.joints[k].name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let actuated = match &sel.joints {
        None => movable.clone(),
        Some(names) => {
            let mut out = Vec::with_capacity(names.len());
            for n in names {
                let k = *index.joint.get(n.as_str()).ok_or_else(|| {
                    UrdfError::general(
                        What::Selection,
                        format!(
                            "no joint `{n}` in the URDF; its movable joints are: {}",
                            movable_names()
                        ),
                    )
                })?;
                if raw.joints[k].kind == RawKind::Fixed {
                    return Err(UrdfError::general(
                        What::Selection,
                        format!("joint `{n}` is fixed and cannot be actuated"),
                    ));
                }
                if out.contains(&k) {
                    return Err(UrdfError::general(
                        What::Selection,
                        format!("joint `{n}` is listed twice"),
                    ));
                }
                out.push(k);
            }
            out
        }
    };
    if actuated.is_empty() {
        return Err(UrdfError::general(
            What::Selection,
            "no joint is actuated: the robot would not move",
        ));
    }
    let mut lock: Vec<Option<f64>> = vec![None; raw.joints.len()];
    for (name, q) in &sel.locked {
        let k = *index.joint.get(name.as_str()).ok_or_else(|| {
            UrdfError::general(
                What::Selection,
                format!("cannot lock `{name}`: no such joint"),
            )
        })?;
        if raw.joints[k].kind == RawKind::Fixed || actuated.contains(&k) {
            return Err(UrdfError::general(
                What::Selection,
                format!("cannot lock `{name}`: only movable joints left out of the joint list are locked"),
            ));
        }
        if !q.is_finite() {
            return Err(UrdfError::general(
                What::Selection,
                format!("the locked position of `{name}` is not finite"),
            ));
        }
        lock[k] = Some(*q);
    }
    for &k in &movable {
        let j = &raw.joints[k];
        if let Some((of, _, _)) = &j.mimic {
            let master = *index.joint.get(of.as_str()).ok_or_else(|| {
                UrdfError::at(
                    j.line,
                    format!("<joint name=\"{}\">", j.name),
                    What::Missing,
                    format!("it mimics `{of}`, which is not defined"),
                )
            })?;
            if actuated.contains(&k) || actuated.contains(&master) {
                return Err(UrdfError::at(
                    j.line,
                    format!("<joint name=\"{}\">", j.name),
                    What::Unsupported,
                    format!(
                        "mimic joints are not supported (it follows `{of}`): leave both `{}` and `{of}` out of \
                         the joint list (--joints) so that they are locked",
                        j.name
                    ),
                ));
            }
        }
    }
    // locked positions: given, else mimicked from a locked master, else 0 within the limits
    for _ in 0..raw.joints.len() {
        for &k in &movable {
            if actuated.contains(&k) || lock[k].is_some() {
                continue;
            }
            let j = &raw.joints[k];
            lock[k] = match &j.mimic {
                Some((of, mult, off)) => lock[index.joint[of.as_str()]].map(|m| mult * m + off),
                None => Some(
                    j.position_limits
                        .map_or(0.0, |(lo, hi)| 0.0_f64.clamp(lo, hi)),
                ),
            };
        }
    }
    if let Some(&k) = movable
        .iter()
        .find(|&&k| !actuated.contains(&k) && lock[k].is_none())
    {
        let j = &raw.joints[k];
        return Err(UrdfError::at(
            j.line,
            format!("<joint name=\"{}\">", j.name),
            What::NotATree,
            "its mimic joints form a loop",
        ));
    }
    Ok(Plan { actuated, lock })
}

/// A body being built: its joint, parent, placement and inertia.
struct BodyDraft {
    joint: usize,
    parent: Option<usize>,
    placement: Pose,
    inertia: RigidInertia,
    has_inertial: bool,
}

fn joint_info(j: &RawJoint) -> JointInfo {
    let (lower, upper) = j
        .position_limits
        .unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
    JointInfo {
        name: j.name.clone(),
        lower,
        upper,
        velocity: j.velocity_limit,
        effort: j.effort_limit,
        damping: j.damping,
        friction: j.friction,
        continuous: j.kind == RawKind::Continuous,
    }
}

/// Builds the robot.
pub(crate) fn build(raw: &RawRobot, sel: &Selection) -> Result<Robot, UrdfError> {
    let index = Index::new(raw)?;
    let root = index.root()?;
    let plan = plan(raw, &index, sel)?;
    let mut bodies: Vec<BodyDraft> = Vec::new();
    let mut frames: Vec<(usize, Frame)> = Vec::new();
    // depth-first from the root: (link, body it is fixed to, its pose in that body)
    let mut stack: Vec<(usize, Option<usize>, Pose)> =
        vec![(root, None, (Matrix3::identity(), Vector3::zeros()))];
    while let Some((l, body, pose)) = stack.pop() {
        let link = &raw.links[l];
        frames.push((
            l,
            Frame {
                name: link.name.clone(),
                body,
                placement: Transform::from_pose(&pose.0, &pose.1),
            },
        ));
        if let (Some(b), Some(inertia)) = (body, link_inertia(link)) {
            let d = &mut bodies[b];
            d.inertia = d
                .inertia
                .add(&inertia.to_parent(&Transform::from_pose(&pose.0, &pose.1)));
            d.has_inertial = true;
        }
        // reversed, so that children are visited in file order
        for &k in index.child_joints[l].iter().rev() {
            let j = &raw.joints[k];
            let child = index.link[j.child.as_str()];
            let joint_pose = compose(&pose, &origin_pose(j));
            if j.kind == RawKind::Fixed || !plan.actuated.contains(&k) {
                let q = plan.lock[k].unwrap_or(0.0);
                let motion = match j.kind {
                    RawKind::Fixed => (Matrix3::identity(), Vector3::zeros()),
                    RawKind::Prismatic => (Matrix3::identity(), j.axis.normalize() * q),
                    RawKind::Revolute | RawKind::Continuous => {
                        (axis_angle(&j.axis.normalize(), q), Vector3::zeros())
                    }
                };
                stack.push((child, body, compose(&joint_pose, &motion)));
            } else {
                bodies.push(BodyDraft {
                    joint: k,
                    parent: body,
                    placement: joint_pose,
                    inertia: RigidInertia::ZERO,
                    has_inertial: false,
                });
                stack.push((
                    child,
                    Some(bodies.len() - 1),
                    (Matrix3::identity(), Vector3::zeros()),
                ));
            }
        }
    }
    // the stack visits depth-first, so a body's parent always has a smaller index
    // a link without <inertial> is massless (URDF's default); a moving one is refused only
    // when nothing it carries has mass either, since M(q) is then singular
    let mut carries_mass: Vec<bool> = bodies.iter().map(|d| d.has_inertial).collect();
    for i in (0..bodies.len()).rev() {
        if let Some(p) = bodies[i].parent {
            carries_mass[p] |= carries_mass[i];
        }
    }
    let mut model = Model::new(raw.name.clone());
    for (d, &carries) in bodies.iter().zip(&carries_mass) {
        let j = &raw.joints[d.joint];
        if !carries {
            let child = &raw.links[index.link[j.child.as_str()]];
            return Err(UrdfError::at(
                child.line,
                format!("<link name=\"{}\">", child.name),
                What::NoInertia,
                format!(
                    "the link is moved by joint `{}` but has no <inertial>, nor does anything it carries: \
                     the joint would have no inertia",
                    j.name
                ),
            ));
        }
        let kind = match j.kind {
            RawKind::Prismatic => JointKind::Prismatic { axis: j.axis },
            _ => JointKind::Revolute { axis: j.axis },
        };
        model
            .add_body(
                d.parent,
                Transform::from_pose(&d.placement.0, &d.placement.1),
                kind,
                d.inertia,
                joint_info(j),
            )
            .map_err(|e| {
                UrdfError::at(
                    j.line,
                    format!("<joint name=\"{}\">", j.name),
                    What::BadValue,
                    e.to_string(),
                )
            })?;
    }
    frames.sort_by_key(|(l, _)| *l);
    model.frames = frames.into_iter().map(|(_, f)| f).collect();
    let mut body_of_joint = vec![0; raw.joints.len()];
    for (b, d) in bodies.iter().enumerate() {
        body_of_joint[d.joint] = b;
    }
    // every actuated joint is reachable from the root (checked above), so it has a body
    let order: Vec<usize> = plan.actuated.iter().map(|&k| body_of_joint[k]).collect();
    let locked = (0..raw.joints.len())
        .filter_map(|k| {
            plan.lock[k]
                .filter(|_| raw.joints[k].kind != RawKind::Fixed)
                .map(|q| (raw.joints[k].name.clone(), q))
        })
        .collect();
    Ok(Robot::new(model, order, locked, raw.warnings.clone()))
}
