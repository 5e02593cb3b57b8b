//! What a live run did: the counters the loop keeps, the once-a-second
//! status line, and the summary printed at the end.
//!
//! The status line says what is happening now: its IMU rate and latency
//! are over the last [`RECENT_S`] ticks (a flood or a stall shows while it
//! lasts, and is gone from the line [`RECENT_S`] s later); the summary keeps
//! the whole-run figures.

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
        self.bins[i] = self.bins[i].saturating_add(1);
        self.n += 1;
    }

    /// Quantile `q` (0..1), ms.
    pub fn quantile_ms(&self, q: f64) -> Option<f64> {
        Latency::quantile_of(std::slice::from_ref(self), q)
    }

    /// Quantile `q` (0..1) of several histograms together, ms.
    fn quantile_of(parts: &[Latency], q: f64) -> Option<f64> {
        let n: u64 = parts.iter().map(|p| p.n).sum();
        if n == 0 {
            return None;
        }
        let target = (q * n as f64).ceil().max(1.0) as u64;
        let mut acc = 0u64;
        for i in 0..parts[0].bins.len() {
            acc += parts.iter().map(|p| p.bins[i] as u64).sum::<u64>();
            if acc >= target {
                return Some(i as f64 * 0.1);
            }
        }
        None
    }

    fn clear(&mut self) {
        self.bins.fill(0);
        self.n = 0;
    }
}

/// Ticks (≈ 1 s each) the status line's figures span.
pub const RECENT_S: usize = 5;
/// Tick periods kept: the one being filled and the [`RECENT_S`] before it.
const RECENT_SLOTS: usize = RECENT_S + 1;

/// The last few ticks, for the status line: a ring of tick periods, each
/// with its latency histogram and where the IMU stood as it began.
#[derive(Clone, Default)]
pub(super) struct Recent {
    latency: [Latency; RECENT_SLOTS],
    /// (IMU samples so far, latest IMU boot time) as each period began;
    /// `None` for a period not yet begun.
    imu_marks: [Option<(u64, Option<u64>)>; RECENT_SLOTS],
    /// The slot being filled.
    current: usize,
}

impl Recent {
    /// A tick: the current period ends and a new one begins at `imu_mark`.
    fn tick(&mut self, imu_mark: (u64, Option<u64>)) {
        self.current = (self.current + 1) % RECENT_SLOTS;
        self.latency[self.current].clear();
        self.imu_marks[self.current] = Some(imu_mark);
    }

    /// The mark of the oldest period kept.
    fn oldest_mark(&self) -> Option<(u64, Option<u64>)> {
        (1..=RECENT_SLOTS)
            .map(|k| (self.current + k) % RECENT_SLOTS)
            .find_map(|i| self.imu_marks[i])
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
    /// IMU arrival → estimate sent, the whole run (the summary's), on the
    /// autopilot's clock as [`super::timesync::BootClock`] maps it.
    pub latency: Latency,
    /// The autopilot's clock rate against ours (boot s per local s), once
    /// fitted, and how often its clock stepped.
    pub clock_rate: Option<f64>,
    pub clock_steps: u64,
    /// The GPS latency in use at the end, ms, and the autopilot parameter
    /// it came from (`None`: the config's).
    pub gps_delay_ms: f64,
    pub gps_delay_from: Option<&'static str>,
    /// PX4's IMU_INTEG_RATE (Hz) and EKF2_EV_DELAY (ms), when read.
    pub imu_integ_rate_hz: Option<f64>,
    pub ev_delay_ms: Option<f64>,
    /// The last [`RECENT_S`] ticks (the status line's).
    pub(super) recent: Recent,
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
    /// A released sample of `kind` stamped `time_us` (boot clock).
    pub(super) fn count_sample(&mut self, kind: SensorKind, time_us: u64) {
        let k = kind.index();
        self.samples[k] += 1;
        self.span_count[k] += 1;
        self.span_us[k] = Some(match self.span_us[k] {
            Some((a, b)) if time_us >= a => (a, b.max(time_us)),
            _ => (time_us, time_us),
        });
    }

    /// The latency of one estimate sent.
    pub(super) fn add_latency(&mut self, d: Duration) {
        self.latency.add(d);
        self.recent.latency[self.recent.current].add(d);
    }

    /// Once per status line (≈ 1 s): a new recent period begins.
    pub(super) fn tick(&mut self) {
        let imu = SensorKind::Imu.index();
        let mark = (self.samples[imu], self.span_us[imu].map(|s| s.1));
        self.recent.tick(mark);
    }

    /// IMU rate over the last [`RECENT_S`] ticks on the autopilot's clock,
    /// Hz: samples since the oldest tick kept over the boot time they
    /// advanced; 0 when none came. Before the first tick, or when the boot
    /// clock went back in the window (a reboot), the rate since the start
    /// (or the reboot) instead.
    pub fn recent_imu_rate_hz(&self) -> Option<f64> {
        let imu = SensorKind::Imu.index();
        let Some((n0, b0)) = self.recent.oldest_mark() else {
            return self.rate_hz(SensorKind::Imu);
        };
        let n = self.samples[imu].saturating_sub(n0);
        if n == 0 {
            return Some(0.0);
        }
        match (b0, self.span_us[imu].map(|s| s.1)) {
            (Some(b0), Some(b1)) if b1 > b0 => Some(n as f64 / ((b1 - b0) as f64 * 1e-6)),
            _ => self.rate_hz(SensorKind::Imu),
        }
    }

    /// Latency quantile `q` (0..1) over the last [`RECENT_S`] ticks, ms.
    pub fn recent_latency_ms(&self, q: f64) -> Option<f64> {
        Latency::quantile_of(&self.recent.latency, q)
    }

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
    /// The status line: counts so far, rate and latency of the last
    /// [`RECENT_S`] ticks.
    pub fn status_line(&self) -> String {
        let p = |q| {
            self.recent_latency_ms(q)
                .map(|v| format!("{v:.1}"))
                .unwrap_or_else(|| "-".into())
        };
        format!(
            // Most important first: a narrow terminal cuts the end.
            "{:<14} | fusion seen: {:<7} | sent {:>6} | latency ({RECENT_S} s) p50 {} ms p99 {} ms | imu {:>7} ({:.0} Hz) gps {:>5} | acks {}/{} | resets {} jumps {} | rest {:.1} s",
            self.mode.map(|m| m.name()).unwrap_or("no data"),
            self.fusion.fusion.name(),
            self.sent,
            p(0.5),
            p(0.99),
            self.samples[SensorKind::Imu.index()],
            self.recent_imu_rate_hz().unwrap_or(0.0),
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
            "  GPS latency {} ms ({})",
            self.gps_delay_ms,
            self.gps_delay_from
                .map(|p| format!("the autopilot's {p}"))
                .unwrap_or("the config's gps.delay_ms".into())
        )?;
        if let (Some(ev), Some(p50)) = (self.ev_delay_ms, self.latency.quantile_ms(0.5)) {
            writeln!(
                f,
                "  EKF2_EV_DELAY {ev} ms; estimates reach the autopilot p50 {p50:.1} ms after their sample{}",
                if (ev - p50).abs() > 10.0 {
                    format!(": set EKF2_EV_DELAY ≈ {p50:.0}")
                } else {
                    String::new()
                }
            )?;
        }
        writeln!(
            f,
            "  autopilot clock: {}; steps {}",
            self.clock_rate
                .map(|r| format!("{r:.5} × ours ({:+.2} %)", (r - 1.0) * 100.0))
                .unwrap_or("rate not fitted".into()),
            self.clock_steps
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

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` IMU samples `dt_us` apart from `from_us`, each sent after `latency`.
    fn imu(r: &mut LiveReport, from_us: u64, n: u64, dt_us: u64, latency_ms: u64) -> u64 {
        for i in 0..n {
            r.count_sample(SensorKind::Imu, from_us + i * dt_us);
            r.add_latency(Duration::from_millis(latency_ms));
        }
        from_us + n * dt_us
    }

    fn rate_in_line(line: &str) -> f64 {
        let after = line.split("imu").nth(1).unwrap();
        let inside = after.split('(').nth(1).unwrap();
        inside.split(" Hz").next().unwrap().trim().parse().unwrap()
    }

    #[test]
    fn the_status_line_shows_the_last_seconds_and_the_summary_the_run() {
        let mut r = LiveReport::default();
        // 10 s at 400 Hz, 5 ms each; one second's tick after each.
        let mut t = 1_000_000;
        for _ in 0..10 {
            t = imu(&mut r, t, 400, 2500, 5);
            r.tick();
        }
        assert!((r.recent_imu_rate_hz().unwrap() - 400.0).abs() < 1.0);
        // A flood: 1 s of boot time at 9 kHz, sent 127 ms late.
        t = imu(&mut r, t, 9000, 111, 127);
        r.tick();
        assert!(r.recent_imu_rate_hz().unwrap() > 1500.0);
        assert_eq!(r.recent_latency_ms(0.99), Some(127.0));
        // Quiet: nothing comes for a few ticks; the line says so at once…
        for _ in 0..2 {
            r.tick();
        }
        assert!(
            rate_in_line(&r.status_line()) > 1000.0,
            "flood still in the window"
        );
        for _ in 0..RECENT_S {
            r.tick();
        }
        let line = r.status_line();
        assert_eq!(rate_in_line(&line), 0.0, "{line}");
        assert!(line.contains("p50 - ms p99 - ms"), "{line}");
        // …then the stream is back at 400 Hz, 5 ms.
        for _ in 0..RECENT_S + 1 {
            t = imu(&mut r, t, 400, 2500, 5);
            r.tick();
        }
        let line = r.status_line();
        assert!((rate_in_line(&line) - 400.0).abs() < 1.0, "{line}");
        assert!(line.contains("p50 5.0 ms p99 5.0 ms"), "{line}");
        // The whole run stays in the summary: the flood's latency is in its
        // p99 and its samples in the mean rate.
        assert_eq!(r.latency.quantile_ms(0.99), Some(127.0));
        assert!(r.rate_hz(SensorKind::Imu).unwrap() > 600.0);
        assert!(r.to_string().contains("p99 127.0 ms"));
    }

    #[test]
    fn before_the_first_tick_and_after_a_reboot_the_rate_is_since_the_start() {
        let mut r = LiveReport::default();
        imu(&mut r, 1_000_000, 401, 2500, 5);
        assert!((r.recent_imu_rate_hz().unwrap() - 400.0).abs() < 1e-6);
        r.tick();
        // A reboot: the boot clock starts again near 0 (the session resets the span).
        r.span_us = [None; SensorKind::COUNT];
        r.span_count = [0; SensorKind::COUNT];
        imu(&mut r, 100_000, 201, 5000, 5);
        assert!((r.recent_imu_rate_hz().unwrap() - 200.0).abs() < 1e-6);
    }
}
