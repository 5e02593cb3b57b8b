//! UDP transports. `udpin` answers whoever sent the last packet (the
//! autopilot or a router in front of it); `udpout` talks to one fixed address.

use std::net::SocketAddr;
use std::sync::atomic::Ordering;

use tokio::net::UdpSocket;
use tokio::sync::mpsc;

use super::{LinkError, LinkUrl, Outgoing, RxSide};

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

/// `fixed_peer`: udpout's target; `None` (udpin): reply to the latest sender.
async fn run(
    url: String,
    sock: UdpSocket,
    fixed_peer: Option<SocketAddr>,
    mut rx: RxSide,
    mut out: mpsc::Receiver<Outgoing>,
) {
    let mut buf = vec![0u8; DATAGRAM];
    let mut peer = fixed_peer;
    let mut warned_no_peer = false;
    loop {
        tokio::select! {
            r = sock.recv_from(&mut buf) => match r {
                Ok((n, from)) => {
                    if fixed_peer.is_none() && peer != Some(from) {
                        tracing::info!("{url}: autopilot packets come from {from}; replying there");
                        peer = Some(from);
                    }
                    rx.deframe(&buf[..n]);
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
