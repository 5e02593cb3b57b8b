//! Live MAVLink transports behind one [`Link`] API: frames in (with their
//! arrival time), our messages out (with our own sysid/compid).
//!
//! One file per transport, picked by the connection string ([`LinkUrl`]):
//! - `udpin:` listens and replies to the address the autopilot's packets come
//!   from (sends before the first packet are dropped, counted, logged once);
//! - `udpout:` sends to a fixed address and receives on our ephemeral port;
//! - `tcpout:` connects, and reconnects by itself with back-off;
//! - `serial:` opens the device on a blocking thread feeding the tokio
//!   channel, and reopens it with back-off when it goes away.
//!
//! Every transport runs the same streaming deframer (`transport`), so
//! partial frames are kept across reads and garbage/CRC failures are
//! counted, never fatal. State changes (connected, lost, retrying) are
//! logged once each, not per retry.
//!
//! One message outside the common dialect is read too: ArduPilot's
//! `EKF_STATUS_REPORT` (#193), decoded by `crate::wire::ekf_status` from the
//! bytes the deframer skipped, and kept as the latest value
//! ([`Link::ekf_status_report`]).

mod serial;
mod tcp;
mod transport;
mod udp;
pub mod url;

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion};
use tokio::sync::mpsc;

use crate::wire::frame::{FrameStats, MAX_FRAME_LEN};
use transport::{CHANNEL, Outgoing, RxSide, Shared};
pub use transport::{EkfStatusSeen, LinkError, Received};
pub use url::{ACCEPTED_FORMS, LinkUrl, LinkUrlError};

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
