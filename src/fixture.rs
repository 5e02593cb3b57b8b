//! A synthetic PX4-like MAVLink stream, generated (not recorded), for tests,
//! benchmarks and a fixture anyone can regenerate: a vehicle sitting level,
//! yawing slowly, with HEARTBEAT and SYSTEM_TIME at 1 Hz, HIGHRES_IMU at
//! 200 Hz (mag flagged at 50 Hz, baro at 25 Hz, honest `fields_updated`),
//! SCALED_PRESSURE at 25 Hz, GPS_RAW_INT at 5 Hz (boot time) and
//! ATTITUDE_QUATERNION at 50 Hz. Deterministic: no RNG, no clock.

use mavlink::dialects::common::*;
use mavlink::{MavHeader, MavlinkVersion};

use crate::wire::frame::encode_frame;

/// UNIX time of boot in the generated tlog, µs (2025-01-01T00:00:00Z).
pub const BOOT_UNIX_US: u64 = 1_735_689_600_000_000;

/// `seconds` of the stream as tlog records (`raw = false`) or a bare byte
/// stream (`raw = true`).
pub fn synthetic_stream(seconds: u32, raw: bool) -> Vec<u8> {
    let mut out = Vec::with_capacity(seconds as usize * 200 * 70);
    let mut seq = 0u8;
    let mut put = |out: &mut Vec<u8>, boot_us: u64, msg: &MavMessage| {
        if !raw {
            out.extend_from_slice(&(BOOT_UNIX_US + boot_us + 300).to_be_bytes());
        }
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        };
        encode_frame(MavlinkVersion::V2, h, msg, out);
        seq = seq.wrapping_add(1);
    };
    let start_us = 5_000_000u64;
    for i in 0..seconds as u64 * 200 {
        let t = start_us + i * 5000; // 200 Hz
        let ts = t as f64 * 1e-6;
        let yaw = 0.05 * ts;
        if i % 200 == 0 {
            put(
                &mut out,
                t,
                &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                    autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                    mavtype: MavType::MAV_TYPE_QUADROTOR,
                    mavlink_version: 3,
                    ..Default::default()
                }),
            );
            put(
                &mut out,
                t,
                &MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
                    time_unix_usec: BOOT_UNIX_US + t,
                    time_boot_ms: (t / 1000) as u32,
                }),
            );
        }
        let mut bits = 0x003F;
        if i % 4 == 0 {
            bits |= 0x01C0;
        }
        if i % 8 == 0 {
            bits |= 0x1200;
        }
        // Level, at rest: specific force −g on z; Earth rate ignored; field
        // rotates in body as the vehicle yaws.
        let wiggle = ((i * 7919) % 101) as f32 * 1e-4;
        put(
            &mut out,
            t,
            &MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
                time_usec: t,
                xacc: 0.01 + wiggle,
                yacc: -0.02,
                zacc: -9.80665 + wiggle,
                xgyro: 0.001,
                ygyro: -0.0005 + wiggle * 0.1,
                zgyro: 0.05,
                xmag: (0.21 * yaw.cos()) as f32 + wiggle,
                ymag: (-0.21 * yaw.sin()) as f32,
                zmag: 0.43,
                abs_pressure: 1013.25 - (i % 13) as f32 * 0.01,
                diff_pressure: 0.0,
                pressure_alt: 0.0,
                temperature: 24.5,
                fields_updated: HighresImuUpdatedFlags::from_bits_retain(bits),
                id: 0,
            }),
        );
        if i % 8 == 4 {
            put(
                &mut out,
                t,
                &MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
                    time_boot_ms: (t / 1000) as u32,
                    press_abs: 1013.25 - (i % 11) as f32 * 0.01,
                    temperature: 2450,
                    ..Default::default()
                }),
            );
        }
        if i % 4 == 1 {
            let (s, c) = ((yaw / 2.0).sin() as f32, (yaw / 2.0).cos() as f32);
            put(
                &mut out,
                t,
                &MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                    time_boot_ms: (t / 1000) as u32,
                    q1: c,
                    q4: s,
                    ..Default::default()
                }),
            );
        }
        if i % 40 == 2 {
            put(
                &mut out,
                t,
                &MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                    time_usec: t - 10_000,
                    fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                    lat: 473_977_420 + (i % 7) as i32,
                    lon: 85_455_940 - (i % 5) as i32,
                    alt: 488_000 + (i % 9) as i32 * 10,
                    eph: 90,
                    epv: 130,
                    vel: (i % 3) as u16,
                    cog: 0,
                    satellites_visible: 14,
                    h_acc: 800,
                    v_acc: 1300,
                    vel_acc: 150,
                    ..Default::default()
                }),
            );
        }
    }
    out
}
