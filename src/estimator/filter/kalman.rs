//! The filter's state and its two everyday operations: predict over an IMU
//! interval, fuse a measurement. Its fields are visible only to `filter`'s
//! own modules.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::estimator::earth::{LocalFrame, earth_rate_ned, normal_gravity_mps2};
use crate::estimator::history::{History, PastState};
use crate::estimator::predict::{
    CovAccumulator, Discretization, ImuStep, ProcessNoise, integrate_nominal, propagate_covariance,
};
use crate::estimator::state::{
    ATT, Cov, ErrVec, MAG_B, MAG_N, N, Nominal, POS, StateMask, VEL, yaw_cos_sin,
};
use crate::estimator::update::{AidStatus, Gate, Measurement, Outcome, fuse};
use crate::estimator::vibration::VibrationMeter;

#[derive(Debug, Clone)]
pub struct Filter {
    pub(super) x: Nominal,
    pub(super) p: Cov,
    /// States estimated (true) or frozen (false), by configuration and observability.
    pub(super) static_mask: StateMask,
    /// While the magnetometer reads a disturbed field, the earth-field and
    /// body-bias states are consider states for every update: the GPS must
    /// not "explain" a yaw correction with a bias the disturbance invalidates.
    pub(super) mag_states_frozen: bool,
    pub(super) floors: [f64; N],
    pub(super) noise: ProcessNoise,
    /// The configured white-noise densities² (gyro, accel), and the meter
    /// that raises them to the measured vibration (`None`: fixed).
    pub(super) base_white_sq: (f64, f64),
    pub(super) vibration: Option<VibrationMeter>,
    pub(super) disc: Discretization,
    pub(super) cov_period_s: f64,
    pub(super) acc: CovAccumulator,
    pub(super) history: History,
    /// The local NED frame, once the first good GPS fix set its origin.
    pub(super) frame: Option<LocalFrame>,
    /// Altitude (AMSL, m) of the plane z = 0 of the local frame: the GPS
    /// origin's, or before any fix the first barometer altitude.
    pub(super) alt_ref_m: Option<f64>,
    /// Latitude and altitude used for gravity and earth rate.
    pub(super) lat_rad: f64,
    pub(super) alt_m: f64,
    pub(super) gravity_n: Vector3<f64>,
    pub(super) earth_rate_n: Vector3<f64>,
    /// Time of the last IMU sample integrated, µs.
    pub(super) time_us: u64,
    /// Where the vehicle last rested (or started in the air): NED down
    /// position, m, and time, µs (the baro's rotor-wash zone). A point of
    /// the navigation frame: frame changes move it, corrections do not.
    pub(super) ground_down_m: Option<f64>,
    pub(super) ground_time_us: u64,
    /// Position offset from the start to the local origin (see
    /// `Estimate::pos_rel_start_ned_m`); frame changes move it too.
    pub(super) start_offset_ned_m: Vector3<f64>,
}

impl Filter {
    pub fn new(
        noise: ProcessNoise,
        disc: Discretization,
        cov_period_s: f64,
        floors: [f64; N],
        static_mask: StateMask,
        lat_rad: f64,
        alt_m: f64,
    ) -> Filter {
        let mut c = Filter {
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
            ground_down_m: None,
            ground_time_us: 0,
            start_offset_ned_m: Vector3::zeros(),
        };
        c.set_location(lat_rad, alt_m);
        c
    }

    /// Raise the white-noise densities to the vibration this meter measures.
    pub fn with_vibration_meter(mut self, meter: VibrationMeter) -> Filter {
        self.vibration = Some(meter);
        self
    }

    /// The nominal state.
    pub fn x(&self) -> &Nominal {
        &self.x
    }

    /// The error covariance (as of the last propagation or update).
    pub fn p(&self) -> &Cov {
        &self.p
    }

    /// The variance of error state `i` (as of the last propagation).
    pub fn variance(&self, i: usize) -> f64 {
        self.p[(i, i)]
    }

    /// The 1σ of error state `i` (a negative variance reads as 0).
    pub fn std(&self, i: usize) -> f64 {
        self.p[(i, i)].max(0.0).sqrt()
    }

    /// States estimated (true) or frozen, by configuration and observability.
    pub fn static_mask(&self) -> StateMask {
        self.static_mask
    }

    /// The local NED frame, once the first good GPS fix set its origin.
    pub fn frame(&self) -> Option<LocalFrame> {
        self.frame
    }

    /// Altitude (AMSL, m) of the plane z = 0 of the local frame.
    pub fn alt_ref_m(&self) -> Option<f64> {
        self.alt_ref_m
    }

    pub fn gravity_n(&self) -> &Vector3<f64> {
        &self.gravity_n
    }

    pub fn earth_rate_n(&self) -> &Vector3<f64> {
        &self.earth_rate_n
    }

    /// Time of the last IMU sample integrated, µs.
    pub fn time_us(&self) -> u64 {
        self.time_us
    }

    /// Roll, pitch, yaw σ: the NED attitude covariance rotated into the
    /// heading frame of `q_nb` (the attitude being reported).
    pub fn att_std_rpy(&self, q_nb: &UnitQuaternion<f64>) -> Vector3<f64> {
        let p = &self.p;
        let (c, s) = yaw_cos_sin(&q_nb.to_rotation_matrix().into_inner());
        // The diagonal of Rzᵀ P_att Rz, Rz the rotation by the yaw: the
        // columns of Rz are (c, s, 0) and (−s, c, 0).
        let (p00, p11, p22) = (p[(ATT, ATT)], p[(ATT + 1, ATT + 1)], p[(ATT + 2, ATT + 2)]);
        let cross = c * s * (p[(ATT, ATT + 1)] + p[(ATT + 1, ATT)]);
        Vector3::new(
            (c * c * p00 + cross + s * s * p11).max(0.0).sqrt(),
            (s * s * p00 - cross + c * c * p11).max(0.0).sqrt(),
            p22.max(0.0).sqrt(),
        )
    }

    /// Where the vehicle last rested: NED down position, m, and time, µs.
    pub fn ground(&self) -> Option<(f64, u64)> {
        self.ground_down_m.map(|d| (d, self.ground_time_us))
    }

    /// The vehicle rests here now (or starts in the air here).
    pub fn set_ground_here(&mut self, time_us: u64) {
        self.ground_down_m = Some(self.x.pos_ned_m.z);
        self.ground_time_us = time_us;
    }

    /// Position offset from the start to the local origin, m.
    pub fn start_offset_ned_m(&self) -> &Vector3<f64> {
        &self.start_offset_ned_m
    }

    /// Treat the earth-field and body-bias states as consider states for
    /// every update (a disturbed field), or estimate them again.
    pub fn freeze_mag_states(&mut self, frozen: bool) {
        self.mag_states_frozen = frozen;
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

    /// Integrate the IMU interval ending at `to_us`, `dt_s` long, with one
    /// sample's raw measurements, in equal sub-steps of at most `max_step_s`
    /// (a short gap in the stream).
    pub fn predict_interval(
        &mut self,
        from_us: u64,
        to_us: u64,
        gyro: &Vector3<f64>,
        accel: &Vector3<f64>,
        dt_s: f64,
        max_step_s: f64,
    ) {
        let steps = (dt_s / max_step_s).ceil().max(1.0);
        let h = dt_s / steps;
        for k in 0..steps as u64 {
            let t = from_us + ((k + 1) as f64 * h * 1e6) as u64;
            self.predict(t.min(to_us), gyro, accel, h);
        }
        self.time_us = to_us;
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

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.p.iter().all(|v| v.is_finite())
    }

    /// The covariance, to corrupt it in tests.
    #[cfg(test)]
    pub fn p_mut(&mut self) -> &mut Cov {
        &mut self.p
    }
}
