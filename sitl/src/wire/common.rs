//! Message builders both flavours share (common-dialect units converted here,
//! once: SI inside, MAVLink units on the wire).

use mavlink::dialects::common::*;
use nalgebra::Vector3;

use crate::sensors::baro::BaroReading;
use crate::sensors::gps::GpsFix;
use crate::sensors::onboard::OnboardEstimate;

/// HEARTBEAT of the autopilot.
pub fn heartbeat(
    autopilot: MavAutopilot,
    fixed_wing: bool,
    armed: bool,
    booting: bool,
) -> MavMessage {
    let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
    if armed {
        base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: if fixed_wing {
            MavType::MAV_TYPE_FIXED_WING
        } else {
            MavType::MAV_TYPE_QUADROTOR
        },
        autopilot,
        base_mode: base,
        system_status: if booting {
            MavState::MAV_STATE_BOOT
        } else if armed {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        },
        mavlink_version: 3,
    })
}

/// EXTENDED_SYS_STATE: the land detector's verdict (no VTOL).
pub fn extended_sys_state(landed: MavLandedState) -> MavMessage {
    MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: landed,
    })
}

/// SYSTEM_TIME: UNIX µs and boot ms.
pub fn system_time(unix_us: u64, boot_us: u64) -> MavMessage {
    MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
        time_unix_usec: unix_us,
        time_boot_ms: (boot_us / 1000) as u32,
    })
}

/// SCALED_PRESSURE: hPa and c°C.
pub fn scaled_pressure(boot_us: u64, b: &BaroReading) -> MavMessage {
    MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
        time_boot_ms: (boot_us / 1000) as u32,
        press_abs: (b.pressure_pa / 100.0) as f32,
        press_diff: 0.0,
        temperature: (b.temperature_c * 100.0).round() as i16,
        temperature_press_diff: 0,
    })
}

/// GPS_RAW_INT with the given `time_usec` (boot or UNIX, per flavour):
/// degE7, mm MSL, cm/s ground speed, cdeg course, mm and mm/s accuracies.
/// `speed_3d`: `vel` carries |v_NED| and `cog` is always set, as PX4 sends
/// them with a DroneCAN GNSS (see `GpsConfig::speed_3d`).
pub fn gps_raw_int(time_usec: u64, f: &GpsFix, speed_3d: bool) -> MavMessage {
    let ground = f.vel_ned_mps.xy().norm();
    let speed = if speed_3d {
        f.vel_ned_mps.norm()
    } else {
        ground
    };
    let cog = if ground > 0.2 || speed_3d {
        (f.vel_ned_mps
            .y
            .atan2(f.vel_ned_mps.x)
            .to_degrees()
            .rem_euclid(360.0)
            * 100.0)
            .round() as u16
            % 36000
    } else {
        u16::MAX
    };
    let (lat, lon, alt) = if f.has_fix {
        (
            (f.geo.lat_rad.to_degrees() * 1e7).round() as i32,
            (f.geo.lon_rad.to_degrees() * 1e7).round() as i32,
            (f.geo.height_m * 1000.0).round() as i32,
        )
    } else {
        (0, 0, 0)
    };
    MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
        time_usec,
        lat,
        lon,
        alt,
        eph: if f.has_fix { 80 } else { u16::MAX },
        epv: if f.has_fix { 120 } else { u16::MAX },
        vel: if f.has_fix {
            (speed * 100.0).round().min(65534.0) as u16
        } else {
            u16::MAX
        },
        cog: if f.has_fix { cog } else { u16::MAX },
        fix_type: if f.has_fix {
            GpsFixType::GPS_FIX_TYPE_3D_FIX
        } else {
            GpsFixType::GPS_FIX_TYPE_NO_FIX
        },
        satellites_visible: f.satellites,
        // Geoid undulation is taken as zero in the simulator.
        alt_ellipsoid: alt,
        h_acc: (f.h_acc_m * 1000.0).round() as u32,
        v_acc: (f.v_acc_m * 1000.0).round() as u32,
        vel_acc: (f.vel_acc_mps * 1000.0).round() as u32,
        hdg_acc: 0,
        yaw: 0,
    })
}

/// ATTITUDE from the onboard estimate (rad, rad/s).
pub fn attitude(boot_us: u64, e: &OnboardEstimate) -> MavMessage {
    let (roll, pitch, yaw) = e.q_nb.euler_angles();
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: (boot_us / 1000) as u32,
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw as f32,
        rollspeed: e.rates_b_radps.x as f32,
        pitchspeed: e.rates_b_radps.y as f32,
        yawspeed: e.rates_b_radps.z as f32,
    })
}

/// ATTITUDE_QUATERNION from the onboard estimate (w, x, y, z).
pub fn attitude_quaternion(boot_us: u64, e: &OnboardEstimate) -> MavMessage {
    let q = e.q_nb.into_inner();
    MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
        time_boot_ms: (boot_us / 1000) as u32,
        q1: q.w as f32,
        q2: q.i as f32,
        q3: q.j as f32,
        q4: q.k as f32,
        rollspeed: e.rates_b_radps.x as f32,
        pitchspeed: e.rates_b_radps.y as f32,
        yawspeed: e.rates_b_radps.z as f32,
        repr_offset_q: [0.0; 4],
    })
}

/// LOCAL_POSITION_NED from the onboard estimate (origin = scenario start).
pub fn local_position_ned(boot_us: u64, e: &OnboardEstimate) -> MavMessage {
    let p: Vector3<f64> = e.pos_ned_m;
    let v: Vector3<f64> = e.vel_ned_mps;
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: (boot_us / 1000) as u32,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
    })
}

/// ODOMETRY of the autopilot's own estimate (PX4 streams it in onboard
/// mode): LOCAL_NED pose, BODY_FRD velocity, no covariance (NaN).
pub fn odometry(boot_us: u64, e: &OnboardEstimate) -> MavMessage {
    let q = e.q_nb.into_inner();
    let p = e.pos_ned_m;
    let v_b = e.q_nb.inverse() * e.vel_ned_mps;
    let w = e.rates_b_radps;
    let mut pose_covariance = [0f32; 21];
    pose_covariance[0] = f32::NAN;
    let mut velocity_covariance = [0f32; 21];
    velocity_covariance[0] = f32::NAN;
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: boot_us,
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        vx: v_b.x as f32,
        vy: v_b.y as f32,
        vz: v_b.z as f32,
        rollspeed: w.x as f32,
        pitchspeed: w.y as f32,
        yawspeed: w.z as f32,
        pose_covariance,
        velocity_covariance,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_AUTOPILOT,
        quality: 100,
    })
}

/// TIMESYNC (request: tc1 = 0; response: tc1 = our clock).
pub fn timesync(tc1: i64, ts1: i64, target_system: u8, target_component: u8) -> MavMessage {
    MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1,
        ts1,
        target_system,
        target_component,
    })
}

/// COMMAND_ACK.
pub fn command_ack(
    command: MavCmd,
    result: MavResult,
    target_system: u8,
    target_component: u8,
) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
        progress: 0,
        result_param2: 0,
        target_system,
        target_component,
    })
}

/// STATUSTEXT (one chunk: the text fits in 50 characters).
pub fn statustext(severity: MavSeverity, text: &str) -> MavMessage {
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: text.into(),
        id: 0,
        chunk_seq: 0,
    })
}

/// PX4 ESTIMATOR_STATUS: which outputs are valid (no per-source bits), test
/// ratios and 1σ position accuracies.
pub fn estimator_status(
    boot_us: u64,
    flags: EstimatorStatusFlags,
    ratios: [f32; 2],
    pos_horiz_accuracy_m: f32,
    pos_vert_accuracy_m: f32,
) -> MavMessage {
    MavMessage::ESTIMATOR_STATUS(ESTIMATOR_STATUS_DATA {
        time_usec: boot_us,
        vel_ratio: ratios[0],
        pos_horiz_ratio: ratios[1],
        pos_vert_ratio: ratios[1],
        mag_ratio: 0.1,
        hagl_ratio: 0.0,
        tas_ratio: 0.0,
        pos_horiz_accuracy: pos_horiz_accuracy_m,
        pos_vert_accuracy: pos_vert_accuracy_m,
        flags,
    })
}

/// MESSAGE_INTERVAL (answer to MAV_CMD_GET_MESSAGE_INTERVAL): −1 = off.
pub fn message_interval(message_id: u32, interval_us: i32) -> MavMessage {
    MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
        interval_us,
        message_id: message_id as u16,
    })
}

/// PARAM_VALUE of `name` (index `index` of `count`): `value` as the
/// autopilot encodes it for `param_type`.
pub fn param_value(
    name: &str,
    value: f32,
    param_type: mavlink::dialects::common::MavParamType,
    index: u16,
    count: u16,
) -> mavlink::dialects::common::PARAM_VALUE_DATA {
    let mut id = [0u8; 16];
    for (d, b) in id.iter_mut().zip(name.bytes()) {
        *d = b;
    }
    mavlink::dialects::common::PARAM_VALUE_DATA {
        param_value: value,
        param_count: count,
        param_index: index,
        param_id: id.into(),
        param_type,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geodesy::Geodetic;
    use crate::wire::{FrameWriter, RxStats, parse_datagram};

    fn round_trip(m: &MavMessage) -> MavMessage {
        let bytes = FrameWriter::default().encode(m);
        let mut out = vec![];
        parse_datagram(&bytes, &mut RxStats::default(), &mut out);
        out.pop().map(|r| r.msg).expect("one message")
    }

    /// Hand-checked units: degE7, mm MSL, cm/s, cdeg, mm and mm/s accuracies.
    #[test]
    fn gps_raw_int_units() {
        let fix = GpsFix {
            t_valid_s: 1.0,
            has_fix: true,
            geo: Geodetic::from_deg(47.1234567, 8.7654321, 488.25),
            vel_ned_mps: Vector3::new(0.0, 3.0, -0.5),
            h_acc_m: 0.8,
            v_acc_m: 1.2,
            vel_acc_mps: 0.08,
            satellites: 14,
        };
        let MavMessage::GPS_RAW_INT(g) = round_trip(&gps_raw_int(123_456, &fix, false)) else {
            panic!()
        };
        assert_eq!(g.time_usec, 123_456);
        assert_eq!(g.lat, 471_234_567);
        assert_eq!(g.lon, 87_654_321);
        assert_eq!(g.alt, 488_250);
        assert_eq!(g.vel, 300);
        assert_eq!(g.cog, 9000, "due east");
        assert_eq!((g.h_acc, g.v_acc, g.vel_acc), (800, 1200, 80));
        // PX4 with a DroneCAN GNSS: |(0, 3, −0.5)| = 3.041 m/s.
        let MavMessage::GPS_RAW_INT(g) = round_trip(&gps_raw_int(123_456, &fix, true)) else {
            panic!()
        };
        assert_eq!((g.vel, g.cog), (304, 9000));
        assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_3D_FIX);
        let lost = GpsFix {
            has_fix: false,
            ..fix
        };
        let MavMessage::GPS_RAW_INT(g) = round_trip(&gps_raw_int(1, &lost, false)) else {
            panic!()
        };
        assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_NO_FIX);
        assert_eq!(g.lat, 0);
    }

    #[test]
    fn pressure_and_time_units() {
        let b = BaroReading {
            pressure_pa: 95_461.5,
            temperature_c: 21.37,
        };
        let MavMessage::SCALED_PRESSURE(p) = round_trip(&scaled_pressure(2_500_000, &b)) else {
            panic!()
        };
        assert_eq!(p.time_boot_ms, 2500);
        assert!((p.press_abs - 954.615).abs() < 1e-3, "hPa");
        assert_eq!(p.temperature, 2137, "c°C");
        let MavMessage::SYSTEM_TIME(t) =
            round_trip(&system_time(1_780_315_200_000_000, 42_000_999))
        else {
            panic!()
        };
        assert_eq!(
            (t.time_unix_usec, t.time_boot_ms),
            (1_780_315_200_000_000, 42_000)
        );
    }
}
