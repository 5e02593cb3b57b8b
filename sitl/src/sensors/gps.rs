//! GNSS receiver model: position error a first-order Gauss–Markov process per
//! axis (time-correlated, as real GNSS errors are), white velocity noise,
//! reported accuracies equal to the simulated 1σ per axis, and a latency from
//! the fix's time of validity to its arrival at the autopilot.

use nalgebra::Vector3;
use rand_chacha::ChaCha8Rng;

use super::noise::{GaussMarkov3, gauss3};
use crate::geodesy::Geodetic;
use crate::scenario::GpsConfig;
use crate::truth::TruthState;

/// One GNSS fix as the receiver reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsFix {
    /// Scenario time of validity, s.
    pub t_valid_s: f64,
    /// Whether the receiver has a 3D fix.
    pub has_fix: bool,
    /// Reported position (height = MSL).
    pub geo: Geodetic,
    /// Reported velocity, NED m/s.
    pub vel_ned_mps: Vector3<f64>,
    /// Reported horizontal accuracy, m.
    pub h_acc_m: f64,
    /// Reported vertical accuracy, m.
    pub v_acc_m: f64,
    /// Reported speed accuracy, m/s.
    pub vel_acc_mps: f64,
    /// Satellites used.
    pub satellites: u8,
}

/// State of the simulated receiver.
#[derive(Debug, Clone)]
pub struct GpsModel {
    rng: ChaCha8Rng,
    err: GaussMarkov3,
    cfg: GpsConfig,
}

impl GpsModel {
    /// A new receiver.
    pub fn new(cfg: &GpsConfig, mut rng: ChaCha8Rng) -> Self {
        let sigma = Vector3::new(cfg.pos_sigma_h_m, cfg.pos_sigma_h_m, cfg.pos_sigma_v_m);
        Self {
            err: GaussMarkov3::new(sigma, cfg.correlation_s, &mut rng),
            rng,
            cfg: cfg.clone(),
        }
    }

    /// Latency from validity to arrival, s.
    pub fn latency_s(&self) -> f64 {
        self.cfg.latency_ms * 1e-3
    }

    /// The current position error, NED m (for tests and diagnostics).
    pub fn position_error_ned_m(&self) -> Vector3<f64> {
        self.err.value
    }

    /// Produce the fix valid at `truth.t_s`, then advance the error process by one fix period.
    pub fn fix(
        &mut self,
        truth: &TruthState,
        origin: &Geodetic,
        outage: bool,
        jump_ned_m: &Vector3<f64>,
    ) -> GpsFix {
        let pos = truth.pos_ned_m + self.err.value + jump_ned_m;
        let vel = truth.vel_ned_mps + gauss3(&mut self.rng) * self.cfg.vel_noise_mps;
        self.err.step(1.0 / self.cfg.rate_hz, &mut self.rng);
        GpsFix {
            t_valid_s: truth.t_s,
            has_fix: !outage,
            geo: origin.offset_ned(&pos),
            vel_ned_mps: vel,
            h_acc_m: if outage { 99.0 } else { self.cfg.pos_sigma_h_m },
            v_acc_m: if outage { 99.0 } else { self.cfg.pos_sigma_v_m },
            vel_acc_mps: if outage { 9.9 } else { self.cfg.vel_noise_mps },
            satellites: if outage { 0 } else { self.cfg.satellites },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::{Stream, rng};

    /// Velocity noise is white with the configured σ, and the reported
    /// accuracies are those σ (mm-level honest); an outage reports no fix.
    #[test]
    fn velocity_noise_and_reported_accuracy() {
        let sc = crate::Scenario::load("survey").unwrap();
        let truth = crate::truth::TruthModel::new(&sc).unwrap();
        let origin = truth.origin();
        let state = truth.at(1.0);
        let mut g = GpsModel::new(&sc.gps, rng(12, Stream::Gps));
        let n = 20_000;
        let mut s2 = 0.0;
        for _ in 0..n {
            let f = g.fix(&state, &origin, false, &Vector3::zeros());
            s2 += (f.vel_ned_mps - state.vel_ned_mps).norm_squared() / 3.0;
            assert_eq!(f.h_acc_m, sc.gps.pos_sigma_h_m);
        }
        let sigma = (s2 / n as f64).sqrt();
        assert!((sigma / sc.gps.vel_noise_mps - 1.0).abs() < 0.03, "{sigma}");
        let f = g.fix(&state, &origin, true, &Vector3::zeros());
        assert!(!f.has_fix && f.satellites == 0);
    }

    /// The position error is time-correlated with the configured σ and τ:
    /// lag-1 autocorrelation at the fix period is e^{−Δt/τ}.
    #[test]
    fn position_error_is_gauss_markov() {
        let cfg = GpsConfig {
            correlation_s: 2.0,
            ..GpsConfig::default()
        };
        let mut g = GpsModel::new(&cfg, rng(11, Stream::Gps));
        let dt = 1.0 / cfg.rate_hz;
        let n = 50_000;
        let mut prev = g.err.value.x;
        let (mut s2, mut s11) = (0.0, 0.0);
        for _ in 0..n {
            g.err.step(dt, &mut g.rng);
            let x = g.err.value.x;
            s2 += x * x;
            s11 += x * prev;
            prev = x;
        }
        let sigma = (s2 / n as f64).sqrt();
        let rho = s11 / s2;
        assert!((sigma / cfg.pos_sigma_h_m - 1.0).abs() < 0.08, "{sigma}");
        assert!(
            (rho - (-dt / cfg.correlation_s).exp()).abs() < 0.02,
            "{rho}"
        );
    }
}
