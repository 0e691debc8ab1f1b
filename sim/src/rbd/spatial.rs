//! Spatial (6D) algebra in Featherstone's Plücker convention, on nalgebra's fixed-size
//! 3-vectors and 3×3 matrices: motion and force vectors, coordinate transforms, rigid-body
//! inertias and the 6×6 articulated inertias of ABA. Everything is `Copy` and on the stack.
//!
//! Conventions (Featherstone, *Rigid Body Dynamics Algorithms*, ch. 2):
//! - a motion vector is `[ω; v]` (angular first), `v` the velocity of the body-fixed point at
//!   the frame's origin; a force vector is `[n; f]`, `n` the moment about the origin;
//! - `Transform { rot: E, trans: r }` is `ᴮX_A`: it maps motion vectors from A's coordinates
//!   to B's, where `E` rotates A-coordinates into B-coordinates and `r` is B's origin in A's
//!   coordinates. As a pose of B in A, the rotation matrix is `Eᵀ` and the position `r`.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// The skew matrix `[a]×` with `[a]× b = a × b`.
#[inline]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// A spatial motion vector (velocity or acceleration): angular part rad/s (rad/s²), linear
/// part m/s (m/s²) of the body point at the frame origin.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Motion {
    /// ω, rad/s (or rad/s² for an acceleration).
    pub ang: Vector3<f64>,
    /// v at the frame origin, m/s (or m/s²).
    pub lin: Vector3<f64>,
}

/// A spatial force vector: moment about the frame origin (N·m) and force (N).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Force {
    /// Moment about the frame origin, N·m.
    pub ang: Vector3<f64>,
    /// Force, N.
    pub lin: Vector3<f64>,
}

impl Motion {
    /// The zero motion.
    pub const ZERO: Motion = Motion {
        ang: Vector3::new(0.0, 0.0, 0.0),
        lin: Vector3::new(0.0, 0.0, 0.0),
    };

    /// `[ang; lin]`.
    #[inline]
    pub fn new(ang: Vector3<f64>, lin: Vector3<f64>) -> Self {
        Self { ang, lin }
    }

    /// `self × m` (the motion cross product `crm(self) m`).
    #[inline]
    pub fn cross_motion(&self, m: &Motion) -> Motion {
        Motion {
            ang: self.ang.cross(&m.ang),
            lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang),
        }
    }

    /// `self ×* f` (the force cross product `crf(self) f = −crm(self)ᵀ f`).
    #[inline]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin),
            lin: self.ang.cross(&f.lin),
        }
    }

    /// The scalar product with a force, `mᵀ f` (power, W, for a velocity).
    #[inline]
    pub fn dot(&self, f: &Force) -> f64 {
        self.ang.dot(&f.ang) + self.lin.dot(&f.lin)
    }

    /// `self · s` for a scalar `s`.
    #[inline]
    pub fn scale(&self, s: f64) -> Motion {
        Motion {
            ang: self.ang * s,
            lin: self.lin * s,
        }
    }

    /// `self + o`.
    #[inline]
    pub fn add(&self, o: &Motion) -> Motion {
        Motion {
            ang: self.ang + o.ang,
            lin: self.lin + o.lin,
        }
    }

    /// As a 6-vector `[ang; lin]`.
    #[inline]
    pub fn to_vector6(&self) -> Vector6<f64> {
        Vector6::new(
            self.ang.x, self.ang.y, self.ang.z, self.lin.x, self.lin.y, self.lin.z,
        )
    }

    /// From a 6-vector `[ang; lin]`.
    #[inline]
    pub fn from_vector6(v: &Vector6<f64>) -> Self {
        Self {
            ang: Vector3::new(v[0], v[1], v[2]),
            lin: Vector3::new(v[3], v[4], v[5]),
        }
    }
}

impl Force {
    /// The zero force.
    pub const ZERO: Force = Force {
        ang: Vector3::new(0.0, 0.0, 0.0),
        lin: Vector3::new(0.0, 0.0, 0.0),
    };

    /// `self + o`.
    #[inline]
    pub fn add(&self, o: &Force) -> Force {
        Force {
            ang: self.ang + o.ang,
            lin: self.lin + o.lin,
        }
    }

    /// `self · s`.
    #[inline]
    pub fn scale(&self, s: f64) -> Force {
        Force {
            ang: self.ang * s,
            lin: self.lin * s,
        }
    }

    /// As a 6-vector `[ang; lin]`.
    #[inline]
    pub fn to_vector6(&self) -> Vector6<f64> {
        Vector6::new(
            self.ang.x, self.ang.y, self.ang.z, self.lin.x, self.lin.y, self.lin.z,
        )
    }

    /// From a 6-vector `[ang; lin]`.
    #[inline]
    pub fn from_vector6(v: &Vector6<f64>) -> Self {
        Self {
            ang: Vector3::new(v[0], v[1], v[2]),
            lin: Vector3::new(v[3], v[4], v[5]),
        }
    }
}

/// A Plücker coordinate transform `ᴮX_A` (see the module comment).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// `E`: rotates A-coordinates into B-coordinates (the transpose of B's orientation in A).
    pub rot: Matrix3<f64>,
    /// `r`: B's origin in A's coordinates, m.
    pub trans: Vector3<f64>,
}

impl Default for Transform {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Transform {
    /// The identity transform.
    pub const IDENTITY: Transform = Transform {
        rot: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        trans: Vector3::new(0.0, 0.0, 0.0),
    };

    /// The transform to a frame B whose pose in A is rotation `r_ab` (B's axes in A's
    /// coordinates) and position `p_ab` (m).
    #[inline]
    pub fn from_pose(r_ab: &Matrix3<f64>, p_ab: &Vector3<f64>) -> Self {
        Self {
            rot: r_ab.transpose(),
            trans: *p_ab,
        }
    }

    /// B's orientation in A (the rotation matrix of the pose).
    #[inline]
    pub fn pose_rotation(&self) -> Matrix3<f64> {
        self.rot.transpose()
    }

    /// `ᴮX_A m`: a motion vector from A- to B-coordinates.
    #[inline]
    pub fn apply_motion(&self, m: &Motion) -> Motion {
        Motion {
            ang: self.rot * m.ang,
            lin: self.rot * (m.lin - self.trans.cross(&m.ang)),
        }
    }

    /// `(ᴮX_A)⁻¹ m`: a motion vector from B- back to A-coordinates.
    #[inline]
    pub fn inv_apply_motion(&self, m: &Motion) -> Motion {
        let ang = self.rot.tr_mul(&m.ang);
        Motion {
            ang,
            lin: self.rot.tr_mul(&m.lin) + self.trans.cross(&ang),
        }
    }

    /// `ᴮX_A* f`: a force vector from A- to B-coordinates.
    #[inline]
    pub fn apply_force(&self, f: &Force) -> Force {
        Force {
            ang: self.rot * (f.ang - self.trans.cross(&f.lin)),
            lin: self.rot * f.lin,
        }
    }

    /// `(ᴮX_A)ᵀ f = ᴬX_B* f`: a force vector from B- back to A-coordinates.
    #[inline]
    pub fn inv_apply_force(&self, f: &Force) -> Force {
        let lin = self.rot.tr_mul(&f.lin);
        Force {
            ang: self.rot.tr_mul(&f.ang) + self.trans.cross(&lin),
            lin,
        }
    }

    /// `self * a`, i.e. `ᶜX_A = ᶜX_B ᴮX_A` with `self = ᶜX_B`, `a = ᴮX_A`.
    #[inline]
    pub fn compose(&self, a: &Transform) -> Transform {
        Transform {
            rot: self.rot * a.rot,
            trans: a.trans + a.rot.tr_mul(&self.trans),
        }
    }

    /// The 6×6 motion-transform matrix `[E 0; −E[r]× E]`.
    pub fn to_matrix6(&self) -> Matrix6<f64> {
        let mut x = Matrix6::zeros();
        let erx = -self.rot * skew(&self.trans);
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rot);
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.rot);
        x.fixed_view_mut::<3, 3>(3, 0).copy_from(&erx);
        x
    }

    /// `Xᵀ I X` for a symmetric 6×6 inertia `I` in B-coordinates: the same inertia in
    /// A-coordinates (the ABA's articulated-inertia step), by 3×3 blocks.
    pub fn inertia_to_parent(&self, ib: &Matrix6<f64>) -> Matrix6<f64> {
        let e = &self.rot;
        let a = ib.fixed_view::<3, 3>(0, 0);
        let b = ib.fixed_view::<3, 3>(0, 3);
        let c = ib.fixed_view::<3, 3>(3, 3);
        // rotate: diag(E, E)ᵀ I diag(E, E)
        let a1 = e.tr_mul(&(a * e));
        let b1 = e.tr_mul(&(b * e));
        let c1 = e.tr_mul(&(c * e));
        // translate: [1 rx; 0 1] [A B; Bᵀ C] [1 0; −rx 1]
        let rx = skew(&self.trans);
        let brx = b1 * rx;
        let crx = c1 * rx;
        let a2 = a1 - brx - brx.transpose() - rx * crx;
        let b2 = b1 + rx * c1;
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&a2);
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&b2);
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&b2.transpose());
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&c1);
        out
    }
}

/// The rotation about a unit `axis` by `angle_rad` (Rodrigues), as B's axes in A.
#[inline]
pub fn axis_angle(axis: &Vector3<f64>, angle_rad: f64) -> Matrix3<f64> {
    let (s, c) = angle_rad.sin_cos();
    // [a]×² = a aᵀ − 1 for a unit axis: R = c 1 + s [a]× + (1 − c) a aᵀ, no 3×3 product
    let (x, y, z) = (axis.x, axis.y, axis.z);
    let t = 1.0 - c;
    Matrix3::new(
        c + t * x * x,
        t * x * y - s * z,
        t * x * z + s * y,
        t * x * y + s * z,
        c + t * y * y,
        t * y * z - s * x,
        t * x * z - s * y,
        t * y * z + s * x,
        c + t * z * z,
    )
}

/// URDF's `rpy` (fixed axes X, then Y, then Z): `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub fn rpy(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    Matrix3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}

/// The inertia of a rigid body in some frame: mass, first moment and rotational inertia
/// about the frame's origin (Featherstone's `[Ī  [h]×; [h]×ᵀ  m1]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidInertia {
    /// Mass, kg.
    pub mass_kg: f64,
    /// First moment `h = m c` (c the centre of mass in this frame), kg·m.
    pub h: Vector3<f64>,
    /// Rotational inertia about the frame origin, kg·m².
    pub i_o: Matrix3<f64>,
}

impl RigidInertia {
    /// No mass.
    pub const ZERO: RigidInertia = RigidInertia {
        mass_kg: 0.0,
        h: Vector3::new(0.0, 0.0, 0.0),
        i_o: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// A body of `mass_kg` with centre of mass `com_m` and inertia `i_com` about the centre of
    /// mass, both in this frame's coordinates (parallel-axis theorem).
    pub fn from_com(mass_kg: f64, com_m: &Vector3<f64>, i_com: &Matrix3<f64>) -> Self {
        let cx = skew(com_m);
        Self {
            mass_kg,
            h: com_m * mass_kg,
            i_o: i_com - cx * cx * mass_kg,
        }
    }

    /// The centre of mass in this frame, m (`None` without mass).
    pub fn com(&self) -> Option<Vector3<f64>> {
        (self.mass_kg > 0.0).then(|| self.h / self.mass_kg)
    }

    /// `I m`: the momentum of a body moving with `m`.
    #[inline]
    pub fn mul_motion(&self, m: &Motion) -> Force {
        Force {
            ang: self.i_o * m.ang + self.h.cross(&m.lin),
            lin: m.lin * self.mass_kg - self.h.cross(&m.ang),
        }
    }

    /// `self + o` (both in the same frame).
    #[inline]
    pub fn add(&self, o: &RigidInertia) -> RigidInertia {
        RigidInertia {
            mass_kg: self.mass_kg + o.mass_kg,
            h: self.h + o.h,
            i_o: self.i_o + o.i_o,
        }
    }

    /// This inertia, given in B-coordinates, expressed in A-coordinates (`Xᵀ I X` with
    /// `x = ᴮX_A`), in closed form.
    #[inline]
    pub fn to_parent(&self, x: &Transform) -> RigidInertia {
        let e = &x.rot;
        let r = &x.trans;
        let h_rot = e.tr_mul(&self.h);
        let h = h_rot + r * self.mass_kg;
        let i_rot = e.tr_mul(&(self.i_o * e));
        // [r]×[a]× = a rᵀ − (r·a) 1, so no 3×3 product is needed for the shift
        let shift = h_rot * r.transpose() + r * h.transpose();
        let mut i_o = i_rot - shift;
        let d = r.dot(&h_rot) + h.dot(r);
        for k in 0..3 {
            i_o[(k, k)] += d;
        }
        RigidInertia {
            mass_kg: self.mass_kg,
            h,
            i_o,
        }
    }

    /// As the symmetric 6×6 matrix.
    pub fn to_matrix6(&self) -> Matrix6<f64> {
        let hx = skew(&self.h);
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.i_o);
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&hx);
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx.transpose());
        out.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(Matrix3::identity() * self.mass_kg));
        out
    }
}

/// `I m` for a 6×6 (articulated) inertia.
#[inline]
pub fn mat6_mul_motion(i: &Matrix6<f64>, m: &Motion) -> Force {
    Force::from_vector6(&(i * m.to_vector6()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rand3(seed: &mut u64) -> Vector3<f64> {
        let mut next = || {
            *seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        Vector3::new(next(), next(), next())
    }

    fn rand_transform(seed: &mut u64) -> Transform {
        let axis = rand3(seed).normalize();
        let angle = rand3(seed).x * 3.0;
        Transform::from_pose(&axis_angle(&axis, angle), &rand3(seed))
    }

    #[test]
    fn closed_forms_equal_the_6x6_matrices() {
        let mut seed = 7;
        for _ in 0..50 {
            let x = rand_transform(&mut seed);
            let xm = x.to_matrix6();
            let m = Motion::new(rand3(&mut seed), rand3(&mut seed));
            let f = Force {
                ang: rand3(&mut seed),
                lin: rand3(&mut seed),
            };
            let close = |a: Vector6<f64>, b: Vector6<f64>| assert!((a - b).norm() < 1e-12);
            close(x.apply_motion(&m).to_vector6(), xm * m.to_vector6());
            close(
                x.inv_apply_motion(&m).to_vector6(),
                xm.try_inverse().expect("invertible") * m.to_vector6(),
            );
            close(
                x.inv_apply_force(&f).to_vector6(),
                xm.transpose() * f.to_vector6(),
            );
            close(
                x.apply_force(&f).to_vector6(),
                xm.try_inverse().expect("invertible").transpose() * f.to_vector6(),
            );
            let c = rand3(&mut seed);
            let i = RigidInertia::from_com(
                2.0,
                &c,
                &Matrix3::from_diagonal(&Vector3::new(0.3, 0.2, 0.1)),
            );
            let want = xm.transpose() * i.to_matrix6() * xm;
            assert!((i.to_parent(&x).to_matrix6() - want).norm() < 1e-12);
            assert!((x.inertia_to_parent(&i.to_matrix6()) - want).norm() < 1e-12);
            close(
                i.mul_motion(&m).to_vector6(),
                i.to_matrix6() * m.to_vector6(),
            );
            let y = rand_transform(&mut seed);
            assert!((y.compose(&x).to_matrix6() - y.to_matrix6() * xm).norm() < 1e-12);
        }
    }

    #[test]
    fn cross_products_are_dual() {
        let mut seed = 3;
        let v = Motion::new(rand3(&mut seed), rand3(&mut seed));
        let m = Motion::new(rand3(&mut seed), rand3(&mut seed));
        let f = Force {
            ang: rand3(&mut seed),
            lin: rand3(&mut seed),
        };
        // (v ×* f) · m = −f · (v × m)
        let lhs = m.dot(&v.cross_force(&f));
        let rhs = -v.cross_motion(&m).dot(&f);
        assert!((lhs - rhs).abs() < 1e-12);
    }

    #[test]
    fn rpy_matches_its_definition() {
        let r = rpy(0.3, -0.7, 1.1);
        let want = axis_angle(&Vector3::z(), 1.1)
            * axis_angle(&Vector3::y(), -0.7)
            * axis_angle(&Vector3::x(), 0.3);
        assert!((r - want).norm() < 1e-14);
    }
}
