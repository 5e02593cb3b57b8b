//! `mavnav demo`, `mavnav sitl` and `mavnav score`: the mock autopilot
//! (the separate `mavnav-sitl` crate, which shares no code with the
//! estimator) and mavnav talking over real UDP sockets on loopback.

use mavnav_sitl::{Flavour, LinkEndpoint, LiveScore, RunOptions, Scenario};

use crate::config::Config;
use crate::link::LinkUrl;
use crate::live::status_line::StatusLine;
use crate::live::{LiveReport, RunLimits, run_live};

/// Result of a demo run: the mock's score against truth and our report.
pub struct DemoResult {
    pub score: LiveScore,
    pub report: LiveReport,
}

/// How to run a demo beyond the scenario and flavour.
#[derive(Debug, Clone, Default)]
pub struct DemoOptions {
    /// Simulated seconds per wall-clock second.
    pub speed: f64,
    /// Simulated time to run (default: the whole scenario).
    pub duration_s: Option<f64>,
    /// Status line on stderr.
    pub show_status: bool,
    /// Both sides keep what each ODOMETRY claimed about its covariance: the
    /// mock what arrived (`score.estimates.covariance_log`), mavnav the
    /// filter's standard deviations (`report.sent_log`).
    pub record_covariance: bool,
    /// mavnav writes every frame it receives to this tlog (`run --record`).
    pub record: Option<std::path::PathBuf>,
}

/// The mock autopilot on `udpin:127.0.0.1:0`, mavnav on `udpout:` to it;
/// runs the scenario at `speed` × real time for `duration_s` of simulated
/// time (default: the whole scenario).
pub async fn run_demo(
    cfg: &Config,
    scenario: &Scenario,
    flavour: Flavour,
    speed: f64,
    duration_s: Option<f64>,
    show_status: bool,
) -> anyhow::Result<DemoResult> {
    let opts = DemoOptions {
        speed,
        duration_s,
        show_status,
        record_covariance: false,
        record: None,
    };
    run_demo_with(cfg, scenario, flavour, &opts).await
}

/// [`run_demo`] with all the options.
pub async fn run_demo_with(
    cfg: &Config,
    scenario: &Scenario,
    flavour: Flavour,
    o: &DemoOptions,
) -> anyhow::Result<DemoResult> {
    let (speed, duration_s, show_status) = (o.speed, o.duration_s, o.show_status);
    let ep = LinkEndpoint::open("udpin:127.0.0.1:0").await?;
    let port = ep.local_addr()?.port();
    let (score_tx, score_rx) = tokio::sync::watch::channel(LiveScore::default());
    let (report_tx, report_rx) = tokio::sync::watch::channel(LiveReport::default());
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let opts = RunOptions {
        speed,
        duration_s,
        status: Some(score_tx),
        wait_for_peer_s: 10.0,
        record_covariance: o.record_covariance,
    };
    let sc = scenario.clone();
    let mock = tokio::spawn(async move {
        let r = mavnav_sitl::run_on_endpoint(&sc, flavour, ep, opts).await;
        let _ = stop_tx.send(true);
        r
    });
    let printer = show_status.then(|| {
        let mut score_rx = score_rx.clone();
        let report_rx = report_rx.clone();
        tokio::spawn(async move {
            let mut out = StatusLine::stderr();
            while score_rx.changed().await.is_ok() {
                // mavnav's side first (a narrow terminal cuts the end).
                let line = format!(
                    "{} || mock: {}",
                    report_rx.borrow().status_line(),
                    score_rx.borrow().status_line()
                );
                out.show(&line);
            }
            out.finish();
        })
    });
    let url: LinkUrl = format!("udpout:127.0.0.1:{port}").parse()?;
    let report = run_live(
        cfg,
        &url,
        RunLimits {
            duration: None,
            status_to_stderr: false,
            stop: Some(stop_rx),
            status: Some(report_tx),
            record_sent: o.record_covariance,
            record: o.record.clone(),
            stop_on_signals: false,
            summary_json: None,
            // The embedded default: the mock's EKF2_GPS_DELAY applies.
            gps_delay_given: false,
        },
    )
    .await?;
    let score = mock.await??;
    if let Some(p) = printer {
        // The mock's status sender is gone with it: the printer ends by itself.
        let _ = p.await;
    }
    Ok(DemoResult { score, report })
}
