//! The autopilot's own estimate (what PX4/ArduPilot stream as ATTITUDE,
//! ATTITUDE_QUATERNION, LOCAL_POSITION_NED): the truth plus slowly varying
//! errors (first-order Gauss–Markov, τ = 20 s). Not a filter: only a stand-in
//! realistic enough for `--compare` against the autopilot.

use nalgebra::{UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;

use super::noise::GaussMarkov3;
use crate::scenario::OnboardConfig;
use crate::truth::TruthState;

const TAU_S: f64 = 20.0;

/// One onboard estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnboardEstimate {
    /// Attitude, body FRD → NED.
    pub q_nb: UnitQuaternion<f64>,
    /// Body rates, rad/s.
    pub rates_b_radps: Vector3<f64>,
    /// Position from the origin, NED m.
    pub pos_ned_m: Vector3<f64>,
    /// Velocity, NED m/s.
    pub vel_ned_mps: Vector3<f64>,
}

/// State of the onboard-estimate error processes.
#[derive(Debug, Clone)]
pub struct OnboardModel {
    rng: ChaCha8Rng,
    att: GaussMarkov3,
    pos: GaussMarkov3,
    vel: GaussMarkov3,
}

impl OnboardModel {
    /// New error processes.
    pub fn new(cfg: &OnboardConfig, mut rng: ChaCha8Rng) -> Self {
        let t = cfg.tilt_sigma_deg.to_radians();
        Self {
            att: GaussMarkov3::new(
                Vector3::new(t, t, cfg.yaw_sigma_deg.to_radians()),
                TAU_S,
                &mut rng,
            ),
            pos: GaussMarkov3::new(Vector3::repeat(cfg.pos_sigma_m), TAU_S, &mut rng),
            vel: GaussMarkov3::new(Vector3::repeat(cfg.vel_sigma_mps), TAU_S, &mut rng),
            rng,
        }
    }

    /// The estimate for `truth`; advances the errors by `dt_s`.
    pub fn estimate(&mut self, truth: &TruthState, dt_s: f64) -> OnboardEstimate {
        let e = self.att.value;
        let q_err = UnitQuaternion::from_euler_angles(e.x, e.y, e.z);
        let out = OnboardEstimate {
            q_nb: q_err * truth.q_nb,
            rates_b_radps: truth.omega_nb_b_radps,
            pos_ned_m: truth.pos_ned_m + self.pos.value,
            vel_ned_mps: truth.vel_ned_mps + self.vel.value,
        };
        self.att.step(dt_s, &mut self.rng);
        self.pos.step(dt_s, &mut self.rng);
        self.vel.step(dt_s, &mut self.rng);
        out
    }
}
