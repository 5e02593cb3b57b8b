//! One live run's state and what it does with each event of the loop: the
//! setup ([`Session::open`]), the once-a-second tick, every received frame
//! (the messages the loop answers itself, the stream requests, the pipeline
//! and estimator, the estimate out, a reboot, our STATUSTEXT), and the
//! summary at the end ([`Session::finish`]).

use std::path::Path;
use std::time::{Duration, Instant};

use mavlink::dialects::common::{MavCmd, MavMessage, MavResult, MavSeverity};
use tracing::{info, warn};

use crate::config::Config;
use crate::decode::options::ImuSource;
use crate::estimator::{Estimator, EstimatorCounters, NavMode, ResetReason};
use crate::link::{Link, LinkUrl, Received};
use crate::live::autopilot_fusion::FusionMonitor;
use crate::live::autopilot_params::{AutopilotParams, Family, Learned};
use crate::live::recorder::Recorder;
use crate::live::report::{LiveReport, SentRecord};
use crate::live::sender::{Sender, heartbeat, statustext};
use crate::live::streams::{
    HIGHRES_FALLBACK_AFTER, HIGHRES_IMU_ID, SCALED_IMU_ID, imu_request, request_message,
    set_interval, stream_requests,
};
use crate::live::timesync::{BootClock, answer};
use crate::output::odometry::FramePreset;
use crate::pipeline::{Event, Pipeline};
use crate::sample::SensorKind;
use crate::wire::heartbeat::is_autopilot_heartbeat;

/// HEARTBEAT, GPS_GLOBAL_ORIGIN, SCALED_IMU, COMMAND_ACK, HIGHRES_IMU,
/// TIMESYNC, ESTIMATOR_STATUS, STATUSTEXT, ODOMETRY (the autopilot's: PX4's
/// loopback echo of ours).
const LIVE_MSG_IDS: [u32; 10] = [0, 22, 49, 26, 77, 105, 111, 230, 253, 331];
/// GPS_GLOBAL_ORIGIN is asked for (MAV_CMD_REQUEST_MESSAGE) this often until
/// one comes: the estimator anchors its frame at the autopilot's origin
/// (`filter.follow_autopilot_origin`), which the autopilot announces only
/// when it sets it — a mavnav started later must ask.
const ORIGIN_REQUEST_EVERY: Duration = Duration::from_secs(5);
/// The IMU rate that arrives is checked this long after the streams were asked for.
const IMU_RATE_CHECK_AFTER: Duration = Duration::from_secs(8);
/// An IMU rate above this is not asked for (the filter's per-sample cost).
const MAX_IMU_RATE_HZ: f64 = 1000.0;

/// A live run in progress.
pub(super) struct Session<'a> {
    cfg: &'a Config,
    link: Link,
    pipe: Pipeline,
    est: Estimator,
    sender: Sender,
    fusion: FusionMonitor,
    /// The autopilot's boot clock, from the arrival of its IMU stamps.
    clock: BootClock,
    /// Whether a clock rate unlike ours was said (once per boot).
    clock_rate_said: bool,
    start: Instant,
    autopilot_sysid: Option<u8>,
    /// Streams requested since the autopilot was found (or rebooted).
    requested: bool,
    /// When HIGHRES_IMU was asked for and none has come yet (the fallback
    /// to SCALED_IMU is asked for after `HIGHRES_FALLBACK_AFTER`).
    highres_awaited: Option<Instant>,
    /// The autopilot's GPS_GLOBAL_ORIGIN has come (else it is asked for).
    origin_seen: bool,
    last_origin_request: Option<Instant>,
    last_mode: Option<NavMode>,
    last_statustext: Option<Instant>,
    /// What one frame makes us send, and the records of the estimates in it.
    out: Vec<MavMessage>,
    out_records: Vec<SentRecord>,
    record_sent: bool,
    recorder: Option<Recorder>,
    /// The autopilot's parameters that tell the filter something.
    params: AutopilotParams,
    /// The user's config file sets `gps.delay_ms` (kept over the autopilot's).
    gps_delay_given: bool,
    /// The IMU rate that arrives was compared with the one asked (once per
    /// boot), so long after the streams were asked for.
    imu_rate_checked: bool,
    streams_requested_at: Option<Instant>,
    /// SCALED_IMU was asked for because no HIGHRES_IMU came.
    fell_back_to_scaled: bool,
    pub(super) report: LiveReport,
}

impl<'a> Session<'a> {
    /// Open the link and set everything up; `record_sent`: keep a
    /// [`SentRecord`] of every estimate sent; `record`: write every
    /// received frame to this tlog.
    pub(super) async fn open(
        cfg: &'a Config,
        url: &LinkUrl,
        record_sent: bool,
        record: Option<&Path>,
        gps_delay_given: bool,
    ) -> anyhow::Result<Session<'a>> {
        let o = &cfg.output;
        let recorder = record.map(Recorder::create).transpose()?;
        let link = Link::open(url, o.sysid, o.compid).await?;
        info!(url = %url, "link open");
        let pipe = Pipeline::new(cfg);
        let est = Estimator::new(&cfg.estimator_options());
        let sender = Sender::new(cfg);
        let report = LiveReport {
            asked_hz: [o.imu_rate_hz, o.baro_rate_hz, o.gps_rate_hz],
            ..LiveReport::default()
        };
        Ok(Session {
            cfg,
            link,
            pipe,
            est,
            sender,
            fusion: FusionMonitor::default(),
            clock: BootClock::new(),
            clock_rate_said: false,
            start: Instant::now(),
            autopilot_sysid: None,
            requested: false,
            highres_awaited: None,
            origin_seen: false,
            last_origin_request: None,
            last_mode: None,
            last_statustext: None,
            out: Vec::with_capacity(8),
            out_records: Vec::with_capacity(8),
            record_sent,
            recorder,
            params: AutopilotParams::default(),
            gps_delay_given,
            imu_rate_checked: false,
            streams_requested_at: None,
            fell_back_to_scaled: false,
            report,
        })
    }

    /// When the run started (the loop's deadline counts from it).
    pub(super) fn start(&self) -> Instant {
        self.start
    }

    /// The next received frame; `None` when the link has closed.
    pub(super) async fn recv(&mut self) -> Option<Received> {
        self.link.recv().await
    }

    /// Once a second: our HEARTBEAT, and the autopilot's latest answer on
    /// fusion (logged when it changes).
    pub(super) fn tick(&mut self) {
        if let Some(r) = self.recorder.as_mut() {
            r.flush();
        }
        if self.link.send(&heartbeat()).is_ok() {
            self.report.heartbeats_sent += 1;
        }
        self.poll_ekf_status();
        self.imu_fallback();
        self.request_origin();
        self.request_params();
        self.check_imu_rate();
        let now_seen = self.fusion.seen(self.sender.preset);
        if now_seen.fusion != self.report.fusion.fusion {
            info!(fusion = now_seen.fusion.name(), why = %now_seen.why, "fusion by the autopilot");
        }
        self.report.fusion = now_seen;
        // The status line, drawn right after, shows the ticks up to this one.
        self.report.tick();
    }

    /// No HIGHRES_IMU came after asking for it (an ArduPilot build without
    /// it): ask for SCALED_IMU, once per connection.
    fn imu_fallback(&mut self) {
        if let (Some(asked), Some(target)) = (self.highres_awaited, self.autopilot_sysid)
            && asked.elapsed() >= HIGHRES_FALLBACK_AFTER
        {
            self.highres_awaited = None;
            self.fell_back_to_scaled = true;
            warn!(
                "no HIGHRES_IMU {} s after asking for it: asking for SCALED_IMU instead \
                 (integer mrad/s and mg; set decode.imu_source to choose)",
                HIGHRES_FALLBACK_AFTER.as_secs()
            );
            if self
                .link
                .send(&set_interval(
                    target,
                    SCALED_IMU_ID,
                    self.cfg.output.imu_rate_hz,
                ))
                .is_ok()
            {
                self.report.stream_requests += 1;
            }
        }
    }

    /// Read the autopilot's parameters that tell the filter something
    /// ([`AutopilotParams`]), asking again until answered.
    fn request_params(&mut self) {
        let (Some(target), Some(preset)) = (self.autopilot_sysid, self.sender.preset) else {
            return;
        };
        if !self.params.started() {
            self.params.start(match preset {
                FramePreset::Px4 => Family::Px4,
                FramePreset::ArduPilot => Family::ArduPilot,
            });
        }
        let (requests, given_up) = self.params.due(Instant::now(), target);
        for r in requests {
            let _ = self.link.send(&MavMessage::PARAM_REQUEST_READ(r));
        }
        for name in given_up {
            info!("the autopilot did not answer for parameter {name}: not used");
        }
    }

    /// A parameter value the autopilot answered with: applied or said.
    fn on_param(&mut self, learned: Learned) {
        let Learned { name, value } = learned;
        match name {
            "EKF2_GPS_DELAY" if self.gps_delay_given => info!(
                "the autopilot's EKF2_GPS_DELAY is {value} ms; the config file's gps.delay_ms {} ms is kept",
                self.est.gps_delay_ms()
            ),
            "EKF2_GPS_DELAY" => {
                let before = self.est.gps_delay_ms();
                if self.est.set_gps_delay_ms(value) {
                    self.report.gps_delay_from = Some(name);
                    if (before - value).abs() > 0.5 {
                        info!(
                            "the autopilot's EKF2_GPS_DELAY is {value} ms: GPS fixes are taken as valid that long                              before their stamp (was {before} ms; set gps.delay_ms in a config file to choose)"
                        );
                    }
                } else {
                    warn!(
                        "the autopilot's EKF2_GPS_DELAY {value} ms is out of range (0–1000): not used"
                    );
                }
            }
            "IMU_INTEG_RATE" => self.report.imu_integ_rate_hz = Some(value),
            "EKF2_EV_DELAY" => self.report.ev_delay_ms = Some(value),
            _ => info!(
                "the autopilot's {name} is {value} ms (said only: 0 there means the receiver driver's own lag)"
            ),
        }
    }

    /// Once per boot, when the streams have run [`IMU_RATE_CHECK_AFTER`]:
    /// the IMU rate that arrives (the last 5 s) against the one asked. PX4
    /// sends HIGHRES_IMU at most once per `vehicle_imu` publication
    /// (IMU_INTEG_RATE, Hz) and its stream scheduler sends on its loop's
    /// ticks: asking a rate that is not the publication rate divided by a
    /// whole number gets the next lower one (SITL, loop on the 250 Hz
    /// simulator tick: 200 asked → 125 Hz). So on PX4, asked more than
    /// arrives, HIGHRES_IMU is asked again at IMU_INTEG_RATE itself.
    fn check_imu_rate(&mut self) {
        let (Some(since), Some(target)) = (self.streams_requested_at, self.autopilot_sysid) else {
            return;
        };
        if self.imu_rate_checked || since.elapsed() < IMU_RATE_CHECK_AFTER {
            return;
        }
        self.imu_rate_checked = true;
        let (Some(got), asked) = (
            self.report.recent_imu_rate_hz(),
            self.cfg.output.imu_rate_hz,
        ) else {
            return;
        };
        if got >= 0.9 * asked {
            return;
        }
        let integ = self.report.imu_integ_rate_hz;
        match (self.sender.preset, integ) {
            (Some(FramePreset::Px4), Some(integ))
                if integ > got * 1.1 && integ <= MAX_IMU_RATE_HZ && self.highres_asked() =>
            {
                warn!(
                    "the IMU arrives at {got:.0} Hz, {asked} Hz asked: PX4 sends HIGHRES_IMU on its \
                     IMU_INTEG_RATE ({integ} Hz) divided by a whole number; asking for {integ} Hz"
                );
                if self
                    .link
                    .send(&set_interval(target, HIGHRES_IMU_ID, integ))
                    .is_ok()
                {
                    self.report.stream_requests += 1;
                    self.report.asked_hz[0] = integ;
                }
            }
            _ => warn!(
                "the IMU arrives at {got:.0} Hz, {asked} Hz asked (the autopilot's IMU stream is \
                 slower, or the link is full): the filter integrates at the rate that comes"
            ),
        }
    }

    /// Whether HIGHRES_IMU is the IMU message asked for.
    fn highres_asked(&self) -> bool {
        imu_request(self.cfg) == HIGHRES_IMU_ID && !self.fell_back_to_scaled
    }

    /// Ask for the autopilot's GPS_GLOBAL_ORIGIN until one comes.
    fn request_origin(&mut self) {
        if self.origin_seen || !self.cfg.output.request_streams {
            return;
        }
        let Some(target) = self.autopilot_sysid else {
            return;
        };
        if self
            .last_origin_request
            .is_some_and(|t| t.elapsed() < ORIGIN_REQUEST_EVERY)
        {
            return;
        }
        self.last_origin_request = Some(Instant::now());
        let _ = self.link.send(&request_message(target, 49));
    }

    /// A new EKF_STATUS_REPORT of the autopilot's, picked up by the link.
    fn poll_ekf_status(&mut self) {
        if let (n, Some(seen)) = self.link.ekf_status_report()
            && n > self.report.ekf_status_reports
            && Some(seen.sysid) == self.autopilot_sysid
        {
            self.report.ekf_status_reports = n;
            self.fusion.on_ekf_status_report(seen.report);
        }
    }

    /// One received frame, start to end.
    pub(super) fn on_frame(&mut self, r: Received) {
        self.report.frames_in += 1;
        if let Some(rec) = self.recorder.as_mut() {
            rec.write(&r);
        }
        let arrival = Instant::now();
        let local_us = (arrival - self.start).as_micros() as u64;
        self.on_live_message(&r, local_us);
        self.note_clock_rate();
        self.request_streams();
        let reboot = self.ingest(&r);
        let sent_before = self.report.sent;
        for m in &self.out {
            if self.link.send(m).is_ok() {
                self.report.sent += 1;
            }
        }
        self.report.sent_log.extend_from_slice(&self.out_records);
        // Latency from the IMU sample to the estimate leaving: the
        // boot clock now (least-delay mapping) minus the sample's time,
        // so the reorder wait and the transport are included.
        if self.report.sent > sent_before
            && let (Some(e), Some(now)) = (
                self.report.last_estimate,
                self.clock
                    .boot_now_us(local_us + arrival.elapsed().as_micros() as u64),
            )
        {
            self.report
                .add_latency(Duration::from_micros(now.saturating_sub(e.time_us)));
        }
        if reboot {
            self.fusion.reboot();
            self.report.reboots += 1;
            self.clock.reset();
            self.clock_rate_said = false;
            self.params.reboot();
            self.imu_rate_checked = false;
            self.streams_requested_at = None;
            self.fell_back_to_scaled = false;
            self.sender.reboot();
            self.requested = false; // re-request the streams
            self.origin_seen = false; // and the origin
            warn!("autopilot reboot: estimator reset, streams re-requested");
        }
        let c = &self.est.counters;
        self.report.resets = c.resets;
        self.report.rest_us = c.rest_us;
        self.report.jumps = c.jumps;
        self.announce_mode();
    }

    /// The autopilot clock's fitted rate into the report; said once per
    /// boot when it differs from ours by more than 0.2 % (a simulator, a
    /// loaded machine): ODOMETRY stamps and TIMESYNC answers follow it.
    fn note_clock_rate(&mut self) {
        self.report.clock_rate = self.clock.rate();
        self.report.clock_steps = self.clock.steps;
        if let Some(r) = self.report.clock_rate
            && (r - 1.0).abs() > 0.002
            && !self.clock_rate_said
        {
            self.clock_rate_said = true;
            info!(
                rate = format!("{r:.4}"),
                "the autopilot's clock runs {:.1} % {} than ours: the boot-clock mapping follows its rate",
                (r - 1.0).abs() * 100.0,
                if r < 1.0 { "slower" } else { "faster" }
            );
        }
    }

    /// The messages the live loop itself handles (not samples; the
    /// pipeline decodes those): HEARTBEAT, IMU stamps, TIMESYNC,
    /// COMMAND_ACK, and what tells whether the autopilot fuses us.
    fn on_live_message(&mut self, r: &Received, local_us: u64) {
        let frame = &r.frame;
        // Not ours echoed by a router: the autopilot's own component.
        let from_autopilot =
            Some(frame.sysid) == self.autopilot_sysid && frame.compid != self.cfg.output.compid;
        if !LIVE_MSG_IDS.contains(&frame.msgid) {
            return;
        }
        let Ok(msg) = frame.parse() else { return };
        match &msg {
            MavMessage::HEARTBEAT(h) if is_autopilot_heartbeat(frame) => {
                if self.autopilot_sysid.is_none() {
                    self.autopilot_sysid = Some(frame.sysid);
                    info!(sysid = frame.sysid, autopilot = ?h.autopilot, "autopilot found");
                }
                self.sender.on_autopilot_heartbeat(h.autopilot);
            }
            // The boot clock is observed at *arrival* (before the
            // reorder buffer), from the autopilot's IMU stamps.
            MavMessage::HIGHRES_IMU(m) if Some(frame.sysid) == self.autopilot_sysid => {
                self.highres_awaited = None;
                self.clock.observe(local_us, m.time_usec);
            }
            MavMessage::SCALED_IMU(m) if Some(frame.sysid) == self.autopilot_sysid => {
                self.clock.observe(local_us, m.time_boot_ms as u64 * 1000);
            }
            MavMessage::PARAM_VALUE(p) if from_autopilot => {
                if let Some(l) = self.params.on_value(p) {
                    self.on_param(l);
                }
            }
            MavMessage::GPS_GLOBAL_ORIGIN(_) if from_autopilot => {
                if !self.origin_seen {
                    info!("the autopilot's GPS_GLOBAL_ORIGIN came: the local frame follows it");
                }
                self.origin_seen = true;
            }
            // Answered once the clock's rate is fitted (2 s of IMU): before,
            // a clock running 5 % slow would be mapped tens of ms off, and
            // PX4's filter, slow to forget, would keep part of that error.
            MavMessage::TIMESYNC(t) if self.clock.rate().is_some() => {
                if let Some(now) = self.clock.boot_now_us(local_us)
                    && let Some(a) = answer(t, now)
                    && self.link.send(&MavMessage::TIMESYNC(a)).is_ok()
                {
                    self.report.timesync_answers += 1;
                }
            }
            MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                if a.result == MavResult::MAV_RESULT_ACCEPTED {
                    self.report.acks_accepted += 1;
                } else {
                    self.report.acks_rejected += 1;
                    warn!(result = ?a.result, "the autopilot refused a stream request");
                }
            }
            MavMessage::STATUSTEXT(s) if from_autopilot => {
                self.fusion
                    .on_statustext(s.text.to_str().unwrap_or_default());
            }
            MavMessage::ESTIMATOR_STATUS(s) if from_autopilot => self.fusion.on_estimator_status(s),
            MavMessage::ODOMETRY(od) if from_autopilot => self.fusion.on_autopilot_odometry(od),
            _ => {}
        }
    }

    /// Once the autopilot and its kind are known (again after a reboot).
    fn request_streams(&mut self) {
        if !self.requested
            && self.cfg.output.request_streams
            && let (Some(target), Some(preset)) = (self.autopilot_sysid, self.sender.preset)
        {
            for (id, rate) in stream_requests(self.cfg, preset) {
                if self.link.send(&set_interval(target, id, rate)).is_ok() {
                    self.report.stream_requests += 1;
                }
                if id == HIGHRES_IMU_ID && self.cfg.decode.imu_source == ImuSource::Auto {
                    self.highres_awaited = Some(Instant::now());
                }
            }
            self.requested = true;
            self.streams_requested_at = Some(Instant::now());
        }
    }

    /// The frame through the pipeline and estimator; the estimates due go
    /// to `out`. True when the autopilot rebooted.
    fn ingest(&mut self, r: &Received) -> bool {
        let Session {
            pipe,
            est,
            sender,
            fusion,
            out,
            out_records,
            record_sent,
            report,
            ..
        } = self;
        out.clear();
        out_records.clear();
        let mut reboot = false;
        pipe.push_frame(
            Some(r.arrival_unix_us),
            &r.frame,
            &mut |ev: &Event| match ev {
                Event::Sample(s) => {
                    report.count_sample(s.kind(), s.time_us());
                    if let Some(e) = est.process(s) {
                        report.estimates += 1;
                        report.mode = Some(e.mode);
                        if sender.send(&e, fusion, out) && *record_sent {
                            out_records.push(SentRecord::of(&e));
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
            },
        );
        reboot
    }

    /// A STATUSTEXT of ours when the mode changes (at most one per 2 s).
    fn announce_mode(&mut self) {
        let mode = self.est.mode();
        if self.cfg.output.statustext && self.last_mode != Some(mode) {
            let quiet = self
                .last_statustext
                .is_some_and(|t| t.elapsed() < Duration::from_secs(2));
            if !quiet && mode != NavMode::Waiting {
                let sev = if mode == NavMode::DeadReckoning {
                    MavSeverity::MAV_SEVERITY_WARNING
                } else {
                    MavSeverity::MAV_SEVERITY_INFO
                };
                let _ = self
                    .link
                    .send(&statustext(sev, &format!("mavnav: {}", mode.name())));
                self.last_statustext = Some(Instant::now());
            }
            self.last_mode = Some(mode);
            self.report.modes_seen[mode as usize] = true;
        }
    }

    /// The summary at the end: the last word on fusion, the aiding
    /// sources, resets and rest.
    /// The end of the run: the report, and the estimator's counters (for
    /// the JSON summary).
    pub(super) fn finish(mut self) -> (LiveReport, EstimatorCounters) {
        self.report.autopilot = self.sender.preset;
        self.poll_ekf_status();
        let Session {
            est,
            sender,
            fusion,
            recorder,
            mut report,
            ..
        } = self;
        if let Some(r) = recorder {
            r.finish();
        }
        report.fusion = fusion.seen(sender.preset);
        report.odometry_echoes = fusion.echoes();
        report.aid = est.aid_status();
        report.gps_resets = est.gps_resets();
        report.baro_resets = est.baro_resets();
        report.rest = crate::replay::rest_line(&est.counters);
        report.gps_delay_ms = est.gps_delay_ms();
        (report, est.counters)
    }
}
