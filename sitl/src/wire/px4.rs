//! PX4-specific encoding: HIGHRES_IMU with honest `fields_updated` — the
//! accelerometer and gyro bits (0x3F) on every message, the magnetometer bits
//! (0x1C0) only when a new magnetometer sample arrived since the previous
//! HIGHRES_IMU, the barometer bits (abs pressure 0x200, pressure altitude
//! 0x800, temperature 0x1000) only with a new barometer sample; the held
//! (previous) values fill the fields otherwise, as PX4 does.
//!
//! And PX4's ways ([`Px4`]): its default streams, GPS stamps on the boot
//! clock, TIMESYNC requests and its offset filter, EKF2's acceptance rules,
//! ESTIMATOR_STATUS and ODOMETRY (its own estimate, or with `MAV_ODOM_LP`
//! the echo of the last accepted one).

use mavlink::dialects::common::{
    EstimatorStatusFlags, HIGHRES_IMU_DATA, HighresImuUpdatedFlags, MavAutopilot, MavMessage,
    MavParamType, ODOMETRY_DATA, PARAM_VALUE_DATA, TIMESYNC_DATA,
};
use nalgebra::Vector3;

use super::behaviour::{EkfView, FlavourBehaviour, Outbox};
use super::common;
use super::frame::SYSTEM_ID;
use crate::acceptance::Rules;
use crate::scenario::Scenario;
use crate::sensors::baro::{BaroReading, isa_altitude_m};
use crate::sensors::imu::ImuReading;
use crate::streams::{Schedule, StreamTable, id, period_us};
use crate::timesync::Px4Timesync;

/// Accelerometer and gyro bits.
pub const UPDATED_IMU: u16 = 0x3F;
/// Magnetometer bits.
pub const UPDATED_MAG: u16 = 0x1C0;
/// Barometer bits: abs pressure, pressure altitude, temperature.
pub const UPDATED_BARO: u16 = 0x200 | 0x800 | 0x1000;

/// HIGHRES_IMU: m/s², rad/s, gauss, hPa, m, °C.
pub fn highres_imu(
    boot_us: u64,
    imu: &ImuReading,
    mag_gauss: &Vector3<f64>,
    baro: &BaroReading,
    new_mag: bool,
    new_baro: bool,
) -> MavMessage {
    let mut bits = UPDATED_IMU;
    if new_mag {
        bits |= UPDATED_MAG;
    }
    if new_baro {
        bits |= UPDATED_BARO;
    }
    MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
        time_usec: boot_us,
        xacc: imu.accel_mps2.x as f32,
        yacc: imu.accel_mps2.y as f32,
        zacc: imu.accel_mps2.z as f32,
        xgyro: imu.gyro_radps.x as f32,
        ygyro: imu.gyro_radps.y as f32,
        zgyro: imu.gyro_radps.z as f32,
        xmag: mag_gauss.x as f32,
        ymag: mag_gauss.y as f32,
        zmag: mag_gauss.z as f32,
        abs_pressure: (baro.pressure_pa / 100.0) as f32,
        diff_pressure: 0.0,
        pressure_alt: isa_altitude_m(baro.pressure_pa) as f32,
        temperature: baro.temperature_c as f32,
        fields_updated: HighresImuUpdatedFlags::from_bits_retain(bits),
        id: 0,
    })
}

/// PX4's behaviour.
#[derive(Debug, Clone)]
pub struct Px4 {
    /// 1σ position accuracy of its own estimate, m (ESTIMATOR_STATUS).
    pos_sigma_m: f64,
    /// `MAV_ODOM_LP`: ODOMETRY echoes the companion's estimate.
    odom_loopback: bool,
    /// With `MAV_ODOM_LP`: the last accepted ODOMETRY, stamped as PX4 would, not yet echoed.
    echo: Option<ODOMETRY_DATA>,
    /// EKF2_GPS_DELAY: the simulated receiver's latency, ms.
    gps_delay_ms: f64,
    /// IMU_INTEG_RATE: the simulated IMU's rate, Hz.
    imu_integ_rate_hz: f64,
    /// HIGHRES_IMU minus a wandering "EKF2 bias" (`Scenario::px4_ekf2_bias_wander`).
    bias_wander: bool,
}

impl Px4 {
    /// PX4 flying `sc`.
    pub fn new(sc: &Scenario) -> Px4 {
        Px4 {
            pos_sigma_m: sc.onboard.pos_sigma_m,
            odom_loopback: sc.px4_odom_loopback,
            echo: None,
            gps_delay_ms: sc.gps.latency_ms,
            imu_integ_rate_hz: sc.imu.rate_hz,
            bias_wander: sc.px4_ekf2_bias_wander,
        }
    }
}

impl FlavourBehaviour for Px4 {
    fn heartbeat_autopilot(&self) -> MavAutopilot {
        MavAutopilot::MAV_AUTOPILOT_PX4
    }

    fn default_streams(&self, sc: &Scenario) -> Vec<(u32, Option<u64>)> {
        vec![
            (id::HEARTBEAT, period_us(1.0)),
            (id::SYSTEM_TIME, period_us(1.0)),
            (id::GPS_RAW_INT, period_us(sc.gps.rate_hz)),
            (id::SCALED_IMU, None),
            (id::SCALED_PRESSURE, period_us(sc.baro.rate_hz)),
            (id::ATTITUDE, period_us(50.0)),
            (id::ATTITUDE_QUATERNION, period_us(50.0)),
            (id::LOCAL_POSITION_NED, period_us(30.0)),
            (id::HIGHRES_IMU, period_us(sc.imu.rate_hz)),
            (id::TIMESYNC, period_us(10.0)),
            (id::ESTIMATOR_STATUS, period_us(1.0)),
            (id::EXTENDED_SYS_STATE, period_us(1.0)),
            // PX4's own estimate; with MAV_ODOM_LP = 1 the echo of the
            // companion's (the mock sends only the echo).
            (id::ODOMETRY, period_us(30.0)),
        ]
    }

    /// Floats as floats; PX4 sends an integer's bytes in the float's place
    /// (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE).
    fn parameter(&self, name: &str) -> Option<PARAM_VALUE_DATA> {
        use MavParamType as T;
        let (value, t, index) = match name {
            "EKF2_GPS_DELAY" => (self.gps_delay_ms as f32, T::MAV_PARAM_TYPE_REAL32, 0),
            "EKF2_EV_DELAY" => (0.0, T::MAV_PARAM_TYPE_REAL32, 1),
            "IMU_INTEG_RATE" => (
                f32::from_bits(self.imu_integ_rate_hz.round() as i32 as u32),
                T::MAV_PARAM_TYPE_INT32,
                2,
            ),
            _ => return None,
        };
        Some(common::param_value(name, value, t, index, 3))
    }

    /// A smooth wander per axis (incommensurate periods of 1.5–4 minutes),
    /// from zero at t = 0 as EKF2 starts from zero.
    fn highres_bias(&self, t_s: f64) -> [Vector3<f64>; 3] {
        if !self.bias_wander {
            return [Vector3::zeros(); 3];
        }
        let w = |period_s: f64, phase: f64| {
            (t_s / period_s * std::f64::consts::TAU + phase).sin() - phase.sin()
        };
        [
            Vector3::new(
                0.2 * w(150.0, 0.3),
                -0.15 * w(210.0, 1.1),
                0.05 * w(97.0, 2.0),
            ),
            Vector3::new(
                0.002 * w(180.0, 0.7),
                -0.0015 * w(130.0, 1.9),
                0.001 * w(240.0, 0.2),
            ),
            Vector3::new(
                0.01 * w(170.0, 2.5),
                0.02 * w(120.0, 0.4),
                -0.005 * w(200.0, 1.3),
            ),
        ]
    }

    /// PX4's rule on the simulator's ticks; the onboard link's 4 MB/s gives
    /// the main loop its 2.5 ms delay (`MAIN_LOOP_DELAY · 1000 / datarate`).
    fn stream_schedule(&self) -> Schedule {
        Schedule::Px4Loop {
            loop_delay_us: 2500,
        }
    }

    /// PX4 stamps the fix when its driver receives it (boot clock).
    fn gps_time_usec(&self, boot_us: u64, _unix_us: u64) -> u64 {
        boot_us
    }

    fn rules(&self) -> Rules {
        Rules::Px4
    }

    fn timesync_answer(&self, ts: &TIMESYNC_DATA, boot_us: u64, filter: &mut Px4Timesync) {
        if ts.target_system == 0 || ts.target_system == SYSTEM_ID {
            filter.update(boot_us, ts.tc1, ts.ts1);
        }
    }

    fn estimate_accepted(&mut self, msg: &MavMessage, synced_stamp: Option<u64>, _new_run: bool) {
        // PX4 MAV_ODOM_LP streams back vehicle_visual_odometry: the pose it
        // received, stamped on its own clock.
        if let (MavMessage::ODOMETRY(o), Some(ts)) = (msg, synced_stamp) {
            self.echo = Some(ODOMETRY_DATA {
                time_usec: ts,
                ..o.clone()
            });
        }
    }

    /// TIMESYNC requests, ESTIMATOR_STATUS (no per-source bits: PX4 does
    /// not say over MAVLink which sources it fuses) and ODOMETRY.
    fn send_own_streams(&mut self, v: &EkfView, streams: &mut StreamTable, tx: &mut dyn Outbox) {
        use EstimatorStatusFlags as F;
        let (boot_us, tol) = (v.boot_us, v.tol_us);
        if streams.due(id::TIMESYNC, boot_us, tol) {
            // PX4 stamps requests with its boot clock in ns.
            tx.send(&common::timesync(0, boot_us as i64 * 1000, 0, 0));
        }
        if streams.due(id::ESTIMATOR_STATUS, boot_us, tol) {
            let flags = F::ESTIMATOR_ATTITUDE
                | F::ESTIMATOR_VELOCITY_VERT
                | F::ESTIMATOR_POS_VERT_ABS
                | if v.aided {
                    F::ESTIMATOR_VELOCITY_HORIZ
                        | F::ESTIMATOR_POS_HORIZ_REL
                        | F::ESTIMATOR_POS_HORIZ_ABS
                        | F::ESTIMATOR_PRED_POS_HORIZ_REL
                        | F::ESTIMATOR_PRED_POS_HORIZ_ABS
                } else {
                    F::ESTIMATOR_CONST_POS_MODE
                };
            let sigma = self.pos_sigma_m as f32;
            tx.send(&common::estimator_status(
                boot_us,
                flags,
                [0.1, 0.15],
                sigma,
                sigma,
            ));
        }
        // ODOMETRY (30 Hz in PX4's onboard mode): its own estimate, or with
        // MAV_ODOM_LP the echo of the last one received.
        if self.odom_loopback {
            if self.echo.is_some()
                && streams.due(id::ODOMETRY, boot_us, tol)
                && let Some(e) = self.echo.take()
            {
                tx.send(&MavMessage::ODOMETRY(e));
            }
        } else if streams.due(id::ODOMETRY, boot_us, tol) {
            tx.send(&common::odometry(boot_us, v.onboard));
        }
    }

    fn reboot(&mut self) {
        self.echo = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{FrameWriter, RxStats, parse_datagram};

    #[test]
    fn highres_imu_round_trips_in_si_and_flags_only_new_samples() {
        let imu = ImuReading {
            gyro_radps: Vector3::new(0.01, -0.02, 0.03),
            accel_mps2: Vector3::new(0.1, 0.2, -9.81),
            clipped: false,
        };
        let baro = BaroReading {
            pressure_pa: 95_000.0,
            temperature_c: 20.0,
        };
        let mag = Vector3::new(0.21, 0.01, 0.43);
        for (nm, nb, want) in [
            (false, false, 0x3F),
            (true, false, 0x1FF),
            (false, true, 0x1A3F),
            (true, true, 0x1BFF),
        ] {
            let bytes = FrameWriter::default().encode(&highres_imu(7, &imu, &mag, &baro, nm, nb));
            let mut out = vec![];
            parse_datagram(&bytes, &mut RxStats::default(), &mut out);
            let MavMessage::HIGHRES_IMU(h) = &out[0].msg else {
                panic!()
            };
            assert_eq!(h.fields_updated.bits(), want);
            assert_eq!(h.time_usec, 7);
            assert!((h.zacc + 9.81).abs() < 1e-6 && (h.ygyro + 0.02).abs() < 1e-7);
            assert!((h.abs_pressure - 950.0).abs() < 1e-4, "hPa");
            assert!(
                (h.pressure_alt - 540.0).abs() < 1.0,
                "ISA altitude of 950 hPa ≈ 540 m"
            );
            assert!((h.xmag - 0.21).abs() < 1e-7, "gauss");
        }
    }
}
