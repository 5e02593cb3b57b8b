//! Accelerometer + gyroscope model:
//! `m = (1 + s) ⊙ x + b + w`, with `w` white (σ per sample = density · √rate),
//! `b` = turn-on bias (uniform within ± the configured maximum) plus a random
//! walk (σ per step = rw · √Δt), `s` a constant scale-factor error, and
//! saturation at the sensor range. Samples are instantaneous (no anti-alias
//! averaging), as a simple MEMS read at the output rate.

use nalgebra::Vector3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::noise::gauss3;
use crate::scenario::ImuConfig;

const G0: f64 = 9.806_65;

/// One IMU output sample (SI, body FRD).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuReading {
    /// Angular rate, rad/s.
    pub gyro_radps: Vector3<f64>,
    /// Specific force, m/s².
    pub accel_mps2: Vector3<f64>,
    /// Whether any accelerometer axis saturated.
    pub clipped: bool,
}

/// State of one simulated IMU.
#[derive(Debug, Clone)]
pub struct ImuModel {
    rng: ChaCha8Rng,
    dt_s: f64,
    gyro_sigma: f64,
    accel_sigma: f64,
    gyro_rw_step: f64,
    accel_rw_step: f64,
    gyro_range: f64,
    accel_range: f64,
    gyro_scale: Vector3<f64>,
    accel_scale: Vector3<f64>,
    /// True gyro bias now, body FRD, rad/s.
    pub gyro_bias_radps: Vector3<f64>,
    /// True accelerometer bias now, body FRD, m/s².
    pub accel_bias_mps2: Vector3<f64>,
}

impl ImuModel {
    /// A new IMU sampled at `rate_hz`, with turn-on biases drawn from `rng`.
    pub fn new(cfg: &ImuConfig, rate_hz: f64, mut rng: ChaCha8Rng) -> Self {
        let dt = 1.0 / rate_hz;
        let mut uniform3 = |max: f64| {
            Vector3::new(
                rng.random_range(-1.0..=1.0),
                rng.random_range(-1.0..=1.0),
                rng.random_range(-1.0..=1.0),
            ) * max
        };
        let gyro_bias = uniform3(cfg.gyro_turn_on_bias_dps.to_radians());
        let accel_bias = uniform3(cfg.accel_turn_on_bias_mg * 1e-3 * G0);
        let gyro_scale = gauss3(&mut rng) * (cfg.gyro_scale_ppm * 1e-6);
        let accel_scale = gauss3(&mut rng) * (cfg.accel_scale_ppm * 1e-6);
        Self {
            rng,
            dt_s: dt,
            gyro_sigma: cfg.gyro_noise_dps_rthz.to_radians() * rate_hz.sqrt(),
            accel_sigma: cfg.accel_noise_ug_rthz * 1e-6 * G0 * rate_hz.sqrt(),
            gyro_rw_step: cfg.gyro_bias_rw_dps_rts.to_radians() * dt.sqrt(),
            accel_rw_step: cfg.accel_bias_rw_ug_rts * 1e-6 * G0 * dt.sqrt(),
            gyro_range: cfg.gyro_range_dps.to_radians(),
            accel_range: cfg.accel_range_g * G0,
            gyro_scale,
            accel_scale,
            gyro_bias_radps: gyro_bias,
            accel_bias_mps2: accel_bias,
        }
    }

    /// Measure the true rate and specific force, then advance the biases by one step.
    /// `clip_mps2` lowers the accelerometer range (the `accel_clip` fault).
    pub fn sample(
        &mut self,
        omega_ib_b: &Vector3<f64>,
        f_b: &Vector3<f64>,
        clip_mps2: Option<f64>,
    ) -> ImuReading {
        let gyro = omega_ib_b
            + omega_ib_b.component_mul(&self.gyro_scale)
            + self.gyro_bias_radps
            + gauss3(&mut self.rng) * self.gyro_sigma;
        let accel = f_b
            + f_b.component_mul(&self.accel_scale)
            + self.accel_bias_mps2
            + gauss3(&mut self.rng) * self.accel_sigma;
        let range = clip_mps2.map_or(self.accel_range, |c| c.min(self.accel_range));
        let clipped = accel.iter().any(|a| a.abs() > range);
        let accel = accel.map(|a| a.clamp(-range, range));
        let gyro = gyro.map(|w| w.clamp(-self.gyro_range, self.gyro_range));
        self.gyro_bias_radps += gauss3(&mut self.rng) * self.gyro_rw_step;
        self.accel_bias_mps2 += gauss3(&mut self.rng) * self.accel_rw_step;
        ImuReading {
            gyro_radps: gyro,
            accel_mps2: accel,
            clipped,
        }
    }

    /// Sample period, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::{Stream, rng};

    /// The white noise has the configured density: σ per sample = N √fs,
    /// checked on the sample standard deviation of a static recording (with
    /// bias random walk off, so the deviation is the white noise alone).
    #[test]
    fn noise_statistics_match_the_configured_density() {
        let cfg = ImuConfig {
            gyro_bias_rw_dps_rts: 0.0,
            accel_bias_rw_ug_rts: 0.0,
            ..ImuConfig::default()
        };
        let rate = 200.0;
        let mut imu = ImuModel::new(&cfg, rate, rng(7, Stream::Imu1));
        let b_g = imu.gyro_bias_radps;
        let b_a = imu.accel_bias_mps2;
        let n = 40_000;
        let (mut sg, mut sa, mut mg, mut ma) = (0.0, 0.0, Vector3::zeros(), Vector3::zeros());
        let f = Vector3::new(0.0, 0.0, -9.8);
        for _ in 0..n {
            let r = imu.sample(&Vector3::zeros(), &f, None);
            let eg = r.gyro_radps - b_g;
            let ea = r.accel_mps2 - f - b_a;
            mg += eg;
            ma += ea;
            sg += eg.norm_squared();
            sa += ea.norm_squared();
        }
        let sigma_g = (sg / (3.0 * n as f64)).sqrt();
        let sigma_a = (sa / (3.0 * n as f64)).sqrt();
        let want_g = 0.005f64.to_radians() * rate.sqrt();
        let want_a = 120e-6 * G0 * rate.sqrt();
        assert!(
            (sigma_g / want_g - 1.0).abs() < 0.02,
            "{sigma_g} vs {want_g}"
        );
        assert!(
            (sigma_a / want_a - 1.0).abs() < 0.02,
            "{sigma_a} vs {want_a}"
        );
        assert!((mg / n as f64).norm() < 4.0 * want_g / (n as f64).sqrt() * 1.8);
        assert!((ma / n as f64).norm() < 4.0 * want_a / (n as f64).sqrt() * 1.8);
        // Turn-on biases stay within the configured maxima.
        assert!(b_g.amax() <= 1f64.to_radians());
        assert!(b_a.amax() <= 0.020 * G0);
    }

    #[test]
    fn bias_random_walk_grows_as_sqrt_time() {
        let cfg = ImuConfig::default();
        let rate = 100.0;
        let steps = 6000; // 60 s
        let runs = 200;
        let mut var = 0.0;
        for seed in 0..runs {
            let mut imu = ImuModel::new(&cfg, rate, rng(seed, Stream::Imu1));
            let b0 = imu.gyro_bias_radps;
            for _ in 0..steps {
                imu.sample(&Vector3::zeros(), &Vector3::zeros(), None);
            }
            var += (imu.gyro_bias_radps - b0).norm_squared() / 3.0;
        }
        let sigma = (var / runs as f64).sqrt();
        let want = cfg.gyro_bias_rw_dps_rts.to_radians() * 60f64.sqrt();
        assert!((sigma / want - 1.0).abs() < 0.1, "{sigma} vs {want}");
    }

    #[test]
    fn clipping_saturates_and_flags() {
        let mut imu = ImuModel::new(&ImuConfig::default(), 200.0, rng(1, Stream::Imu1));
        let r = imu.sample(
            &Vector3::zeros(),
            &Vector3::new(0.0, 0.0, -30.0),
            Some(20.0),
        );
        assert!(r.clipped);
        assert_eq!(r.accel_mps2.z, -20.0);
        let r = imu.sample(&Vector3::zeros(), &Vector3::new(0.0, 0.0, -9.8), Some(20.0));
        assert!(!r.clipped);
    }
}
