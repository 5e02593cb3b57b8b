//! What a live run did: the counters the loop keeps, the once-a-second
//! status line, and the summary printed at the end.

use std::time::Duration;

use crate::estimator::update::AidStatus;
use crate::estimator::{Estimate, NavMode};
use crate::live::autopilot_fusion::FusionSeen;
use crate::output::odometry::FramePreset;
use crate::sample::{PerKind, SensorKind};

/// Latency histogram, 0.1 ms bins up to 1 s (fixed size: no allocation per sample).
#[derive(Clone)]
pub struct Latency {
    bins: Box<[u32; 10_001]>,
    n: u64,
}

impl Default for Latency {
    fn default() -> Self {
        Latency {
            bins: Box::new([0; 10_001]),
            n: 0,
        }
    }
}

impl Latency {
    pub fn add(&mut self, d: Duration) {
        let i = ((d.as_secs_f64() * 1e4) as usize).min(10_000);
        self.bins[i] += 1;
        self.n += 1;
    }

    /// Quantile `q` (0..1), ms.
    pub fn quantile_ms(&self, q: f64) -> Option<f64> {
        if self.n == 0 {
            return None;
        }
        let target = (q * self.n as f64).ceil().max(1.0) as u64;
        let mut acc = 0u64;
        for (i, c) in self.bins.iter().enumerate() {
            acc += *c as u64;
            if acc >= target {
                return Some(i as f64 * 0.1);
            }
        }
        None
    }
}

/// What a live run did (printed at the end, and used by tests and the demo).
#[derive(Clone, Default)]
pub struct LiveReport {
    pub frames_in: u64,
    pub samples: PerKind<u64>,
    pub estimates: u64,
    pub sent: u64,
    pub heartbeats_sent: u64,
    pub timesync_answers: u64,
    pub stream_requests: u64,
    pub acks_accepted: u64,
    pub acks_rejected: u64,
    pub reboots: u64,
    pub resets: u64,
    /// Whether the autopilot fuses our estimate, and on what evidence (`super::autopilot_fusion`).
    pub fusion: FusionSeen,
    /// ArduPilot EKF_STATUS_REPORTs received.
    pub ekf_status_reports: u64,
    /// PX4 ODOMETRY loopback echoes of ours (MAV_ODOM_LP = 1).
    pub odometry_echoes: u64,
    pub autopilot: Option<FramePreset>,
    pub latency: Latency,
    pub mode: Option<NavMode>,
    pub last_estimate: Option<Estimate>,
    /// First and last boot time seen per sensor ([`SensorKind::ALL`] order), for rates.
    pub span_us: PerKind<Option<(u64, u64)>>,
    /// Samples inside `span_us` (reset with it after a reboot).
    pub span_count: PerKind<u64>,
    /// Rates asked for (imu, baro, gps), Hz.
    pub asked_hz: [f64; 3],
    /// The aiding sources' status at the end, and GPS resets.
    pub aid: [AidStatus; 8],
    pub gps_resets: u64,
    pub baro_resets: u64,
    /// Steps of the estimate's reset_counter so far (every jump ODOMETRY
    /// reports: resets, GPS and baro-height resets, origin set or moved).
    pub jumps: u64,
    /// IMU time treated as rest so far, µs, and at the end the summary's
    /// rest line (what vetoed it).
    pub rest_us: u64,
    pub rest: String,
    /// Modes the estimator went through (waiting, aligning, navigating, dead_reckoning).
    pub modes_seen: [bool; 4],
    /// The filter's standard deviations of every estimate sent, when
    /// [`RunLimits::record_sent`] (tests compare them with what arrived).
    pub sent_log: Vec<SentRecord>,
}

/// What one sent estimate claimed about itself (the filter's `P`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SentRecord {
    /// `time_usec` of the message.
    pub time_us: u64,
    pub pos_std_ned_m: [f64; 3],
    pub vel_std_ned_mps: [f64; 3],
    pub att_std_rpy_rad: [f64; 3],
}

impl SentRecord {
    pub(super) fn of(e: &Estimate) -> SentRecord {
        SentRecord {
            time_us: e.time_us,
            pos_std_ned_m: e.pos_std_ned_m.into(),
            vel_std_ned_mps: e.vel_std_ned_mps.into(),
            att_std_rpy_rad: e.att_std_rpy_rad.into(),
        }
    }
}

impl LiveReport {
    /// Received rate of a sensor on the autopilot's clock, Hz.
    pub fn rate_hz(&self, kind: SensorKind) -> Option<f64> {
        let k = kind.index();
        let (a, b) = self.span_us[k]?;
        (b > a && self.span_count[k] > 1)
            .then(|| (self.span_count[k] - 1) as f64 / ((b - a) as f64 * 1e-6))
    }

    fn rates_line(&self) -> String {
        let r = |k: SensorKind| {
            self.rate_hz(k)
                .map(|v| format!("{v:.1}"))
                .unwrap_or_else(|| "-".into())
        };
        format!(
            "imu {} Hz (asked {}), baro {} Hz (asked {}), gps {} Hz (asked {}), mag {} Hz",
            r(SensorKind::Imu),
            self.asked_hz[0],
            r(SensorKind::Baro),
            self.asked_hz[1],
            r(SensorKind::Gps),
            self.asked_hz[2],
            r(SensorKind::Mag)
        )
    }
}

impl LiveReport {
    pub fn status_line(&self) -> String {
        let p = |q| {
            self.latency
                .quantile_ms(q)
                .map(|v| format!("{v:.1}"))
                .unwrap_or_else(|| "-".into())
        };
        format!(
            // Most important first: a narrow terminal cuts the end.
            "{:<14} | fusion seen: {:<7} | sent {:>6} | latency p50 {} ms p99 {} ms | imu {:>7} ({:.0} Hz) gps {:>5} | acks {}/{} | resets {} jumps {} | rest {:.1} s",
            self.mode.map(|m| m.name()).unwrap_or("no data"),
            self.fusion.fusion.name(),
            self.sent,
            p(0.5),
            p(0.99),
            self.samples[SensorKind::Imu.index()],
            self.rate_hz(SensorKind::Imu).unwrap_or(0.0),
            self.samples[SensorKind::Gps.index()],
            self.acks_accepted,
            self.stream_requests,
            self.resets,
            self.jumps,
            self.rest_us as f64 * 1e-6
        )
    }
}

impl std::fmt::Display for LiveReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "live run:")?;
        writeln!(
            f,
            "  frames in {}; samples imu {} mag {} baro {} gps {}",
            self.frames_in,
            self.samples[SensorKind::Imu.index()],
            self.samples[SensorKind::Mag.index()],
            self.samples[SensorKind::Baro.index()],
            self.samples[SensorKind::Gps.index()]
        )?;
        writeln!(
            f,
            "  estimates {}; sent {} ({:?} conventions)",
            self.estimates, self.sent, self.autopilot
        )?;
        writeln!(f, "  rates received: {}", self.rates_line())?;
        writeln!(
            f,
            "  latency IMU arrival → estimate sent: p50 {} ms, p99 {} ms",
            self.latency
                .quantile_ms(0.5)
                .map(|v| format!("{v:.1}"))
                .unwrap_or("-".into()),
            self.latency
                .quantile_ms(0.99)
                .map(|v| format!("{v:.1}"))
                .unwrap_or("-".into())
        )?;
        writeln!(
            f,
            "  stream requests {} (accepted {}, refused {}); heartbeats {}; TIMESYNC answers {}",
            self.stream_requests,
            self.acks_accepted,
            self.acks_rejected,
            self.heartbeats_sent,
            self.timesync_answers
        )?;
        writeln!(
            f,
            "  autopilot reboots {}; estimator resets {}; GPS resets {}; baro resets {}; jumps of the estimate (reset_counter steps) {}",
            self.reboots, self.resets, self.gps_resets, self.baro_resets, self.jumps
        )?;
        writeln!(f, "  rest: {}", self.rest)?;
        writeln!(f, "  fusion seen: {}", self.fusion)
    }
}
