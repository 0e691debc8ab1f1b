//! The flexible two-wheel self-balancing humanoid of seed 001 (MODELS.md C): parameters,
//! the nonlinear model derived from the Lagrangian of eq. (10), the paper's linear model
//! (K12..K27), the analytic and numeric linearisations of the derived model, energy, and the
//! two-wheel + heading extension.
//!
//! Generalised coordinates (x, θ1, θ2): axle position (m), base tilt and upper-body tilt (rad,
//! from the vertical). The paper's input is the axle acceleration u = ẍ (x is driven), so the
//! model returns θ̈1, θ̈2 given ẍ. From eq. (10), with `a1 = (m2 + m3) l1`, `a2 = m2 (l1 + l2)`,
//! `b = m2 l1 (l1 + l2)`, `M11 = (m2 + 3/2 m3) l1²`,
//! `M22 = m2 (3 l1² + 7 l2² + 6 l1 l2)/3 + m3 l1²/2`, and `s21 = sin(θ2 − θ1)`:
//!
//! ```text
//! M11 θ̈1 + b cos(θ2−θ1) θ̈2 = a1 cosθ1 ẍ + b s21 θ̇2² + a1 g sinθ1 + τ_s1
//! b cos(θ2−θ1) θ̈1 + M22 θ̈2 = a2 cosθ2 ẍ − b s21 θ̇1² + a2 g sinθ2 + τ_s2
//! Q_x = Mxx ẍ − a1 cosθ1 θ̈1 − a2 cosθ2 θ̈2 + a1 sinθ1 θ̇1² + a2 sinθ2 θ̇2²   (axle force)
//! ```
//!
//! with `Mxx = m1 + m2 + m3` and the optional lumbar torque `τ_s2 = −k(θ2−θ1) − c(θ̇2−θ̇1)`,
//! `τ_s1 = −τ_s2` (default k = c = 0, the paper as printed).
//!
//! Two-wheel extension (assumptions, the seed gives no data): wheel radius 0.08 m, track width
//! 0.36 m, wheel inertia 0.004 kg·m² each (a 1.25 kg, 0.08 m disc-like wheel with hub).
//! Wheels left/right with ground-contact accelerations a_L, a_R: ẍ = (a_L + a_R)/2 and the
//! heading (ψ, positive counter-clockwise seen from above) follows the kinematic
//! differential ψ̈ = (a_R − a_L)/W. With the paper's split `u_L = u_lin + u_rot`,
//! `u_R = u_lin − u_rot`, a positive u_rot turns clockwise: ψ̈ = −2 u_rot / W.

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// 6×6 state matrix.
pub type SMatrix6 = SMatrix<f64, 6, 6>;
/// 6-vector (state z = [x, θ1, θ2, ẋ, θ̇1, θ̇2] or input column).
pub type SVector6 = SVector<f64, 6>;

/// Parameters of the balancer (MODELS.md C) plus the documented wheel assumptions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BalancerParams {
    /// Base mass m1, kg.
    pub m1_kg: f64,
    /// Upper-body mass m2, kg.
    pub m2_kg: f64,
    /// Lumbar spring and hinge mass m3, kg.
    pub m3_kg: f64,
    /// l1, m.
    pub l1_m: f64,
    /// l2, m.
    pub l2_m: f64,
    /// l3, m (listed by the paper; it does not appear in eq. (10)).
    pub l3_m: f64,
    /// Gravitational acceleration, m/s².
    #[serde(default = "default_g")]
    pub gravity_mps2: f64,
    /// Optional lumbar stiffness k, N·m/rad (0 = paper).
    #[serde(default)]
    pub lumbar_stiffness_nm_per_rad: f64,
    /// Optional lumbar damping c, N·m·s/rad (0 = paper).
    #[serde(default)]
    pub lumbar_damping_nms_per_rad: f64,
    /// Wheel radius, m (assumption).
    #[serde(default = "default_wheel_radius")]
    pub wheel_radius_m: f64,
    /// Track width (distance between wheel contact points), m (assumption).
    #[serde(default = "default_track")]
    pub track_width_m: f64,
    /// Rotational inertia of one wheel about its axle, kg·m² (assumption; used when the
    /// wheels are free, `Disabled`).
    #[serde(default = "default_wheel_inertia")]
    pub wheel_inertia_kgm2: f64,
}

fn default_g() -> f64 {
    9.8
}
fn default_wheel_radius() -> f64 {
    0.08
}
fn default_track() -> f64 {
    0.36
}
fn default_wheel_inertia() -> f64 {
    0.004
}

impl BalancerParams {
    /// The paper's values with the documented wheel assumptions and no lumbar spring.
    pub fn paper() -> Self {
        Self {
            m1_kg: 8.0,
            m2_kg: 10.0,
            m3_kg: 1.0,
            l1_m: 0.05,
            l2_m: 0.3,
            l3_m: 0.05,
            gravity_mps2: 9.8,
            lumbar_stiffness_nm_per_rad: 0.0,
            lumbar_damping_nms_per_rad: 0.0,
            wheel_radius_m: default_wheel_radius(),
            track_width_m: default_track(),
            wheel_inertia_kgm2: default_wheel_inertia(),
        }
    }

    /// Checks finiteness and signs.
    pub fn validate(&self) -> Result<(), crate::params::ParamError> {
        let v = [
            self.m1_kg,
            self.m2_kg,
            self.m3_kg,
            self.l1_m,
            self.l2_m,
            self.l3_m,
            self.gravity_mps2,
            self.lumbar_stiffness_nm_per_rad,
            self.lumbar_damping_nms_per_rad,
            self.wheel_radius_m,
            self.track_width_m,
            self.wheel_inertia_kgm2,
        ];
        if v.iter().any(|x| !x.is_finite()) {
            return Err(crate::params::ParamError::new(
                "balancer",
                "parameter is not finite",
            ));
        }
        if self.m1_kg < 0.0 || self.m2_kg <= 0.0 || self.m3_kg < 0.0 {
            return Err(crate::params::ParamError::new(
                "balancer",
                "masses must be >= 0 (m2 > 0)",
            ));
        }
        if self.l1_m <= 0.0 || self.l2_m < 0.0 || self.wheel_radius_m <= 0.0 {
            return Err(crate::params::ParamError::new(
                "balancer",
                "lengths and wheel radius must be > 0",
            ));
        }
        if self.track_width_m <= 0.0 || self.wheel_inertia_kgm2 < 0.0 {
            return Err(crate::params::ParamError::new(
                "balancer",
                "track width must be > 0 and wheel inertia >= 0",
            ));
        }
        if self.lumbar_stiffness_nm_per_rad < 0.0 || self.lumbar_damping_nms_per_rad < 0.0 {
            return Err(crate::params::ParamError::new(
                "balancer",
                "lumbar stiffness/damping must be >= 0",
            ));
        }
        Ok(())
    }
}

/// The paper's linear-model coefficients (eq. 17–21): `θ̈1 = K12 θ1 + K13 θ2 + K17 u` and
/// `θ̈2 = K22 θ1 + K23 θ2 + K27 u`, with u = ẍ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PaperCoefficients {
    /// K12: θ̈1 per θ1, 1/s².
    pub k12: f64,
    /// K13: θ̈1 per θ2, 1/s².
    pub k13: f64,
    /// K17: θ̈1 per axle acceleration u, rad/m.
    pub k17: f64,
    /// K22: θ̈2 per θ1, 1/s².
    pub k22: f64,
    /// K23: θ̈2 per θ2, 1/s².
    pub k23: f64,
    /// K27: θ̈2 per axle acceleration u, rad/m.
    pub k27: f64,
}

/// The balancer model with constants precomputed.
#[derive(Clone, Debug, PartialEq)]
pub struct Balancer {
    /// The parameters the model was built from. The dynamics use constants precomputed from
    /// the masses and lengths: to change those, build a new model with [`Balancer::new`].
    pub params: BalancerParams,
    a1: f64,
    a2: f64,
    b: f64,
    m11: f64,
    m22: f64,
    mxx: f64,
}

impl Balancer {
    /// Builds the model; parameters are not validated here (see
    /// [`BalancerParams::validate`]).
    pub fn new(params: BalancerParams) -> Self {
        let (m1, m2, m3) = (params.m1_kg, params.m2_kg, params.m3_kg);
        let (l1, l2) = (params.l1_m, params.l2_m);
        Self {
            a1: (m2 + m3) * l1,
            a2: m2 * (l1 + l2),
            b: m2 * l1 * (l1 + l2),
            m11: (m2 + 1.5 * m3) * l1 * l1,
            m22: m2 * (3.0 * l1 * l1 + 7.0 * l2 * l2 + 6.0 * l1 * l2) / 3.0 + 0.5 * m3 * l1 * l1,
            mxx: m1 + m2 + m3,
            params,
        }
    }

    /// The paper's robot.
    pub fn paper() -> Self {
        Self::new(BalancerParams::paper())
    }

    /// Lumbar torques (τ_s1, τ_s2) on base and upper body, N·m.
    #[inline]
    pub fn lumbar_torque(&self, th: &Vector2<f64>, thd: &Vector2<f64>) -> Vector2<f64> {
        let k = self.params.lumbar_stiffness_nm_per_rad;
        let c = self.params.lumbar_damping_nms_per_rad;
        let t2 = -k * (th[1] - th[0]) - c * (thd[1] - thd[0]);
        Vector2::new(-t2, t2)
    }

    /// θ̈ = (θ̈1, θ̈2) for a given axle acceleration `xdd_mps2`, rad/s². `None` if singular.
    #[inline]
    pub fn theta_accel(
        &self,
        th: &Vector2<f64>,
        thd: &Vector2<f64>,
        xdd_mps2: f64,
    ) -> Option<Vector2<f64>> {
        let (s1, c1) = th[0].sin_cos();
        let (s2, c2) = th[1].sin_cos();
        self.theta_accel_sc([s1, c1, s2, c2], th, thd, xdd_mps2)
    }

    /// [`Balancer::theta_accel`] from `[sin θ1, cos θ1, sin θ2, cos θ2]`.
    #[inline]
    pub fn theta_accel_sc(
        &self,
        sc: [f64; 4],
        th: &Vector2<f64>,
        thd: &Vector2<f64>,
        xdd_mps2: f64,
    ) -> Option<Vector2<f64>> {
        let g = self.params.gravity_mps2;
        let [s1, c1, s2, c2] = sc;
        let s21 = s2 * c1 - c2 * s1;
        let c21 = c2 * c1 + s2 * s1;
        let m = Matrix2::new(self.m11, self.b * c21, self.b * c21, self.m22);
        let ts = self.lumbar_torque(th, thd);
        let rhs = Vector2::new(
            self.a1 * c1 * xdd_mps2 + self.b * s21 * thd[1] * thd[1] + self.a1 * g * s1 + ts[0],
            self.a2 * c2 * xdd_mps2 - self.b * s21 * thd[0] * thd[0] + self.a2 * g * s2 + ts[1],
        );
        crate::linalg::solve2(&m, &rhs)
    }

    /// Generalised axle force Q_x (N) needed for ẍ given the θ̈ that results.
    pub fn axle_force(
        &self,
        th: &Vector2<f64>,
        thd: &Vector2<f64>,
        xdd_mps2: f64,
        thdd: &Vector2<f64>,
    ) -> f64 {
        let (s1, c1) = th[0].sin_cos();
        let (s2, c2) = th[1].sin_cos();
        self.axle_force_sc([s1, c1, s2, c2], thd, xdd_mps2, thdd)
    }

    /// [`Balancer::axle_force`] from `[sin θ1, cos θ1, sin θ2, cos θ2]`.
    #[inline]
    pub fn axle_force_sc(
        &self,
        sc: [f64; 4],
        thd: &Vector2<f64>,
        xdd_mps2: f64,
        thdd: &Vector2<f64>,
    ) -> f64 {
        let [s1, c1, s2, c2] = sc;
        self.mxx * xdd_mps2 - self.a1 * c1 * thdd[0] - self.a2 * c2 * thdd[1]
            + self.a1 * s1 * thd[0] * thd[0]
            + self.a2 * s2 * thd[1] * thd[1]
    }

    /// Full 3×3 mass matrix of (x, θ1, θ2), with `extra_xx` added to M_xx (e.g. the wheels'
    /// equivalent mass 2 J_w / r²).
    pub fn mass_matrix_full(&self, th: &Vector2<f64>, extra_xx: f64) -> Matrix3<f64> {
        let c1 = th[0].cos();
        let c2 = th[1].cos();
        let c21 = (th[1] - th[0]).cos();
        let mx1 = -self.a1 * c1;
        let mx2 = -self.a2 * c2;
        let m12 = self.b * c21;
        Matrix3::new(
            self.mxx + extra_xx,
            mx1,
            mx2,
            mx1,
            self.m11,
            m12,
            mx2,
            m12,
            self.m22,
        )
    }

    /// Accelerations (ẍ, θ̈1, θ̈2) with the axle free: generalised axle force `q_x_n`
    /// (0 = wheels unpowered) and the wheels' rotational inertia included.
    pub fn free_accel(
        &self,
        th: &Vector2<f64>,
        thd: &Vector2<f64>,
        q_x_n: f64,
    ) -> Option<Vector3<f64>> {
        let g = self.params.gravity_mps2;
        let r = self.params.wheel_radius_m;
        let extra = 2.0 * self.params.wheel_inertia_kgm2 / (r * r);
        let m = self.mass_matrix_full(th, extra);
        let (s1, _) = th[0].sin_cos();
        let (s2, _) = th[1].sin_cos();
        let s21 = (th[1] - th[0]).sin();
        let ts = self.lumbar_torque(th, thd);
        let rhs = Vector3::new(
            q_x_n - self.a1 * s1 * thd[0] * thd[0] - self.a2 * s2 * thd[1] * thd[1],
            self.b * s21 * thd[1] * thd[1] + self.a1 * g * s1 + ts[0],
            -self.b * s21 * thd[0] * thd[0] + self.a2 * g * s2 + ts[1],
        );
        crate::linalg::solve_spd3(&m, &rhs)
    }

    /// ż = f(z, u) for z = [x, θ1, θ2, ẋ, θ̇1, θ̇2] and u = ẍ. Non-finite on singular M.
    #[inline]
    pub fn deriv(&self, z: &SVector6, u_mps2: f64) -> SVector6 {
        let th = Vector2::new(z[1], z[2]);
        let thd = Vector2::new(z[4], z[5]);
        let a = self
            .theta_accel(&th, &thd, u_mps2)
            .unwrap_or(Vector2::new(f64::NAN, f64::NAN));
        SVector6::new(z[3], z[4], z[5], u_mps2, a[0], a[1])
    }

    /// Ground-frame mechanical energy T + V (+ lumbar spring), J.
    pub fn energy(&self, z: &SVector6) -> f64 {
        let th = Vector2::new(z[1], z[2]);
        let m = self.mass_matrix_full(&th, 0.0);
        let qd = Vector3::new(z[3], z[4], z[5]);
        0.5 * qd.dot(&(m * qd)) + self.potential_energy(&th)
    }

    /// Potential energy `g(a1 cosθ1 + a2 cosθ2) + ½ k (θ2 − θ1)²`, J.
    pub fn potential_energy(&self, th: &Vector2<f64>) -> f64 {
        let g = self.params.gravity_mps2;
        let d = th[1] - th[0];
        g * (self.a1 * th[0].cos() + self.a2 * th[1].cos())
            + 0.5 * self.params.lumbar_stiffness_nm_per_rad * d * d
    }

    /// Energy in the frame moving with the axle, `½ θ̇ᵀ M_θθ θ̇ + V`, J. It is the conserved
    /// quantity (Jacobi integral plus the constant ½ Mxx ẋ²) when ẍ = 0 and c = 0, whatever ẋ is.
    pub fn internal_energy(&self, z: &SVector6) -> f64 {
        let th = Vector2::new(z[1], z[2]);
        let c21 = (z[2] - z[1]).cos();
        let m = Matrix2::new(self.m11, self.b * c21, self.b * c21, self.m22);
        let thd = Vector2::new(z[4], z[5]);
        0.5 * thd.dot(&(m * thd)) + self.potential_energy(&th)
    }

    /// K12..K27 by the paper's formulas (MODELS.md C, eq. 17–21), with the paper's g.
    pub fn paper_coefficients(&self) -> PaperCoefficients {
        let p = &self.params;
        let (m2, m3, l1, l2, g) = (p.m2_kg, p.m3_kg, p.l1_m, p.l2_m, p.gravity_mps2);
        let a = (m2 + 0.5 * m3) * l1 * l1 / 3.0 + m2 / 3.0 * (6.0 * l1 * l2 + 7.0 * l2 * l2);
        let l12 = l1 + l2;
        let den1 = (m2 + 0.75 * m3) * l1 * l1 * a - m2 * m2 * l1 * l1 * l12 * l12;
        let k12 = a * (m2 + m3) * g * l1 / den1;
        let k13 = g * m2 * m2 * l1 * l12 * l12 / den1;
        let k17 = (a * (m2 + m3) * l1 + m2 * m2 * l1 * l12 * l12) / den1;
        let mm = m2 + 0.75 * m3;
        let den2 = m2 * m2 * l12 * l12 * l1
            - mm * mm * l1 * l1 / 3.0
            - (7.0 * l2 * l2 + 6.0 * l1 * l2) * m2 * mm / 3.0;
        let k22 = l1 * l12 * m2 * mm / den2;
        let k23 = -g * l12 * m2 * mm * l1 / den2;
        let k27 = m2 * l1 * mm * l12 / den2;
        PaperCoefficients {
            k12,
            k13,
            k17,
            k22,
            k23,
            k27,
        }
    }

    /// The paper's linear model ż = A z + B u (eq. 17–21).
    pub fn paper_linear_model(&self) -> (SMatrix6, SVector6) {
        let k = self.paper_coefficients();
        let mut a = kinematic_rows();
        a[(4, 1)] = k.k12;
        a[(4, 2)] = k.k13;
        a[(5, 1)] = k.k22;
        a[(5, 2)] = k.k23;
        let mut b = SVector6::zeros();
        b[3] = 1.0;
        b[4] = k.k17;
        b[5] = k.k27;
        (a, b)
    }

    /// The analytic linearisation of the derived model about upright rest (z = 0, u = 0),
    /// including the optional lumbar spring and damper.
    pub fn derived_linearisation(&self) -> (SMatrix6, SVector6) {
        let g = self.params.gravity_mps2;
        let k = self.params.lumbar_stiffness_nm_per_rad;
        let c = self.params.lumbar_damping_nms_per_rad;
        let m = Matrix2::new(self.m11, self.b, self.b, self.m22);
        let minv = m.try_inverse().unwrap_or(Matrix2::from_element(f64::NAN));
        // M θ̈ = Kθ θ + Cθ θ̇ + Bθ u
        let kth = Matrix2::new(self.a1 * g - k, k, k, self.a2 * g - k);
        let cth = Matrix2::new(-c, c, c, -c);
        let bth = Vector2::new(self.a1, self.a2);
        let (ak, ac, bu) = (minv * kth, minv * cth, minv * bth);
        let mut a = kinematic_rows();
        for i in 0..2 {
            for j in 0..2 {
                a[(4 + i, 1 + j)] = ak[(i, j)];
                a[(4 + i, 4 + j)] = ac[(i, j)];
            }
        }
        let mut b = SVector6::zeros();
        b[3] = 1.0;
        b[4] = bu[0];
        b[5] = bu[1];
        (a, b)
    }

    /// Central finite-difference linearisation of [`Balancer::deriv`] about (z0, u0).
    pub fn linearise_numeric(&self, z0: &SVector6, u0: f64, eps: f64) -> (SMatrix6, SVector6) {
        let mut a = SMatrix6::zeros();
        for j in 0..6 {
            let mut zp = *z0;
            let mut zm = *z0;
            zp[j] += eps;
            zm[j] -= eps;
            let col = (self.deriv(&zp, u0) - self.deriv(&zm, u0)) / (2.0 * eps);
            a.set_column(j, &col);
        }
        let b = (self.deriv(z0, u0 + eps) - self.deriv(z0, u0 - eps)) / (2.0 * eps);
        (a, b)
    }

    /// Splits (u_lin, u_rot) into wheel accelerations [a_L, a_R] = [u_lin + u_rot, u_lin − u_rot].
    pub fn wheel_split(u_lin_mps2: f64, u_rot_mps2: f64) -> [f64; 2] {
        [u_lin_mps2 + u_rot_mps2, u_lin_mps2 - u_rot_mps2]
    }

    /// (ẍ, ψ̈) from wheel accelerations [a_L, a_R]: ẍ = (a_L + a_R)/2, ψ̈ = (a_R − a_L)/W.
    pub fn wheel_combine(&self, wheels_mps2: [f64; 2]) -> (f64, f64) {
        (
            0.5 * (wheels_mps2[0] + wheels_mps2[1]),
            (wheels_mps2[1] - wheels_mps2[0]) / self.params.track_width_m,
        )
    }

    /// Wheel rotation angles [φ_L, φ_R] (rad) for axle position x (m) and heading ψ (rad),
    /// assuming rolling without slip and both wheels at 0 when x = ψ = 0.
    pub fn wheel_angles(&self, x_m: f64, psi_rad: f64) -> [f64; 2] {
        let half = 0.5 * self.params.track_width_m * psi_rad;
        let r = self.params.wheel_radius_m;
        [(x_m - half) / r, (x_m + half) / r]
    }
}

fn kinematic_rows() -> SMatrix6 {
    let mut a = SMatrix6::zeros();
    a[(0, 3)] = 1.0;
    a[(1, 4)] = 1.0;
    a[(2, 5)] = 1.0;
    a
}
