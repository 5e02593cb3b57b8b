//! Decoding of every message against hand-computed values: HIGHRES_IMU
//! (fields_updated), SCALED_IMU/2/3, RAW_IMU, SCALED_PRESSURE/2/3,
//! GPS_RAW_INT/GPS2_RAW (boot and UNIX time), HEARTBEAT (sysid), SYSTEM_TIME
//! and the autopilot's own estimate.

use mavlink::MavlinkVersion;
use mavlink::dialects::common::*;
use mavnav::config::Config;
use mavnav::decode::clock::GpsTimeSource;
use mavnav::decode::{DecodeStats, Decoded, Decoder, FrameOrigin, Rejected};
use mavnav::sample::{AutopilotEstimate, LandedState, Sample, VehicleStateSample};
use mavnav::wire::frame::Frame;
use nalgebra::Vector3;

use crate::common::header;

pub fn heartbeat(autopilot: MavAutopilot, mavtype: MavType) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        autopilot,
        mavtype,
        mavlink_version: 3,
        ..Default::default()
    })
}

pub fn px4_heartbeat() -> MavMessage {
    heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, MavType::MAV_TYPE_QUADROTOR)
}

fn cfg(overrides: &str) -> Config {
    Config::from_overrides(overrides, "test").unwrap()
}

/// Decode `(sysid, arrival UNIX µs, message)` in order.
fn decode(cfg: &Config, msgs: &[(u8, Option<u64>, MavMessage)]) -> (Vec<Decoded>, DecodeStats) {
    let mut d = Decoder::new(&cfg.decode);
    let mut out = Vec::new();
    for (i, (sysid, arrival, m)) in msgs.iter().enumerate() {
        let f = Frame::from_message(MavlinkVersion::V2, header(*sysid, i as u8), m);
        d.decode(
            &f,
            FrameOrigin {
                arrival_unix_us: *arrival,
                offset: Some(i as u64),
            },
            &mut |x| out.push(x),
        );
    }
    (out, d.stats().clone())
}

fn samples(out: &[Decoded]) -> Vec<Sample> {
    out.iter()
        .filter_map(|d| match d {
            Decoded::Sample(s) => Some(*s),
            _ => None,
        })
        .collect()
}

fn highres(time_usec: u64, bits: u16) -> MavMessage {
    MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
        time_usec,
        xacc: 0.5,
        yacc: -0.25,
        zacc: -9.75,
        xgyro: 0.125,
        ygyro: -0.0625,
        zgyro: 0.03125,
        xmag: 0.25,
        ymag: -0.125,
        zmag: 0.5,
        abs_pressure: 1000.5,
        diff_pressure: 0.0,
        pressure_alt: 100.0,
        temperature: 21.5,
        fields_updated: HighresImuUpdatedFlags::from_bits_retain(bits),
        id: 0,
    })
}

#[test]
fn highres_imu_respects_fields_updated() {
    // (In `auto`, HIGHRES baro is used only after a few messages with no
    // SCALED_PRESSURE; fix the source here to see it on the first.)
    let c = cfg("[decode]\nbaro_source = \"highres_imu\"\n");
    let msgs = [
        (1, None, px4_heartbeat()),
        (1, None, highres(1_000_000, 0x003F)), // accel + gyro only
        (1, None, highres(1_004_000, 0x11FF)), // + mag + temperature, no abs_pressure
        (1, None, highres(1_008_000, 0x123F)), // + abs_pressure + temperature
        (1, None, highres(1_012_000, 0x0007)), // accel only: no IMU sample
    ];
    let (out, stats) = decode(&c, &msgs);
    let s = samples(&out);
    assert_eq!(s.len(), 5, "{s:?}");
    let Sample::Imu(imu) = s[0] else {
        panic!("{s:?}")
    };
    assert_eq!(imu.time_us, 1_000_000);
    assert_eq!(imu.accel_mps2, Vector3::new(0.5, -0.25, -9.75));
    assert_eq!(imu.gyro_radps, Vector3::new(0.125, -0.0625, 0.03125));
    assert!(matches!(s[1], Sample::Imu(_)));
    let Sample::Mag(mag) = s[2] else {
        panic!("{s:?}")
    };
    assert_eq!(
        (mag.time_us, mag.field_gauss),
        (1_004_000, Vector3::new(0.25, -0.125, 0.5))
    );
    assert!(matches!(s[3], Sample::Imu(_)));
    let Sample::Baro(b) = s[4] else {
        panic!("{s:?}")
    };
    // 1000.5 hPa = 100050 Pa; the HIGHRES temperature is the baro's.
    assert_eq!(
        (b.time_us, b.pressure_pa, b.temperature_c),
        (1_008_000, 100_050.0, Some(21.5))
    );
    assert_eq!(stats.imu_source, Some("HIGHRES_IMU"));
}

#[test]
fn held_mag_copy_is_not_a_new_sample() {
    // ArduPilot flags 0x1FFF on every message: identical mag values are held copies.
    let (out, stats) = decode(
        &cfg(""),
        &[
            (1, None, px4_heartbeat()),
            (1, None, highres(1, 0x01FF)),
            (1, None, highres(2, 0x01FF)),
        ],
    );
    let mags = samples(&out)
        .iter()
        .filter(|s| matches!(s, Sample::Mag(_)))
        .count();
    assert_eq!(mags, 1);
    assert_eq!(
        stats
            .ignored
            .get(&("HIGHRES_IMU", "mag repeated (held copy)")),
        Some(&1)
    );
}

#[test]
fn nan_field_rejects_the_sample_and_is_counted() {
    let mut m = highres(5, 0x003F);
    if let MavMessage::HIGHRES_IMU(ref mut d) = m {
        d.ygyro = f32::NAN;
    }
    let (out, stats) = decode(&cfg(""), &[(1, None, px4_heartbeat()), (1, None, m)]);
    assert!(samples(&out).is_empty());
    assert_eq!(
        stats.rejected.get(&(
            "HIGHRES_IMU",
            Rejected {
                field: "gyro",
                why: "not finite"
            }
        )),
        Some(&1)
    );
}

fn scaled(time_boot_ms: u32) -> SCALED_IMU_DATA {
    SCALED_IMU_DATA {
        time_boot_ms,
        xacc: 1000,
        yacc: -500,
        zacc: -1000,
        xgyro: 500,
        ygyro: -250,
        zgyro: 10,
        xmag: 250,
        ymag: -120,
        zmag: 400,
        temperature: 2550,
    }
}

#[test]
fn scaled_imu_units_mg_mrad_mgauss() {
    let c = cfg("[decode]\nimu_source = \"scaled_imu\"\n");
    let (out, _) = decode(
        &c,
        &[
            (1, None, px4_heartbeat()),
            (1, None, MavMessage::SCALED_IMU(scaled(2500))),
        ],
    );
    let s = samples(&out);
    let Sample::Imu(imu) = s[0] else { panic!() };
    assert_eq!(imu.time_us, 2_500_000);
    assert_eq!(
        imu.accel_mps2,
        Vector3::new(9.80665, -0.5 * 9.80665, -9.80665)
    );
    assert_eq!(imu.gyro_radps, Vector3::new(0.5, -0.25, 0.01));
    assert_eq!(imu.temperature_c, Some(25.5));
    let Sample::Mag(mag) = s[1] else { panic!() };
    assert_eq!(mag.field_gauss, Vector3::new(0.25, -0.12, 0.4));
}

#[test]
fn imu_instances_are_never_mixed() {
    let m1 = MavMessage::SCALED_IMU(scaled(10));
    let d = scaled(10);
    let m2 = MavMessage::SCALED_IMU2(SCALED_IMU2_DATA {
        time_boot_ms: 11,
        xacc: 2000,
        yacc: d.yacc,
        zacc: d.zacc,
        xgyro: d.xgyro,
        ygyro: d.ygyro,
        zgyro: d.zgyro,
        xmag: d.xmag,
        ymag: d.ymag,
        zmag: d.zmag,
        temperature: 0,
    });
    let m3 = MavMessage::SCALED_IMU3(SCALED_IMU3_DATA {
        time_boot_ms: 12,
        xacc: 3000,
        ..Default::default()
    });
    for (inst, want_ms, want_ax) in [(1u8, 11u64, 2.0 * 9.80665), (2, 12, 3.0 * 9.80665)] {
        let c = cfg(&format!(
            "[decode]\nimu_source = \"scaled_imu\"\nimu_instance = {inst}\n"
        ));
        let (out, _) = decode(
            &c,
            &[
                (1, None, px4_heartbeat()),
                (1, None, m1.clone()),
                (1, None, m2.clone()),
                (1, None, m3.clone()),
            ],
        );
        let imus: Vec<_> = samples(&out)
            .into_iter()
            .filter_map(|s| {
                if let Sample::Imu(i) = s {
                    Some(i)
                } else {
                    None
                }
            })
            .collect();
        assert_eq!(imus.len(), 1, "instance {inst}");
        assert_eq!(
            (imus[0].time_us, imus[0].accel_mps2.x),
            (want_ms * 1000, want_ax)
        );
    }
}

#[test]
fn raw_imu_only_when_configured_as_scaled() {
    let raw = MavMessage::RAW_IMU(RAW_IMU_DATA {
        time_usec: 3_000_123,
        xacc: -1000,
        zgyro: 100,
        xmag: 300,
        ..Default::default()
    });
    let (out, stats) = decode(
        &cfg(""),
        &[(1, None, px4_heartbeat()), (1, None, raw.clone())],
    );
    assert!(samples(&out).is_empty());
    assert_eq!(
        stats
            .ignored
            .get(&("RAW_IMU", "decode.raw_imu_is_scaled = false")),
        Some(&1)
    );
    let c = cfg("[decode]\nimu_source = \"raw_imu\"\nraw_imu_is_scaled = true\n");
    let (out, _) = decode(&c, &[(1, None, px4_heartbeat()), (1, None, raw)]);
    let s = samples(&out);
    let Sample::Imu(imu) = s[0] else { panic!() };
    assert_eq!(
        (imu.time_us, imu.accel_mps2.x, imu.gyro_radps.z),
        (3_000_123, -9.80665, 0.1)
    );
    let Sample::Mag(mag) = s[1] else { panic!() };
    assert_eq!(mag.field_gauss, Vector3::new(0.3, 0.0, 0.0));
}

#[test]
fn scaled_pressure_instances_ms_and_hpa() {
    let p1 = MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
        time_boot_ms: 1500,
        press_abs: 1013.25,
        temperature: 2015,
        ..Default::default()
    });
    let p2 = MavMessage::SCALED_PRESSURE2(SCALED_PRESSURE2_DATA {
        time_boot_ms: 1501,
        press_abs: 950.5,
        temperature: -550,
        ..Default::default()
    });
    let p3 = MavMessage::SCALED_PRESSURE3(SCALED_PRESSURE3_DATA {
        time_boot_ms: 1502,
        press_abs: 800.0,
        temperature: 0,
        ..Default::default()
    });
    for (inst, want) in [
        (0u8, (1_500_000u64, 101_325.0, 20.15)),
        (1, (1_501_000, 95_050.0, -5.5)),
        (2, (1_502_000, 80_000.0, 0.0)),
    ] {
        let c = cfg(&format!("[decode]\nbaro_instance = {inst}\n"));
        let (out, _) = decode(
            &c,
            &[
                (1, None, px4_heartbeat()),
                (1, None, p1.clone()),
                (1, None, p2.clone()),
                (1, None, p3.clone()),
            ],
        );
        let s = samples(&out);
        assert_eq!(s.len(), 1, "instance {inst}: {s:?}");
        let Sample::Baro(b) = s[0] else { panic!() };
        assert_eq!(
            (b.time_us, b.pressure_pa, b.temperature_c),
            (want.0, want.1, Some(want.2))
        );
    }
}

fn gps_raw(time_usec: u64) -> GPS_RAW_INT_DATA {
    GPS_RAW_INT_DATA {
        time_usec,
        fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
        lat: 473_977_420,
        lon: 85_455_940,
        alt: 488_120,
        eph: 121, // HDOP 1.21: not an accuracy
        epv: 65535,
        vel: 1000,  // 10 m/s
        cog: 13500, // 135°: south-east
        satellites_visible: 14,
        alt_ellipsoid: 0,
        h_acc: 1200,
        v_acc: 0,
        vel_acc: 300,
        hdg_acc: 0,
        yaw: 0,
    }
}

fn first_gps(out: &[Decoded]) -> mavnav::sample::GpsSample {
    samples(out)
        .into_iter()
        .find_map(|s| {
            if let Sample::Gps(g) = s {
                Some(g)
            } else {
                None
            }
        })
        .expect("a GPS sample")
}

#[test]
fn gps_raw_int_boot_time_units_and_velocity() {
    let (out, stats) = decode(
        &cfg(""),
        &[
            (1, None, px4_heartbeat()),
            (1, None, MavMessage::GPS_RAW_INT(gps_raw(12_000_000))),
        ],
    );
    let g = first_gps(&out);
    assert_eq!(g.time_us, 12_000_000);
    assert_eq!(
        (g.lat_deg, g.lon_deg, g.alt_msl_m),
        (47.397742, 8.545594, 488.12)
    );
    let h = 10.0 * std::f64::consts::FRAC_1_SQRT_2;
    assert!(
        (g.vel_n_mps + h).abs() < 1e-12 && (g.vel_e_mps - h).abs() < 1e-12,
        "{g:?}"
    );
    assert!(g.vel_valid);
    assert_eq!(
        (g.h_acc_m, g.v_acc_m, g.vel_acc_mps),
        (Some(1.2), None, Some(0.3))
    );
    assert_eq!((g.fix_type, g.satellites), (3, Some(14)));
    assert_eq!(stats.gps_time.get(&GpsTimeSource::Boot), Some(&1));
}

#[test]
fn gps_unix_time_is_mapped_with_system_time() {
    // SYSTEM_TIME: boot 100 s ↔ UNIX 1_700_000_000 s. A fix stamped UNIX
    // 1_700_000_000.25 s is boot 100.25 s.
    let st = MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
        time_unix_usec: 1_700_000_000_000_000,
        time_boot_ms: 100_000,
    });
    let gps = MavMessage::GPS_RAW_INT(gps_raw(1_700_000_000_250_000));
    let (out, stats) = decode(
        &cfg(""),
        &[
            (1, None, px4_heartbeat()),
            (1, None, st),
            (1, None, gps.clone()),
            (1, None, gps),
        ],
    );
    assert_eq!(first_gps(&out).time_us, 100_250_000);
    assert_eq!(samples(&out).len(), 1, "the repeated fix is dropped");
    assert_eq!(
        stats.gps_time.get(&GpsTimeSource::UnixViaSystemTime),
        Some(&1)
    );
}

#[test]
fn system_time_beyond_2100_is_counted_and_not_used() {
    // A SYSTEM_TIME whose time_unix_usec is garbage (≥ 2^63 overflowed the
    // offset arithmetic) is counted as rejected; the GPS fix after it is put
    // on the boot clock by its arrival, not by the garbage offset.
    let garbage = |t: u64| {
        MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: t,
            time_boot_ms: 50_000,
        })
    };
    let gps = MavMessage::GPS_RAW_INT(gps_raw(1_699_999_999_000_000));
    let msgs = [
        (1, None, px4_heartbeat()),
        (1, Some(1_700_000_000_000_000), garbage(u64::MAX)),
        (1, Some(1_700_000_000_000_000), garbage(1 << 63)),
        (1, Some(1_700_000_000_300_000), gps),
    ];
    let (out, stats) = decode(&cfg(""), &msgs);
    let r = Rejected {
        field: "time_unix_usec",
        why: "beyond 2100-01-01: not a UNIX time",
    };
    assert_eq!(stats.rejected.get(&("SYSTEM_TIME", r)), Some(&2));
    assert_eq!(first_gps(&out).time_us, 50_300_000);
    assert_eq!(stats.gps_time.get(&GpsTimeSource::Arrival), Some(&1));
    assert_eq!(stats.unix_resyncs, 0);
}

#[test]
fn gps_unix_time_without_system_time_uses_arrival() {
    // A baro sample at boot 50 s arrived at UNIX 1_700_000_000 s; the fix
    // arrives 0.3 s later: boot 50.3 s.
    let baro = MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
        time_boot_ms: 50_000,
        press_abs: 1000.0,
        ..Default::default()
    });
    let gps = MavMessage::GPS_RAW_INT(gps_raw(1_699_999_999_000_000));
    let msgs = [
        (1, None, px4_heartbeat()),
        (1, Some(1_700_000_000_000_000), baro),
        (1, Some(1_700_000_000_300_000), gps),
    ];
    let (out, stats) = decode(&cfg(""), &msgs);
    assert_eq!(first_gps(&out).time_us, 50_300_000);
    assert_eq!(stats.gps_time.get(&GpsTimeSource::Arrival), Some(&1));
}

#[test]
fn gps_without_fix_gives_no_sample() {
    let mut g = gps_raw(5_000_000);
    g.fix_type = GpsFixType::GPS_FIX_TYPE_NO_FIX;
    let (out, stats) = decode(
        &cfg(""),
        &[
            (1, None, px4_heartbeat()),
            (1, None, MavMessage::GPS_RAW_INT(g)),
        ],
    );
    assert!(samples(&out).is_empty());
    assert_eq!(
        stats
            .ignored
            .get(&("GPS_RAW_INT", "no fix (fix_type 0 or 1)")),
        Some(&1)
    );
}

#[test]
fn gps2_raw_with_gps_instance_1() {
    let g2 = MavMessage::GPS2_RAW(GPS2_RAW_DATA {
        time_usec: 7_000_000,
        fix_type: GpsFixType::GPS_FIX_TYPE_RTK_FIXED,
        lat: -338_688_000,
        lon: 1_512_093_000,
        alt: -5_000,
        vel: u16::MAX, // unknown
        cog: 0,
        satellites_visible: 255,
        ..Default::default()
    });
    let g1 = MavMessage::GPS_RAW_INT(gps_raw(7_000_001));
    let (out, _) = decode(
        &cfg("[decode]\ngps_instance = 1\n"),
        &[(1, None, px4_heartbeat()), (1, None, g1), (1, None, g2)],
    );
    assert_eq!(samples(&out).len(), 1);
    let g = first_gps(&out);
    assert_eq!(
        (g.time_us, g.lat_deg, g.lon_deg, g.alt_msl_m),
        (7_000_000, -33.8688, 151.2093, -5.0)
    );
    assert_eq!(
        (g.vel_valid, g.fix_type, g.satellites, g.h_acc_m),
        (false, 6, None, None)
    );
}

#[test]
fn sysid_from_first_autopilot_heartbeat_others_ignored() {
    let gcs = heartbeat(MavAutopilot::MAV_AUTOPILOT_INVALID, MavType::MAV_TYPE_GCS);
    let ap = heartbeat(
        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        MavType::MAV_TYPE_QUADROTOR,
    );
    let imu = highres(1000, 0x3F);
    let msgs = [
        (255, None, gcs),
        (7, None, ap),
        (255, None, imu.clone()),
        (3, None, imu.clone()),
        (7, None, imu),
    ];
    let (out, stats) = decode(&cfg(""), &msgs);
    assert_eq!(stats.autopilot_sysid, Some(7));
    assert_eq!(samples(&out).len(), 1);
    assert_eq!(stats.other_systems.get(&255), Some(&1));
    assert_eq!(stats.other_systems.get(&3), Some(&1));
    // Configured sysid wins over heartbeats.
    let (_, stats) = decode(&cfg("[decode]\nsysid = 3\n"), &msgs);
    assert_eq!(stats.autopilot_sysid, Some(3));
}

#[test]
fn sensor_data_before_any_heartbeat_is_kept_provisionally() {
    let imu = highres(1000, 0x3F);
    let msgs = [
        (5, None, imu.clone()),
        (1, None, px4_heartbeat()),
        (5, None, highres(2000, 0x3F)),
        (1, None, highres(3000, 0x3F)),
    ];
    let (out, stats) = decode(&cfg(""), &msgs);
    // (The heartbeat that takes over gives no vehicle state: the boot time
    // known then was system 5's.)
    let times: Vec<u64> = samples(&out).iter().map(|s| s.time_us()).collect();
    assert_eq!(
        times,
        vec![1000, 3000],
        "system 5 provisionally, then the heartbeat's system 1"
    );
    assert_eq!(stats.autopilot_sysid, Some(1));
    assert_eq!(stats.other_systems.get(&5), Some(&1));
}

#[test]
fn autopilot_estimate_messages() {
    let msgs = [
        (1, None, px4_heartbeat()),
        (
            1,
            None,
            MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                time_boot_ms: 10,
                q1: 0.0,
                q2: 1.0,
                q3: 0.0,
                q4: 0.0,
                ..Default::default()
            }),
        ),
        (
            1,
            None,
            MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms: 11,
                roll: 0.1,
                ..Default::default()
            }),
        ),
        (
            1,
            None,
            MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                time_boot_ms: 12,
                x: 1.5,
                y: -2.0,
                z: -10.0,
                vx: 0.5,
                vy: 0.0,
                vz: -1.0,
            }),
        ),
        (
            1,
            None,
            MavMessage::GPS_GLOBAL_ORIGIN(GPS_GLOBAL_ORIGIN_DATA {
                latitude: 473_977_420,
                longitude: 85_455_940,
                altitude: 488_000,
                time_usec: 0,
            }),
        ),
    ];
    let (out, _) = decode(&cfg(""), &msgs);
    let est: Vec<AutopilotEstimate> = out
        .iter()
        .filter_map(|d| {
            if let Decoded::Autopilot(e) = d {
                Some(*e)
            } else {
                None
            }
        })
        .collect();
    assert_eq!(
        est.len(),
        3,
        "ATTITUDE is not used once ATTITUDE_QUATERNION is: {est:?}"
    );
    let AutopilotEstimate::Attitude { time_us, q_nb } = est[0] else {
        panic!()
    };
    // q = (0, 1, 0, 0): 180° roll, body down = NED up.
    assert_eq!(time_us, 10_000);
    assert!((q_nb * Vector3::z() + Vector3::z()).norm() < 1e-12);
    assert_eq!(
        est[1],
        AutopilotEstimate::LocalPosition {
            time_us: 12_000,
            pos_ned_m: Vector3::new(1.5, -2.0, -10.0),
            vel_ned_mps: Vector3::new(0.5, 0.0, -1.0)
        }
    );
    assert_eq!(
        est[2],
        AutopilotEstimate::Origin {
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_msl_m: 488.0
        }
    );
}

#[test]
fn the_autopilots_armed_flag_and_land_detector_become_vehicle_states() {
    let armed = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
            | MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        mavlink_version: 3,
        ..Default::default()
    });
    // (mavlink's default `base_mode` has the armed bit: say it.)
    let disarmed = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        mavlink_version: 3,
        ..Default::default()
    });
    // A camera of the same system: its HEARTBEAT says nothing of the vehicle.
    let camera = heartbeat(
        MavAutopilot::MAV_AUTOPILOT_INVALID,
        MavType::MAV_TYPE_CAMERA,
    );
    let landed = |s: MavLandedState| {
        MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
            vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
            landed_state: s,
        })
    };
    let msgs = [
        (1, None, px4_heartbeat()), // before any time stamp: no boot time
        (1, None, highres(1000, 0x3F)),
        (1, None, armed),
        (1, None, camera),
        (1, None, landed(MavLandedState::MAV_LANDED_STATE_IN_AIR)),
        (1, None, highres(2000, 0x3F)),
        (1, None, landed(MavLandedState::MAV_LANDED_STATE_UNDEFINED)),
        (1, None, disarmed),
        (1, None, landed(MavLandedState::MAV_LANDED_STATE_ON_GROUND)),
    ];
    let (out, stats) = decode(&cfg(""), &msgs);
    let states: Vec<VehicleStateSample> = samples(&out)
        .iter()
        .filter_map(|s| match s {
            Sample::Vehicle(v) => Some(*v),
            _ => None,
        })
        .collect();
    let v = |time_us, armed, landed| VehicleStateSample {
        time_us,
        armed,
        landed,
        nav_origin: None,
    };
    assert_eq!(
        states,
        vec![
            v(1000, Some(true), None),
            v(1000, None, Some(LandedState::InAir)),
            v(2000, Some(false), None),
            v(2000, None, Some(LandedState::OnGround)),
        ]
    );
    let ignored = |why: &str| {
        stats
            .ignored
            .iter()
            .filter(|((_, w), _)| w.contains(why))
            .map(|(_, n)| *n)
            .sum::<u64>()
    };
    assert_eq!(ignored("no boot time yet"), 1);
    assert_eq!(ignored("landed_state undefined"), 1);
}

#[test]
fn only_the_autopilot_component_says_whether_the_vehicle_flies() {
    // A companion process on the autopilot's system id whose HEARTBEAT
    // names an autopilot type, disarmed: not the vehicle's armed flag.
    let companion_hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        base_mode: MavModeFlag::empty(),
        mavlink_version: 3,
        ..Default::default()
    });
    let state = MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: MavLandedState::MAV_LANDED_STATE_ON_GROUND,
    });
    let mut d = Decoder::new(&cfg("").decode);
    let mut out = Vec::new();
    let frames = [
        (1u8, px4_heartbeat()),
        (1, highres(1000, 0x3F)),
        (191, companion_hb),
        (191, state),
    ];
    for (i, (compid, m)) in frames.iter().enumerate() {
        let h = mavlink::MavHeader {
            system_id: 1,
            component_id: *compid,
            sequence: i as u8,
        };
        let f = Frame::from_message(MavlinkVersion::V2, h, m);
        d.decode(&f, FrameOrigin::default(), &mut |x| out.push(x));
    }
    let vehicle: Vec<Sample> = samples(&out)
        .into_iter()
        .filter(|s| matches!(s, Sample::Vehicle(_)))
        .collect();
    assert!(vehicle.is_empty(), "{vehicle:?}");
}

/// GPS_GLOBAL_ORIGIN becomes a vehicle state the estimator anchors its frame
/// at; said before any time-stamped message (ArduPilot answers the request
/// on connect at once), it is handed on with the first boot time.
#[test]
fn the_autopilots_origin_becomes_a_vehicle_state_even_before_a_boot_time() {
    let origin = MavMessage::GPS_GLOBAL_ORIGIN(GPS_GLOBAL_ORIGIN_DATA {
        latitude: -353_632_621,
        longitude: 1_491_652_374,
        altitude: 584_090,
        time_usec: 0,
    });
    let msgs = [
        (1, None, px4_heartbeat()),
        (1, None, origin.clone()),
        (1, None, highres(1000, 0x3F)),
        (1, None, origin),
    ];
    let (out, _) = decode(&cfg(""), &msgs);
    let origins: Vec<(u64, mavnav::sample::NavOrigin)> = samples(&out)
        .iter()
        .filter_map(|s| match s {
            Sample::Vehicle(v) => v.nav_origin.map(|o| (v.time_us, o)),
            _ => None,
        })
        .collect();
    assert_eq!(origins.len(), 2, "{origins:?}");
    assert!(origins.iter().all(|(t, _)| *t == 1000));
    let o = origins[0].1;
    assert!((o.lat_deg + 35.3632621).abs() < 1e-9 && (o.lon_deg - 149.1652374).abs() < 1e-9);
    assert!((o.alt_msl_m - 584.09).abs() < 1e-9);
}
