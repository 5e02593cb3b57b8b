//! Running the mock autopilot on a real UDP link (tokio), in real time or
//! faster (`speed` = simulated seconds per wall-clock second), while scoring
//! what the companion sends back.
//!
//! Connection strings: `udpout:HOST:PORT` — bind an ephemeral local port and
//! send to HOST:PORT (what PX4 SITL does towards a companion), replies are
//! taken from wherever they come; `udpin:HOST:PORT` — bind HOST:PORT (port 0 =
//! any; read [`LinkEndpoint::local_addr`]) and wait for the companion's first
//! datagram before starting the flight (nothing can be sent before a peer is
//! known; the wait is bounded by `RunOptions::wait_for_peer_s`).

use std::fmt;
use std::net::SocketAddr;
use std::time::Duration;

use anyhow::{Context, bail};
use tokio::net::UdpSocket;
use tokio::sync::watch;
use tokio::time::Instant;

use crate::autopilot::{Autopilot, AutopilotStats};
use crate::flavour::Flavour;
use crate::link::{LinkShaper, LinkStats};
use crate::live_score::EstimateScore;
use crate::scenario::Scenario;

/// A UDP socket and (once known) the companion's address.
#[derive(Debug)]
pub struct LinkEndpoint {
    socket: UdpSocket,
    peer: Option<SocketAddr>,
}

impl LinkEndpoint {
    /// Open from a connection string (`udpin:` / `udpout:`).
    pub async fn open(url: &str) -> anyhow::Result<LinkEndpoint> {
        let (kind, addr) = url.split_once(':').with_context(|| {
            format!("connection `{url}`: expected udpin:HOST:PORT or udpout:HOST:PORT")
        })?;
        let target: SocketAddr = tokio::net::lookup_host(addr)
            .await
            .with_context(|| format!("connection `{url}`: cannot resolve `{addr}`"))?
            .next()
            .with_context(|| format!("connection `{url}`: `{addr}` resolves to nothing"))?;
        match kind {
            "udpin" => {
                let socket = UdpSocket::bind(target)
                    .await
                    .with_context(|| format!("connection `{url}`: cannot bind {target}"))?;
                Ok(LinkEndpoint { socket, peer: None })
            }
            "udpout" => {
                let local: SocketAddr = if target.is_ipv4() {
                    "0.0.0.0:0".parse()?
                } else {
                    "[::]:0".parse()?
                };
                let socket = UdpSocket::bind(local)
                    .await
                    .with_context(|| format!("connection `{url}`: cannot bind a local port"))?;
                Ok(LinkEndpoint {
                    socket,
                    peer: Some(target),
                })
            }
            other => bail!("connection `{url}`: unknown kind `{other}` (use udpin or udpout)"),
        }
    }

    /// Use an already bound socket; `peer` = where to send (None: learn it from the first datagram).
    pub fn from_socket(socket: UdpSocket, peer: Option<SocketAddr>) -> LinkEndpoint {
        LinkEndpoint { socket, peer }
    }

    /// The bound local address.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }
}

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Simulated seconds per wall-clock second (> 0).
    pub speed: f64,
    /// Stop after this much simulated time (default: the scenario's duration).
    pub duration_s: Option<f64>,
    /// Live status, updated about once per simulated second.
    pub status: Option<watch::Sender<LiveScore>>,
    /// For `udpin`: how long to wait for the companion's first datagram, wall-clock s.
    pub wait_for_peer_s: f64,
    /// Keep the covariance diagonal of every ODOMETRY received
    /// (`EstimateScore::covariance_log`; for tests, capped).
    pub record_covariance: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            speed: 1.0,
            duration_s: None,
            status: None,
            wait_for_peer_s: 30.0,
            record_covariance: false,
        }
    }
}

/// Everything measured during a live run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LiveScore {
    /// Scenario name.
    pub scenario: String,
    /// Flavour simulated.
    pub flavour: Option<Flavour>,
    /// Simulated time reached, s.
    pub sim_time_s: f64,
    /// Autopilot counters (frames sent, received, commands, TIMESYNC answered…).
    pub autopilot: AutopilotStats,
    /// Link fault counters.
    pub link: LinkStats,
    /// UDP send errors (e.g. nobody listening yet on udpout).
    pub send_errors: u64,
    /// PX4 TIMESYNC: converged (≥ 500 accepted exchanges with RTT < 10 ms).
    pub timesync_converged: bool,
    /// PX4 TIMESYNC accepted exchanges.
    pub timesync_accepted: u32,
    /// PX4 TIMESYNC offset estimate, µs (our clock = companion clock + offset).
    pub timesync_offset_us: i64,
    /// PX4 TIMESYNC exchanges refused for RTT ≥ 10 ms.
    pub timesync_high_rtt: u64,
    /// Estimate accuracy, latency and acceptance.
    pub estimates: EstimateScore,
}

impl LiveScore {
    fn from_autopilot(
        ap: &Autopilot,
        sc: &Scenario,
        t: f64,
        link: &LinkShaper,
        send_errors: u64,
    ) -> Self {
        let ts = ap.timesync();
        LiveScore {
            scenario: sc.name.clone(),
            flavour: Some(ap.flavour()),
            sim_time_s: t,
            autopilot: ap.stats().clone(),
            link: link.stats,
            send_errors,
            timesync_converged: ts.converged(),
            timesync_accepted: ts.accepted(),
            timesync_offset_us: ts.offset_us(),
            timesync_high_rtt: ts.high_rtt_count,
            estimates: ap.scorer().score(),
        }
    }

    /// One line for a terminal status display.
    pub fn status_line(&self) -> String {
        let e = &self.estimates;
        // "-" until there is something to score (no estimate yet).
        let fig = |v: f64, decimals: usize| {
            if v.is_finite() {
                format!("{v:.decimals$}")
            } else {
                "-".to_string()
            }
        };
        format!(
            "t={:6.1}s sent={} rx={} est={} ({:.0} Hz) tilt={}° yaw={}° vel={} m/s lat p50={} ms px4 ok/rej={}/{} ap ok/rej={}/{}",
            self.sim_time_s,
            self.autopilot.frames_sent,
            self.autopilot.rx.by_name.values().sum::<u64>(),
            e.odometry + e.vision_position + e.vision_speed,
            e.rate_hz,
            fig(e.tilt_deg.rms(), 2),
            fig(e.yaw_deg.rms(), 2),
            fig(e.vel_mps.rms(), 2),
            fig(e.latency_ms.0, 0),
            e.px4.accepted,
            e.px4.rejected_total(),
            e.ardupilot.accepted,
            e.ardupilot.rejected_total(),
        )
    }
}

impl fmt::Display for LiveScore {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "mock autopilot {}, scenario `{}`, {:.1} s simulated",
            self.flavour
                .map_or_else(|| "?".to_string(), |f| f.to_string()),
            self.scenario,
            self.sim_time_s
        )?;
        let a = &self.autopilot;
        writeln!(
            f,
            "sent {} frames ({} bytes); received {:?}; CRC errors {}, unknown {}; send errors {}",
            a.frames_sent,
            a.bytes_sent,
            a.rx.by_name,
            a.rx.crc_errors,
            a.rx.unknown_or_bad,
            self.send_errors
        )?;
        writeln!(
            f,
            "commands: intervals accepted {}, denied {}, unsupported {}; TIMESYNC answered {}; parameters read {}; reboots {}; ignored while rebooting {}",
            a.intervals_accepted,
            a.intervals_denied,
            a.commands_unsupported,
            a.timesync_answered,
            a.params_answered,
            a.reboots,
            a.ignored_while_rebooting
        )?;
        writeln!(
            f,
            "PX4 timesync: converged {}, {} accepted, offset {} µs, {} high-RTT; PX4 stamp error RMS {:.1} ms",
            self.timesync_converged,
            self.timesync_accepted,
            self.timesync_offset_us,
            self.timesync_high_rtt,
            a.px4_stamp_error_ms.rms()
        )?;
        writeln!(
            f,
            "link: lost {}, duplicated {}, reordered {}, delayed {}",
            self.link.lost, self.link.duplicated, self.link.reordered, self.link.delayed
        )?;
        write!(f, "{}", self.estimates)
    }
}

/// Open `url` and run `sc` on it at `speed` for `duration_s` (default: the whole scenario).
pub async fn run_on_link(
    sc: &Scenario,
    flavour: Flavour,
    url: &str,
    speed: f64,
    duration_s: Option<f64>,
) -> anyhow::Result<LiveScore> {
    let ep = LinkEndpoint::open(url).await?;
    run_on_endpoint(
        sc,
        flavour,
        ep,
        RunOptions {
            speed,
            duration_s,
            ..RunOptions::default()
        },
    )
    .await
}

/// Run `sc` on an open endpoint.
pub async fn run_on_endpoint(
    sc: &Scenario,
    flavour: Flavour,
    mut ep: LinkEndpoint,
    opts: RunOptions,
) -> anyhow::Result<LiveScore> {
    if !(opts.speed.is_finite() && opts.speed > 0.0) {
        bail!(
            "speed must be > 0 on a link (got {}); to run as fast as possible without a network, record instead",
            opts.speed
        );
    }
    let mut ap = Autopilot::new(sc, flavour)?;
    ap.record_covariance(opts.record_covariance);
    let mut link = LinkShaper::new(&sc.faults, sc.seed);
    let end_s = opts
        .duration_s
        .unwrap_or(f64::INFINITY)
        .min(sc.duration_s());
    let mut buf = vec![0u8; 65_536];
    let mut first: Option<Vec<u8>> = None;
    // udpin learns (and follows) its peer; udpout keeps sending to its target.
    let learn_peer = ep.peer.is_none();
    if learn_peer {
        let wait = Duration::from_secs_f64(opts.wait_for_peer_s.max(0.0));
        let (n, from) = tokio::time::timeout(wait, ep.socket.recv_from(&mut buf))
            .await
            .with_context(|| {
                format!(
                    "no datagram from the companion within {} s on {:?}",
                    opts.wait_for_peer_s,
                    ep.socket.local_addr().ok()
                )
            })?
            .context("receiving the first datagram")?;
        ep.peer = Some(from);
        first = Some(buf[..n].to_vec());
    }
    let Some(mut peer) = ep.peer else {
        bail!("no peer address");
    };
    let start = Instant::now();
    let sim_now = |start: Instant| start.elapsed().as_secs_f64() * opts.speed;
    let mut send_errors = 0u64;
    if let Some(d) = first {
        ap.handle(&d, 0.0, &mut |t, b: &[u8]| link.push(t, b));
    }
    let mut next_status = 0.0;
    loop {
        let now = sim_now(start).min(end_s);
        while let Some(t) = ap.next_tick_s() {
            if t > now {
                break;
            }
            ap.step(&mut |t, b: &[u8]| link.push(t, b));
        }
        while let Some((_, bytes)) = link.pop_due(now) {
            if ep.socket.send_to(&bytes, peer).await.is_err() {
                send_errors += 1;
            }
        }
        if let Some(tx) = &opts.status
            && now >= next_status
        {
            next_status = now + 1.0;
            let _ = tx.send(LiveScore::from_autopilot(&ap, sc, now, &link, send_errors));
        }
        let finished = ap.next_tick_s().is_none_or(|t| t > end_s);
        if finished && link.next_arrival_s().is_none_or(|a| a > end_s) {
            break;
        }
        let next_event = [ap.next_tick_s(), link.next_arrival_s()]
            .into_iter()
            .flatten()
            .fold(end_s, f64::min);
        let deadline = start + Duration::from_secs_f64((next_event / opts.speed).max(0.0));
        tokio::select! {
            _ = tokio::time::sleep_until(deadline) => {}
            r = ep.socket.recv_from(&mut buf) => {
                if let Ok((n, from)) = r {
                    // A udpin peer may move (new companion process): follow it.
                    if learn_peer && from != peer && n > 0 {
                        peer = from;
                    }
                    let t = sim_now(start).min(end_s);
                    ap.handle(&buf[..n], t, &mut |t, b: &[u8]| link.push(t, b));
                }
            }
        }
    }
    let final_t = sim_now(start).min(end_s);
    let score = LiveScore::from_autopilot(&ap, sc, final_t, &link, send_errors);
    if let Some(tx) = &opts.status {
        let _ = tx.send(score.clone());
    }
    Ok(score)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{FrameWriter, RxStats, parse_datagram};
    use mavlink::dialects::common::*;
    use nalgebra::{Quaternion, UnitQuaternion, Vector3};

    /// A minimal companion over real UDP: asks for HIGHRES_IMU at 100 Hz,
    /// answers TIMESYNC with the autopilot's own clock, and sends ODOMETRY
    /// built from the autopilot's ATTITUDE_QUATERNION / LOCAL_POSITION_NED.
    async fn companion(
        sock: UdpSocket,
        wall_limit: Duration,
        frame: MavFrame,
    ) -> (u64, u64, u64, u64) {
        let mut w = FrameWriter::default();
        let mut buf = vec![0u8; 4096];
        let mut stats = RxStats::default();
        let (mut acks, mut highres, mut odom_sent, mut ts_answers) = (0u64, 0u64, 0u64, 0u64);
        let mut asked = false;
        let (mut q, mut last_imu_us) = (None, 0u64);
        let deadline = Instant::now() + wall_limit;
        loop {
            let Ok(Ok((n, from))) = tokio::time::timeout_at(
                deadline.min(Instant::now() + Duration::from_secs(1)),
                sock.recv_from(&mut buf),
            )
            .await
            else {
                break;
            };
            let mut msgs = vec![];
            parse_datagram(&buf[..n], &mut stats, &mut msgs);
            for m in msgs {
                if matches!(m.msg, MavMessage::HEARTBEAT(_)) {
                    // Our own TIMESYNC request; the autopilot must answer it.
                    let req = MavMessage::TIMESYNC(TIMESYNC_DATA {
                        tc1: 0,
                        ts1: 777,
                        target_system: 1,
                        target_component: 1,
                    });
                    let _ = sock.send_to(&w.encode(&req), from).await;
                }
                let reply = match m.msg {
                    MavMessage::TIMESYNC(t) if t.tc1 != 0 => {
                        assert_eq!(t.ts1, 777);
                        ts_answers += 1;
                        None
                    }
                    MavMessage::HEARTBEAT(_) if !asked => {
                        asked = true;
                        Some(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                            param1: 105.0,
                            param2: 10_000.0,
                            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                            target_system: 1,
                            target_component: 1,
                            ..COMMAND_LONG_DATA::default()
                        }))
                    }
                    MavMessage::COMMAND_ACK(a) => {
                        assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED);
                        acks += 1;
                        None
                    }
                    MavMessage::HIGHRES_IMU(h) => {
                        highres += 1;
                        last_imu_us = h.time_usec;
                        None
                    }
                    MavMessage::TIMESYNC(t) if t.tc1 == 0 => {
                        Some(MavMessage::TIMESYNC(TIMESYNC_DATA {
                            tc1: t.ts1,
                            ts1: t.ts1,
                            target_system: 1,
                            target_component: 1,
                        }))
                    }
                    MavMessage::ATTITUDE(a) => {
                        q = Some(UnitQuaternion::from_euler_angles(
                            a.roll as f64,
                            a.pitch as f64,
                            a.yaw as f64,
                        ));
                        None
                    }
                    MavMessage::ATTITUDE_QUATERNION(a) => {
                        q = Some(UnitQuaternion::from_quaternion(Quaternion::new(
                            a.q1 as f64,
                            a.q2 as f64,
                            a.q3 as f64,
                            a.q4 as f64,
                        )));
                        None
                    }
                    MavMessage::LOCAL_POSITION_NED(p) if q.is_some() && last_imu_us > 0 => {
                        let q = q.unwrap_or_default();
                        let v_b = q.inverse() * Vector3::new(p.vx as f64, p.vy as f64, p.vz as f64);
                        let qq = q.into_inner();
                        odom_sent += 1;
                        Some(MavMessage::ODOMETRY(ODOMETRY_DATA {
                            time_usec: last_imu_us,
                            x: p.x,
                            y: p.y,
                            z: p.z,
                            q: [qq.w as f32, qq.i as f32, qq.j as f32, qq.k as f32],
                            vx: v_b.x as f32,
                            vy: v_b.y as f32,
                            vz: v_b.z as f32,
                            frame_id: frame,
                            child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
                            estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
                            quality: 80,
                            ..ODOMETRY_DATA::default()
                        }))
                    }
                    _ => None,
                };
                if let Some(r) = reply {
                    let _ = sock.send_to(&w.encode(&r), from).await;
                }
            }
        }
        (acks, highres, odom_sent, ts_answers)
    }

    #[tokio::test(flavor = "current_thread")]
    async fn px4_mock_talks_to_a_companion_over_udp() {
        let comp = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let addr = comp.local_addr().unwrap();
        let sc = Scenario::load("survey").unwrap();
        let ep = LinkEndpoint::open(&format!("udpout:{addr}")).await.unwrap();
        let (tx, rx) = watch::channel(LiveScore::default());
        let opts = RunOptions {
            speed: 20.0,
            duration_s: Some(30.0),
            status: Some(tx),
            ..RunOptions::default()
        };
        let (score, (acks, highres, odom_sent, ts_answers)) = tokio::join!(
            run_on_endpoint(&sc, Flavour::Px4, ep, opts),
            companion(comp, Duration::from_secs(20), MavFrame::MAV_FRAME_LOCAL_NED)
        );
        assert!(ts_answers >= 25, "{ts_answers}");
        let score = score.unwrap();
        assert!(rx.borrow().sim_time_s > 29.0);
        assert_eq!(acks, 1);
        assert_eq!(score.autopilot.intervals_accepted, 1);
        // 100 Hz after the request (2 s of 200 Hz at most before it).
        assert!((2900..3500).contains(&highres), "{highres}");
        let e = &score.estimates;
        assert!(
            odom_sent > 600 && e.odometry + 10 >= odom_sent,
            "{odom_sent} sent, {}",
            e.odometry
        );
        assert_eq!(e.px4.rejected_total(), 0, "{:?}", e.px4.rejected);
        assert!(
            e.ardupilot
                .rejected
                .contains_key("odometry_not_local_frd_body_frd")
        );
        // The companion echoes the onboard estimate: errors of its size.
        assert!(e.tilt_deg.rms() < 1.0 && e.yaw_deg.rms() < 4.0, "{e}");
        assert!(e.vel_mps.rms() < 0.3, "{e}");
        assert!(score.autopilot.timesync_answered >= ts_answers);
        // Every TIMESYNC answer went through PX4's filter; at 20× speed many round
        // trips exceed 10 ms of simulated time, so convergence is not asserted here
        // (the filter itself is tested in `timesync`).
        let answers = score
            .autopilot
            .rx
            .by_name
            .get("TIMESYNC")
            .copied()
            .unwrap_or(0)
            - score.autopilot.timesync_answered;
        assert!(answers > 200, "{score}");
        assert_eq!(
            score.timesync_accepted as u64 + score.timesync_high_rtt,
            answers,
            "{score}"
        );
        if score.timesync_accepted > 0 {
            assert!(score.timesync_offset_us.abs() < 20_000, "{score}");
        }
        assert!(score.to_string().contains("PX4: accepted"));
    }

    /// ArduPilot flavour on `udpin` with port 0: the mock waits for the
    /// companion, streams no HIGHRES_IMU until asked, answers TIMESYNC, and its
    /// rules accept LOCAL_FRD odometry.
    #[tokio::test(flavor = "current_thread")]
    async fn ardupilot_mock_on_udpin_port_zero() {
        let sc = Scenario::load("figure8").unwrap();
        let ep = LinkEndpoint::open("udpin:127.0.0.1:0").await.unwrap();
        let mock_addr = ep.local_addr().unwrap();
        assert_ne!(mock_addr.port(), 0);
        let comp = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        // The first datagram tells the mock where the companion is.
        let hb = FrameWriter::default().encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        comp.send_to(&hb, mock_addr).await.unwrap();
        let opts = RunOptions {
            speed: 20.0,
            duration_s: Some(15.0),
            ..RunOptions::default()
        };
        let (score, (acks, highres, odom_sent, ts_answers)) = tokio::join!(
            run_on_endpoint(&sc, Flavour::ArduPilot, ep, opts),
            companion(comp, Duration::from_secs(20), MavFrame::MAV_FRAME_LOCAL_FRD)
        );
        let score = score.unwrap();
        assert_eq!(acks, 1);
        let sent = &score.autopilot.sent_by_name;
        assert!(
            sent["SCALED_IMU"] >= 700 && sent["RAW_IMU"] >= 700 && sent["SCALED_IMU2"] >= 700,
            "{sent:?}"
        );
        // Requested at 100 Hz but the ArduPilot IMU stream is 50 Hz: capped.
        assert!(highres > 600 && highres <= 751, "{highres}");
        assert!(
            !sent.contains_key("TIMESYNC") || score.autopilot.timesync_answered == sent["TIMESYNC"]
        );
        assert!(ts_answers >= 10);
        let e = &score.estimates;
        assert!(
            odom_sent >= 120 && e.ardupilot.accepted + 5 >= odom_sent,
            "{e}"
        );
        assert_eq!(e.ardupilot.rejected_total(), 0, "{e}");
        assert_eq!(e.px4.rejected_total(), 0, "PX4 takes LOCAL_FRD too: {e}");
    }

    /// PX4's TIMESYNC converges on a companion whose clock runs 5 s ahead of
    /// the autopilot's, once 500 exchanges with RTT < 10 ms are in; the
    /// companion speeds the exchanges up with SET_MESSAGE_INTERVAL(TIMESYNC).
    #[tokio::test(flavor = "current_thread")]
    async fn px4_timesync_converges_on_the_companion_clock() {
        let comp = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let addr = comp.local_addr().unwrap();
        let sc = Scenario::load("survey").unwrap();
        let ep = LinkEndpoint::open(&format!("udpout:{addr}")).await.unwrap();
        // PX4 needs 500 exchanges with a round trip under 10 ms: at 200 Hz
        // that is 2.5 s; 6 s at real time leaves room for a loaded machine
        // (a round trip measured in mock time grows with the speed-up).
        let opts = RunOptions {
            speed: 1.0,
            duration_s: Some(6.0),
            ..RunOptions::default()
        };
        let companion = async {
            let mut w = FrameWriter::default();
            let mut buf = vec![0u8; 4096];
            let mut asked = false;
            let ahead_ns: i64 = 5_000_000_000;
            while let Ok(Ok((n, from))) =
                tokio::time::timeout(Duration::from_millis(300), comp.recv_from(&mut buf)).await
            {
                let mut msgs = vec![];
                parse_datagram(&buf[..n], &mut RxStats::default(), &mut msgs);
                for m in msgs {
                    let reply = match m.msg {
                        MavMessage::HEARTBEAT(_) if !asked => {
                            asked = true;
                            Some(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                                param1: 111.0,
                                param2: 5000.0,
                                command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                                target_system: 1,
                                target_component: 1,
                                ..COMMAND_LONG_DATA::default()
                            }))
                        }
                        // Our clock = autopilot clock + 5 s (we echo its stamp, shifted).
                        MavMessage::TIMESYNC(t) if t.tc1 == 0 => {
                            Some(MavMessage::TIMESYNC(TIMESYNC_DATA {
                                tc1: t.ts1 + ahead_ns,
                                ts1: t.ts1,
                                target_system: 1,
                                target_component: 1,
                            }))
                        }
                        _ => None,
                    };
                    if let Some(r) = reply {
                        let _ = comp.send_to(&w.encode(&r), from).await;
                    }
                }
            }
        };
        let (score, ()) = tokio::join!(run_on_endpoint(&sc, Flavour::Px4, ep, opts), companion);
        let score = score.unwrap();
        assert!(score.timesync_converged, "{score}");
        assert!(score.timesync_accepted >= 500);
        // local = remote + offset: offset ≈ −5 s.
        assert!(
            (score.timesync_offset_us + 5_000_000).abs() < 2_000,
            "{score}"
        );
    }

    #[tokio::test(flavor = "current_thread")]
    async fn speed_zero_is_refused_with_a_hint() {
        let sc = Scenario::load("survey").unwrap();
        let ep = LinkEndpoint::open("udpout:127.0.0.1:9").await.unwrap();
        let e = run_on_endpoint(
            &sc,
            Flavour::Px4,
            ep,
            RunOptions {
                speed: 0.0,
                ..RunOptions::default()
            },
        )
        .await
        .unwrap_err();
        assert!(e.to_string().contains("record"), "{e}");
    }
}
