//! `tcpout`: connect to the autopilot (or SITL, mavlink-router), and when the
//! peer goes away, reconnect with back-off. Each state change is logged once.

use std::sync::atomic::Ordering;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio::sync::mpsc;

use super::transport::{Backoff, Outgoing, RxSide};
use super::url::LinkUrl;

pub(super) fn spawn(url: &LinkUrl, target: String, rx: RxSide, out: mpsc::Receiver<Outgoing>) {
    tokio::spawn(run(url.to_string(), target, rx, out));
}

async fn run(url: String, target: String, mut rx: RxSide, mut out: mpsc::Receiver<Outgoing>) {
    let mut backoff = Backoff::new();
    let mut buf = vec![0u8; 16 * 1024];
    let mut failing_logged = false;
    loop {
        let mut stream = match TcpStream::connect(&target).await {
            Ok(s) => s,
            Err(e) => {
                if !failing_logged {
                    failing_logged = true;
                    tracing::warn!(
                        "{url}: cannot connect ({e}); retrying with back-off up to every 5 s"
                    );
                }
                let wait = backoff.next();
                // Keep draining outgoing frames while disconnected (dropped, counted).
                let sleep = tokio::time::sleep(wait);
                tokio::pin!(sleep);
                loop {
                    tokio::select! {
                        _ = &mut sleep => break,
                        o = out.recv() => match o {
                            Some(_) => { rx.shared.dropped_out.fetch_add(1, Ordering::Relaxed); }
                            None => return,
                        },
                    }
                }
                if rx.tx.is_closed() {
                    return;
                }
                continue;
            }
        };
        let _ = stream.set_nodelay(true);
        failing_logged = false;
        backoff.reset();
        rx.shared.connects.fetch_add(1, Ordering::Relaxed);
        tracing::info!("{url}: connected");
        let reason = loop {
            tokio::select! {
                r = stream.read(&mut buf) => match r {
                    Ok(0) => break "closed by the peer".to_string(),
                    Ok(n) => {
                        rx.deframe(&buf[..n]);
                        if !rx.flush().await {
                            return;
                        }
                    }
                    Err(e) => break e.to_string(),
                },
                o = out.recv() => match o {
                    Some(o) => {
                        if let Err(e) = stream.write_all(o.bytes()).await {
                            rx.shared.dropped_out.fetch_add(1, Ordering::Relaxed);
                            break e.to_string();
                        }
                    }
                    None => return,
                },
            }
        };
        rx.stream_ended();
        if !rx.flush().await {
            return;
        }
        tracing::warn!("{url}: connection lost ({reason}); reconnecting with back-off");
    }
}
