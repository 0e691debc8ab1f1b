//! URDF XML into plain structs, every one with the line it came from. Checks what one
//! element can check alone (attributes present, numbers finite, known joint types); the
//! tree is checked in `build`. Visual, collision, transmission and gazebo elements are
//! skipped: spine needs kinematics and inertia only.

use crate::error::{UrdfError, What};
use nalgebra::Vector3;

/// One `<link>`.
#[derive(Debug, Clone)]
pub(crate) struct RawLink {
    pub name: String,
    pub line: u32,
    pub inertial: Option<RawInertial>,
}

/// One `<inertial>`: the centre-of-mass frame, mass and inertia about the centre of mass.
#[derive(Debug, Clone)]
pub(crate) struct RawInertial {
    pub xyz: Vector3<f64>,
    pub rpy: Vector3<f64>,
    pub mass_kg: f64,
    /// ixx, ixy, ixz, iyy, iyz, izz, kg·m², in the inertial frame.
    pub inertia: [f64; 6],
    /// Why the inertia is not physical, when it is not (accepted, reported).
    pub warning: Option<String>,
}

/// The URDF joint types spine models (others are rejected while parsing).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum RawKind {
    Revolute,
    Continuous,
    Prismatic,
    Fixed,
}

/// One `<joint>`.
#[derive(Debug, Clone)]
pub(crate) struct RawJoint {
    pub name: String,
    pub line: u32,
    pub kind: RawKind,
    pub parent: String,
    pub child: String,
    pub xyz: Vector3<f64>,
    pub rpy: Vector3<f64>,
    pub axis: Vector3<f64>,
    /// lower, upper (rad or m); `None` without a `<limit>` (or for continuous joints).
    pub position_limits: Option<(f64, f64)>,
    pub velocity_limit: f64,
    pub effort_limit: f64,
    pub damping: f64,
    pub friction: f64,
    /// `(joint, multiplier, offset)` of a `<mimic>`.
    pub mimic: Option<(String, f64, f64)>,
}

/// The whole file.
#[derive(Debug, Clone)]
pub(crate) struct RawRobot {
    pub name: String,
    /// Problems spine accepts (as pinocchio does) but reports: `line N: element: what`.
    pub warnings: Vec<String>,
    pub links: Vec<RawLink>,
    pub joints: Vec<RawJoint>,
}

/// A parse position: the document, for line numbers.
struct Ctx<'a, 'input> {
    doc: &'a roxmltree::Document<'input>,
}

impl Ctx<'_, '_> {
    fn line(&self, node: roxmltree::Node) -> u32 {
        self.doc.text_pos_at(node.range().start).row
    }

    fn err(&self, node: roxmltree::Node, what: What, message: impl Into<String>) -> UrdfError {
        UrdfError::at(self.line(node), element_label(node), what, message)
    }

    fn attr<'n>(&self, node: roxmltree::Node<'n, '_>, name: &str) -> Result<&'n str, UrdfError> {
        node.attribute(name).ok_or_else(|| {
            self.err(
                node,
                What::Missing,
                format!("the attribute `{name}` is required"),
            )
        })
    }

    /// A finite number attribute; `default` when absent (required when `None`).
    fn number(
        &self,
        node: roxmltree::Node,
        name: &str,
        default: Option<f64>,
    ) -> Result<f64, UrdfError> {
        match (node.attribute(name), default) {
            (None, Some(d)) => Ok(d),
            (None, None) => Err(self.err(
                node,
                What::Missing,
                format!("the attribute `{name}` is required"),
            )),
            (Some(text), _) => parse_finite(text.trim()).ok_or_else(|| {
                self.err(
                    node,
                    What::BadNumber,
                    format!("`{name}=\"{text}\"` is not a finite number"),
                )
            }),
        }
    }

    /// A 3-vector attribute (`"x y z"`); `default` when absent.
    fn vec3(
        &self,
        node: roxmltree::Node,
        name: &str,
        default: Vector3<f64>,
    ) -> Result<Vector3<f64>, UrdfError> {
        let Some(text) = node.attribute(name) else {
            return Ok(default);
        };
        let parts: Vec<Option<f64>> = text.split_whitespace().map(parse_finite).collect();
        match parts.as_slice() {
            [Some(x), Some(y), Some(z)] => Ok(Vector3::new(*x, *y, *z)),
            _ => Err(self.err(
                node,
                What::BadNumber,
                format!("`{name}=\"{text}\"` must be three finite numbers"),
            )),
        }
    }

    /// The single child element `tag`, if any (two are an error).
    fn child<'n, 'i>(
        &self,
        node: roxmltree::Node<'n, 'i>,
        tag: &str,
    ) -> Result<Option<roxmltree::Node<'n, 'i>>, UrdfError> {
        let mut found = node
            .children()
            .filter(|c| c.is_element() && c.tag_name().name() == tag);
        let first = found.next();
        if let Some(second) = found.next() {
            return Err(self.err(
                second,
                What::Duplicate,
                format!("a second <{tag}> in the same element"),
            ));
        }
        Ok(first)
    }

    /// `xyz` and `rpy` of an optional `<origin>` child.
    fn origin(&self, node: roxmltree::Node) -> Result<(Vector3<f64>, Vector3<f64>), UrdfError> {
        match self.child(node, "origin")? {
            None => Ok((Vector3::zeros(), Vector3::zeros())),
            Some(o) => Ok((
                self.vec3(o, "xyz", Vector3::zeros())?,
                self.vec3(o, "rpy", Vector3::zeros())?,
            )),
        }
    }
}

/// `<joint name="x">` or `<inertia>`: how an error names its element.
fn element_label(node: roxmltree::Node) -> String {
    let tag = node.tag_name().name();
    if let Some(name) = node.attribute("name") {
        return format!("<{tag} name=\"{name}\">");
    }
    // the nearest named ancestor: `<inertia> of <link name="a">`
    let named = node
        .ancestors()
        .skip(1)
        .filter(|a| a.is_element())
        .find_map(|a| a.attribute("name").map(|n| (a.tag_name().name(), n)));
    match named {
        Some((ptag, n)) => format!("<{tag}> of <{ptag} name=\"{n}\">"),
        None => format!("<{tag}>"),
    }
}

fn parse_finite(text: &str) -> Option<f64> {
    text.parse::<f64>().ok().filter(|v| v.is_finite())
}

/// Parses URDF text.
pub(crate) fn parse(text: &str) -> Result<RawRobot, UrdfError> {
    let doc =
        roxmltree::Document::parse(text).map_err(|e| UrdfError::xml(e.pos().row, e.to_string()))?;
    let ctx = Ctx { doc: &doc };
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(ctx.err(root, What::NotUrdf, "the root element must be <robot>"));
    }
    if let Some(x) = root.descendants().find(|n| n.is_element() && is_xacro(*n)) {
        return Err(ctx.err(
            x,
            What::Unsupported,
            "this is a xacro file: expand it first (`xacro robot.urdf.xacro > robot.urdf`)",
        ));
    }
    let name = ctx.attr(root, "name")?.to_string();
    let mut links = Vec::new();
    let mut joints = Vec::new();
    for node in root.children().filter(|n| n.is_element()) {
        match node.tag_name().name() {
            "link" => links.push(parse_link(&ctx, node)?),
            "joint" => joints.push(parse_joint(&ctx, node)?),
            _ => {}
        }
    }
    let warnings = links
        .iter()
        .filter_map(|l: &RawLink| l.inertial.as_ref()?.warning.clone())
        .collect();
    Ok(RawRobot {
        name,
        warnings,
        links,
        joints,
    })
}

fn is_xacro(node: roxmltree::Node) -> bool {
    node.tag_name()
        .namespace()
        .is_some_and(|ns| ns.contains("xacro"))
}

fn parse_link(ctx: &Ctx, node: roxmltree::Node) -> Result<RawLink, UrdfError> {
    let name = ctx.attr(node, "name")?.to_string();
    let inertial = match ctx.child(node, "inertial")? {
        None => None,
        Some(i) => Some(parse_inertial(ctx, i)?),
    };
    Ok(RawLink {
        name,
        line: ctx.line(node),
        inertial,
    })
}

fn parse_inertial(ctx: &Ctx, node: roxmltree::Node) -> Result<RawInertial, UrdfError> {
    let (xyz, rpy) = ctx.origin(node)?;
    let mass = ctx.child(node, "mass")?.ok_or_else(|| {
        ctx.err(
            node,
            What::Missing,
            "<inertial> needs a <mass value=\"…\"/>",
        )
    })?;
    let mass_kg = ctx.number(mass, "value", None)?;
    if mass_kg < 0.0 {
        return Err(ctx.err(mass, What::BadValue, format!("negative mass {mass_kg} kg")));
    }
    let inertia = ctx.child(node, "inertia")?.ok_or_else(|| {
        ctx.err(
            node,
            What::Missing,
            "<inertial> needs an <inertia ixx=… …/>",
        )
    })?;
    let mut values = [0.0; 6];
    for (v, key) in values
        .iter_mut()
        .zip(["ixx", "ixy", "ixz", "iyy", "iyz", "izz"])
    {
        *v = ctx.number(inertia, key, None)?;
    }
    // positive semi-definite up to rounding (files carry values such as -5.4e-20); real
    // robots' files (tiago's) have worse, which pinocchio takes as given: so does spine,
    // with a warning
    let [ixx, ixy, ixz, iyy, iyz, izz] = values;
    let eig =
        nalgebra::Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz).symmetric_eigenvalues();
    let warning = (eig.min() < -(1e-9 * eig.amax() + 1e-12)).then(|| {
        format!(
            "line {}: {}: the inertia matrix is not positive semi-definite (eigenvalues {:.4e}, {:.4e}, {:.4e} kg·m²); used as given",
            ctx.line(inertia),
            element_label(inertia),
            eig[0],
            eig[1],
            eig[2]
        )
    });
    Ok(RawInertial {
        xyz,
        rpy,
        mass_kg,
        inertia: values,
        warning,
    })
}

fn parse_joint(ctx: &Ctx, node: roxmltree::Node) -> Result<RawJoint, UrdfError> {
    let name = ctx.attr(node, "name")?.to_string();
    let kind = match ctx.attr(node, "type")? {
        "revolute" => RawKind::Revolute,
        "continuous" => RawKind::Continuous,
        "prismatic" => RawKind::Prismatic,
        "fixed" => RawKind::Fixed,
        t @ ("floating" | "planar") => {
            return Err(ctx.err(
                node,
                What::Unsupported,
                format!(
                    "`{t}` joints are not supported: spine models fixed-base arms of revolute, \
                     continuous, prismatic and fixed joints"
                ),
            ))
        }
        t => return Err(ctx.err(node, What::BadValue, format!("unknown joint type `{t}`"))),
    };
    let link_of = |tag: &str| -> Result<String, UrdfError> {
        let el = ctx.child(node, tag)?.ok_or_else(|| {
            ctx.err(
                node,
                What::Missing,
                format!("a joint needs a <{tag} link=\"…\"/>"),
            )
        })?;
        Ok(ctx.attr(el, "link")?.to_string())
    };
    let parent = link_of("parent")?;
    let child = link_of("child")?;
    let (xyz, rpy) = ctx.origin(node)?;
    let axis = match ctx.child(node, "axis")? {
        None => Vector3::x(),
        Some(a) => {
            let axis = ctx.vec3(a, "xyz", Vector3::x())?;
            if kind != RawKind::Fixed && axis.norm() < 1e-9 {
                return Err(ctx.err(a, What::BadValue, "the joint axis is zero"));
            }
            axis
        }
    };
    let mut joint = RawJoint {
        name,
        line: ctx.line(node),
        kind,
        parent,
        child,
        xyz,
        rpy,
        axis,
        position_limits: None,
        velocity_limit: f64::INFINITY,
        effort_limit: f64::INFINITY,
        damping: 0.0,
        friction: 0.0,
        mimic: None,
    };
    if let Some(l) = ctx.child(node, "limit")? {
        let lower = ctx.number(l, "lower", Some(0.0))?;
        let upper = ctx.number(l, "upper", Some(0.0))?;
        joint.velocity_limit = ctx.number(l, "velocity", Some(f64::INFINITY))?;
        joint.effort_limit = ctx.number(l, "effort", Some(f64::INFINITY))?;
        if joint.velocity_limit < 0.0 || joint.effort_limit < 0.0 {
            return Err(ctx.err(l, What::BadValue, "velocity and effort limits must be >= 0"));
        }
        if kind != RawKind::Continuous {
            if lower > upper {
                return Err(ctx.err(
                    l,
                    What::BadValue,
                    format!("lower limit {lower} > upper limit {upper}"),
                ));
            }
            joint.position_limits = Some((lower, upper));
        }
    }
    if let Some(d) = ctx.child(node, "dynamics")? {
        joint.damping = ctx.number(d, "damping", Some(0.0))?;
        joint.friction = ctx.number(d, "friction", Some(0.0))?;
        if joint.damping < 0.0 || joint.friction < 0.0 {
            return Err(ctx.err(d, What::BadValue, "damping and friction must be >= 0"));
        }
    }
    if let Some(m) = ctx.child(node, "mimic")? {
        let of = ctx.attr(m, "joint")?.to_string();
        let multiplier = ctx.number(m, "multiplier", Some(1.0))?;
        let offset = ctx.number(m, "offset", Some(0.0))?;
        joint.mimic = Some((of, multiplier, offset));
    }
    Ok(joint)
}
