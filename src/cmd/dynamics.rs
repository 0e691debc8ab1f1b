//! `spine dynamics`: a URDF robot's rigid-body terms at one state, as one JSON object (for
//! checking against other libraries and for scripts) or as a readable table.

use anyhow::Context;
use clap::Args;
use serde_json::{json, Map, Value};
use spine::cli_values;
use spine_sim::rbd;
use spine_urdf::{Robot, Selection};
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `spine dynamics`.
#[derive(Args, Debug)]
#[command(
    after_help = "Prints, at the state (q, v) and for the joint torques tau:\n  \
    joints  the actuated joints, in the order of every vector\n  \
    M       the joint-space mass matrix M(q) (rows)\n  \
    g       the gravity torques g(q)\n  \
    bias    C(q, v) v + g(q)\n  \
    qdd     the forward dynamics M⁻¹ (tau − bias)\n  \
    fk      every link's pose in the base frame: xyz (m), quat_xyzw and R (rows)\n\
Rigid-body terms only: no joint friction, damping or motor inertia. Units: rad, m, rad/s, \
m/s, N·m, N; gravity −9.81 m/s² along the base's z unless --gravity says otherwise. \
Continuous joints take plain angles.\n\n\
Examples:\n  \
    spine dynamics --urdf config/robots/arm3/arm3.urdf --q=0.1,0.2,0.3 --json\n  \
    spine dynamics --urdf ur5.urdf --q=0,-1.57,1.57,0,0,0 --v=0.1,0,0,0,0,0 --tau=0,0,0,0,0,0\n  \
    spine dynamics --urdf panda.urdf --joints=panda_joint1,panda_joint2 --lock=panda_joint4=-1.5 --json"
)]
pub(crate) struct DynamicsArgs {
    /// The robot's URDF file.
    #[arg(long, value_name = "FILE")]
    pub(crate) urdf: PathBuf,
    /// The actuated joints, comma-separated, in the order of q, v and tau (default: every
    /// movable joint, in the file's order). The others are locked (see --lock).
    #[arg(long, value_delimiter = ',', value_name = "NAMES")]
    pub(crate) joints: Option<Vec<String>>,
    /// Positions of locked joints, NAME=VALUE comma-separated, rad or m (default 0, or the
    /// nearest limit when 0 is outside them).
    #[arg(long, value_delimiter = ',', value_name = "NAME=VALUE", value_parser = super::roles::parse_lock, allow_hyphen_values = true)]
    pub(crate) lock: Vec<(String, f64)>,
    /// Joint positions, comma-separated, rad or m (default: all zero).
    #[arg(long, value_delimiter = ',', value_name = "Q", value_parser = cli_values::JOINT_VALUE.parser())]
    pub(crate) q: Option<Vec<f64>>,
    /// Joint velocities, comma-separated, rad/s or m/s (default: all zero).
    #[arg(long, value_delimiter = ',', value_name = "V", value_parser = cli_values::JOINT_VALUE.parser())]
    pub(crate) v: Option<Vec<f64>>,
    /// Joint torques (forces) for qdd, comma-separated, N·m or N (default: all zero).
    #[arg(long, value_delimiter = ',', value_name = "TAU", value_parser = cli_values::JOINT_VALUE.parser())]
    pub(crate) tau: Option<Vec<f64>>,
    /// Gravity in the base frame, m/s², comma-separated x,y,z.
    #[arg(long, value_delimiter = ',', value_name = "X,Y,Z", num_args = 1, value_parser = cli_values::JOINT_VALUE.parser())]
    pub(crate) gravity: Option<Vec<f64>>,
    /// Print one JSON object (default: a readable table).
    #[arg(long)]
    pub(crate) json: bool,
}

/// A vector argument in joint order (zeros when absent), checked against the robot.
fn vector(v: &Option<Vec<f64>>, robot: &Robot, what: &str) -> anyhow::Result<Vec<f64>> {
    let n = robot.dof();
    match v {
        None => Ok(vec![0.0; n]),
        Some(x) if x.len() != n => anyhow::bail!(
            "--{what} has {} values; the robot has {n} actuated joints ({})",
            x.len(),
            robot.joint_names().join(", ")
        ),
        Some(x) => Ok(x.clone()),
    }
}

/// Every term of the help text, in joint order.
pub(crate) fn evaluate(robot: &Robot, q: &[f64], v: &[f64], tau: &[f64]) -> anyhow::Result<Value> {
    let n = robot.dof();
    // joint order in and out; the algorithms' body order stays inside `Dynamics`
    let mut dynamics = robot.dynamics();
    let mut mass = nalgebra::DMatrix::zeros(n, n);
    dynamics.mass(q, &mut mass)?;
    let (mut g, mut bias, mut qdd) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    dynamics.gravity(q, &mut g)?;
    dynamics.bias(q, v, &mut bias)?;
    dynamics.forward(q, v, tau, &mut qdd)?;
    let rows: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| mass[(i, j)]).collect())
        .collect();
    dynamics.forward_kinematics(q)?;
    let model = &dynamics.model;
    let mut fk = Map::new();
    for (k, frame) in model.frames.iter().enumerate() {
        let (r, p) = rbd::algo::frame_pose(model, &dynamics.data, k);
        let quat = nalgebra::UnitQuaternion::from_matrix(&r);
        fk.insert(
            frame.name.clone(),
            json!({
                "xyz": [p.x, p.y, p.z],
                "quat_xyzw": [quat.i, quat.j, quat.k, quat.w],
                "R": (0..3).map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]).collect::<Vec<_>>(),
            }),
        );
    }
    let all_finite = rows
        .iter()
        .flatten()
        .chain(&g)
        .chain(&bias)
        .chain(&qdd)
        .all(|x| x.is_finite());
    anyhow::ensure!(
        all_finite,
        "the dynamics are not finite at this state (a massless subtree?)"
    );
    Ok(json!({
        "robot": robot.name(),
        "joints": robot.joint_names(),
        "locked": robot.locked.iter().map(|(n, q)| (n.clone(), json!(q))).collect::<Map<_, _>>(),
        "gravity": [model.gravity_mps2.x, model.gravity_mps2.y, model.gravity_mps2.z],
        "q": q, "v": v, "tau": tau,
        "M": rows, "g": g, "bias": bias, "qdd": qdd,
        "fk": fk,
    }))
}

/// Runs `spine dynamics`.
pub(crate) fn run(a: &DynamicsArgs) -> anyhow::Result<()> {
    let sel = Selection {
        joints: a.joints.clone(),
        locked: a.lock.clone(),
    };
    let mut robot = Robot::load(&a.urdf, &sel)?;
    for w in &robot.warnings {
        eprintln!("spine: warning: {}: {w}", a.urdf.display());
    }
    if let Some(g) = &a.gravity {
        anyhow::ensure!(
            g.len() == 3,
            "--gravity needs 3 values (x,y,z m/s²), got {}",
            g.len()
        );
        robot.model.gravity_mps2 = nalgebra::Vector3::new(g[0], g[1], g[2]);
    }
    let q = vector(&a.q, &robot, "q")?;
    let v = vector(&a.v, &robot, "v")?;
    let tau = vector(&a.tau, &robot, "tau")?;
    let value = evaluate(&robot, &q, &v, &tau)?;
    let mut out = std::io::stdout().lock();
    if a.json {
        writeln!(out, "{value}").context("writing the JSON")?;
    } else {
        write_table(&mut out, &value).context("writing the table")?;
    }
    Ok(())
}

/// The readable form: one row per joint, then M, then the link positions.
fn write_table(out: &mut impl Write, v: &Value) -> std::io::Result<()> {
    let nums = |key: &str| -> Vec<f64> {
        v[key]
            .as_array()
            .map_or(Vec::new(), |a| a.iter().filter_map(Value::as_f64).collect())
    };
    let (g, bias, qdd) = (nums("g"), nums("bias"), nums("qdd"));
    writeln!(out, "robot {}", v["robot"].as_str().unwrap_or("?"))?;
    writeln!(
        out,
        "{:<24} {:>14} {:>14} {:>14}",
        "joint", "g", "bias", "qdd"
    )?;
    let names = v["joints"].as_array().cloned().unwrap_or_default();
    for (i, name) in names.iter().enumerate() {
        writeln!(
            out,
            "{:<24} {:>14.6} {:>14.6} {:>14.6}",
            name.as_str().unwrap_or("?"),
            g.get(i).copied().unwrap_or(f64::NAN),
            bias.get(i).copied().unwrap_or(f64::NAN),
            qdd.get(i).copied().unwrap_or(f64::NAN)
        )?;
    }
    writeln!(out, "M (kg·m², kg·m, kg):")?;
    for row in v["M"].as_array().into_iter().flatten() {
        let cells: Vec<String> = row
            .as_array()
            .into_iter()
            .flatten()
            .map(|x| format!("{:>12.6}", x.as_f64().unwrap_or(f64::NAN)))
            .collect();
        writeln!(out, "  {}", cells.join(" "))?;
    }
    writeln!(out, "link positions (m):")?;
    for (name, pose) in v["fk"].as_object().into_iter().flatten() {
        let p: Vec<String> = pose["xyz"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|x| format!("{:>10.5}", x.as_f64().unwrap_or(f64::NAN)))
            .collect();
        writeln!(out, "  {name:<24} {}", p.join(" "))?;
    }
    Ok(())
}
