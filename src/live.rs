//! `mavnav run`: the live loop. Frames from the link go through the same
//! pipeline and estimator as replay; the estimate goes back to the autopilot
//! as ODOMETRY (or VISION_*), at `output.rate_hz` of autopilot time, right
//! after the IMU sample that produced it (lowest latency, and independent of
//! how fast the autopilot's clock runs — a simulator may run faster).
//!
//! Also: HEARTBEAT at 1 Hz (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID),
//! TIMESYNC answers on the autopilot's boot clock (`crate::timesync`),
//! MAV_CMD_SET_MESSAGE_INTERVAL stream requests on connect and after a
//! reboot with their COMMAND_ACKs counted, rate-limited STATUSTEXT on state
//! changes, the latency from an IMU sample's arrival to the estimate leaving
//! (p50/p99), whether the autopilot fuses the estimate (`crate::fusion`:
//! STATUSTEXT, EKF_STATUS_REPORT, ESTIMATOR_STATUS, the ODOMETRY echo), and
//! a one-line status once per second.

use std::time::{Duration, Instant};

use mavlink::dialects::common::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult,
    MavSeverity, MavState, MavType, STATUSTEXT_DATA,
};
use tracing::{info, warn};

use crate::config::Config;
use crate::decode::options::ImuSource;
use crate::estimator::{Estimate, Estimator, NavMode, ResetReason};
use crate::fusion::{FusionMonitor, FusionSeen};
use crate::link::{Link, LinkUrl};
use crate::output::odometry::{FramePreset, OutputMode, odometry, vision_position, vision_speed};
use crate::output::options::{Autopilot, OutputMessage};
use crate::pipeline::{Event, Pipeline};
use crate::sample::SensorKind;
use crate::status_line::StatusLine;
use crate::timeline::PerKind;
use crate::timesync::{BootClock, answer};

/// HEARTBEAT, SCALED_IMU, COMMAND_ACK, HIGHRES_IMU, TIMESYNC, ESTIMATOR_STATUS,
/// STATUSTEXT, ODOMETRY (the autopilot's: PX4's loopback echo of ours).
const LIVE_MSG_IDS: [u32; 8] = [0, 26, 77, 105, 111, 230, 253, 331];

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
    /// Whether the autopilot fuses our estimate, and on what evidence (`crate::fusion`).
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
    pub aid: [crate::estimator::update::AidStatus; 8],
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
    fn of(e: &Estimate) -> SentRecord {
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
    pub fn rate_hz(&self, k: usize) -> Option<f64> {
        let (a, b) = self.span_us[k]?;
        (b > a && self.span_count[k] > 1)
            .then(|| (self.span_count[k] - 1) as f64 / ((b - a) as f64 * 1e-6))
    }

    fn rates_line(&self) -> String {
        let r = |k: usize| {
            self.rate_hz(k)
                .map(|v| format!("{v:.1}"))
                .unwrap_or_else(|| "-".into())
        };
        format!(
            "imu {} Hz (asked {}), baro {} Hz (asked {}), gps {} Hz (asked {}), mag {} Hz",
            r(0),
            self.asked_hz[0],
            r(2),
            self.asked_hz[1],
            r(3),
            self.asked_hz[2],
            r(1)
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
            self.samples[0],
            self.rate_hz(0).unwrap_or(0.0),
            self.samples[3],
            self.acks_accepted,
            self.stream_requests,
            self.resets,
            self.jumps,
            self.rest_us as f64 * 1e-6
        )
    }
}

/// Options of one live run beyond the config.
#[derive(Default)]
pub struct RunLimits {
    /// Stop after this long (wall clock).
    pub duration: Option<Duration>,
    /// The status line on stderr once per second (redrawn in place on a
    /// terminal, a line per second otherwise: `crate::status_line`).
    pub status_to_stderr: bool,
    /// Stop when this becomes `true` (the demo stops with the mock autopilot).
    pub stop: Option<tokio::sync::watch::Receiver<bool>>,
    /// Publish the report here once per second (for a combined status line).
    pub status: Option<tokio::sync::watch::Sender<LiveReport>>,
    /// Keep a [`SentRecord`] of every estimate sent in `LiveReport::sent_log` (tests).
    pub record_sent: bool,
}

struct Sender {
    preset_cfg: Autopilot,
    preset: Option<FramePreset>,
    mode: OutputMode,
    est_type: mavlink::dialects::common::MavEstimatorType,
    vision: bool,
    period_us: u64,
    last_sent_us: Option<u64>,
}

fn stream_requests(cfg: &Config, preset: FramePreset) -> Vec<(u32, f64)> {
    let o = &cfg.output;
    let mut v = Vec::new();
    let imu_id = match (cfg.decode.imu_source, preset) {
        (ImuSource::HighresImu, _) | (ImuSource::Auto, FramePreset::Px4) => 105,
        (ImuSource::RawImu, _) => 27,
        _ => 26,
    };
    v.push((imu_id, o.imu_rate_hz));
    v.push((29, o.baro_rate_hz)); // SCALED_PRESSURE
    v.push((24, o.gps_rate_hz)); // GPS_RAW_INT
    v.push((2, 1.0)); // SYSTEM_TIME
    // The land detector: no rest while it says the vehicle flies
    // (`estimator::airborne`); ArduCopter streams it only when asked.
    v.push((245, 1.0)); // EXTENDED_SYS_STATE
    // What tells whether our estimate is fused (`crate::fusion`); ArduPilot
    // streams EKF_STATUS_REPORT in SRn_EXTRA3, off by default on many ports.
    v.push(match preset {
        FramePreset::Px4 => (230, 1.0),       // ESTIMATOR_STATUS
        FramePreset::ArduPilot => (193, 1.0), // EKF_STATUS_REPORT
    });
    if o.timesync_rate_hz > 0.0 {
        v.push((111, o.timesync_rate_hz)); // TIMESYNC (faster convergence where supported)
    }
    v
}

fn set_interval(target: u8, msg_id: u32, rate_hz: f64) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: msg_id as f32,
        param2: (1e6 / rate_hz) as f32,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        target_system: target,
        target_component: 1,
        confirmation: 0,
    })
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn statustext(severity: MavSeverity, text: &str) -> MavMessage {
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: text.into(),
        id: 0,
        chunk_seq: 0,
    })
}

/// Run until the link closes or `limits.duration` passes.
pub async fn run_live(
    cfg: &Config,
    url: &LinkUrl,
    limits: RunLimits,
) -> anyhow::Result<LiveReport> {
    let o = &cfg.output;
    let mut link = Link::open(url, o.sysid, o.compid).await?;
    info!(url = %url, "link open");
    let mut pipe = Pipeline::new(cfg);
    let mut est = Estimator::new(&cfg.estimator_options());
    let mut sender = Sender {
        preset_cfg: o.autopilot,
        preset: o.autopilot.preset(),
        mode: o.mode,
        est_type: o.estimator_type.mav(),
        vision: o.message == OutputMessage::Vision,
        period_us: (1e6 / o.rate_hz) as u64,
        last_sent_us: None,
    };
    if sender.vision && sender.preset == Some(FramePreset::Px4) {
        warn!(
            "PX4 has no VISION_SPEED_ESTIMATE handler: use output.message = \"odometry\" for velocity"
        );
    }
    let mut report = LiveReport {
        asked_hz: [o.imu_rate_hz, o.baro_rate_hz, o.gps_rate_hz],
        ..LiveReport::default()
    };
    let start = Instant::now();
    let mut clock = BootClock::new(5_000_000);
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    let mut autopilot_sysid: Option<u8> = None;
    let mut requested = false;
    let mut last_mode: Option<NavMode> = None;
    let mut last_statustext: Option<Instant> = None;
    let deadline = limits.duration.map(|d| start + d);
    let mut out: Vec<MavMessage> = Vec::with_capacity(8);
    let mut out_records: Vec<SentRecord> = Vec::with_capacity(8);
    let mut stop = limits.stop.clone();
    let mut fusion = FusionMonitor::default();
    let mut status_line = limits.status_to_stderr.then(StatusLine::stderr);

    loop {
        let sleep_until = deadline.unwrap_or(start + Duration::from_secs(u32::MAX as u64));
        tokio::select! {
            _ = tokio::time::sleep_until(sleep_until.into()), if deadline.is_some() => break,
            r = async { stop.as_mut().expect("guarded").changed().await }, if stop.is_some() => {
                if r.is_err() || *stop.as_ref().expect("guarded").borrow() {
                    break;
                }
            }
            _ = tick.tick() => {
                if link.send(&heartbeat()).is_ok() {
                    report.heartbeats_sent += 1;
                }
                if let (n, Some(seen)) = link.ekf_status_report()
                    && n > report.ekf_status_reports
                    && Some(seen.sysid) == autopilot_sysid
                {
                    report.ekf_status_reports = n;
                    fusion.on_ekf_status_report(seen.report);
                }
                let now_seen = fusion.seen(sender.preset);
                if now_seen.fusion != report.fusion.fusion {
                    info!(fusion = now_seen.fusion.name(), why = %now_seen.why, "fusion by the autopilot");
                }
                report.fusion = now_seen;
                if let Some(sl) = status_line.as_mut() {
                    sl.show(&report.status_line());
                }
                if let Some(tx) = &limits.status {
                    // The log stays out of the once-a-second copy.
                    let log = std::mem::take(&mut report.sent_log);
                    let _ = tx.send(report.clone());
                    report.sent_log = log;
                }
            }
            r = link.recv() => {
                let Some(r) = r else { break };
                report.frames_in += 1;
                let arrival = Instant::now();
                let local_us = (arrival - start).as_micros() as u64;
                let frame = r.frame;
                // Messages the live loop itself handles (not samples).
                // Only the few messages this loop handles are parsed here (the
                // pipeline decodes the sensor ones itself): HEARTBEAT, IMU stamps,
                // TIMESYNC, COMMAND_ACK, STATUSTEXT.
                // Not ours echoed by a router: the autopilot's own component.
                let from_autopilot = Some(frame.sysid) == autopilot_sysid && frame.compid != o.compid;
                if LIVE_MSG_IDS.contains(&frame.msgid)
                    && let Ok(msg) = frame.parse()
                {
                    match &msg {
                        MavMessage::HEARTBEAT(h)
                            if h.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                                && h.mavtype != MavType::MAV_TYPE_GCS =>
                        {
                            if autopilot_sysid.is_none() {
                                autopilot_sysid = Some(frame.sysid);
                                info!(sysid = frame.sysid, autopilot = ?h.autopilot, "autopilot found");
                            }
                            if sender.preset_cfg == Autopilot::Auto && sender.preset.is_none() {
                                sender.preset = Some(if h.autopilot == MavAutopilot::MAV_AUTOPILOT_PX4 {
                                    FramePreset::Px4
                                } else {
                                    FramePreset::ArduPilot
                                });
                            }
                        }
                        // The boot clock is observed at *arrival* (before the
                        // reorder buffer), from the autopilot's IMU stamps.
                        MavMessage::HIGHRES_IMU(m) if Some(frame.sysid) == autopilot_sysid => {
                            clock.observe(local_us, m.time_usec);
                        }
                        MavMessage::SCALED_IMU(m) if Some(frame.sysid) == autopilot_sysid => {
                            clock.observe(local_us, m.time_boot_ms as u64 * 1000);
                        }
                        MavMessage::TIMESYNC(t) => {
                            if let Some(now) = clock.boot_now_us(local_us)
                                && let Some(a) = answer(t, now)
                                && link.send(&MavMessage::TIMESYNC(a)).is_ok()
                            {
                                report.timesync_answers += 1;
                            }
                        }
                        MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                            if a.result == MavResult::MAV_RESULT_ACCEPTED {
                                report.acks_accepted += 1;
                            } else {
                                report.acks_rejected += 1;
                                warn!(result = ?a.result, "the autopilot refused a stream request");
                            }
                        }
                        MavMessage::STATUSTEXT(s) if from_autopilot => {
                            fusion.on_statustext(s.text.to_str().unwrap_or_default());
                        }
                        MavMessage::ESTIMATOR_STATUS(s) if from_autopilot => fusion.on_estimator_status(s),
                        MavMessage::ODOMETRY(od) if from_autopilot => fusion.on_autopilot_odometry(od),
                        _ => {}
                    }
                }
                if !requested
                    && o.request_streams
                    && let (Some(target), Some(preset)) = (autopilot_sysid, sender.preset)
                {
                    for (id, rate) in stream_requests(cfg, preset) {
                        if link.send(&set_interval(target, id, rate)).is_ok() {
                            report.stream_requests += 1;
                        }
                    }
                    requested = true;
                }
                out.clear();
                out_records.clear();
                let mut reboot = false;
                pipe.push_frame(Some(r.arrival_unix_us), &frame, &mut |ev: &Event| match ev {
                    Event::Sample(s) => {
                        let k = s.kind().index();
                        report.samples[k] += 1;
                        report.span_count[k] += 1;
                        let t = s.time_us();
                        report.span_us[k] = Some(match report.span_us[k] {
                            Some((a, b)) if t >= a => (a, b.max(t)),
                            _ => (t, t),
                        });
                        if let Some(e) = est.process(s) {
                            report.estimates += 1;
                            report.mode = Some(e.mode);
                            let due = sender
                                .last_sent_us
                                .is_none_or(|t| e.time_us.saturating_sub(t) + 500 >= sender.period_us || e.time_us < t);
                            if due && let Some(preset) = sender.preset {
                                if sender.vision {
                                    out.push(MavMessage::VISION_POSITION_ESTIMATE(vision_position(&e)));
                                    out.push(MavMessage::VISION_SPEED_ESTIMATE(vision_speed(&e)));
                                } else {
                                    let od = odometry(&e, preset, sender.mode, sender.est_type);
                                    fusion.on_sent(&od, od.quality >= 0);
                                    out.push(MavMessage::ODOMETRY(od));
                                }
                                if limits.record_sent {
                                    out_records.push(SentRecord::of(&e));
                                }
                                sender.last_sent_us = Some(e.time_us);
                            }
                            report.last_estimate = Some(e);
                        }
                    }
                    Event::Reboot { .. } => {
                        // Estimates from the samples flushed just before the
                        // reboot carry the old boot clock: sending one would make
                        // the rebooted autopilot reject every newer-but-smaller stamp.
                        out.clear();
                        out_records.clear();
                        reboot = true;
                        report.span_us = [None; SensorKind::COUNT];
                        report.span_count = [0; SensorKind::COUNT];
                        est.reset(ResetReason::AutopilotReboot);
                    }
                    Event::Autopilot(_) => {}
                });
                let sent_before = report.sent;
                for m in &out {
                    if link.send(m).is_ok() {
                        report.sent += 1;
                    }
                }
                report.sent_log.extend_from_slice(&out_records);
                // Latency from the IMU sample to the estimate leaving: the
                // boot clock now (least-delay mapping) minus the sample's time,
                // so the reorder wait and the transport are included.
                if report.sent > sent_before
                    && let (Some(e), Some(now)) = (report.last_estimate, clock.boot_now_us(local_us + arrival.elapsed().as_micros() as u64))
                {
                    report.latency.add(Duration::from_micros(now.saturating_sub(e.time_us)));
                }
                if reboot {
                    fusion.reboot();
                    report.reboots += 1;
                    clock.reset();
                    sender.last_sent_us = None;
                    requested = false; // re-request the streams
                    warn!("autopilot reboot: estimator reset, streams re-requested");
                }
                report.resets = est.counters.resets;
                report.rest_us = est.counters.rest_us;
                report.jumps = est.counters.jumps;
                let mode = est.mode();
                if o.statustext && last_mode != Some(mode) {
                    let quiet = last_statustext.is_some_and(|t| t.elapsed() < Duration::from_secs(2));
                    if !quiet && mode != NavMode::Waiting {
                        let sev = if mode == NavMode::DeadReckoning { MavSeverity::MAV_SEVERITY_WARNING } else { MavSeverity::MAV_SEVERITY_INFO };
                        let _ = link.send(&statustext(sev, &format!("mavnav: {}", mode.name())));
                        last_statustext = Some(Instant::now());
                    }
                    last_mode = Some(mode);
                    report.modes_seen[mode as usize] = true;
                }
            }
        }
    }
    if let Some(sl) = status_line.as_mut() {
        sl.show(&report.status_line());
        sl.finish();
    }
    report.autopilot = sender.preset;
    if let (n, Some(seen)) = link.ekf_status_report()
        && n > report.ekf_status_reports
        && Some(seen.sysid) == autopilot_sysid
    {
        report.ekf_status_reports = n;
        fusion.on_ekf_status_report(seen.report);
    }
    report.fusion = fusion.seen(sender.preset);
    report.odometry_echoes = fusion.echoes();
    report.aid = est.aid_status();
    report.gps_resets = est.gps_resets();
    report.baro_resets = est.baro_resets();
    report.rest = crate::replay::rest_line(&est.counters);
    Ok(report)
}

impl std::fmt::Display for LiveReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "live run:")?;
        writeln!(
            f,
            "  frames in {}; samples imu {} mag {} baro {} gps {}",
            self.frames_in, self.samples[0], self.samples[1], self.samples[2], self.samples[3]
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
