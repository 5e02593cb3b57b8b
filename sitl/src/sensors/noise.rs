//! The random side of the sensor models: one seeded stream per consumer,
//! normal draws and a first-order Gauss–Markov process.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Independent random streams, one per consumer.
#[derive(Debug, Clone, Copy)]
#[repr(u64)]
pub enum Stream {
    /// First IMU.
    Imu1 = 1,
    /// Second IMU (ArduPilot SCALED_IMU2).
    Imu2 = 2,
    /// Magnetometer.
    Mag = 3,
    /// Barometer.
    Baro = 4,
    /// GNSS.
    Gps = 5,
    /// Autopilot's onboard estimate.
    Onboard = 6,
    /// Link faults.
    Link = 7,
}

/// The seeded generator of one stream.
pub fn rng(seed: u64, stream: Stream) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream as u64);
    r
}

/// One standard normal draw.
pub fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// Three independent standard normal draws.
pub fn gauss3(rng: &mut ChaCha8Rng) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(gauss(rng), gauss(rng), gauss(rng))
}

/// First-order Gauss–Markov process with stationary σ and correlation time τ,
/// discretized exactly: x ← φ x + σ √(1 − φ²) w, φ = e^{−Δt/τ}.
#[derive(Debug, Clone, Copy)]
pub struct GaussMarkov3 {
    /// Current value.
    pub value: nalgebra::Vector3<f64>,
    sigma: nalgebra::Vector3<f64>,
    tau_s: f64,
}

impl GaussMarkov3 {
    /// Start from a draw of the stationary distribution.
    pub fn new(sigma: nalgebra::Vector3<f64>, tau_s: f64, rng: &mut ChaCha8Rng) -> Self {
        Self {
            value: gauss3(rng).component_mul(&sigma),
            sigma,
            tau_s,
        }
    }

    /// Advance by `dt_s`.
    pub fn step(&mut self, dt_s: f64, rng: &mut ChaCha8Rng) {
        let phi = (-dt_s / self.tau_s).exp();
        let k = (1.0 - phi * phi).sqrt();
        self.value = self.value * phi + gauss3(rng).component_mul(&self.sigma) * k;
    }
}
