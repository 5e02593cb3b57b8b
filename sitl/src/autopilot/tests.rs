//! The autopilot on its own: what each flavour streams, commands, faults,
//! reboots.

use super::*;
use crate::wire::{FrameWriter, RxStats, parse_datagram};
use mavlink::Message;
use mavlink::dialects::common::{COMMAND_LONG_DATA, MavAutopilot, MavCmd, MavResult};

fn collect(ap: &mut Autopilot, seconds: f64) -> Vec<Received> {
    let mut frames: Vec<Vec<u8>> = vec![];
    let n = (seconds * ap.rate_hz()) as usize;
    for _ in 0..n {
        ap.step(&mut |_, b: &[u8]| frames.push(b.to_vec()));
    }
    let mut out = vec![];
    let mut st = RxStats::default();
    for f in &frames {
        parse_datagram(f, &mut st, &mut out);
    }
    assert_eq!(st.crc_errors, 0);
    out
}

/// The survey flown as `flavour` for `seconds`: what it sent.
fn fly_survey(flavour: Flavour, seconds: f64) -> (Scenario, Autopilot, Vec<Received>) {
    let sc = Scenario::load("survey").unwrap();
    let mut ap = Autopilot::new(&sc, flavour).unwrap();
    let msgs = collect(&mut ap, seconds);
    (sc, ap, msgs)
}

/// The survey scenario with `faults`.
fn survey_with(faults: Vec<Fault>) -> Scenario {
    let mut sc = Scenario::load("survey").unwrap();
    sc.faults = faults;
    sc
}

fn count(msgs: &[Received], name: &str) -> usize {
    msgs.iter().filter(|m| m.msg.message_name() == name).count()
}

#[test]
fn px4_streams_highres_imu_with_honest_flags() {
    let (_, _, msgs) = fly_survey(Flavour::Px4, 2.0);
    assert_eq!(count(&msgs, "HIGHRES_IMU"), 400);
    assert_eq!(count(&msgs, "SCALED_IMU"), 0);
    assert!((9..=11).contains(&count(&msgs, "GPS_RAW_INT")));
    assert!(count(&msgs, "TIMESYNC") >= 19);
    // Its own estimate as ODOMETRY (MAV_ODOM_LP off) and ESTIMATOR_STATUS.
    assert_eq!(count(&msgs, "ODOMETRY"), 60);
    assert_eq!(count(&msgs, "ESTIMATOR_STATUS"), 2);
    let (mut mag, mut baro) = (0, 0);
    for m in &msgs {
        if let MavMessage::HIGHRES_IMU(h) = &m.msg {
            let b = h.fields_updated.bits();
            assert_eq!(b & 0x3F, 0x3F);
            assert!(b & 0x1C0 == 0 || b & 0x1C0 == 0x1C0);
            mag += (b & 0x1C0 != 0) as u32;
            baro += (b & 0x200 != 0) as u32;
            assert_eq!(b & 0x400, 0, "no differential pressure sensor");
            // Units: m/s² at rest ≈ −g on z (slightly tilted ground).
            assert!((h.zacc + 9.8).abs() < 0.2, "{}", h.zacc);
            assert!((900.0..1013.0).contains(&h.abs_pressure), "hPa");
        }
        if let MavMessage::HEARTBEAT(hb) = &m.msg {
            assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
        }
    }
    assert_eq!(mag, 100, "50 Hz magnetometer over 2 s");
    assert_eq!(baro, 100);
}

#[test]
fn ardupilot_streams_scaled_imu_in_its_units_and_no_highres() {
    let (sc, ap, msgs) = fly_survey(Flavour::ArduPilot, 2.0);
    assert_eq!(count(&msgs, "HIGHRES_IMU"), 0);
    assert_eq!(count(&msgs, "SCALED_IMU"), 100);
    assert_eq!(count(&msgs, "SCALED_IMU2"), 100);
    assert_eq!(count(&msgs, "RAW_IMU"), 100);
    assert_eq!(count(&msgs, "TIMESYNC"), 0);
    // EKF_STATUS_REPORT (ardupilotmega) at 1 Hz, outside the common dialect.
    assert_eq!(ap.stats().sent_by_name.get("EKF_STATUS_REPORT"), Some(&2));
    for m in &msgs {
        if let MavMessage::SCALED_IMU(s) = &m.msg {
            // mG: about −1000 on z at rest.
            assert!((s.zacc as i32 + 1000).abs() < 30, "{}", s.zacc);
            // mgauss: the earth field is about 480 mG.
            let b = ((s.xmag as f64).powi(2) + (s.ymag as f64).powi(2) + (s.zmag as f64).powi(2))
                .sqrt();
            assert!((430.0..530.0).contains(&b), "{b}");
        }
        if let MavMessage::GPS_RAW_INT(g) = &m.msg {
            // UNIX time stamps.
            assert!(g.time_usec >= sc.location.start_unix_s * 1_000_000);
        }
    }
}

#[test]
fn set_message_interval_is_acked_and_applied() {
    let (_, mut ap, _) = fly_survey(Flavour::ArduPilot, 0.1);
    let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 105.0,
        param2: 20_000.0,
        command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        target_system: 1,
        target_component: 1,
        ..COMMAND_LONG_DATA::default()
    });
    let mut w = FrameWriter::default();
    let bytes = w.encode(&cmd);
    let mut replies = vec![];
    ap.handle(&bytes, 0.1, &mut |_, b: &[u8]| replies.push(b.to_vec()));
    let mut out = vec![];
    parse_datagram(&replies.concat(), &mut RxStats::default(), &mut out);
    assert!(matches!(
        &out[0].msg,
        MavMessage::COMMAND_ACK(a) if a.result == MavResult::MAV_RESULT_ACCEPTED
            && a.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
    ));
    let msgs = collect(&mut ap, 1.0);
    assert_eq!(count(&msgs, "HIGHRES_IMU"), 50);
}

#[test]
fn sensor_faults_show_on_the_wire() {
    let sc = survey_with(vec![
        Fault::ImuDropout {
            start_s: 1.0,
            end_s: 1.5,
        },
        Fault::MagDisturbance {
            start_s: 2.0,
            end_s: 3.0,
            field_body_gauss: [0.5, 0.0, 0.0],
        },
        Fault::AccelClip {
            start_s: 3.0,
            end_s: 4.0,
            range_mps2: 5.0,
        },
    ]);
    let mut ap = Autopilot::new(&sc, Flavour::Px4).unwrap();
    let msgs = collect(&mut ap, 5.0);
    let boot0 = sc.location.boot_time_at_start_s;
    let (mut mag_in, mut mag_out) = (vec![], vec![]);
    for m in &msgs {
        if let MavMessage::HIGHRES_IMU(h) = &m.msg {
            let t = h.time_usec as f64 * 1e-6 - boot0;
            assert!(
                !(1.0..1.5).contains(&(t + 1e-9)),
                "IMU sample during dropout at {t}"
            );
            if (3.0..4.0).contains(&t) {
                assert!(h.zacc >= -5.0, "clipped at 5 m/s²: {}", h.zacc);
            }
            if h.fields_updated.bits() & 0x40 != 0 {
                if (2.0..3.0).contains(&t) {
                    mag_in.push(h.xmag)
                } else if t < 1.0 {
                    mag_out.push(h.xmag)
                }
            }
        }
    }
    assert_eq!(ap.stats().imu_dropped, 100);
    assert!(ap.stats().imu_clipped >= 190);
    let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
    assert!((mean(&mag_in) - mean(&mag_out) - 0.5).abs() < 0.01);
}

/// ArduPilot stamps GPS with UNIX time, extrapolated to the send time;
/// SYSTEM_TIME maps it onto the boot clock at the message's arrival,
/// `latency_ms` after the fix's time of validity.
#[test]
fn ardupilot_gps_time_maps_through_system_time() {
    let (_, _, msgs) = fly_survey(Flavour::ArduPilot, 3.0);
    let mut unix_minus_boot = None;
    let mut last_imu_boot_us = 0u64;
    let mut checked = 0;
    for m in &msgs {
        match &m.msg {
            MavMessage::SYSTEM_TIME(s) => {
                unix_minus_boot = Some(s.time_unix_usec as i64 - s.time_boot_ms as i64 * 1000)
            }
            MavMessage::RAW_IMU(r) => last_imu_boot_us = r.time_usec,
            MavMessage::GPS_RAW_INT(g) => {
                if let Some(off) = unix_minus_boot {
                    let stamp_boot = g.time_usec as i64 - off;
                    let lag_ms = (last_imu_boot_us as i64 - stamp_boot) as f64 / 1000.0;
                    assert!(lag_ms.abs() <= 1.0, "{lag_ms}");
                    checked += 1;
                }
            }
            _ => {}
        }
    }
    assert!(checked >= 10);
}

/// ArduPilot: accepted estimates for 1 s → "is using external nav data"
/// (once per EKF core); they stop while GPS is out → "stopped aiding";
/// EKF_STATUS_REPORT shows the horizontal solution come and go.
#[test]
fn ardupilot_announces_external_nav_and_its_loss() {
    use mavlink::dialects::common::{MavEstimatorType, MavFrame, ODOMETRY_DATA};
    let sc = survey_with(vec![Fault::GpsOutage {
        start_s: 0.0,
        end_s: 100.0,
    }]);
    let mut ap = Autopilot::new(&sc, Flavour::ArduPilot).unwrap();
    let mut w = FrameWriter::default();
    let mut texts = vec![];
    let mut ekf_flags = vec![];
    let sink = |bytes: &[u8], texts: &mut Vec<String>, flags: &mut Vec<u16>| {
        let mut out = vec![];
        parse_datagram(bytes, &mut RxStats::default(), &mut out);
        for m in out {
            if let MavMessage::STATUSTEXT(s) = m.msg {
                texts.push(s.text.to_str().unwrap().to_string());
            }
        }
        // EKF_STATUS_REPORT: flags at payload offset 20.
        if bytes.len() >= 10 && bytes[0] == 0xFD && bytes[7] == 193 {
            let p = &bytes[10..10 + bytes[1] as usize];
            let mut b = [0u8; 26];
            b[..p.len()].copy_from_slice(p);
            flags.push(u16::from_le_bytes([b[20], b[21]]));
        }
    };
    for k in 0..(4.0 * ap.rate_hz()) as u64 {
        let t = k as f64 / ap.rate_hz();
        let mut frames: Vec<Vec<u8>> = vec![];
        ap.step(&mut |_, b: &[u8]| frames.push(b.to_vec()));
        // Estimates at 25 Hz for the first 2.5 s, then nothing.
        if k % 2 == 0 && t < 2.5 {
            let o = MavMessage::ODOMETRY(ODOMETRY_DATA {
                time_usec: ap.boot_us_at(t),
                q: [1.0, 0.0, 0.0, 0.0],
                frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
                child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
                estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
                quality: 80,
                ..ODOMETRY_DATA::default()
            });
            ap.handle(&w.encode(&o), t, &mut |_, b: &[u8]| frames.push(b.to_vec()));
        }
        for f in frames {
            sink(&f, &mut texts, &mut ekf_flags);
        }
    }
    assert_eq!(
        texts,
        vec![
            "EKF3 IMU0 is using external nav data",
            "EKF3 IMU1 is using external nav data",
            "EKF3 IMU0 stopped aiding",
            "EKF3 IMU1 stopped aiding"
        ]
    );
    use crate::wire::ardupilot::ekf_flags::*;
    assert_eq!(ekf_flags.len(), 4, "1 Hz");
    assert_ne!(
        ekf_flags[0] & CONST_POS_MODE,
        0,
        "GPS out, nothing fused yet"
    );
    assert_ne!(ekf_flags[2] & POS_HORIZ_ABS, 0, "external nav fused");
    assert_ne!(ekf_flags[3] & CONST_POS_MODE, 0, "lost again");
}

#[test]
fn reboot_restarts_the_boot_clock_and_the_defaults() {
    let mut boots = vec![];
    let mut sent_while_down = 0;
    let sc = survey_with(vec![Fault::Reboot {
        at_s: 1.0,
        down_s: 0.5,
    }]);
    let mut ap = Autopilot::new(&sc, Flavour::Px4).unwrap();
    while let Some(tick) = ap.step(&mut |t, _: &[u8]| {
        if (1.0..1.5).contains(&t) {
            sent_while_down += 1;
        }
    }) {
        boots.push(tick.boot_us);
        if tick.t_s > 2.0 {
            break;
        }
    }
    assert_eq!(sent_while_down, 0);
    assert_eq!(boots[0], 12_000_000);
    assert_eq!(boots[200], 0, "boot clock restarts at the reboot");
    assert_eq!(ap.stats().reboots, 1);
}
