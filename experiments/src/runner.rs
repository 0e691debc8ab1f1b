//! The closed loop used by every experiment: a `dyn SimPlant` stepped one control period at a
//! time with the command held (the plants integrate with RK4 substeps, 4 × 0.25 ms per 1 ms by
//! default), a `dyn DynLaw` answering each sample, and a setpoint function. Deterministic.

use anyhow::Result;
use spine_controllers::{DynLaw, Setpoint};
use spine_sim::{ActuatorCommand, PlantError, SimPlant};

/// Everything recorded at each control sample (before the command is applied).
#[derive(Clone, Debug, Default)]
pub struct Trace {
    /// Sample times, s.
    pub t: Vec<f64>,
    /// Joint positions at each sample (rad; m for the balancer's x).
    pub q: Vec<Vec<f64>>,
    /// Joint velocities at each sample (rad/s; m/s).
    pub qd: Vec<Vec<f64>>,
    /// The setpoint's positions q* at each sample.
    pub q_ref: Vec<Vec<f64>>,
    /// The setpoint's velocities q̇* at each sample (empty where the setpoint has none).
    pub qd_ref: Vec<Vec<f64>>,
    /// The command's values (torques N·m, or u0 for the acceleration loop, or wheel accels).
    pub cmd: Vec<Vec<f64>>,
    /// Plant effort at the end of the period (applied torque; axle force for the balancer).
    pub effort: Vec<Vec<f64>>,
    /// Time at which the state diverged (non-finite or |q| > `blowup`), if it did.
    pub diverged_at_s: Option<f64>,
}

impl Trace {
    /// Tracking error q − q* of joint j at every sample.
    pub fn err(&self, j: usize) -> Vec<f64> {
        self.q
            .iter()
            .zip(&self.q_ref)
            .map(|(q, r)| q[j] - r[j])
            .collect()
    }

    /// max |e_j| over samples with t in [t0, t1] (∞ if the run diverged before t1).
    pub fn max_abs_err(&self, j: usize, t0: f64, t1: f64) -> f64 {
        if let Some(td) = self.diverged_at_s {
            if td <= t1 {
                return f64::INFINITY;
            }
        }
        self.err(j)
            .iter()
            .zip(&self.t)
            .filter(|(_, t)| **t >= t0 - 1e-12 && **t <= t1 + 1e-12)
            .map(|(e, _)| e.abs())
            .fold(0.0, f64::max)
    }

    /// RMS of e_j over [t0, t1].
    pub fn rms_err(&self, j: usize, t0: f64, t1: f64) -> f64 {
        if self.diverged_at_s.is_some() {
            return f64::INFINITY;
        }
        let v: Vec<f64> = self
            .err(j)
            .iter()
            .zip(&self.t)
            .filter(|(_, t)| **t >= t0 - 1e-12 && **t <= t1 + 1e-12)
            .map(|(e, _)| e * e)
            .collect();
        if v.is_empty() {
            return f64::NAN;
        }
        (v.iter().sum::<f64>() / v.len() as f64).sqrt()
    }

    /// |e_j| at the last sample.
    pub fn final_abs_err(&self, j: usize) -> f64 {
        if self.diverged_at_s.is_some() {
            return f64::INFINITY;
        }
        self.err(j).last().map(|e| e.abs()).unwrap_or(f64::NAN)
    }

    /// Earliest time after which |e_j| stays below `tol` (∞ if never).
    pub fn settling_time(&self, j: usize, tol: f64) -> f64 {
        if self.diverged_at_s.is_some() {
            return f64::INFINITY;
        }
        let e = self.err(j);
        let mut settle = 0.0;
        for (i, v) in e.iter().enumerate() {
            if v.abs() >= tol {
                settle = match self.t.get(i + 1) {
                    Some(t) => *t,
                    None => f64::INFINITY,
                };
            }
        }
        settle
    }

    /// max |effort_j|.
    pub fn peak_effort(&self, j: usize) -> f64 {
        self.effort
            .iter()
            .map(|e| e.get(j).map(|v| v.abs()).unwrap_or(0.0))
            .fold(0.0, f64::max)
    }

    /// One row per sample for a CSV: t, then q, q* and the effort (as many values as each
    /// has; no effort where the run stopped before one was recorded).
    pub fn tracking_rows(&self) -> Vec<Vec<f64>> {
        (0..self.t.len())
            .map(|i| {
                let mut r = vec![self.t[i]];
                r.extend(&self.q[i]);
                r.extend(&self.q_ref[i]);
                r.extend(self.effort.get(i).cloned().unwrap_or_default());
                r
            })
            .collect()
    }

    /// (t, value) pairs for plotting.
    pub fn series(&self, pick: impl Fn(usize) -> f64) -> Vec<(f64, f64)> {
        (0..self.t.len()).map(|i| (self.t[i], pick(i))).collect()
    }
}

fn cmd_values(c: &ActuatorCommand) -> Vec<f64> {
    match c {
        ActuatorCommand::Disabled => vec![],
        ActuatorCommand::Torque(v)
        | ActuatorCommand::Acceleration(v)
        | ActuatorCommand::Velocity(v) => v.clone(),
        ActuatorCommand::AccelLoop { u0_nm, .. } => u0_nm.clone(),
    }
}

/// Runs the loop from the plant's current state for `t_end_s` at period `dt_s`.
/// `blowup` bounds |q| (beyond it the run counts as diverged and stops).
pub fn run_loop(
    plant: &mut dyn SimPlant,
    law: &mut dyn DynLaw,
    mut setpoint: impl FnMut(f64) -> Result<Setpoint>,
    t_end_s: f64,
    dt_s: f64,
    blowup: f64,
) -> Result<Trace> {
    let steps = (t_end_s / dt_s).round() as usize;
    let mut tr = Trace::default();
    for k in 0..=steps {
        let t = k as f64 * dt_s;
        let s = plant.sample();
        let sp = setpoint(t)?;
        if s.position
            .iter()
            .chain(&s.velocity)
            .any(|v| !v.is_finite() || v.abs() > blowup)
        {
            tr.diverged_at_s = Some(t);
            break;
        }
        let cmd = law.step(&s, &sp, dt_s)?;
        tr.t.push(t);
        tr.q.push(s.position.clone());
        tr.qd.push(s.velocity.clone());
        tr.q_ref.push(sp.q.clone());
        tr.qd_ref.push(sp.qd.clone());
        tr.cmd.push(cmd_values(&cmd));
        if k == steps {
            tr.effort.push(s.effort.clone());
            break;
        }
        match plant.step(&cmd, dt_s) {
            Ok(()) => tr.effort.push(plant.sample().effort),
            Err(PlantError::Diverged { t_s }) => {
                tr.effort.push(s.effort.clone());
                tr.diverged_at_s = Some(t_s);
                break;
            }
            Err(e) => return Err(e.into()),
        }
    }
    Ok(tr)
}
