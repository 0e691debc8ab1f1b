//! config/robots/arm2/arm2.urdf and arm3/arm3.urdf through the generic algorithms equal the
//! closed-form M, C q̇ and g of `spine_sim::{arm2, arm3}` to 1e-12 (relative to the largest
//! entry) at random states.

use nalgebra::{DMatrix, DVector, SMatrix, SVector, Vector3};
use spine_sim::rbd::{bias, crba, gravity, Data};
use spine_sim::Manipulator;
use spine_urdf::{Robot, Selection};
use std::path::PathBuf;

fn robot(name: &str) -> Robot {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../config/robots/{name}/{name}.urdf"));
    Robot::load(&path, &Selection::default()).unwrap_or_else(|e| panic!("{e}"))
}

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

fn check_against<const N: usize>(robot: &Robot, arm: &impl Manipulator<N>, seed: u64) -> f64 {
    assert!(robot.is_model_order());
    let model = &robot.model;
    let mut data = Data::new(model);
    let mut rng = Lcg(seed);
    let mut worst: f64 = 0.0;
    for _ in 0..200 {
        let q: SVector<f64, N> = SVector::from_fn(|_, _| rng.next() * 4.0);
        let v: SVector<f64, N> = SVector::from_fn(|_, _| rng.next() * 5.0);
        let m_want: SMatrix<f64, N, N> = arm.mass_matrix(&q);
        let g_want = arm.gravity(&q);
        let c_want = arm.coriolis(&q, &v) * v;
        let m = crba(model, &mut data, q.as_slice()).expect("sizes").clone();
        let g = gravity(model, &mut data, q.as_slice())
            .expect("sizes")
            .clone();
        let b = bias(model, &mut data, q.as_slice(), v.as_slice())
            .expect("sizes")
            .clone();
        let rel = |got: &DMatrix<f64>, want: &[f64]| {
            let want = DMatrix::from_column_slice(got.nrows(), got.ncols(), want);
            (got - &want).amax() / want.amax().max(1.0)
        };
        worst = worst
            .max(rel(&m, m_want.as_slice()))
            .max(rel(
                &DMatrix::from_column_slice(N, 1, g.as_slice()),
                g_want.as_slice(),
            ))
            .max(rel(
                &DMatrix::from_column_slice(N, 1, (b - &g).as_slice()),
                c_want.as_slice(),
            ));
        let _: &DVector<f64> = &data.tau;
    }
    worst
}

#[test]
fn arm3_urdf_equals_the_closed_form() {
    let mut robot = robot("arm3");
    assert_eq!(robot.joint_names(), ["q1", "q2", "q3"]);
    // the paper's g; the URDF's plane is x-z (see the file's comment)
    robot.model.gravity_mps2 = Vector3::new(0.0, 0.0, -9.8);
    let worst = check_against(&robot, &spine_sim::arm3::Arm3::paper(), 1);
    assert!(worst < 1e-12, "largest relative difference {worst:e}");
}

#[test]
fn arm2_urdf_equals_the_closed_form() {
    let robot = robot("arm2");
    let worst = check_against(&robot, &spine_sim::arm2::Arm2::paper(), 2);
    assert!(worst < 1e-12, "largest relative difference {worst:e}");
    let j = &robot.model.joint[0];
    assert_eq!((j.damping, j.friction, j.effort), (2.288, 7.170, 1500.0));
}
