//! The one ingest path shared by live runs and replay: frame → [`Decoder`] →
//! [`Timeline`] → ordered [`Event`]s for the consumer (the estimator, a CSV
//! writer). `replay` is exactly this path fed from a file as fast as it
//! goes; `run` feeds it from a link. At the end, a [`Summary`] says what came
//! in and what was rejected, per message, sensor and reason.

use std::fmt;
use std::io::IsTerminal;
use std::path::Path;

use crate::config::Config;
use crate::decode::{DecodeStats, Decoded, Decoder, FrameOrigin};
use crate::sample::{AutopilotEstimate, PerKind, Sample, SensorKind};
use crate::timeline::{Timeline, TimelineEvent, TimelineStats};
use crate::wire::frame::{Frame, FrameStats, Record, message_name};
use crate::wire::tlog::{FileFormat, ReadError, TlogReader};

/// What the consumer receives, in boot-time order for samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    Sample(Sample),
    /// The autopilot rebooted (boot time jumped back from `last_us` to
    /// `new_us`): reset the estimator and say so.
    Reboot {
        last_us: u64,
        new_us: u64,
    },
    /// The autopilot's own estimate (passed through in arrival order, not
    /// via the reorder buffer), for comparison only.
    Autopilot(AutopilotEstimate),
}

const GAPS_KEPT: usize = 3;

/// Released samples of one sensor: count, span, largest gaps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SensorSpan {
    pub count: u64,
    pub first_us: Option<u64>,
    pub last_us: Option<u64>,
    /// Largest gaps, `(gap_us, starting at boot µs)`, largest first.
    pub gaps: [(u64, u64); GAPS_KEPT],
}

impl SensorSpan {
    fn add(&mut self, t: u64) {
        if let Some(last) = self.last_us {
            let gap = (t.saturating_sub(last), last);
            if gap.0 > self.gaps[GAPS_KEPT - 1].0 {
                self.gaps[GAPS_KEPT - 1] = gap;
                self.gaps.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
            }
        } else {
            self.first_us = Some(t);
        }
        self.last_us = Some(t);
        self.count += 1;
    }

    /// Mean rate, Hz: (N − 1) / (last − first).
    pub fn rate_hz(&self) -> Option<f64> {
        let (f, l) = (self.first_us?, self.last_us?);
        (l > f && self.count > 1).then(|| (self.count - 1) as f64 / ((l - f) as f64 * 1e-6))
    }
}

/// Ingest: push frames in, get ordered events out.
pub struct Pipeline {
    decoder: Decoder,
    timeline: Timeline,
    spans: PerKind<SensorSpan>,
    autopilot_estimates: u64,
}

impl Pipeline {
    pub fn new(cfg: &Config) -> Pipeline {
        let d = &cfg.decode;
        Pipeline {
            decoder: Decoder::new(d),
            timeline: Timeline::with_lateness(
                d.reorder_window_ms,
                d.reboot_jump_ms,
                d.gps_late_ms,
                d.baro_late_ms,
            ),
            spans: [SensorSpan::default(); SensorKind::COUNT],
            autopilot_estimates: 0,
        }
    }

    /// One frame that arrived at `arrival_unix_us` (wall clock for links,
    /// record time for tlogs, `None` for raw streams).
    pub fn push_frame(
        &mut self,
        arrival_unix_us: Option<u64>,
        frame: &Frame,
        on_event: &mut impl FnMut(&Event),
    ) {
        self.push(
            frame,
            FrameOrigin {
                arrival_unix_us,
                offset: None,
            },
            on_event,
        );
    }

    /// One record of a file (its timestamp is the arrival time; its offset
    /// goes into log lines).
    pub fn push_record(&mut self, rec: &Record, on_event: &mut impl FnMut(&Event)) {
        self.push(
            &rec.frame,
            FrameOrigin {
                arrival_unix_us: rec.timestamp_us,
                offset: Some(rec.offset),
            },
            on_event,
        );
    }

    fn push(&mut self, frame: &Frame, origin: FrameOrigin, on_event: &mut impl FnMut(&Event)) {
        let Pipeline {
            decoder,
            timeline,
            spans,
            autopilot_estimates,
        } = self;
        let mut rebooted = false;
        decoder.decode(frame, origin, &mut |d| match d {
            Decoded::Sample(s) => {
                timeline.push(s, &mut |te| forward(te, spans, &mut rebooted, on_event))
            }
            Decoded::Autopilot(e) => {
                *autopilot_estimates += 1;
                on_event(&Event::Autopilot(e));
            }
        });
        if rebooted {
            decoder.reboot();
        }
        decoder.suspect_reboot(timeline.reboot_suspected());
    }

    /// End of input: release what the reorder buffer still holds.
    pub fn finish(&mut self, on_event: &mut impl FnMut(&Event)) {
        let Pipeline {
            timeline, spans, ..
        } = self;
        let mut rebooted = false;
        timeline.finish(&mut |te| forward(te, spans, &mut rebooted, on_event));
    }

    pub fn decode_stats(&self) -> &DecodeStats {
        self.decoder.stats()
    }

    pub fn timeline_stats(&self) -> &TimelineStats {
        self.timeline.stats()
    }

    /// The summary so far; `frames` are the deframer's counters, `source`
    /// names the input.
    pub fn summary(&self, source: &str, frames: &FrameStats) -> Summary {
        Summary {
            source: source.to_string(),
            frames: frames.clone(),
            decode: self.decoder.stats().clone(),
            timeline: self.timeline.stats().clone(),
            spans: self.spans,
            autopilot_estimates: self.autopilot_estimates,
        }
    }
}

fn forward(
    te: TimelineEvent,
    spans: &mut PerKind<SensorSpan>,
    rebooted: &mut bool,
    on_event: &mut impl FnMut(&Event),
) {
    match te {
        TimelineEvent::Sample(s) => {
            spans[s.kind().index()].add(s.time_us());
            on_event(&Event::Sample(s));
        }
        TimelineEvent::Reboot { last_us, new_us } => {
            *rebooted = true;
            on_event(&Event::Reboot { last_us, new_us });
        }
    }
}

/// Replay a tlog (or a raw MAVLink stream when `raw`) through the pipeline,
/// as fast as it goes, giving every event to `on_event`. A progress bar is
/// drawn only when stderr is a terminal. A file without one valid frame is
/// an error ([`ReadError::NoFrames`]: `replay`, `decode` and `allan` exit
/// non-zero instead of reporting an empty run).
pub fn replay_file(
    path: &Path,
    cfg: &Config,
    raw: bool,
    mut on_event: impl FnMut(&Event),
) -> Result<Summary, ReadError> {
    let format = if raw {
        FileFormat::Raw
    } else {
        FileFormat::Tlog
    };
    let mut reader = TlogReader::open(path, format)?;
    let bar = if std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(reader.file_len());
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{bar:40} {bytes}/{total_bytes} {bytes_per_sec} {msg}",
        ) {
            b.set_style(style);
        }
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut pipe = Pipeline::new(cfg);
    let read = reader.read_all(
        |rec| pipe.push_record(rec, &mut on_event),
        |n| bar.set_position(n),
    );
    // Cleared before any error line, so the bar does not overwrite it.
    bar.finish_and_clear();
    read?;
    pipe.finish(&mut on_event);
    Ok(pipe.summary(&path.display().to_string(), reader.stats()))
}

/// What a replay/decode saw. `Display` prints the end-of-run report.
#[derive(Debug, Clone)]
pub struct Summary {
    pub source: String,
    pub frames: FrameStats,
    pub decode: DecodeStats,
    pub timeline: TimelineStats,
    /// Released samples per sensor (imu, mag, baro, gps).
    pub spans: PerKind<SensorSpan>,
    pub autopilot_estimates: u64,
}

impl Summary {
    pub fn span(&self, k: SensorKind) -> &SensorSpan {
        &self.spans[k.index()]
    }

    /// Samples released per sensor.
    pub fn samples(&self, k: SensorKind) -> u64 {
        self.span(k).count
    }

    /// Frames of one message type (all systems), by name.
    pub fn messages(&self, name: &str) -> u64 {
        self.decode
            .messages
            .values()
            .filter(|(n, _)| *n == name)
            .map(|(_, c)| c)
            .sum()
    }
}

fn secs(us: u64) -> f64 {
    us as f64 * 1e-6
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let fr = &self.frames;
        writeln!(f, "summary of {}", self.source)?;
        writeln!(
            f,
            "  input: {} bytes, {} valid frames; skipped {} bytes in {} runs; {} CRC failures; {} bad-flag frames; truncated tail {} bytes",
            fr.bytes,
            fr.frames,
            fr.garbage_bytes,
            fr.garbage_runs,
            fr.crc_failures,
            fr.bad_flags,
            fr.truncated_tail_bytes
        )?;
        if !fr.unknown_ids.is_empty() {
            let list: Vec<String> = fr
                .unknown_ids
                .iter()
                .map(|(id, n)| format!("{id}×{n}"))
                .collect();
            writeln!(
                f,
                "  unknown to the common dialect (id×frames, CRC not checkable): {}",
                list.join(", ")
            )?;
        }
        let d = &self.decode;
        match d.autopilot_sysid {
            Some(id) => write!(f, "  autopilot: system {id}")?,
            None => write!(
                f,
                "  autopilot: not found (no autopilot HEARTBEAT or sensor message)"
            )?,
        }
        writeln!(f, "; IMU from {}", d.imu_source.unwrap_or("nothing"))?;
        if !d.other_systems.is_empty() {
            let list: Vec<String> = d
                .other_systems
                .iter()
                .map(|(id, n)| format!("system {id}: {n}"))
                .collect();
            writeln!(f, "  ignored frames of other systems: {}", list.join(", "))?;
        }
        if d.before_autopilot > 0 {
            writeln!(
                f,
                "  ignored before the autopilot was known: {} frames",
                d.before_autopilot
            )?;
        }
        writeln!(f, "  messages (all systems):")?;
        let mut by_name: Vec<(&str, u32, u64)> = d
            .messages
            .iter()
            .map(|(id, (n, c))| (*n, *id, *c))
            .collect();
        by_name.sort();
        for (name, id, c) in by_name {
            writeln!(f, "    {name:<28} {id:>6} {c:>9}")?;
        }
        for (name, c) in &d.parse_errors {
            writeln!(f, "  parse errors: {name}: {c}")?;
        }
        if !d.rejected.is_empty() {
            writeln!(f, "  rejected samples:")?;
            for ((name, r), c) in &d.rejected {
                writeln!(f, "    {name}: {r}: {c}")?;
            }
        }
        if !d.ignored.is_empty() {
            writeln!(f, "  not used:")?;
            for ((name, why), c) in &d.ignored {
                writeln!(f, "    {name}: {why}: {c}")?;
            }
        }
        if !d.gps_time.is_empty() {
            let list: Vec<String> = d
                .gps_time
                .iter()
                .map(|(s, n)| format!("{s:?} {n}"))
                .collect();
            writeln!(
                f,
                "  GPS time base: {}; SYSTEM_TIME re-syncs: {}",
                list.join(", "),
                d.unix_resyncs
            )?;
        }
        if d.px4_bias_restored + d.px4_bias_not_one_imu > 0 {
            writeln!(
                f,
                "  PX4 HIGHRES_IMU with EKF2's bias added back (from SCALED_IMU): {}; left as they came (SCALED_IMU is another IMU): {}",
                d.px4_bias_restored, d.px4_bias_not_one_imu
            )?;
        }
        let t = &self.timeline;
        let per_kind = |c: &PerKind<u64>| {
            TimelineStats::per_kind(c)
                .map(|(k, n)| format!("{} {n}", k.name()))
                .collect::<Vec<_>>()
                .join(", ")
        };
        writeln!(
            f,
            "  reorder buffer: duplicates dropped: {}; late dropped: {}; late passed on (GPS, baro): {}; released early (buffer full): {}; reboots: {}",
            per_kind(&t.duplicates),
            per_kind(&t.late),
            per_kind(&t.late_passed),
            t.forced,
            t.reboots
        )?;
        if t.unconfirmed_jumps.iter().any(|&n| n > 0) {
            writeln!(
                f,
                "  stamps jumped ahead or back, not confirmed by the samples after them (dropped, no gap or reboot): {}",
                per_kind(&t.unconfirmed_jumps)
            )?;
        }
        writeln!(f, "  samples (boot time, s):")?;
        writeln!(
            f,
            "    {:<7} {:>9} {:>11} {:>11} {:>9}  largest gaps (gap s @ s)",
            "", "count", "first", "last", "rate Hz"
        )?;
        for k in SensorKind::ALL {
            let s = self.span(k);
            let opt = |v: Option<u64>| v.map_or("-".to_string(), |x| format!("{:.3}", secs(x)));
            let gaps: Vec<String> = s
                .gaps
                .iter()
                .filter(|g| g.0 > 0)
                .map(|(g, at)| format!("{:.3} @ {:.3}", secs(*g), secs(*at)))
                .collect();
            writeln!(
                f,
                "    {:<7} {:>9} {:>11} {:>11} {:>9}  {}",
                k.name(),
                s.count,
                opt(s.first_us),
                opt(s.last_us),
                s.rate_hz().map_or("-".to_string(), |r| format!("{r:.1}")),
                gaps.join(", ")
            )?;
        }
        let first = self.spans.iter().filter_map(|s| s.first_us).min();
        let last = self.spans.iter().filter_map(|s| s.last_us).max();
        if let (Some(a), Some(b)) = (first, last) {
            writeln!(
                f,
                "  time span: {:.3} s .. {:.3} s ({:.3} s)",
                secs(a),
                secs(b),
                secs(b.saturating_sub(a))
            )?;
        }
        write!(
            f,
            "  autopilot estimates passed through: {}",
            self.autopilot_estimates
        )
    }
}

/// Name of a message id, or `id N` when the common dialect does not know it.
pub fn describe_msgid(id: u32) -> String {
    message_name(id).map_or_else(|| format!("id {id}"), str::to_string)
}
