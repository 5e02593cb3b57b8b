//! The autopilot's sensors together, sampled on the IMU's clock: two IMUs
//! every step, the magnetometer, barometer and GNSS each at its own cadence
//! (a sensor faster than the IMU runs once per step), the GNSS fixes
//! delivered `gps.latency_ms` after their validity, and the autopilot's own
//! estimate. The latest magnetometer and barometer readings are held for
//! HIGHRES_IMU, with whether they are new since the last one sent.

use std::collections::VecDeque;

use nalgebra::Vector3;

use super::baro::{self, BaroModel, BaroReading};
use super::gps::{GpsFix, GpsModel};
use super::imu::{ImuModel, ImuReading};
use super::mag::{MagModel, earth_field_ned_gauss};
use super::noise::{Stream, rng};
use super::onboard::{OnboardEstimate, OnboardModel};
use crate::faults::SensorFaults;
use crate::geodesy::Geodetic;
use crate::scenario::Scenario;
use crate::truth::TruthState;

/// Slack of the sensors' schedules, s.
const EPS: f64 = 1e-9;

/// What the sensors gave at one step.
#[derive(Debug, Clone)]
pub struct Samples {
    /// First IMU.
    pub imu1: ImuReading,
    /// Second IMU (independent errors).
    pub imu2: ImuReading,
    /// A new barometer reading this step.
    pub new_baro: bool,
    /// The GNSS fix arriving this step (the latest, if several).
    pub gps: Option<GpsFix>,
    /// The autopilot's own estimate.
    pub onboard: OnboardEstimate,
}

/// The sensors of one vehicle and their schedules.
pub struct SensorSuite {
    origin: Geodetic,
    imu1: ImuModel,
    imu2: ImuModel,
    mag: MagModel,
    baro: BaroModel,
    gps: GpsModel,
    onboard: OnboardModel,
    mag_rate_hz: f64,
    baro_rate_hz: f64,
    gps_rate_hz: f64,
    /// Rotor wash: a multicopter's barometer reads low near the ground.
    multicopter: bool,
    ground_alt_m: f64,
    ground_effect_m: f64,
    ground_effect_height_m: f64,
    next_mag_t: f64,
    next_baro_t: f64,
    next_gps_t: f64,
    pending_gps: VecDeque<(f64, GpsFix)>,
    last_mag: Vector3<f64>,
    last_baro: BaroReading,
    mag_new: bool,
    baro_new: bool,
}

impl SensorSuite {
    /// The sensors of `sc`, the IMUs at `imu_rate_hz`, GNSS positions from `origin`.
    pub fn new(sc: &Scenario, imu_rate_hz: f64, origin: Geodetic) -> anyhow::Result<SensorSuite> {
        let earth = earth_field_ned_gauss(sc)?;
        Ok(SensorSuite {
            origin,
            imu1: ImuModel::new(&sc.imu, imu_rate_hz, rng(sc.seed, Stream::Imu1)),
            imu2: ImuModel::new(&sc.imu, imu_rate_hz, rng(sc.seed, Stream::Imu2)),
            mag: MagModel::new(&sc.mag, earth, rng(sc.seed, Stream::Mag)),
            baro: BaroModel::new(&sc.baro, rng(sc.seed, Stream::Baro)),
            gps: GpsModel::new(&sc.gps, rng(sc.seed, Stream::Gps)),
            onboard: OnboardModel::new(&sc.onboard, rng(sc.seed, Stream::Onboard)),
            mag_rate_hz: sc.mag.rate_hz,
            baro_rate_hz: sc.baro.rate_hz,
            gps_rate_hz: sc.gps.rate_hz,
            multicopter: sc.vehicle == "multicopter",
            ground_alt_m: sc.location.alt_m,
            ground_effect_m: sc.baro.ground_effect_m,
            ground_effect_height_m: sc.baro.ground_effect_height_m,
            next_mag_t: 0.0,
            next_baro_t: 0.0,
            next_gps_t: 0.0,
            pending_gps: VecDeque::new(),
            last_mag: Vector3::zeros(),
            last_baro: BaroReading {
                pressure_pa: 101_325.0,
                temperature_c: 15.0,
            },
            mag_new: false,
            baro_new: false,
        })
    }

    /// True `(gyro, accelerometer)` biases of IMU 1 before the next sample,
    /// body rad/s and m/s².
    pub fn imu1_biases(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.imu1.gyro_bias_radps, self.imu1.accel_bias_mps2)
    }

    /// Sample what is due at scenario time `t` (one IMU step of `dt_s`)
    /// under `faults`; `rotors_on`: the motors run (ground effect on the
    /// barometer).
    pub fn sample(
        &mut self,
        t: f64,
        dt_s: f64,
        truth: &TruthState,
        faults: &SensorFaults,
        rotors_on: bool,
    ) -> Samples {
        let imu1 = self.imu1.sample(
            &truth.omega_ib_b_radps,
            &truth.specific_force_b_mps2,
            faults.accel_clip_mps2,
        );
        let imu2 = self.imu2.sample(
            &truth.omega_ib_b_radps,
            &truth.specific_force_b_mps2,
            faults.accel_clip_mps2,
        );
        let mut new_baro = false;
        if t + EPS >= self.next_mag_t {
            self.next_mag_t = (self.next_mag_t + 1.0 / self.mag_rate_hz).max(t + EPS);
            self.last_mag = self
                .mag
                .sample(&truth.q_nb, &Vector3::from(faults.mag_disturbance_gauss));
            self.mag_new = true;
        }
        if t + EPS >= self.next_baro_t {
            self.next_baro_t = (self.next_baro_t + 1.0 / self.baro_rate_hz).max(t + EPS);
            let ground_effect = if self.multicopter && rotors_on {
                baro::ground_effect_m(
                    truth.geo.height_m - self.ground_alt_m,
                    self.ground_effect_m,
                    self.ground_effect_height_m,
                )
            } else {
                0.0
            };
            self.last_baro = self.baro.sample(
                truth.geo.height_m,
                ground_effect + faults.baro_offset_m,
                1.0 / self.baro_rate_hz,
                faults.baro_spikes,
            );
            self.baro_new = true;
            new_baro = true;
        }
        if t + EPS >= self.next_gps_t {
            self.next_gps_t = (self.next_gps_t + 1.0 / self.gps_rate_hz).max(t + EPS);
            let fix = self.gps.fix(
                truth,
                &self.origin,
                faults.gps_outage,
                &Vector3::from(faults.gps_offset_ned_m),
            );
            self.pending_gps.push_back((t + self.gps.latency_s(), fix));
        }
        let onboard = self.onboard.estimate(truth, dt_s);
        let mut gps = None;
        while self.pending_gps.front().is_some_and(|(a, _)| *a <= t + EPS) {
            gps = self.pending_gps.pop_front().map(|(_, f)| f);
        }
        Samples {
            imu1,
            imu2,
            new_baro,
            gps,
            onboard,
        }
    }

    /// The latest magnetometer reading, body gauss.
    pub fn last_mag(&self) -> &Vector3<f64> {
        &self.last_mag
    }

    /// The latest barometer reading.
    pub fn last_baro(&self) -> &BaroReading {
        &self.last_baro
    }

    /// Whether the held (magnetometer, barometer) readings are new since
    /// the last call: HIGHRES_IMU flags them once.
    pub fn take_new_mag_baro(&mut self) -> (bool, bool) {
        let new = (self.mag_new, self.baro_new);
        self.mag_new = false;
        self.baro_new = false;
        new
    }

    /// An autopilot reboot: the held readings count as sent.
    pub fn reboot(&mut self) {
        self.mag_new = false;
        self.baro_new = false;
    }
}
