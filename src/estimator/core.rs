//! The filter core: nominal state, covariance, and the two operations every
//! other part uses — predict on an IMU sample, fuse a measurement (through
//! the shared routine in `update`). Aiding sources never touch `P` directly.

use nalgebra::{Matrix3, Vector3};

use super::earth::{LocalFrame, earth_rate_ned, normal_gravity_mps2};
use super::history::{History, PastState};
use super::predict::{
    CovAccumulator, Discretization, ImuStep, ProcessNoise, integrate_nominal, propagate_covariance,
};
use super::state::{ATT, Cov, ErrVec, MAG_B, MAG_N, N, Nominal, POS, StateMask, VEL};
use super::update::{AidStatus, Gate, Measurement, Outcome, fuse};
use super::vibration::VibrationMeter;

#[derive(Debug, Clone)]
pub struct Core {
    pub x: Nominal,
    pub p: Cov,
    /// States estimated (true) or frozen (false), by configuration and observability.
    pub static_mask: StateMask,
    /// While the magnetometer reads a disturbed field, the earth-field and
    /// body-bias states are consider states for every update: the GPS must
    /// not "explain" a yaw correction with a bias the disturbance invalidates.
    pub mag_states_frozen: bool,
    pub floors: [f64; N],
    pub noise: ProcessNoise,
    /// The configured white-noise densities² (gyro, accel), and the meter
    /// that raises them to the measured vibration (`None`: fixed).
    base_white_sq: (f64, f64),
    pub vibration: Option<VibrationMeter>,
    pub disc: Discretization,
    pub cov_period_s: f64,
    acc: CovAccumulator,
    pub history: History,
    /// The local NED frame, once the first good GPS fix set its origin.
    pub frame: Option<LocalFrame>,
    /// Altitude (AMSL, m) of the plane z = 0 of the local frame: the GPS
    /// origin's, or before any fix the first barometer altitude.
    pub alt_ref_m: Option<f64>,
    /// Latitude and altitude used for gravity and earth rate.
    pub lat_rad: f64,
    pub alt_m: f64,
    pub gravity_n: Vector3<f64>,
    pub earth_rate_n: Vector3<f64>,
    /// Time of the last IMU sample integrated, µs.
    pub time_us: u64,
}

impl Core {
    pub fn new(
        noise: ProcessNoise,
        disc: Discretization,
        cov_period_s: f64,
        floors: [f64; N],
        static_mask: StateMask,
        lat_rad: f64,
        alt_m: f64,
    ) -> Core {
        let mut c = Core {
            x: Nominal::default(),
            p: Cov::zeros(),
            static_mask,
            mag_states_frozen: false,
            floors,
            base_white_sq: (noise.qc_diag[ATT], noise.qc_diag[VEL]),
            noise,
            vibration: None,
            disc,
            cov_period_s,
            acc: CovAccumulator::default(),
            history: History::with_capacity(512),
            frame: None,
            alt_ref_m: None,
            lat_rad,
            alt_m,
            gravity_n: Vector3::zeros(),
            earth_rate_n: Vector3::zeros(),
            time_us: 0,
        };
        c.set_location(lat_rad, alt_m);
        c
    }

    /// Update the location used for gravity and earth rate.
    pub fn set_location(&mut self, lat_rad: f64, alt_m: f64) {
        self.lat_rad = lat_rad;
        self.alt_m = alt_m;
        self.gravity_n = Vector3::new(0.0, 0.0, normal_gravity_mps2(lat_rad, alt_m));
        self.earth_rate_n = earth_rate_ned(lat_rad);
    }

    pub fn gravity_mps2(&self) -> f64 {
        self.gravity_n.z
    }

    pub fn r_nb(&self) -> Matrix3<f64> {
        self.x.q_nb.to_rotation_matrix().into_inner()
    }

    /// Integrate one IMU step (raw measurements; biases removed here).
    pub fn predict(&mut self, time_us: u64, gyro: &Vector3<f64>, accel: &Vector3<f64>, dt_s: f64) {
        if let Some(v) = &mut self.vibration {
            v.push(gyro, accel, dt_s);
        }
        let step = ImuStep {
            omega_ib_b: gyro - self.x.gyro_bias_radps,
            f_b: accel - self.x.accel_bias_mps2,
            dt_s,
        };
        let (r_mid, f_n) =
            integrate_nominal(&mut self.x, &step, &self.earth_rate_n, &self.gravity_n);
        self.acc.add(&r_mid, &f_n, dt_s);
        if self.acc.dt_s >= self.cov_period_s {
            self.flush_covariance();
        }
        self.time_us = time_us;
        self.history.push(PastState {
            time_us,
            q_nb: self.x.q_nb,
            vel_ned_mps: self.x.vel_ned_mps,
            pos_ned_m: self.x.pos_ned_m,
        });
    }

    /// The nominal state at `time_us` from the history (clamped to its span),
    /// or the current state when the history is empty.
    pub fn state_at(&self, time_us: u64) -> PastState {
        self.history.at(time_us).unwrap_or(PastState {
            time_us: self.time_us,
            q_nb: self.x.q_nb,
            vel_ned_mps: self.x.vel_ned_mps,
            pos_ned_m: self.x.pos_ned_m,
        })
    }

    /// Bring `P` up to the current time (before any update, or any output of `P`).
    pub fn flush_covariance(&mut self) {
        if let Some(v) = self.vibration.as_ref().filter(|v| v.ready()) {
            let (qg, qa) = v.densities_sq();
            for k in 0..3 {
                self.noise.qc_diag[ATT + k] = self.base_white_sq.0.max(qg);
                self.noise.qc_diag[VEL + k] = self.base_white_sq.1.max(qa);
            }
        }
        propagate_covariance(&mut self.p, &mut self.acc, &self.noise, self.disc);
    }

    /// Fuse through the shared routine, inject the correction and carry it
    /// into the state history. `extra_frozen` freezes states for this update
    /// only (e.g. the baro bias while it is unobservable).
    pub fn fuse<const M: usize>(
        &mut self,
        meas: &Measurement<M>,
        gate: &Gate,
        extra_frozen: &[usize],
        status: &mut AidStatus,
        time_us: u64,
    ) -> Outcome {
        self.flush_covariance();
        let mut mask = self.static_mask;
        if self.mag_states_frozen {
            for i in MAG_N..MAG_B + 3 {
                mask.0[i] = false;
            }
        }
        for &i in extra_frozen {
            mask.0[i] = false;
        }
        let (outcome, dx) = fuse(
            &mut self.p,
            meas,
            gate,
            &mask,
            &self.floors,
            status,
            time_us,
        );
        if outcome == Outcome::Fused {
            self.apply(&dx);
        }
        outcome
    }

    fn apply(&mut self, dx: &ErrVec) {
        self.x.inject(dx);
        let dpos = dx.fixed_rows::<3>(POS).into_owned();
        let dvel = dx.fixed_rows::<3>(VEL).into_owned();
        self.history.shift(&dpos, &dvel);
        self.history.rotate(&dx.fixed_rows::<3>(ATT).into_owned());
    }

    /// Replace the covariance rows/columns of `[start, start+len)` by a
    /// diagonal with variance `var` (used by resets).
    pub fn reset_block(&mut self, start: usize, len: usize, var: f64) {
        self.flush_covariance();
        for i in start..start + len {
            for j in 0..N {
                self.p[(i, j)] = 0.0;
                self.p[(j, i)] = 0.0;
            }
            self.p[(i, i)] = var;
        }
    }

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.p.iter().all(|v| v.is_finite())
    }

    /// Discard pending covariance propagation (after a full reset).
    pub fn clear_accumulator(&mut self) {
        self.acc = CovAccumulator::default();
    }
}
