//! Live links with real sockets on port 0: a mock autopilot socket sends real
//! MAVLink frames; the link receives them, the pipeline turns them into
//! samples, and our reply reaches the autopilot's address. TCP reconnects
//! after the peer goes away. Every wait is bounded.

use std::time::Duration;

use mavlink::MavlinkVersion;
use mavlink::dialects::common::*;
use mavnav::config::Config;
use mavnav::link::{Link, LinkUrl};
use mavnav::pipeline::{Event, Pipeline};
use mavnav::sample::Sample;
use mavnav::wire::frame::{Deframer, encode_frame};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, UdpSocket};
use tokio::time::timeout;

use crate::common::header;
use crate::decode::px4_heartbeat;

const WAIT: Duration = Duration::from_secs(5);

fn imu(t: u64) -> MavMessage {
    MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
        time_usec: t,
        xacc: 0.5,
        zacc: -9.81,
        zgyro: 0.25,
        fields_updated: HighresImuUpdatedFlags::from_bits_retain(0x3F),
        ..Default::default()
    })
}

/// The autopilot's stream: a heartbeat and `n` IMU messages, 5 ms apart.
fn autopilot_bytes(n: u64) -> Vec<u8> {
    let mut b = Vec::new();
    encode_frame(MavlinkVersion::V2, header(1, 0), &px4_heartbeat(), &mut b);
    for i in 0..n {
        encode_frame(
            MavlinkVersion::V2,
            header(1, i as u8 + 1),
            &imu(1_000_000 + i * 5000),
            &mut b,
        );
    }
    b
}

/// Receive until `n` IMU samples came out of the pipeline.
async fn receive_imu(link: &mut Link, p: &mut Pipeline, n: usize) -> Vec<f64> {
    let mut got = Vec::new();
    while got.len() < n {
        let r = timeout(WAIT, link.recv())
            .await
            .expect("frames arrive in time")
            .expect("link open");
        p.push_frame(Some(r.arrival_unix_us), &r.frame, &mut |e| {
            if let Event::Sample(Sample::Imu(s)) = e {
                got.push(s.accel_mps2.x);
            }
        });
        // Window 0: every sample is released as it comes.
    }
    got
}

fn cfg() -> Config {
    Config::from_overrides("[decode]\nreorder_window_ms = 0\n", "test").unwrap()
}

#[tokio::test]
async fn udpin_receives_real_frames_and_replies_to_the_sender() {
    let url: LinkUrl = "udpin:127.0.0.1:0".parse().unwrap();
    let mut link = Link::open(&url, 1, 191).await.unwrap();
    let addr = link.local_addr().unwrap();
    // Before anything arrived there is nobody to reply to: dropped, counted.
    link.send(&px4_heartbeat()).unwrap();

    let autopilot = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    // Send in small datagrams that cut frames in half: the link keeps partial frames.
    let bytes = autopilot_bytes(20);
    for chunk in bytes.chunks(37) {
        autopilot.send_to(chunk, addr).await.unwrap();
    }
    let mut p = Pipeline::new(&cfg());
    let got = receive_imu(&mut link, &mut p, 20).await;
    assert!(got.iter().all(|&x| x == 0.5), "{got:?}");
    assert_eq!(p.decode_stats().autopilot_sysid, Some(1));

    // A ground station sending to the same port does not steal our replies.
    let gcs = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let mut hb = Vec::new();
    let gcs_hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    });
    encode_frame(MavlinkVersion::V2, header(255, 0), &gcs_hb, &mut hb);
    gcs.send_to(&hb, addr).await.unwrap();
    loop {
        let r = timeout(WAIT, link.recv()).await.unwrap().unwrap();
        if r.frame.sysid == 255 {
            break;
        }
    }

    // Our reply goes to the autopilot's address, as a real frame from us.
    link.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
        .unwrap();
    let mut buf = [0u8; 512];
    let (n, from) = timeout(WAIT, autopilot.recv_from(&mut buf))
        .await
        .unwrap()
        .unwrap();
    assert_eq!(from, addr);
    let mut d = Deframer::raw("reply");
    let mut frames = Vec::new();
    d.push(&buf[..n], &mut |r| frames.push(r.frame));
    assert_eq!(frames.len(), 1);
    assert_eq!(
        (frames[0].sysid, frames[0].compid, frames[0].msgid),
        (1, 191, 0)
    );
    assert!(link.dropped_outgoing() >= 1);
}

#[tokio::test]
async fn udpout_sends_first_and_receives_the_answer() {
    let autopilot = UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let url: LinkUrl = format!("udpout:{}", autopilot.local_addr().unwrap())
        .parse()
        .unwrap();
    let mut link = Link::open(&url, 1, 191).await.unwrap();
    link.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
        .unwrap();
    let mut buf = [0u8; 512];
    let (_, from) = timeout(WAIT, autopilot.recv_from(&mut buf))
        .await
        .unwrap()
        .unwrap();
    autopilot.send_to(&autopilot_bytes(5), from).await.unwrap();
    let mut p = Pipeline::new(&cfg());
    assert_eq!(receive_imu(&mut link, &mut p, 5).await.len(), 5);
}

#[tokio::test]
async fn tcpout_reconnects_after_the_peer_goes_away() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url: LinkUrl = format!("tcpout:{}", listener.local_addr().unwrap())
        .parse()
        .unwrap();
    let mut link = Link::open(&url, 1, 191).await.unwrap();
    let mut p = Pipeline::new(&cfg());
    for round in 0..2 {
        let (mut conn, _) = timeout(WAIT, listener.accept())
            .await
            .expect("link connects")
            .unwrap();
        conn.write_all(&autopilot_bytes(10)).await.unwrap();
        // A fresh boot each round (new boot times would be duplicates otherwise).
        if round == 0 {
            assert_eq!(receive_imu(&mut link, &mut p, 10).await.len(), 10);
        } else {
            let mut p2 = Pipeline::new(&cfg());
            assert_eq!(receive_imu(&mut link, &mut p2, 10).await.len(), 10);
        }
        // Our frames reach the peer over TCP too.
        link.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
            .unwrap();
        let mut buf = [0u8; 64];
        let n = timeout(WAIT, conn.read(&mut buf)).await.unwrap().unwrap();
        assert!(n >= 12);
        drop(conn); // the peer goes away; the link must come back by itself
    }
    assert_eq!(link.connects(), 2);
}

/// A pseudo-terminal pair stands in for the autopilot's serial port: real
/// termios, real device path, real bytes.
#[cfg(unix)]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn serial_receives_real_frames_and_sends_back() {
    use serialport::SerialPort;
    use std::io::{Read, Write};

    let (mut master, slave) = serialport::TTYPort::pair().expect("a pty pair");
    let path = slave.name().expect("the pty has a path");
    let url: LinkUrl = format!("serial:{path}:115200").parse().unwrap();
    let mut link = Link::open(&url, 1, 191).await.unwrap();
    // Wait (bounded) until the link thread has the device open.
    let t0 = std::time::Instant::now();
    while link.connects() == 0 {
        assert!(t0.elapsed() < WAIT, "serial link never opened {path}");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    master.write_all(&autopilot_bytes(15)).unwrap();
    let mut p = Pipeline::new(&cfg());
    assert_eq!(receive_imu(&mut link, &mut p, 15).await.len(), 15);

    link.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
        .unwrap();
    master.set_timeout(Duration::from_millis(100)).unwrap();
    let mut d = Deframer::raw("pty");
    let mut frames = Vec::new();
    let mut buf = [0u8; 256];
    let t0 = std::time::Instant::now();
    while frames.is_empty() && t0.elapsed() < WAIT {
        if let Ok(n) = master.read(&mut buf) {
            d.push(&buf[..n], &mut |r| frames.push(r.frame));
        }
    }
    assert_eq!(frames.len(), 1, "our heartbeat came out of the serial port");
    assert_eq!((frames[0].sysid, frames[0].compid), (1, 191));
    drop(slave);
}

#[tokio::test]
async fn tcpout_keeps_retrying_until_the_peer_appears() {
    // A port nobody listens on (yet).
    let addr = TcpListener::bind("127.0.0.1:0")
        .await
        .unwrap()
        .local_addr()
        .unwrap();
    let url: LinkUrl = format!("tcpout:{addr}").parse().unwrap();
    let mut link = Link::open(&url, 1, 191).await.unwrap();
    link.send(&px4_heartbeat()).unwrap(); // not connected: dropped, counted
    tokio::time::sleep(Duration::from_millis(350)).await; // a few refused attempts (0.1 s, 0.2 s back-off)
    assert_eq!(link.connects(), 0);
    let listener = TcpListener::bind(addr).await.unwrap();
    let (mut conn, _) = timeout(WAIT, listener.accept())
        .await
        .expect("the link connects once the peer is up")
        .unwrap();
    conn.write_all(&autopilot_bytes(3)).await.unwrap();
    let mut p = Pipeline::new(&cfg());
    assert_eq!(receive_imu(&mut link, &mut p, 3).await.len(), 3);
    assert_eq!(link.connects(), 1);
    assert_eq!(link.dropped_outgoing(), 1);
}

/// SIGTERM (systemd's stop) and SIGINT (Ctrl-C) end `mavnav run` cleanly:
/// exit 0, the end-of-run summary on stdout and in `--summary-json`, the
/// recording closed; the log into a pipe carries no colour codes.
#[cfg(unix)]
#[test]
fn run_stops_cleanly_on_sigterm_and_sigint() {
    use std::process::{Command, Stdio};
    for signal in ["TERM", "INT"] {
        let dir = tempfile::tempdir().unwrap();
        let rec = dir.path().join("in.tlog");
        let json = dir.path().join("summary.json");
        let child = Command::new(env!("CARGO_BIN_EXE_mavnav"))
            .args(["run", "--connect", "udpin:127.0.0.1:0", "--record"])
            .arg(&rec)
            .arg("--summary-json")
            .arg(&json)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Let it set up its handlers and link.
        std::thread::sleep(std::time::Duration::from_millis(700));
        let killed = Command::new("kill")
            .args([format!("-{signal}"), child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(
            out.status.success(),
            "SIG{signal}: {:?}\n{stderr}",
            out.status
        );
        assert!(
            String::from_utf8_lossy(&out.stdout).contains("live run:"),
            "SIG{signal}: the summary is written"
        );
        assert!(
            stderr.contains(&format!("SIG{signal}: stopping")),
            "{stderr}"
        );
        assert!(stderr.contains("recording closed"), "{stderr}");
        assert!(rec.exists());
        assert!(
            !stderr.contains('\x1b'),
            "no colour codes into a file or pipe"
        );
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert_eq!(
            v["command"], "run",
            "SIG{signal}: the JSON summary is written"
        );
        assert_eq!(v["estimates"], 0);
    }
}
