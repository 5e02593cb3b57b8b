//! `mavnav run`: the live wing, at the top of the crate. Frames from the
//! link go through the same pipeline and estimator as replay; the estimate
//! goes back to the autopilot as ODOMETRY (or VISION_*), at `output.rate_hz`
//! of autopilot time, right after the IMU sample that produced it (lowest
//! latency, and independent of how fast the autopilot's clock runs — a
//! simulator may run faster).
//!
//! Also: HEARTBEAT at 1 Hz (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID),
//! TIMESYNC answers on the autopilot's boot clock ([`timesync`]),
//! MAV_CMD_SET_MESSAGE_INTERVAL stream requests on connect and after a
//! reboot with their COMMAND_ACKs counted (`streams`), rate-limited
//! STATUSTEXT on state changes, the latency from an IMU sample's arrival to
//! the estimate leaving (p50/p99), whether the autopilot fuses the estimate
//! ([`autopilot_fusion`]: STATUSTEXT, EKF_STATUS_REPORT, ESTIMATOR_STATUS,
//! the ODOMETRY echo), and a one-line status once per second
//! ([`status_line`]).
//!
//! [`run_live`] is the loop; `session` holds the run's state and handles
//! each of its events (setup, tick, frame, the summary at the end),
//! `sender` builds what goes out, `report` is what a run did, `recorder`
//! writes what came in to a tlog (`--record`).

pub mod autopilot_fusion;
pub mod autopilot_params;
mod recorder;
mod report;
mod sender;
mod session;
pub mod status_line;
mod streams;
pub mod timesync;

use std::time::Duration;

use crate::config::Config;
use crate::link::LinkUrl;
pub use report::{Latency, LiveReport, SentRecord};
use session::Session;
use status_line::StatusLine;

/// Options of one live run beyond the config.
#[derive(Default)]
pub struct RunLimits {
    /// Stop after this long (wall clock).
    pub duration: Option<Duration>,
    /// The status line on stderr once per second (redrawn in place on a
    /// terminal, a line per second otherwise: [`status_line`]).
    pub status_to_stderr: bool,
    /// Stop when this becomes `true` (the demo stops with the mock autopilot).
    pub stop: Option<tokio::sync::watch::Receiver<bool>>,
    /// Publish the report here once per second (for a combined status line).
    pub status: Option<tokio::sync::watch::Sender<LiveReport>>,
    /// Keep a [`SentRecord`] of every estimate sent in `LiveReport::sent_log` (tests).
    pub record_sent: bool,
    /// Write every received frame to this tlog (`run --record`).
    pub record: Option<std::path::PathBuf>,
    /// Stop cleanly on SIGINT and SIGTERM: flush the recording, write the
    /// summary, return (so `run` exits 0 under systemd and Ctrl-C).
    pub stop_on_signals: bool,
    /// Write the end-of-run summary as JSON here (`run --summary-json`),
    /// with what `--config` named.
    pub summary_json: Option<(std::path::PathBuf, Option<String>)>,
    /// The user's config file sets `gps.delay_ms`: the autopilot's own
    /// GPS-delay parameter is then reported, not applied ([`autopilot_params`]).
    pub gps_delay_given: bool,
}

/// SIGINT and SIGTERM as streams (registered once, so a signal that comes
/// between two loop turns is not lost).
struct StopSignals {
    #[cfg(unix)]
    int: tokio::signal::unix::Signal,
    #[cfg(unix)]
    term: tokio::signal::unix::Signal,
}

impl StopSignals {
    fn new() -> anyhow::Result<StopSignals> {
        #[cfg(unix)]
        {
            use tokio::signal::unix::{SignalKind, signal};
            Ok(StopSignals {
                int: signal(SignalKind::interrupt())?,
                term: signal(SignalKind::terminate())?,
            })
        }
        #[cfg(not(unix))]
        Ok(StopSignals {})
    }

    /// The name of the signal that came.
    async fn next(&mut self) -> &'static str {
        #[cfg(unix)]
        {
            tokio::select! {
                _ = self.int.recv() => "SIGINT",
                _ = self.term.recv() => "SIGTERM",
            }
        }
        #[cfg(not(unix))]
        {
            let _ = tokio::signal::ctrl_c().await;
            "Ctrl-C"
        }
    }
}

/// Run until the link closes or `limits.duration` passes.
pub async fn run_live(
    cfg: &Config,
    url: &LinkUrl,
    limits: RunLimits,
) -> anyhow::Result<LiveReport> {
    let mut s = Session::open(
        cfg,
        url,
        limits.record_sent,
        limits.record.as_deref(),
        limits.gps_delay_given,
    )
    .await?;
    let start = s.start();
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    let deadline = limits.duration.map(|d| start + d);
    let mut stop = limits.stop.clone();
    let mut status_line = limits.status_to_stderr.then(StatusLine::stderr);
    let mut signals = if limits.stop_on_signals {
        Some(StopSignals::new()?)
    } else {
        None
    };

    loop {
        let sleep_until = deadline.unwrap_or(start + Duration::from_secs(u32::MAX as u64));
        tokio::select! {
            _ = tokio::time::sleep_until(sleep_until.into()), if deadline.is_some() => break,
            name = async { signals.as_mut().expect("guarded").next().await }, if signals.is_some() => {
                tracing::info!("{name}: stopping; the recording is flushed and the summary written");
                break;
            }
            r = async { stop.as_mut().expect("guarded").changed().await }, if stop.is_some() => {
                if r.is_err() || *stop.as_ref().expect("guarded").borrow() {
                    break;
                }
            }
            _ = tick.tick() => {
                s.tick();
                if let Some(sl) = status_line.as_mut() {
                    sl.show(&s.report.status_line());
                }
                if let Some(tx) = &limits.status {
                    // The log stays out of the once-a-second copy.
                    let log = std::mem::take(&mut s.report.sent_log);
                    let _ = tx.send(s.report.clone());
                    s.report.sent_log = log;
                }
            }
            r = s.recv() => {
                let Some(r) = r else { break };
                s.on_frame(r);
            }
        }
    }
    if let Some(sl) = status_line.as_mut() {
        sl.show(&s.report.status_line());
        sl.finish();
    }
    let (report, counters) = s.finish();
    if let Some((path, config)) = &limits.summary_json {
        let autopilot = report.autopilot.map(|p| match p {
            crate::output::odometry::FramePreset::Px4 => "PX4".to_string(),
            crate::output::odometry::FramePreset::ArduPilot => "ArduPilot".to_string(),
        });
        let mut summary = crate::output::summary_json::SummaryJson::new(
            "run",
            url.to_string(),
            config.clone(),
            autopilot,
            &cfg.estimator_options(),
            &counters,
            &report.aid,
            (report.gps_resets, report.baro_resets, report.reboots),
        );
        summary.latency_ms_p50 = report.latency.quantile_ms(0.5);
        summary.latency_ms_p99 = report.latency.quantile_ms(0.99);
        summary.autopilot_clock_rate = report.clock_rate;
        summary.gps_latency_ms = report.gps_delay_ms;
        if report.gps_delay_from.is_some() {
            summary.gps_latency_source = "autopilot parameter EKF2_GPS_DELAY";
        }
        summary.write(path)?;
        tracing::info!(path = %path.display(), "summary written (JSON)");
    }
    Ok(report)
}
