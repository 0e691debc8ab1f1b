//! The algorithms checked against each other (CRBA against RNEA's columns, ABA against
//! RNEA), against energy, and against the papers' closed forms (arm3 built by hand here;
//! the URDF files of `config/robots/` are checked in `spine-urdf`).

use super::*;
use crate::arm3::Arm3;
use crate::Manipulator;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
    fn vec3(&mut self) -> Vector3<f64> {
        Vector3::new(self.uniform(), self.uniform(), self.uniform())
    }
    fn vec(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.uniform() * 2.0).collect()
    }
}

fn info(name: &str) -> JointInfo {
    JointInfo {
        name: name.into(),
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
        velocity: f64::INFINITY,
        effort: f64::INFINITY,
        damping: 0.0,
        friction: 0.0,
        continuous: true,
    }
}

/// A branching tree of 7 joints (revolute and prismatic, random axes and inertias).
fn random_tree(rng: &mut Lcg) -> Model {
    let parents = [None, Some(0), Some(1), Some(1), Some(3), Some(0), Some(5)];
    let mut m = Model::new("random");
    for (i, parent) in parents.into_iter().enumerate() {
        let axis = rng.vec3();
        let kind = if i % 3 == 2 {
            JointKind::Prismatic { axis }
        } else {
            JointKind::Revolute { axis }
        };
        let placement = Transform::from_pose(
            &spatial::axis_angle(&rng.vec3().normalize(), rng.uniform() * 3.0),
            &(rng.vec3() * 0.4),
        );
        let d = Vector3::new(0.1, 0.2, 0.15) + rng.vec3().abs() * 0.1;
        let i_com = Matrix3::from_diagonal(&d);
        let inertia =
            RigidInertia::from_com(1.0 + rng.uniform().abs() * 3.0, &(rng.vec3() * 0.2), &i_com);
        m.add_body(parent, placement, kind, inertia, info(&format!("j{i}")))
            .expect("valid body");
    }
    m
}

#[test]
fn crba_equals_the_columns_of_rnea_and_is_symmetric_positive_definite() {
    let mut rng = Lcg(11);
    let mut model = random_tree(&mut rng);
    model.armature[2] = 0.2;
    let n = model.dof();
    let mut data = Data::new(&model);
    for _ in 0..20 {
        let q = rng.vec(n);
        let m = crba(&model, &mut data, &q).expect("sizes").clone();
        let g = gravity(&model, &mut data, &q).expect("sizes").clone();
        for j in 0..n {
            let mut e = vec![0.0; n];
            e[j] = 1.0;
            let col = rnea(&model, &mut data, &q, &vec![0.0; n], &e).expect("sizes") - &g;
            assert!((m.column(j) - col).amax() < 1e-12, "column {j}");
        }
        assert!((&m - m.transpose()).amax() < 1e-14);
        assert!(
            m.clone().cholesky().is_some(),
            "M must be positive definite"
        );
    }
}

#[test]
fn aba_inverts_rnea() {
    let mut rng = Lcg(5);
    let mut model = random_tree(&mut rng);
    // with rotor inertia on two joints, which every algorithm must add alike
    model.armature[1] = 0.3;
    model.armature[4] = 0.05;
    let n = model.dof();
    let mut data = Data::new(&model);
    for _ in 0..20 {
        let (q, v, a) = (rng.vec(n), rng.vec(n), rng.vec(n));
        let tau = rnea(&model, &mut data, &q, &v, &a).expect("sizes").clone();
        let qdd = aba(&model, &mut data, &q, &v, tau.as_slice()).expect("sizes");
        let err = (qdd - DVector::from_vec(a)).amax();
        assert!(err < 1e-10, "ABA(RNEA(a)) − a = {err}");
    }
}

#[test]
fn bias_is_the_power_balance_of_the_energy() {
    // d/dt (T + V) = vᵀ τ with τ = M a + b: check with a central difference along a path
    let mut rng = Lcg(9);
    let model = random_tree(&mut rng);
    let n = model.dof();
    let mut data = Data::new(&model);
    let (q, v, a) = (rng.vec(n), rng.vec(n), rng.vec(n));
    let energy = |data: &mut Data, t: f64| {
        let qt: Vec<f64> = (0..n)
            .map(|i| q[i] + v[i] * t + 0.5 * a[i] * t * t)
            .collect();
        let vt: Vec<f64> = (0..n).map(|i| v[i] + a[i] * t).collect();
        bias(&model, data, &qt, &vt).expect("sizes");
        let kinetic = algo::kinetic_energy(&model, data, &vt);
        forward_kinematics(&model, data, &qt).expect("sizes");
        kinetic + algo::potential_energy(&model, data)
    };
    let h = 1e-5;
    let de = (energy(&mut data, h) - energy(&mut data, -h)) / (2.0 * h);
    let tau = rnea(&model, &mut data, &q, &v, &a).expect("sizes").clone();
    let power: f64 = tau.iter().zip(&v).map(|(t, v)| t * v).sum();
    assert!(
        (de - power).abs() < 1e-6 * power.abs().max(1.0),
        "dE/dt {de} vs vᵀτ {power}"
    );
}

#[test]
fn the_jacobian_maps_joint_velocity_to_frame_velocity() {
    let mut rng = Lcg(21);
    let mut model = random_tree(&mut rng);
    model.frames.push(Frame {
        name: "tip".into(),
        body: Some(4),
        placement: Transform::from_pose(&Matrix3::identity(), &Vector3::new(0.1, -0.2, 0.3)),
    });
    let n = model.dof();
    let mut data = Data::new(&model);
    let (q, v) = (rng.vec(n), rng.vec(n));
    forward_kinematics(&model, &mut data, &q).expect("sizes");
    let mut jac = DMatrix::zeros(6, n);
    frame_jacobian(&model, &data, 0, &mut jac).expect("sizes");
    let (r0, p0) = algo::frame_pose(&model, &data, 0);
    let h = 1e-6;
    let q1: Vec<f64> = (0..n).map(|i| q[i] + v[i] * h).collect();
    forward_kinematics(&model, &mut data, &q1).expect("sizes");
    let (r1, p1) = algo::frame_pose(&model, &data, 0);
    let twist = &jac * DVector::from_vec(v);
    let lin_fd = (p1 - p0) / h;
    let w = (r1 * r0.transpose() - Matrix3::identity()) / h;
    let ang_fd = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
    assert!((twist.fixed_rows::<3>(3) - lin_fd).amax() < 1e-4);
    assert!((twist.fixed_rows::<3>(0) - ang_fd).amax() < 1e-4);
    // joints 5 and 6 are on another branch
    assert!(jac.column(5).amax() == 0.0 && jac.column(6).amax() == 0.0);
}

/// The paper's arm3 as a tree: vertical x-y plane, gravity −y, axes +z.
fn arm3_tree() -> Model {
    let p = crate::arm3::Arm3Params::paper();
    let com = p.com_m();
    let mut m = Model::new("arm3");
    m.gravity_mps2 = Vector3::new(0.0, -p.gravity_mps2, 0.0);
    let mut offset = 0.0;
    #[allow(clippy::needless_range_loop)] // i indexes four parameter arrays alike
    for i in 0..3 {
        let placement = Transform::from_pose(&Matrix3::identity(), &Vector3::new(offset, 0.0, 0.0));
        let j = p.inertia_kgm2[i];
        let inertia = RigidInertia::from_com(
            p.mass_kg[i],
            &Vector3::new(com[i], 0.0, 0.0),
            &Matrix3::from_diagonal(&Vector3::new(0.01, j, j)),
        );
        let parent = i.checked_sub(1);
        m.add_body(
            parent,
            placement,
            JointKind::Revolute { axis: Vector3::z() },
            inertia,
            info("q"),
        )
        .expect("valid");
        offset = p.h_m[i];
    }
    m
}

#[test]
fn the_tree_of_arm3_equals_its_closed_form() {
    let model = arm3_tree();
    let arm = Arm3::paper();
    let mut data = Data::new(&model);
    let mut rng = Lcg(77);
    for _ in 0..100 {
        let (q, v) = (rng.vec(3), rng.vec(3));
        let qv = Vector3::from_column_slice(&q);
        let vv = Vector3::from_column_slice(&v);
        let m = crba(&model, &mut data, &q).expect("sizes").clone();
        let want_m = arm.mass_matrix(&qv);
        assert!(
            (m - DMatrix::from_column_slice(3, 3, want_m.as_slice())).amax()
                < 1e-12 * want_m.amax()
        );
        let g = gravity(&model, &mut data, &q).expect("sizes").clone();
        let want_g = arm.gravity(&qv);
        assert!((g - DVector::from_column_slice(want_g.as_slice())).amax() < 1e-12 * want_g.amax());
        let b = bias(&model, &mut data, &q, &v).expect("sizes").clone();
        let want_c = arm.coriolis(&qv, &vv) * vv;
        let c = b - DVector::from_column_slice(want_g.as_slice());
        assert!((c - DVector::from_column_slice(want_c.as_slice())).amax() < 1e-12 * want_m.amax());
    }
}

#[test]
fn wrong_lengths_are_errors_not_panics() {
    let model = arm3_tree();
    let mut data = Data::new(&model);
    let err = rnea(&model, &mut data, &[0.0; 3], &[0.0; 2], &[0.0; 3]).expect_err("short v");
    assert_eq!(err.what, "v");
    assert!(aba(&model, &mut data, &[0.0; 4], &[0.0; 3], &[0.0; 3]).is_err());
    assert!(crba(&model, &mut data, &[]).is_err());
}

#[test]
fn the_builder_rejects_a_zero_axis_and_a_later_parent() {
    let mut m = Model::new("bad");
    let zero = m.add_body(
        None,
        Transform::IDENTITY,
        JointKind::Revolute {
            axis: Vector3::zeros(),
        },
        RigidInertia::ZERO,
        info("z"),
    );
    assert!(matches!(zero, Err(ModelError::BadAxis { .. })));
    let later = m.add_body(
        Some(3),
        Transform::IDENTITY,
        JointKind::Revolute { axis: Vector3::x() },
        RigidInertia::ZERO,
        info("p"),
    );
    assert!(matches!(later, Err(ModelError::BadParent { .. })));
}
