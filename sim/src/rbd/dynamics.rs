//! [`Dynamics`]: a model, its workspace and the joint order of the bus, so that callers
//! (the URDF plant, the generic laws, `spine dynamics`) pass and get vectors in joint
//! order while the algorithms run in the model's parents-first body order. Allocation-free
//! after [`Dynamics::new`].

use super::algo::{self, Data, DimensionError};
use super::model::Model;
use nalgebra::DMatrix;

/// A model with its workspace, in joint order.
#[derive(Clone, Debug)]
pub struct Dynamics {
    /// The tree.
    pub model: Model,
    /// The algorithms' workspace.
    pub data: Data,
    /// `order[k]`: the body moved by the k-th joint of the bus.
    order: Vec<usize>,
    /// True when `order` is the identity (no permutation needed).
    identity: bool,
    /// Scratch in model order: q, v, a (or τ).
    qm: Vec<f64>,
    vm: Vec<f64>,
    am: Vec<f64>,
}

impl Dynamics {
    /// `order[k]` is the body of the k-th joint; it must be a permutation of the bodies.
    pub fn new(model: Model, order: Vec<usize>) -> Result<Self, DimensionError> {
        let n = model.dof();
        let mut seen = vec![false; n];
        let is_permutation = order.len() == n
            && order
                .iter()
                .all(|&b| b < n && !std::mem::replace(&mut seen[b], true));
        if !is_permutation {
            return Err(DimensionError {
                what: "joint order",
                got: order.len(),
                want: n,
            });
        }
        let identity = order.iter().enumerate().all(|(k, &b)| k == b);
        Ok(Self {
            data: Data::new(&model),
            model,
            order,
            identity,
            qm: vec![0.0; n],
            vm: vec![0.0; n],
            am: vec![0.0; n],
        })
    }

    /// The model in its own order (joint order = body order).
    pub fn in_model_order(model: Model) -> Self {
        let n = model.dof();
        Self {
            data: Data::new(&model),
            model,
            order: (0..n).collect(),
            identity: true,
            qm: vec![0.0; n],
            vm: vec![0.0; n],
            am: vec![0.0; n],
        }
    }

    /// The number of joints.
    pub fn dof(&self) -> usize {
        self.order.len()
    }

    /// `order[k]`: the body of joint k.
    pub fn body_of(&self, k: usize) -> usize {
        self.order[k]
    }

    fn load(
        &mut self,
        q: &[f64],
        v: Option<&[f64]>,
        a: Option<&[f64]>,
    ) -> Result<(), DimensionError> {
        let n = self.dof();
        let check = |what, x: &[f64]| algo::check(what, x, n);
        check("q", q)?;
        for (k, &b) in self.order.iter().enumerate() {
            self.qm[b] = q[k];
        }
        if let Some(v) = v {
            check("v", v)?;
            for (k, &b) in self.order.iter().enumerate() {
                self.vm[b] = v[k];
            }
        }
        if let Some(a) = a {
            check("a", a)?;
            for (k, &b) in self.order.iter().enumerate() {
                self.am[b] = a[k];
            }
        }
        Ok(())
    }

    fn store(&self, from: &[f64], out: &mut [f64]) {
        for (k, &b) in self.order.iter().enumerate() {
            out[k] = from[b];
        }
    }

    fn check_out(&self, out: &[f64]) -> Result<(), DimensionError> {
        algo::check("output", out, self.dof())
    }

    /// Gravity torques g(q) into `out`, N·m or N.
    pub fn gravity(&mut self, q: &[f64], out: &mut [f64]) -> Result<(), DimensionError> {
        self.check_out(out)?;
        self.load(q, None, None)?;
        algo::gravity(&self.model, &mut self.data, &self.qm)?;
        self.store(self.data.tau.as_slice(), out);
        Ok(())
    }

    /// Bias torques C(q, v) v + g(q) into `out`.
    pub fn bias(&mut self, q: &[f64], v: &[f64], out: &mut [f64]) -> Result<(), DimensionError> {
        self.check_out(out)?;
        self.load(q, Some(v), None)?;
        algo::bias(&self.model, &mut self.data, &self.qm, &self.vm)?;
        self.store(self.data.tau.as_slice(), out);
        Ok(())
    }

    /// Inverse dynamics M(q) a + C(q, v) v + g(q) into `out`.
    pub fn inverse(
        &mut self,
        q: &[f64],
        v: &[f64],
        a: &[f64],
        out: &mut [f64],
    ) -> Result<(), DimensionError> {
        self.check_out(out)?;
        self.load(q, Some(v), Some(a))?;
        algo::rnea(&self.model, &mut self.data, &self.qm, &self.vm, &self.am)?;
        self.store(self.data.tau.as_slice(), out);
        Ok(())
    }

    /// Forward dynamics: accelerations for torques `tau` into `out`.
    pub fn forward(
        &mut self,
        q: &[f64],
        v: &[f64],
        tau: &[f64],
        out: &mut [f64],
    ) -> Result<(), DimensionError> {
        self.check_out(out)?;
        self.load(q, Some(v), Some(tau))?;
        algo::aba(&self.model, &mut self.data, &self.qm, &self.vm, &self.am)?;
        self.store(self.data.qdd.as_slice(), out);
        Ok(())
    }

    /// The mass matrix M(q) in joint order into `out` (dof × dof).
    pub fn mass(&mut self, q: &[f64], out: &mut DMatrix<f64>) -> Result<(), DimensionError> {
        let n = self.dof();
        if out.nrows() != n || out.ncols() != n {
            return Err(DimensionError {
                what: "mass matrix",
                got: out.nrows(),
                want: n,
            });
        }
        self.load(q, None, None)?;
        algo::crba(&self.model, &mut self.data, &self.qm)?;
        if self.identity {
            out.copy_from(&self.data.mass);
        } else {
            for i in 0..n {
                for j in 0..n {
                    out[(i, j)] = self.data.mass[(self.order[i], self.order[j])];
                }
            }
        }
        Ok(())
    }

    /// Forward kinematics at `q`: every body's pose into `self.data` (read the frames with
    /// `algo::frame_pose(&self.model, &self.data, k)`).
    pub fn forward_kinematics(&mut self, q: &[f64]) -> Result<(), DimensionError> {
        self.load(q, None, None)?;
        algo::forward_kinematics(&self.model, &mut self.data, &self.qm)
    }

    /// Kinetic plus potential energy at (q, v), J (potential zero at the base origin).
    pub fn energy(&mut self, q: &[f64], v: &[f64]) -> Result<f64, DimensionError> {
        self.load(q, Some(v), None)?;
        algo::bias(&self.model, &mut self.data, &self.qm, &self.vm)?;
        let kinetic = algo::kinetic_energy(&self.model, &self.data, &self.vm);
        algo::forward_kinematics(&self.model, &mut self.data, &self.qm)?;
        Ok(kinetic + algo::potential_energy(&self.model, &self.data))
    }
}
