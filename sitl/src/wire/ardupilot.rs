//! ArduPilot-style IMU messages: SCALED_IMU / SCALED_IMU2 (boot ms) and
//! RAW_IMU (boot µs), all in ArduPilot's units — acceleration in mG, rates in
//! mrad/s, field in mgauss — as i16 (saturating), temperature in c°C.
//! Also EKF_STATUS_REPORT (#193), which is in the ardupilotmega dialect, not
//! the common one we compile: built here from its documented byte layout.
//!
//! And ArduPilot's ways ([`ArduPilot`]): its default streams, GPS stamps in
//! UNIX time, AP_VisualOdom's acceptance rules, no TIMESYNC of its own (it
//! answers requests), EKF_STATUS_REPORT and the EKF3 STATUSTEXTs when it
//! starts or stops using the companion's estimate.

use mavlink::dialects::common::{
    MavAutopilot, MavMessage, MavParamType, MavSeverity, PARAM_VALUE_DATA, RAW_IMU_DATA,
    SCALED_IMU_DATA, SCALED_IMU2_DATA, TIMESYNC_DATA,
};
use nalgebra::Vector3;

use super::behaviour::{EkfView, FlavourBehaviour, Outbox};
use super::common;
use crate::acceptance::Rules;
use crate::scenario::Scenario;
use crate::sensors::imu::ImuReading;
use crate::streams::{Schedule, StreamTable, id, period_us};
use crate::timesync::Px4Timesync;

const G0: f64 = 9.806_65;

fn sat(x: f64) -> i16 {
    x.round().clamp(i16::MIN as f64, i16::MAX as f64) as i16
}

/// The nine scaled fields `[acc mG; gyro mrad/s; mag mgauss]`.
pub fn scaled_fields(imu: &ImuReading, mag_gauss: &Vector3<f64>) -> [i16; 9] {
    let a = imu.accel_mps2 / G0 * 1000.0;
    let w = imu.gyro_radps * 1000.0;
    let m = mag_gauss * 1000.0;
    [
        sat(a.x),
        sat(a.y),
        sat(a.z),
        sat(w.x),
        sat(w.y),
        sat(w.z),
        sat(m.x),
        sat(m.y),
        sat(m.z),
    ]
}

/// EKF_STATUS_REPORT message id and `crc_extra` (ardupilotmega.xml).
pub const EKF_STATUS_REPORT_ID: u32 = 193;
/// `crc_extra` of EKF_STATUS_REPORT.
pub const EKF_STATUS_REPORT_CRC_EXTRA: u8 = 71;

/// `EKF_STATUS_FLAGS` bits used by the mock.
pub mod ekf_flags {
    /// Attitude good.
    pub const ATTITUDE: u16 = 1;
    /// Horizontal velocity good.
    pub const VELOCITY_HORIZ: u16 = 2;
    /// Vertical velocity good.
    pub const VELOCITY_VERT: u16 = 4;
    /// Relative horizontal position good.
    pub const POS_HORIZ_REL: u16 = 8;
    /// Absolute horizontal position good.
    pub const POS_HORIZ_ABS: u16 = 16;
    /// Absolute vertical position good.
    pub const POS_VERT_ABS: u16 = 32;
    /// Constant-position mode: no horizontal aiding.
    pub const CONST_POS_MODE: u16 = 128;
    /// Predicted relative horizontal position good.
    pub const PRED_POS_HORIZ_REL: u16 = 256;
    /// Predicted absolute horizontal position good.
    pub const PRED_POS_HORIZ_ABS: u16 = 512;
}

/// EKF_STATUS_REPORT payload in wire order (fields sorted by size): the
/// five test ratios ("variances") as f32 at 0..20, `flags` u16 at 20; the
/// `airspeed_variance` extension (f32 at 22) is sent as 0 (trimmed).
pub fn ekf_status_report_payload(flags: u16, ratios: [f32; 5]) -> [u8; 26] {
    let mut p = [0u8; 26];
    for (i, r) in ratios.iter().enumerate() {
        p[4 * i..4 * i + 4].copy_from_slice(&r.to_le_bytes());
    }
    p[20..22].copy_from_slice(&flags.to_le_bytes());
    p
}

/// IMU temperature reported, c°C.
const TEMP_CDEG: i16 = 4500;

/// SCALED_IMU and SCALED_IMU2 are two types with the same fields.
macro_rules! scaled_imu_msg {
    ($variant:ident, $data:ident, $boot_us:expr, $f:expr) => {
        MavMessage::$variant($data {
            time_boot_ms: ($boot_us / 1000) as u32,
            xacc: $f[0],
            yacc: $f[1],
            zacc: $f[2],
            xgyro: $f[3],
            ygyro: $f[4],
            zgyro: $f[5],
            xmag: $f[6],
            ymag: $f[7],
            zmag: $f[8],
            temperature: TEMP_CDEG,
        })
    };
}

/// SCALED_IMU (first IMU).
pub fn scaled_imu(boot_us: u64, imu: &ImuReading, mag_gauss: &Vector3<f64>) -> MavMessage {
    let f = scaled_fields(imu, mag_gauss);
    scaled_imu_msg!(SCALED_IMU, SCALED_IMU_DATA, boot_us, f)
}

/// SCALED_IMU2 (second IMU).
pub fn scaled_imu2(boot_us: u64, imu: &ImuReading, mag_gauss: &Vector3<f64>) -> MavMessage {
    let f = scaled_fields(imu, mag_gauss);
    scaled_imu_msg!(SCALED_IMU2, SCALED_IMU2_DATA, boot_us, f)
}

/// RAW_IMU (first IMU; ArduPilot fills it with the same scaled units).
pub fn raw_imu(boot_us: u64, imu: &ImuReading, mag_gauss: &Vector3<f64>) -> MavMessage {
    let f = scaled_fields(imu, mag_gauss);
    MavMessage::RAW_IMU(RAW_IMU_DATA {
        time_usec: boot_us,
        xacc: f[0],
        yacc: f[1],
        zacc: f[2],
        xgyro: f[3],
        ygyro: f[4],
        zgyro: f[5],
        xmag: f[6],
        ymag: f[7],
        zmag: f[8],
        id: 0,
        temperature: TEMP_CDEG,
    })
}

/// ArduPilot's behaviour.
#[derive(Debug, Clone, Default)]
pub struct ArduPilot {
    /// "EKF3 IMUn is using external nav data" sent for the current run of estimates.
    announced: bool,
}

impl ArduPilot {
    /// EKF3 tells each of its cores (one per IMU: the mock has two).
    fn statustext_per_core(tx: &mut dyn Outbox, what: &str) {
        for imu in 0..2 {
            tx.send(&common::statustext(
                MavSeverity::MAV_SEVERITY_INFO,
                &format!("EKF3 IMU{imu} {what}"),
            ));
        }
    }
}

impl FlavourBehaviour for ArduPilot {
    /// GPS1_DELAY_MS 0: "the receiver driver's own lag" (ArduPilot's
    /// default); integers as the nearest float (PARAM_ENCODE_C_CAST).
    fn stream_schedule(&self) -> Schedule {
        Schedule::CatchUp
    }

    fn parameter(&self, name: &str) -> Option<PARAM_VALUE_DATA> {
        (name == "GPS1_DELAY_MS")
            .then(|| common::param_value(name, 0.0, MavParamType::MAV_PARAM_TYPE_INT16, 0, 1))
    }

    fn heartbeat_autopilot(&self) -> MavAutopilot {
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA
    }

    fn default_streams(&self, sc: &Scenario) -> Vec<(u32, Option<u64>)> {
        let imu = period_us(sc.imu.ardupilot_rate_hz);
        vec![
            (id::HEARTBEAT, period_us(1.0)),
            (id::SYSTEM_TIME, period_us(1.0)),
            (id::GPS_RAW_INT, period_us(sc.gps.rate_hz)),
            (id::SCALED_IMU, imu),
            (id::RAW_IMU, imu),
            (id::SCALED_PRESSURE, period_us(sc.baro.rate_hz)),
            (id::ATTITUDE, period_us(10.0)),
            (id::LOCAL_POSITION_NED, period_us(10.0)),
            (id::HIGHRES_IMU, None),
            (id::SCALED_IMU2, imu),
            (id::EKF_STATUS_REPORT, period_us(1.0)),
            // ArduCopter streams it only when asked.
            (id::EXTENDED_SYS_STATE, None),
        ]
    }

    /// ArduPilot sends AP_GPS::time_epoch_usec(): the fix's GPS epoch
    /// extrapolated to now, as UNIX µs. The receiver's latency sits before
    /// the stamp, as with PX4.
    fn gps_time_usec(&self, _boot_us: u64, unix_us: u64) -> u64 {
        unix_us
    }

    fn rules(&self) -> Rules {
        Rules::ArduPilot
    }

    /// ArduPilot sends no requests of its own.
    fn timesync_answer(&self, _ts: &TIMESYNC_DATA, _boot_us: u64, _filter: &mut Px4Timesync) {}

    fn estimate_accepted(&mut self, _msg: &MavMessage, _synced_stamp: Option<u64>, new_run: bool) {
        if new_run {
            self.announced = false;
        }
    }

    /// The EKF3 STATUSTEXTs when the companion's estimate is taken up or
    /// lost, and EKF_STATUS_REPORT.
    fn send_own_streams(&mut self, v: &EkfView, streams: &mut StreamTable, tx: &mut dyn Outbox) {
        if self.announced && !v.fused {
            // The source timed out: with GPS gone too, EKF3 says so.
            self.announced = false;
            if !v.aided {
                Self::statustext_per_core(tx, "stopped aiding");
            }
        }
        if v.fused && !self.announced {
            self.announced = true;
            Self::statustext_per_core(tx, "is using external nav data");
        }
        if streams.due(id::EKF_STATUS_REPORT, v.boot_us, v.tol_us) {
            use ekf_flags::*;
            let flags = ATTITUDE
                | VELOCITY_VERT
                | POS_VERT_ABS
                | if v.aided {
                    VELOCITY_HORIZ
                        | POS_HORIZ_REL
                        | POS_HORIZ_ABS
                        | PRED_POS_HORIZ_REL
                        | PRED_POS_HORIZ_ABS
                } else {
                    CONST_POS_MODE
                };
            // Test ratios of a healthy EKF (innovation / gate).
            let ratios = [0.1, 0.15, 0.1, 0.05, 0.0];
            let p = ekf_status_report_payload(flags, ratios);
            tx.send_raw(
                "EKF_STATUS_REPORT",
                EKF_STATUS_REPORT_ID,
                EKF_STATUS_REPORT_CRC_EXTRA,
                &p,
            );
        }
    }

    fn reboot(&mut self) {
        self.announced = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{FrameWriter, RxStats, parse_datagram};

    #[test]
    fn scaled_units_are_mg_mrad_mgauss_and_saturate() {
        let imu = ImuReading {
            gyro_radps: Vector3::new(0.1, -0.0125, 40.0),
            accel_mps2: Vector3::new(G0 * 0.5, 0.0, -G0),
            clipped: false,
        };
        let mag = Vector3::new(0.2, -0.05, 0.431);
        let bytes = FrameWriter::default().encode(&scaled_imu(1_234_567, &imu, &mag));
        let mut out = vec![];
        parse_datagram(&bytes, &mut RxStats::default(), &mut out);
        let MavMessage::SCALED_IMU(s) = &out[0].msg else {
            panic!()
        };
        assert_eq!(s.time_boot_ms, 1234);
        assert_eq!((s.xacc, s.yacc, s.zacc), (500, 0, -1000));
        assert_eq!((s.xgyro, s.ygyro), (100, -13));
        assert_eq!(s.zgyro, i16::MAX, "40 rad/s saturates the i16");
        assert_eq!((s.xmag, s.ymag, s.zmag), (200, -50, 431));
        let MavMessage::RAW_IMU(r) = raw_imu(1_234_567, &imu, &mag) else {
            panic!()
        };
        assert_eq!(r.time_usec, 1_234_567);
    }
}
