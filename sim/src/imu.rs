//! Tilt sensor (inclinometer + rate gyro) model: the true tilt and tilt rate plus constant
//! bias, an optional bias random walk, and white Gaussian noise, from a seeded ChaCha8.

use crate::noise::Gaussian;
use serde::{Deserialize, Serialize};

/// Tilt-sensor parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltSensorParams {
    /// White noise on the angle, rad (1σ per sample).
    #[serde(default)]
    pub angle_noise_rad: f64,
    /// Constant angle bias, rad.
    #[serde(default)]
    pub angle_bias_rad: f64,
    /// White noise on the rate, rad/s (1σ per sample).
    #[serde(default)]
    pub rate_noise_radps: f64,
    /// Initial rate bias, rad/s.
    #[serde(default)]
    pub rate_bias_radps: f64,
    /// Rate-bias random walk, rad/s per √s (0 = constant bias).
    #[serde(default)]
    pub rate_bias_walk_radps_per_sqrt_s: f64,
    /// Noise seed.
    #[serde(default)]
    pub seed: u64,
}

impl TiltSensorParams {
    /// Checks that every value is finite and the noise levels are not negative.
    pub fn validate(&self) -> Result<(), crate::params::ParamError> {
        let v = [
            self.angle_noise_rad,
            self.angle_bias_rad,
            self.rate_noise_radps,
            self.rate_bias_radps,
            self.rate_bias_walk_radps_per_sqrt_s,
        ];
        if v.iter().any(|x| !x.is_finite()) {
            return Err(crate::params::ParamError::new(
                "tilt sensor",
                "parameter not finite",
            ));
        }
        if self.angle_noise_rad < 0.0
            || self.rate_noise_radps < 0.0
            || self.rate_bias_walk_radps_per_sqrt_s < 0.0
        {
            return Err(crate::params::ParamError::new(
                "tilt sensor",
                "noise levels must be >= 0",
            ));
        }
        Ok(())
    }
}

/// One tilt-sensor reading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TiltReading {
    /// Measured tilt, rad.
    pub angle_rad: f64,
    /// Measured tilt rate, rad/s.
    pub rate_radps: f64,
}

/// A tilt sensor with its noise state.
#[derive(Clone, Debug)]
pub struct TiltSensor {
    /// Noise levels, biases and seed; the rate bias evolves in the sensor (see
    /// [`TiltSensor::rate_bias_radps`]), not here.
    pub params: TiltSensorParams,
    rate_bias_radps: f64,
    noise: Gaussian,
}

impl TiltSensor {
    /// A sensor with `params`, its rate bias at the initial value and its noise seeded.
    pub fn new(params: TiltSensorParams) -> Self {
        Self {
            rate_bias_radps: params.rate_bias_radps,
            noise: Gaussian::new(params.seed),
            params,
        }
    }

    /// Current rate bias, rad/s.
    pub fn rate_bias_radps(&self) -> f64 {
        self.rate_bias_radps
    }

    /// Measures the true tilt (rad) and rate (rad/s); `dt_s` is the time since the last
    /// reading (drives the bias random walk). Non-finite inputs give non-finite readings,
    /// which the consumer must reject.
    pub fn measure(&mut self, angle_rad: f64, rate_radps: f64, dt_s: f64) -> TiltReading {
        let p = &self.params;
        if p.rate_bias_walk_radps_per_sqrt_s > 0.0 && dt_s > 0.0 {
            self.rate_bias_radps += self
                .noise
                .sample(p.rate_bias_walk_radps_per_sqrt_s * dt_s.sqrt());
        }
        TiltReading {
            angle_rad: angle_rad + p.angle_bias_rad + self.noise.sample(p.angle_noise_rad),
            rate_radps: rate_radps + self.rate_bias_radps + self.noise.sample(p.rate_noise_radps),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bias_and_noise_statistics() {
        let mut s = TiltSensor::new(TiltSensorParams {
            angle_noise_rad: 0.01,
            angle_bias_rad: 0.02,
            rate_noise_radps: 0.0,
            rate_bias_radps: 0.1,
            rate_bias_walk_radps_per_sqrt_s: 0.0,
            seed: 3,
        });
        let n = 5000;
        let mut sum = 0.0;
        let mut sq = 0.0;
        for _ in 0..n {
            let r = s.measure(0.5, 1.0, 1e-3);
            assert_eq!(r.rate_radps, 1.1);
            sum += r.angle_rad - 0.5;
            sq += (r.angle_rad - 0.52).powi(2);
        }
        let mean = sum / n as f64;
        let sd = (sq / n as f64).sqrt();
        assert!((mean - 0.02).abs() < 1e-3, "{mean}");
        assert!((sd - 0.01).abs() < 1e-3, "{sd}");
    }
}
