//! In-flight vibration measured from the IMU itself, to raise the white-noise
//! part of the process noise above the datasheet figures when the airframe
//! shakes (the notes: in flight, vibration dominates the accelerometer's
//! high-frequency error; the SITL quad shows 0.2–0.3 m/s² RMS against a
//! 0.6 mm/s² floor at rest).
//!
//! Per axis: a short exponential mean `m` (τ_hp) removes the motion, the
//! residual's variance `σ²` is tracked with a long one (τ). A discrete white
//! sequence of variance σ² at interval Δt has the continuous density
//! `N² = σ² Δt` (the Allan convention used for `imu.*_noise_density`), so
//! the density used is `max(N_config², σ² Δt)`. Fixed-size state: nothing
//! allocates per sample.

use nalgebra::Vector3;

/// High-pass time constant: motion slower than this is not vibration, s.
const HIGH_PASS_TAU_S: f64 = 0.1;

#[derive(Debug, Clone, Copy)]
pub struct VibrationMeter {
    tau_s: f64,
    mean_gyro: Vector3<f64>,
    mean_accel: Vector3<f64>,
    var_gyro: Vector3<f64>,
    var_accel: Vector3<f64>,
    mean_dt_s: f64,
    samples: u64,
}

impl VibrationMeter {
    pub fn new(tau_s: f64) -> VibrationMeter {
        VibrationMeter {
            tau_s,
            mean_gyro: Vector3::zeros(),
            mean_accel: Vector3::zeros(),
            var_gyro: Vector3::zeros(),
            var_accel: Vector3::zeros(),
            mean_dt_s: 0.0,
            samples: 0,
        }
    }

    pub fn push(&mut self, gyro: &Vector3<f64>, accel: &Vector3<f64>, dt_s: f64) {
        if self.samples == 0 {
            self.mean_gyro = *gyro;
            self.mean_accel = *accel;
            self.mean_dt_s = dt_s;
        }
        self.samples += 1;
        let a_hp = (dt_s / HIGH_PASS_TAU_S).min(1.0);
        let a_var = (dt_s / self.tau_s).min(1.0);
        self.mean_gyro += (gyro - self.mean_gyro) * a_hp;
        self.mean_accel += (accel - self.mean_accel) * a_hp;
        let rg = gyro - self.mean_gyro;
        let ra = accel - self.mean_accel;
        self.var_gyro += (rg.component_mul(&rg) - self.var_gyro) * a_var;
        self.var_accel += (ra.component_mul(&ra) - self.var_accel) * a_var;
        self.mean_dt_s += (dt_s - self.mean_dt_s) * a_var;
    }

    /// Warm: at least one long time constant of samples.
    pub fn ready(&self) -> bool {
        self.samples as f64 * self.mean_dt_s >= self.tau_s
    }

    /// Measured white-noise densities² (gyro (rad/s)²/Hz, accel (m/s²)²/Hz),
    /// the axis mean (the filter's attitude and velocity noise is isotropic).
    pub fn densities_sq(&self) -> (f64, f64) {
        let dt = self.mean_dt_s;
        (self.var_gyro.mean() * dt, self.var_accel.mean() * dt)
    }

    /// RMS of the high-frequency accelerometer residual, m/s² (for status).
    pub fn accel_rms_mps2(&self) -> f64 {
        self.var_accel.mean().sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic pseudo-random ±1 sequence (no RNG dependency).
    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*state >> 33) as f64 / (1u64 << 31) as f64) * 2.0 - 1.0
    }

    #[test]
    fn white_noise_density_is_recovered() {
        // Uniform on ±a has variance a²/3; at 200 Hz the density² is σ² Δt.
        let (dt, a) = (0.005, 0.3);
        let mut m = VibrationMeter::new(2.0);
        let mut s = 1u64;
        for k in 0..20_000 {
            let t = k as f64 * dt;
            // Slow motion (0.2 Hz, 1 m/s²) must not count as vibration.
            let slow = (2.0 * std::f64::consts::PI * 0.2 * t).sin();
            let accel = Vector3::new(lcg(&mut s), lcg(&mut s), lcg(&mut s)) * a
                + Vector3::new(slow, 0.0, -9.81);
            m.push(&Vector3::zeros(), &accel, dt);
        }
        assert!(m.ready());
        let (_, qa) = m.densities_sq();
        let expected = a * a / 3.0 * dt;
        assert!((qa / expected - 1.0).abs() < 0.15, "{qa} vs {expected}");
    }

    #[test]
    fn a_still_imu_reads_no_vibration() {
        let mut m = VibrationMeter::new(1.0);
        for _ in 0..1000 {
            m.push(
                &Vector3::new(0.01, 0.0, 0.0),
                &Vector3::new(0.0, 0.0, -9.81),
                0.005,
            );
        }
        let (qg, qa) = m.densities_sq();
        assert!(qg < 1e-20 && qa < 1e-20, "{qg} {qa}");
    }
}
