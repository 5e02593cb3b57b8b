//! Recording a flight without a network, as fast as the CPU allows: the
//! frames as the companion would receive them (after the link faults) into a
//! standard tlog — each frame preceded by its arrival time as a big-endian u64
//! of UNIX µs — and the truth as CSV, one row per IMU sample.
//!
//! Truth CSV columns (exactly):
//! `time_usec,lat_deg,lon_deg,alt_m,x_m,y_m,z_m,vn,ve,vd,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,gyro_bias_x,gyro_bias_y,gyro_bias_z,accel_bias_x,accel_bias_y,accel_bias_z`
//! — `time_usec` the autopilot boot clock (it restarts at a reboot; rows go on
//! while the autopilot is down), lat/lon WGS-84 degrees, alt m MSL, x/y/z NED
//! metres from the scenario origin (the start point, i.e. the first row),
//! velocity NED m/s, `q` body FRD → NED (w first), Euler ZYX degrees, and the
//! true biases of IMU 1 (the one in HIGHRES_IMU / SCALED_IMU / RAW_IMU) in
//! body axes, rad/s and m/s² (scale-factor errors not included).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use anyhow::Context;

use crate::autopilot::{Autopilot, TickInfo};
use crate::flavour::Flavour;
use crate::link::{LinkShaper, LinkStats};
use crate::scenario::Scenario;

/// The truth CSV header.
pub const TRUTH_HEADER: &str = "time_usec,lat_deg,lon_deg,alt_m,x_m,y_m,z_m,vn,ve,vd,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,gyro_bias_x,gyro_bias_y,gyro_bias_z,accel_bias_x,accel_bias_y,accel_bias_z";

/// What a recording wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordSummary {
    /// Frames in the tlog.
    pub frames: u64,
    /// Bytes in the tlog.
    pub tlog_bytes: u64,
    /// Truth rows.
    pub truth_rows: u64,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Frames sent by message name (before link faults).
    pub sent_by_name: BTreeMap<&'static str, u64>,
    /// What the link faults did.
    pub link: LinkStats,
}

/// Record `sc` as `flavour` into a tlog file and a truth CSV file.
pub fn record(
    sc: &Scenario,
    flavour: Flavour,
    tlog_path: &Path,
    truth_csv_path: &Path,
) -> anyhow::Result<RecordSummary> {
    let tlog = File::create(tlog_path)
        .with_context(|| format!("creating tlog {}", tlog_path.display()))?;
    let truth = File::create(truth_csv_path)
        .with_context(|| format!("creating truth CSV {}", truth_csv_path.display()))?;
    let mut tlog = BufWriter::with_capacity(1 << 20, tlog);
    let mut truth = BufWriter::with_capacity(1 << 20, truth);
    let s = record_to_writers(sc, flavour, &mut tlog, &mut truth)?;
    tlog.flush()
        .with_context(|| format!("writing {}", tlog_path.display()))?;
    truth
        .flush()
        .with_context(|| format!("writing {}", truth_csv_path.display()))?;
    Ok(s)
}

/// Record into any writers (tests use memory).
pub fn record_to_writers(
    sc: &Scenario,
    flavour: Flavour,
    tlog: &mut impl Write,
    truth: &mut impl Write,
) -> anyhow::Result<RecordSummary> {
    let mut ap = Autopilot::new(sc, flavour)?;
    let mut link = LinkShaper::new(&sc.faults, sc.seed);
    let start_unix_us = sc.location.start_unix_s * 1_000_000;
    writeln!(truth, "{TRUTH_HEADER}")?;
    let mut frames = 0u64;
    let mut bytes = 0u64;
    let mut rows = 0u64;
    let mut line = String::with_capacity(400);
    let mut write_frame = |tlog: &mut dyn Write, arrival_s: f64, b: &[u8]| -> std::io::Result<()> {
        let stamp = start_unix_us + (arrival_s * 1e6).round() as u64;
        tlog.write_all(&stamp.to_be_bytes())?;
        tlog.write_all(b)?;
        frames += 1;
        bytes += 8 + b.len() as u64;
        Ok(())
    };
    let mut last_t = 0.0;
    loop {
        let tick = ap.step(&mut |t, b: &[u8]| link.push(t, b));
        let Some(tick) = tick else { break };
        last_t = tick.t_s;
        while let Some((a, b)) = link.pop_due(tick.t_s) {
            write_frame(tlog, a, &b)?;
        }
        line.clear();
        truth_row(&tick, &mut line);
        truth.write_all(line.as_bytes())?;
        rows += 1;
    }
    for (a, b) in link.flush() {
        write_frame(tlog, a, &b)?;
    }
    Ok(RecordSummary {
        frames,
        tlog_bytes: bytes,
        truth_rows: rows,
        duration_s: last_t,
        sent_by_name: ap.stats().sent_by_name.clone(),
        link: link.stats,
    })
}

/// Format one truth CSV row (with the newline) into `out`.
pub fn truth_row(t: &TickInfo, out: &mut String) {
    use std::fmt::Write as _;
    let s = &t.truth;
    let q = s.q_nb.into_inner();
    let (r, p, y) = s.q_nb.euler_angles();
    let _ = writeln!(
        out,
        "{},{:.9},{:.9},{:.4},{:.4},{:.4},{:.4},{:.5},{:.5},{:.5},{:.9},{:.9},{:.9},{:.9},{:.5},{:.5},{:.5},{:.9},{:.9},{:.9},{:.7},{:.7},{:.7}",
        t.boot_us,
        s.geo.lat_rad.to_degrees(),
        s.geo.lon_rad.to_degrees(),
        s.geo.height_m,
        s.pos_ned_m.x,
        s.pos_ned_m.y,
        s.pos_ned_m.z,
        s.vel_ned_mps.x,
        s.vel_ned_mps.y,
        s.vel_ned_mps.z,
        q.w,
        q.i,
        q.j,
        q.k,
        r.to_degrees(),
        p.to_degrees(),
        y.to_degrees(),
        t.gyro_bias_radps.x,
        t.gyro_bias_radps.y,
        t.gyro_bias_radps.z,
        t.accel_bias_mps2.x,
        t.accel_bias_mps2.y,
        t.accel_bias_mps2.z,
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{RxStats, parse_datagram};

    fn short(name: &str, seconds: f64) -> Scenario {
        let mut sc = Scenario::load(name).unwrap();
        sc.duration_s = Some(seconds);
        sc
    }

    /// Split a tlog into (stamp, frame) and check every frame's CRC.
    pub(crate) fn read_tlog(bytes: &[u8]) -> Vec<(u64, mavlink::dialects::common::MavMessage)> {
        let mut out = vec![];
        let mut i = 0;
        while i + 8 < bytes.len() {
            let stamp = u64::from_be_bytes(bytes[i..i + 8].try_into().unwrap());
            let len = bytes[i + 9] as usize;
            let total = 10 + len + 2;
            let mut st = RxStats::default();
            let mut msgs = vec![];
            parse_datagram(&bytes[i + 8..i + 8 + total], &mut st, &mut msgs);
            assert_eq!(
                st,
                RxStats {
                    by_name: st.by_name.clone(),
                    ..RxStats::default()
                }
            );
            out.push((stamp, msgs.pop().unwrap().msg));
            i += 8 + total;
        }
        assert_eq!(i, bytes.len());
        out
    }

    #[test]
    fn recording_is_deterministic_and_well_formed() {
        let sc = short("figure8", 30.0);
        let (mut a, mut ta, mut b, mut tb) = (vec![], vec![], vec![], vec![]);
        let s = record_to_writers(&sc, Flavour::Px4, &mut a, &mut ta).unwrap();
        record_to_writers(&sc, Flavour::Px4, &mut b, &mut tb).unwrap();
        assert_eq!(a, b, "tlog bytes identical");
        assert_eq!(ta, tb, "truth bytes identical");
        let frames = read_tlog(&a);
        assert_eq!(frames.len() as u64, s.frames);
        assert!(
            frames.windows(2).all(|w| w[0].0 <= w[1].0),
            "tlog stamps monotonic"
        );
        let text = String::from_utf8(ta).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(TRUTH_HEADER));
        let first: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(first.len(), 23);
        for c in &first[4..7] {
            assert_eq!(c.parse::<f64>().unwrap(), 0.0, "x/y/z start at the origin");
        }
        assert_eq!(s.truth_rows, 30 * 200 + 1);
        // Another seed changes the noise.
        let mut sc2 = sc.clone();
        sc2.seed += 1;
        let (mut c, mut tc) = (vec![], vec![]);
        record_to_writers(&sc2, Flavour::Px4, &mut c, &mut tc).unwrap();
        assert_ne!(a, c);
    }

    #[test]
    fn gps_outage_and_jump_show_in_the_frames() {
        let mut sc = short("survey", 12.0);
        sc.faults = vec![
            crate::faults::Fault::GpsOutage {
                start_s: 2.0,
                end_s: 4.0,
            },
            crate::faults::Fault::GpsJump {
                start_s: 6.0,
                end_s: 8.0,
                offset_ned_m: [30.0, 0.0, 0.0],
            },
        ];
        let (mut a, mut t) = (vec![], vec![]);
        record_to_writers(&sc, Flavour::Px4, &mut a, &mut t).unwrap();
        let start = sc.location.start_unix_s * 1_000_000;
        let mut lat_normal = vec![];
        let mut lat_jump = vec![];
        let mut no_fix = 0;
        for (stamp, m) in read_tlog(&a) {
            let ts = (stamp - start) as f64 * 1e-6;
            if let mavlink::dialects::common::MavMessage::GPS_RAW_INT(g) = m {
                let valid_t = ts - sc.gps.latency_ms * 1e-3;
                if (2.0..3.95).contains(&valid_t) {
                    assert_eq!(
                        g.fix_type,
                        mavlink::dialects::common::GpsFixType::GPS_FIX_TYPE_NO_FIX
                    );
                    no_fix += 1;
                } else if (6.05..7.95).contains(&valid_t) {
                    lat_jump.push(g.lat as f64 * 1e-7);
                } else if valid_t > 8.05 {
                    lat_normal.push(g.lat as f64 * 1e-7);
                }
            }
        }
        assert!(no_fix >= 9, "{no_fix}");
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let d_m = (mean(&lat_jump) - mean(&lat_normal)).to_radians() * 6.37e6;
        assert!((d_m - 30.0).abs() < 3.0, "jump {d_m} m");
    }

    #[test]
    fn link_loss_applies_to_the_recording() {
        let mut sc = short("survey", 5.0);
        let (mut a, mut t) = (vec![], vec![]);
        let clean = record_to_writers(&sc, Flavour::Px4, &mut a, &mut t).unwrap();
        sc.faults = vec![crate::faults::Fault::PacketLoss {
            start_s: 0.0,
            end_s: 10.0,
            probability: 0.2,
        }];
        let (mut b, mut t2) = (vec![], vec![]);
        let lossy = record_to_writers(&sc, Flavour::Px4, &mut b, &mut t2).unwrap();
        assert_eq!(t, t2, "truth does not depend on the link");
        assert_eq!(lossy.frames, clean.frames - lossy.link.lost);
        let f = lossy.link.lost as f64 / clean.frames as f64;
        assert!((0.17..0.23).contains(&f), "{f}");
    }
}
