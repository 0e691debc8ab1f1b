//! Fast, accurate sines and cosines near a base angle, for the RK4 stage evaluations of one
//! control period: `sin(a0 + d)` and `cos(a0 + d)` from the base's `sin_cos` and a Taylor
//! polynomial in d (exact to < 1e-17 for |d| ≤ 0.1 rad), falling back to `sin_cos` beyond.
//! Within a 1 ms period joint angles move far less than 0.1 rad, so the libm calls (the bulk
//! of a derivative evaluation) happen once per period instead of once per stage.

/// A base angle with its sine and cosine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SinCosNear {
    a0: f64,
    s0: f64,
    c0: f64,
}

/// Largest |a − a0| served by the polynomial, rad.
pub const NEAR_LIMIT_RAD: f64 = 0.1;

impl SinCosNear {
    /// The base angle `a0` (rad), with its sine and cosine from libm.
    #[inline]
    pub fn new(a0: f64) -> Self {
        let (s0, c0) = a0.sin_cos();
        Self { a0, s0, c0 }
    }

    /// (sin a, cos a).
    #[inline]
    pub fn sin_cos(&self, a: f64) -> (f64, f64) {
        let d = a - self.a0;
        if d == 0.0 {
            return (self.s0, self.c0);
        }
        if d.abs() <= NEAR_LIMIT_RAD {
            let d2 = d * d;
            // truncation: |d|^11/11! < 3e-19 and |d|^12/12! < 3e-21 at |d| = 0.1
            let sd = d
                * (1.0
                    + d2 * (-1.0 / 6.0
                        + d2 * (1.0 / 120.0 + d2 * (-1.0 / 5040.0 + d2 * (1.0 / 362_880.0)))));
            let cd = 1.0
                + d2 * (-0.5
                    + d2 * (1.0 / 24.0
                        + d2 * (-1.0 / 720.0 + d2 * (1.0 / 40_320.0 + d2 * (-1.0 / 3_628_800.0)))));
            (self.s0 * cd + self.c0 * sd, self.c0 * cd - self.s0 * sd)
        } else {
            a.sin_cos()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_libm() {
        for &a0 in &[-3.0, -0.88, 0.0, 0.33, 1.34, 2.9, 100.0] {
            let b = SinCosNear::new(a0);
            for k in -300..=300 {
                let a = a0 + k as f64 * 5e-4;
                let (s, c) = b.sin_cos(a);
                assert!((s - a.sin()).abs() < 4e-16, "sin {a}");
                assert!((c - a.cos()).abs() < 4e-16, "cos {a}");
            }
        }
    }
}
