//! Featherstone's recursive algorithms on a [`Model`]: RNEA (inverse dynamics, and so
//! g(q) and C(q, q̇)q̇), CRBA (the joint-space mass matrix M(q)), ABA (forward dynamics),
//! forward kinematics and link Jacobians.
//!
//! [`Data`] holds every intermediate, sized once by [`Data::new`]; the algorithms write
//! into it and allocate nothing. They are deterministic: the same inputs give the same bits.
//! Rigid-body terms only: joint friction, damping and motor inertia belong to the plant.

use super::model::Model;
use super::spatial::{mat6_mul_motion, Force, Motion, RigidInertia, Transform};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector3, Vector6};

/// Wrong-length input to an algorithm.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{what} has {got} entries; the model has {want} joints")]
pub struct DimensionError {
    /// Which argument (`q`, `v`, `a`, `tau`).
    pub what: &'static str,
    /// Its length.
    pub got: usize,
    /// The model's number of joints.
    pub want: usize,
}

/// The workspace of the algorithms, for one model.
#[derive(Clone, Debug)]
pub struct Data {
    /// `ᵢX_parent(q)` of the last call.
    pub x_up: Vec<Transform>,
    /// Body velocities in body coordinates.
    pub v: Vec<Motion>,
    /// Body accelerations in body coordinates.
    pub a: Vec<Motion>,
    /// Body forces (RNEA), or articulated bias forces (ABA), in body coordinates.
    pub f: Vec<Force>,
    /// Velocity-product accelerations (ABA).
    c: Vec<Motion>,
    /// Articulated inertias (ABA).
    ia: Vec<Matrix6<f64>>,
    /// `U = IA S` (ABA).
    u_col: Vec<Vector6<f64>>,
    /// `D = Sᵀ U` (ABA).
    d: Vec<f64>,
    /// `u = τ − Sᵀ pA` (ABA).
    u: Vec<f64>,
    /// Composite rigid-body inertias (CRBA).
    ic: Vec<RigidInertia>,
    /// Joint torques of the last RNEA, N·m or N.
    pub tau: DVector<f64>,
    /// Joint accelerations of the last ABA, rad/s² or m/s².
    pub qdd: DVector<f64>,
    /// The mass matrix of the last CRBA (symmetric, full).
    pub mass: DMatrix<f64>,
    /// Each body's pose in the base frame after [`forward_kinematics`]: `(R, p)`, the body's
    /// axes in base coordinates and its origin, m.
    pub body_pose: Vec<(Matrix3<f64>, Vector3<f64>)>,
}

impl Data {
    /// A workspace for `model`.
    pub fn new(model: &Model) -> Self {
        let n = model.dof();
        Self {
            x_up: vec![Transform::IDENTITY; n],
            v: vec![Motion::ZERO; n],
            a: vec![Motion::ZERO; n],
            f: vec![Force::ZERO; n],
            c: vec![Motion::ZERO; n],
            ia: vec![Matrix6::zeros(); n],
            u_col: vec![Vector6::zeros(); n],
            d: vec![0.0; n],
            u: vec![0.0; n],
            ic: vec![RigidInertia::ZERO; n],
            tau: DVector::zeros(n),
            qdd: DVector::zeros(n),
            mass: DMatrix::zeros(n, n),
            body_pose: vec![(Matrix3::identity(), Vector3::zeros()); n],
        }
    }
}

/// `Ok` when `x` has `n` entries, else the error naming `what`.
pub(super) fn check(what: &'static str, x: &[f64], n: usize) -> Result<(), DimensionError> {
    if x.len() == n {
        Ok(())
    } else {
        Err(DimensionError {
            what,
            got: x.len(),
            want: n,
        })
    }
}

/// The motion subspace `S` of joint `i` (in body coordinates).
#[inline]
fn subspace(model: &Model, i: usize) -> Motion {
    match model.kind[i] {
        super::model::JointKind::Revolute { axis } => Motion::new(axis, Vector3::zeros()),
        super::model::JointKind::Prismatic { axis } => Motion::new(Vector3::zeros(), axis),
    }
}

/// `Sᵀ f` for joint `i`.
#[inline]
fn project(model: &Model, i: usize, f: &Force) -> f64 {
    match &model.kind[i] {
        super::model::JointKind::Revolute { axis } => axis.dot(&f.ang),
        super::model::JointKind::Prismatic { axis } => axis.dot(&f.lin),
    }
}

/// The base's acceleration that stands in for gravity: `a₀ = −[0; g]`.
#[inline]
fn base_acceleration(model: &Model) -> Motion {
    Motion::new(Vector3::zeros(), -model.gravity_mps2)
}

/// Fills `data.x_up` from `q`.
#[inline]
fn update_transforms(model: &Model, data: &mut Data, q: &[f64]) {
    for (i, x) in data.x_up.iter_mut().enumerate() {
        *x = model.kind[i].transform(q[i]).compose(&model.placement[i]);
    }
}

/// Inverse dynamics: the joint torques `τ = M(q) a + C(q, v) v + g(q)` (into `data.tau`).
pub fn rnea<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    v: &[f64],
    a: &[f64],
) -> Result<&'d DVector<f64>, DimensionError> {
    check("v", v, model.dof())?;
    check("a", a, model.dof())?;
    rnea_terms(model, data, q, Some(v), Some(a))
}

/// Gravity torques `g(q)` (into `data.tau`).
pub fn gravity<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
) -> Result<&'d DVector<f64>, DimensionError> {
    rnea_terms(model, data, q, None, None)
}

/// The bias torques `C(q, v) v + g(q)` (into `data.tau`).
pub fn bias<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    v: &[f64],
) -> Result<&'d DVector<f64>, DimensionError> {
    check("v", v, model.dof())?;
    rnea_terms(model, data, q, Some(v), None)
}

/// RNEA with `v` and `a` taken as zero when `None` (lengths of `v` and `a` checked by the
/// caller).
fn rnea_terms<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    v: Option<&[f64]>,
    a: Option<&[f64]>,
) -> Result<&'d DVector<f64>, DimensionError> {
    let n = model.dof();
    check("q", q, n)?;
    update_transforms(model, data, q);
    let a0 = base_acceleration(model);
    for i in 0..n {
        let s = subspace(model, i);
        let vj = v.map_or(Motion::ZERO, |v| s.scale(v[i]));
        let aj = a.map_or(Motion::ZERO, |a| s.scale(a[i]));
        let x = &data.x_up[i];
        let (vi, ai) = match model.parent[i] {
            None => (vj, x.apply_motion(&a0).add(&aj)),
            Some(p) => {
                let vi = x.apply_motion(&data.v[p]).add(&vj);
                let ai = x
                    .apply_motion(&data.a[p])
                    .add(&aj)
                    .add(&vi.cross_motion(&vj));
                (vi, ai)
            }
        };
        let inertia = &model.inertia[i];
        data.f[i] = inertia
            .mul_motion(&ai)
            .add(&vi.cross_force(&inertia.mul_motion(&vi)));
        data.v[i] = vi;
        data.a[i] = ai;
    }
    for i in (0..n).rev() {
        data.tau[i] = project(model, i, &data.f[i]) + a.map_or(0.0, |a| model.armature[i] * a[i]);
        if let Some(p) = model.parent[i] {
            let fp = data.x_up[i].inv_apply_force(&data.f[i]);
            data.f[p] = data.f[p].add(&fp);
        }
    }
    Ok(&data.tau)
}

/// The joint-space mass matrix `M(q)` (into `data.mass`, symmetric and full).
pub fn crba<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
) -> Result<&'d DMatrix<f64>, DimensionError> {
    let n = model.dof();
    check("q", q, n)?;
    update_transforms(model, data, q);
    data.ic.copy_from_slice(&model.inertia);
    // entries of joints on different branches stay zero
    data.mass.fill(0.0);
    for i in (0..n).rev() {
        if let Some(p) = model.parent[i] {
            let up = data.ic[i].to_parent(&data.x_up[i]);
            data.ic[p] = data.ic[p].add(&up);
        }
    }
    for i in 0..n {
        let mut f = data.ic[i].mul_motion(&subspace(model, i));
        data.mass[(i, i)] = project(model, i, &f) + model.armature[i];
        let mut j = i;
        while let Some(p) = model.parent[j] {
            f = data.x_up[j].inv_apply_force(&f);
            j = p;
            let mij = project(model, j, &f);
            data.mass[(i, j)] = mij;
            data.mass[(j, i)] = mij;
        }
    }
    Ok(&data.mass)
}

/// Forward dynamics (the articulated-body algorithm): the joint accelerations for torques
/// `tau` (into `data.qdd`). A body whose articulated inertia about its joint is zero (a
/// massless subtree) gives non-finite accelerations; the model builder rejects such trees.
pub fn aba<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &[f64],
    v: &[f64],
    tau: &[f64],
) -> Result<&'d DVector<f64>, DimensionError> {
    let n = model.dof();
    check("q", q, n)?;
    check("v", v, n)?;
    check("tau", tau, n)?;
    update_transforms(model, data, q);
    for (i, &vq) in v.iter().enumerate() {
        let vj = subspace(model, i).scale(vq);
        let (vi, ci) = match model.parent[i] {
            None => (vj, Motion::ZERO),
            Some(p) => {
                let vi = data.x_up[i].apply_motion(&data.v[p]).add(&vj);
                (vi, vi.cross_motion(&vj))
            }
        };
        let inertia = &model.inertia[i];
        data.ia[i] = inertia.to_matrix6();
        data.f[i] = vi.cross_force(&inertia.mul_motion(&vi));
        data.v[i] = vi;
        data.c[i] = ci;
    }
    for i in (0..n).rev() {
        let s = subspace(model, i).to_vector6();
        let u_col = data.ia[i] * s;
        let d = s.dot(&u_col) + model.armature[i];
        let u = tau[i] - project(model, i, &data.f[i]);
        data.u_col[i] = u_col;
        data.d[i] = d;
        data.u[i] = u;
        if let Some(p) = model.parent[i] {
            let ia = data.ia[i] - u_col * (u_col.transpose() / d);
            let pa = data.f[i]
                .add(&mat6_mul_motion(&ia, &data.c[i]))
                .add(&Force::from_vector6(&(u_col * (u / d))));
            let x = data.x_up[i];
            data.ia[p] += x.inertia_to_parent(&ia);
            data.f[p] = data.f[p].add(&x.inv_apply_force(&pa));
        }
    }
    let a0 = base_acceleration(model);
    for i in 0..n {
        let x = &data.x_up[i];
        let ap = match model.parent[i] {
            None => x.apply_motion(&a0),
            Some(p) => x.apply_motion(&data.a[p]).add(&data.c[i]),
        };
        let qdd = (data.u[i] - data.u_col[i].dot(&ap.to_vector6())) / data.d[i];
        data.qdd[i] = qdd;
        data.a[i] = ap.add(&subspace(model, i).scale(qdd));
    }
    Ok(&data.qdd)
}

/// Forward kinematics: every body's pose in the base frame (into `data.body_pose`).
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[f64]) -> Result<(), DimensionError> {
    let n = model.dof();
    check("q", q, n)?;
    update_transforms(model, data, q);
    for i in 0..n {
        let x = &data.x_up[i];
        let local_r = x.pose_rotation();
        data.body_pose[i] = match model.parent[i] {
            None => (local_r, x.trans),
            Some(p) => {
                let (rp, pp) = data.body_pose[p];
                (rp * local_r, pp + rp * x.trans)
            }
        };
    }
    Ok(())
}

/// The pose in the base frame of frame `k` of `model.frames` after [`forward_kinematics`]:
/// `(R, p)`, the frame's axes in base coordinates and its origin, m.
pub fn frame_pose(model: &Model, data: &Data, k: usize) -> (Matrix3<f64>, Vector3<f64>) {
    let fr = &model.frames[k];
    let local_r = fr.placement.pose_rotation();
    match fr.body {
        None => (local_r, fr.placement.trans),
        Some(b) => {
            let (rb, pb) = data.body_pose[b];
            (rb * local_r, pb + rb * fr.placement.trans)
        }
    }
}

/// The geometric Jacobian of frame `k` after [`forward_kinematics`], into `jac` (6 × dof):
/// rows 0–2 the angular velocity, rows 3–5 the velocity of the frame's origin, both in base
/// coordinates (pinocchio's `LOCAL_WORLD_ALIGNED`). Columns of joints that do not move the
/// frame are zero.
pub fn frame_jacobian(
    model: &Model,
    data: &Data,
    k: usize,
    jac: &mut DMatrix<f64>,
) -> Result<(), DimensionError> {
    let n = model.dof();
    if jac.nrows() != 6 || jac.ncols() != n {
        return Err(DimensionError {
            what: "jacobian columns",
            got: jac.ncols(),
            want: n,
        });
    }
    jac.fill(0.0);
    let (_, p_frame) = frame_pose(model, data, k);
    let mut b = model.frames[k].body;
    while let Some(i) = b {
        let (r, p) = data.body_pose[i];
        let axis_w = r * model.kind[i].axis();
        let (ang, lin) = if model.kind[i].is_revolute() {
            (axis_w, axis_w.cross(&(p_frame - p)))
        } else {
            (Vector3::zeros(), axis_w)
        };
        for r in 0..3 {
            jac[(r, i)] = ang[r];
            jac[(r + 3, i)] = lin[r];
        }
        b = model.parent[i];
    }
    Ok(())
}

/// Kinetic energy `½ vᵀ M v`, J, after an [`rnea`], [`bias`] or [`aba`] call at `v`
/// (which leave the body velocities in `data.v`); `v` adds the rotor inertia (armature).
pub fn kinetic_energy(model: &Model, data: &Data, v: &[f64]) -> f64 {
    let bodies: f64 = (0..model.dof())
        .map(|i| 0.5 * data.v[i].dot(&model.inertia[i].mul_motion(&data.v[i])))
        .sum();
    let rotors: f64 = model
        .armature
        .iter()
        .zip(v)
        .map(|(a, v)| 0.5 * a * v * v)
        .sum();
    bodies + rotors
}

/// Potential energy of gravity, J, after [`forward_kinematics`] (zero at the base origin).
pub fn potential_energy(model: &Model, data: &Data) -> f64 {
    (0..model.dof())
        .map(|i| {
            let inertia = &model.inertia[i];
            let (r, p) = data.body_pose[i];
            let com_w = p * inertia.mass_kg + r * inertia.h;
            -model.gravity_mps2.dot(&com_w)
        })
        .sum()
}
