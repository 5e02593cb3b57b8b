//! UDP transports. `udpin` answers whoever sent the last packet (the
//! autopilot or a router in front of it); `udpout` talks to one fixed address.

use std::net::SocketAddr;
use std::sync::atomic::Ordering;

use tokio::net::UdpSocket;
use tokio::sync::mpsc;

use super::transport::{LinkError, Outgoing, RxSide};
use super::url::LinkUrl;
use crate::wire::heartbeat::is_autopilot_heartbeat;

const DATAGRAM: usize = 65_536;

pub(super) async fn spawn_in(
    url: &LinkUrl,
    addr: SocketAddr,
    rx: RxSide,
    out: mpsc::Receiver<Outgoing>,
) -> Result<SocketAddr, LinkError> {
    let sock = UdpSocket::bind(addr)
        .await
        .map_err(|source| LinkError::Io {
            url: url.to_string(),
            what: "cannot listen",
            source,
        })?;
    let local = sock.local_addr().map_err(|source| LinkError::Io {
        url: url.to_string(),
        what: "no local address",
        source,
    })?;
    tracing::info!("{url}: listening on {local}");
    tokio::spawn(run(url.to_string(), sock, None, rx, out));
    Ok(local)
}

pub(super) async fn spawn_out(
    url: &LinkUrl,
    target: &str,
    rx: RxSide,
    out: mpsc::Receiver<Outgoing>,
) -> Result<SocketAddr, LinkError> {
    let io = |what, source| LinkError::Io {
        url: url.to_string(),
        what,
        source,
    };
    let peer = tokio::net::lookup_host(target)
        .await
        .map_err(|e| io("cannot resolve", e))?
        .next()
        .ok_or_else(|| io("cannot resolve", std::io::Error::other("no address")))?;
    let any: SocketAddr = if peer.is_ipv4() {
        "0.0.0.0:0".parse().unwrap()
    } else {
        "[::]:0".parse().unwrap()
    };
    let sock = UdpSocket::bind(any)
        .await
        .map_err(|e| io("cannot bind", e))?;
    let local = sock.local_addr().map_err(|e| io("no local address", e))?;
    tracing::info!("{url}: sending to {peer} from {local}");
    tokio::spawn(run(url.to_string(), sock, Some(peer), rx, out));
    Ok(local)
}

/// `fixed_peer`: udpout's target. `None` (udpin): reply to where the
/// autopilot's packets come from — the sender of the first autopilot
/// HEARTBEAT, then of any packet carrying that system's frames (so a ground
/// station sending to the same port does not steal the replies). Until an
/// autopilot is heard, the latest sender.
async fn run(
    url: String,
    sock: UdpSocket,
    fixed_peer: Option<SocketAddr>,
    mut rx: RxSide,
    mut out: mpsc::Receiver<Outgoing>,
) {
    let mut buf = vec![0u8; DATAGRAM];
    let mut peer = fixed_peer;
    let mut autopilot: Option<u8> = None;
    let mut warned_no_peer = false;
    loop {
        tokio::select! {
            r = sock.recv_from(&mut buf) => match r {
                Ok((n, from)) => {
                    rx.deframe(&buf[..n]);
                    if fixed_peer.is_none() {
                        if autopilot.is_none() {
                            autopilot = rx.pending.iter().find(|r| is_autopilot_heartbeat(&r.frame)).map(|r| r.frame.sysid);
                        }
                        let from_autopilot = match autopilot {
                            Some(id) => rx.pending.iter().any(|r| r.frame.sysid == id),
                            None => true,
                        };
                        if from_autopilot && peer != Some(from) {
                            tracing::info!("{url}: autopilot packets come from {from}; replying there");
                            peer = Some(from);
                        }
                    }
                    if !rx.flush().await {
                        return;
                    }
                }
                // E.g. ICMP port unreachable after a send (Linux reports it on the next recv).
                Err(e) => tracing::debug!("{url}: receive error: {e}"),
            },
            o = out.recv() => {
                let Some(o) = o else { return };
                match peer {
                    Some(p) => {
                        if let Err(e) = sock.send_to(o.bytes(), p).await {
                            tracing::debug!("{url}: send to {p} failed: {e}");
                            rx.shared.dropped_out.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                    None => {
                        rx.shared.dropped_out.fetch_add(1, Ordering::Relaxed);
                        if !warned_no_peer {
                            warned_no_peer = true;
                            tracing::warn!("{url}: nothing received yet, so no address to reply to; outgoing frames are dropped (counted) until the autopilot is heard");
                        }
                    }
                }
            }
        }
    }
}
