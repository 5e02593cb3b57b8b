//! Live MAVLink transports behind one [`Link`] API: frames in (with their
//! arrival time), our messages out (with our own sysid/compid).
//!
//! One folder per transport, picked by the connection string ([`LinkUrl`]):
//! - `udpin:` listens and replies to the address the autopilot's packets come
//!   from (sends before the first packet are dropped, counted, logged once);
//! - `udpout:` sends to a fixed address and receives on our ephemeral port;
//! - `tcpout:` connects, and reconnects by itself with back-off;
//! - `serial:` opens the device on a blocking thread feeding the tokio
//!   channel, and reopens it with back-off when it goes away.
//!
//! Every transport runs the same streaming [`Deframer`], so partial frames are
//! kept across reads and garbage/CRC failures are counted, never fatal. State
//! changes (connected, lost, retrying) are logged once each, not per retry.
//!
//! One message outside the common dialect is read too: ArduPilot's
//! `EKF_STATUS_REPORT` (#193), decoded by `crate::wire::ekf_status` from the bytes
//! the deframer skipped, and kept as the latest value
//! ([`Link::ekf_status_report`]).

mod serial;
mod tcp;
mod udp;
pub mod url;

use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion};
use tokio::sync::mpsc;

use crate::wire::ekf_status::{EKF_STATUS_REPORT_ID, EkfStatusReport, scan_ekf_status_reports};
use crate::wire::frame::{Deframer, Frame, FrameStats, MAX_FRAME_LEN};
pub use url::{ACCEPTED_FORMS, LinkUrl, LinkUrlError};

/// One received frame and when it arrived (wall clock, UNIX µs; used only to
/// map times, never written to output).
#[derive(Debug, Clone, Copy)]
pub struct Received {
    pub arrival_unix_us: u64,
    pub frame: Frame,
}

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error(transparent)]
    Url(#[from] LinkUrlError),
    #[error("{url}: {what}: {source}")]
    Io {
        url: String,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{0}: the link task has stopped")]
    Closed(String),
}

/// A serialized outgoing frame (fixed buffer: no allocation per send).
pub(crate) struct Outgoing {
    len: usize,
    buf: [u8; MAX_FRAME_LEN],
}

impl Outgoing {
    pub(crate) fn bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }
}

/// Counters shared between the transport task and the [`Link`].
#[derive(Default)]
pub(crate) struct Shared {
    stats: Mutex<FrameStats>,
    dropped_out: AtomicU64,
    connects: AtomicU64,
    /// The latest ArduPilot EKF_STATUS_REPORT and how many have arrived.
    ekf_status: Mutex<(u64, Option<EkfStatusSeen>)>,
}

/// An ArduPilot `EKF_STATUS_REPORT` (outside the common dialect the deframer
/// knows) and who sent it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfStatusSeen {
    pub sysid: u8,
    pub report: EkfStatusReport,
}

/// Bytes of the previous chunk kept so a frame cut across two reads can be
/// found (the longest MAVLink frame).
const TAIL: usize = MAX_FRAME_LEN;

/// Receive side of a transport: bytes → frames → channel.
pub(crate) struct RxSide {
    deframer: Deframer,
    pending: Vec<Received>,
    tx: mpsc::Sender<Received>,
    shared: Arc<Shared>,
    last_snapshot: Instant,
    tail: [u8; TAIL],
    tail_len: usize,
}

const CHANNEL: usize = 4096;
const SNAPSHOT_EVERY: Duration = Duration::from_millis(500);

pub(crate) fn unix_now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

impl RxSide {
    fn new(name: String, tx: mpsc::Sender<Received>, shared: Arc<Shared>) -> RxSide {
        RxSide {
            deframer: Deframer::raw(name),
            pending: Vec::with_capacity(256),
            tx,
            shared,
            last_snapshot: Instant::now(),
            tail: [0; TAIL],
            tail_len: 0,
        }
    }

    fn ekf_status_count(&self) -> u64 {
        self.deframer
            .stats()
            .unknown_ids
            .get(&EKF_STATUS_REPORT_ID)
            .copied()
            .unwrap_or(0)
    }

    /// The deframer skips ids outside the common dialect; when it has just
    /// skipped an EKF_STATUS_REPORT (about 1 Hz), find and decode it in the
    /// bytes (the previous chunk's tail included: a stream may cut a frame).
    fn pick_ekf_status(&mut self, before: u64, b: &[u8]) {
        let now = self.ekf_status_count();
        if now > before {
            let mut joined = Vec::with_capacity(self.tail_len + b.len());
            joined.extend_from_slice(&self.tail[..self.tail_len]);
            joined.extend_from_slice(b);
            let mut last = None;
            scan_ekf_status_reports(&joined, &mut |sysid, report| {
                last = Some(EkfStatusSeen { sysid, report })
            });
            if let (Some(seen), Ok(mut slot)) = (last, self.shared.ekf_status.lock()) {
                slot.0 = now;
                slot.1 = Some(seen);
            }
        }
        // Keep the last TAIL bytes of the stream.
        if b.len() >= TAIL {
            self.tail.copy_from_slice(&b[b.len() - TAIL..]);
            self.tail_len = TAIL;
        } else {
            let keep = self.tail_len.min(TAIL - b.len());
            self.tail
                .copy_within(self.tail_len - keep..self.tail_len, 0);
            self.tail[keep..keep + b.len()].copy_from_slice(b);
            self.tail_len = keep + b.len();
        }
    }

    /// Deframe `b`; the frames wait in `pending`.
    fn deframe(&mut self, b: &[u8]) {
        let arrival_unix_us = unix_now_us();
        let before = self.ekf_status_count();
        let RxSide {
            deframer, pending, ..
        } = self;
        deframer.push(b, &mut |r| {
            pending.push(Received {
                arrival_unix_us,
                frame: r.frame,
            })
        });
        self.pick_ekf_status(before, b);
        if self.last_snapshot.elapsed() >= SNAPSHOT_EVERY {
            self.snapshot();
        }
    }

    fn snapshot(&mut self) {
        self.last_snapshot = Instant::now();
        if let Ok(mut s) = self.shared.stats.lock() {
            s.clone_from(self.deframer.stats());
        }
    }

    /// The stream broke (reconnect): a partial frame is a truncated tail.
    fn stream_ended(&mut self) {
        let arrival_unix_us = unix_now_us();
        let RxSide {
            deframer, pending, ..
        } = self;
        deframer.finish(&mut |r| {
            pending.push(Received {
                arrival_unix_us,
                frame: r.frame,
            })
        });
        self.snapshot();
    }

    /// Hand pending frames to the [`Link`]; false when it is gone.
    async fn flush(&mut self) -> bool {
        for r in self.pending.drain(..) {
            if self.tx.send(r).await.is_err() {
                return false;
            }
        }
        true
    }

    fn flush_blocking(&mut self) -> bool {
        for r in self.pending.drain(..) {
            if self.tx.blocking_send(r).is_err() {
                return false;
            }
        }
        true
    }
}

/// Retry delays: 0.1 s doubling to 5 s, reset after a success.
pub(crate) struct Backoff(Duration);

impl Backoff {
    pub(crate) fn new() -> Backoff {
        Backoff(Duration::from_millis(100))
    }
    pub(crate) fn next(&mut self) -> Duration {
        let d = self.0;
        self.0 = (self.0 * 2).min(Duration::from_secs(5));
        d
    }
    pub(crate) fn reset(&mut self) {
        self.0 = Duration::from_millis(100);
    }
}

/// An open link. See the module docs.
pub struct Link {
    url: LinkUrl,
    rx: mpsc::Receiver<Received>,
    out: mpsc::Sender<Outgoing>,
    sysid: u8,
    compid: u8,
    seq: u8,
    shared: Arc<Shared>,
    local_addr: Option<SocketAddr>,
}

impl Link {
    /// Open `url`; our frames go out as `sysid`/`compid` (e.g. 1/191, the
    /// MAV_COMP_ID_ONBOARD_COMPUTER range). UDP binds now (an error names the
    /// address); TCP and serial connect in the background and keep retrying.
    pub async fn open(url: &LinkUrl, sysid: u8, compid: u8) -> Result<Link, LinkError> {
        let (in_tx, rx) = mpsc::channel(CHANNEL);
        let (out, out_rx) = mpsc::channel(64);
        let shared = Arc::new(Shared::default());
        let rxs = RxSide::new(url.to_string(), in_tx, shared.clone());
        let local_addr = match url {
            LinkUrl::UdpIn(addr) => Some(udp::spawn_in(url, *addr, rxs, out_rx).await?),
            LinkUrl::UdpOut(target) => Some(udp::spawn_out(url, target, rxs, out_rx).await?),
            LinkUrl::TcpOut(target) => {
                tcp::spawn(url, target.clone(), rxs, out_rx);
                None
            }
            LinkUrl::Serial { device, baud } => {
                serial::spawn(url, device.clone(), *baud, rxs, out_rx);
                None
            }
        };
        Ok(Link {
            url: url.clone(),
            rx,
            out,
            sysid,
            compid,
            seq: 0,
            shared,
            local_addr,
        })
    }

    /// The next frame; `None` when the transport task has stopped.
    pub async fn recv(&mut self) -> Option<Received> {
        self.rx.recv().await
    }

    /// Send `msg` as MAVLink 2 from our sysid/compid. Never blocks: when the
    /// transport is not connected (or its queue is full) the frame is
    /// dropped and counted ([`Link::dropped_outgoing`]).
    pub fn send(&mut self, msg: &MavMessage) -> Result<(), LinkError> {
        let mut o = Outgoing {
            len: 0,
            buf: [0; MAX_FRAME_LEN],
        };
        let h = MavHeader {
            system_id: self.sysid as u32,
            component_id: self.compid,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        let mut w: &mut [u8] = &mut o.buf;
        let n = mavlink::write_versioned_msg(&mut w, MavlinkVersion::V2, h, msg).map_err(|e| {
            LinkError::Io {
                url: self.url.to_string(),
                what: "cannot serialize",
                source: std::io::Error::other(e.to_string()),
            }
        })?;
        o.len = n;
        match self.out.try_send(o) {
            Ok(()) => Ok(()),
            Err(mpsc::error::TrySendError::Full(_)) => {
                self.shared.dropped_out.fetch_add(1, Ordering::Relaxed);
                Ok(())
            }
            Err(mpsc::error::TrySendError::Closed(_)) => {
                Err(LinkError::Closed(self.url.to_string()))
            }
        }
    }

    pub fn url(&self) -> &LinkUrl {
        &self.url
    }

    /// The bound local address (UDP links), e.g. to learn the port of `udpin:…:0`.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.local_addr
    }

    /// The deframer's counters (refreshed twice a second and on reconnect).
    pub fn frame_stats(&self) -> FrameStats {
        self.shared
            .stats
            .lock()
            .map(|s| s.clone())
            .unwrap_or_default()
    }

    /// Outgoing frames dropped because the peer was unknown or disconnected.
    pub fn dropped_outgoing(&self) -> u64 {
        self.shared.dropped_out.load(Ordering::Relaxed)
    }

    /// The latest ArduPilot `EKF_STATUS_REPORT` and how many arrived so far.
    pub fn ekf_status_report(&self) -> (u64, Option<EkfStatusSeen>) {
        self.shared
            .ekf_status
            .lock()
            .map(|s| *s)
            .unwrap_or((0, None))
    }

    /// Successful (re)connections so far (TCP and serial).
    pub fn connects(&self) -> u64 {
        self.shared.connects.load(Ordering::Relaxed)
    }
}

/// A serial port `mavnav ports` lists.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PortInfo {
    pub name: String,
    /// "USB 2dae:1058 CubeOrange" / "PCI" / "Bluetooth" / "unknown".
    pub description: String,
}

/// The serial ports of this machine (sorted by name).
pub fn list_ports() -> Result<Vec<PortInfo>, serialport::Error> {
    let mut v: Vec<PortInfo> = serialport::available_ports()?
        .into_iter()
        .map(|p| {
            let description = match p.port_type {
                serialport::SerialPortType::UsbPort(u) => {
                    let mut s = format!("USB {:04x}:{:04x}", u.vid, u.pid);
                    for part in [u.manufacturer, u.product].into_iter().flatten() {
                        s.push(' ');
                        s.push_str(&part);
                    }
                    s
                }
                serialport::SerialPortType::PciPort => "PCI".to_string(),
                serialport::SerialPortType::BluetoothPort => "Bluetooth".to_string(),
                serialport::SerialPortType::Unknown => "unknown".to_string(),
            };
            PortInfo {
                name: p.port_name,
                description,
            }
        })
        .collect();
    v.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{HEARTBEAT_DATA, MavMessage};

    fn heartbeat(seq: u8) -> Vec<u8> {
        let mut v = vec![];
        let h = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        };
        crate::wire::frame::encode_frame(
            MavlinkVersion::V2,
            h,
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
            &mut v,
        );
        v
    }

    /// An EKF_STATUS_REPORT frame from system 1 (flags 0x1f, position ratio 0.25).
    fn ekf_status() -> Vec<u8> {
        let mut p = vec![];
        for r in [0.1f32, 0.25, 0.3, 0.05, 0.0] {
            p.extend_from_slice(&r.to_le_bytes());
        }
        p.extend_from_slice(&0x1fu16.to_le_bytes());
        let mut f = vec![0xFD, p.len() as u8, 0, 0, 7, 1, 1, 193, 0, 0];
        f.extend_from_slice(&p);
        let crc = mavlink::calculate_crc(
            &f[1..],
            crate::wire::ekf_status::EKF_STATUS_REPORT_CRC_EXTRA,
        );
        f.extend_from_slice(&crc.to_le_bytes());
        f
    }

    /// The report is found however a stream cuts it, and the common-dialect
    /// frames around it still go through.
    #[test]
    fn ekf_status_report_is_picked_up_across_any_chunking() {
        let mut stream = heartbeat(0);
        stream.extend_from_slice(&ekf_status());
        stream.extend_from_slice(&heartbeat(1));
        for chunk in 1..=stream.len() {
            let (tx, _rx) = mpsc::channel(16);
            let shared = Arc::new(Shared::default());
            let mut side = RxSide::new("test".into(), tx, shared.clone());
            for c in stream.chunks(chunk) {
                side.deframe(c);
            }
            let (n, seen) = *shared.ekf_status.lock().unwrap();
            assert_eq!(n, 1, "chunk {chunk}");
            let seen = seen.expect("decoded");
            assert_eq!(seen.sysid, 1);
            assert_eq!(seen.report.flags, 0x1f);
            assert_eq!(seen.report.pos_horiz_variance, 0.25);
            // Both heartbeats wait for the transport task's flush.
            assert_eq!(side.pending.len(), 2, "chunk {chunk}");
        }
    }
}
