//! `serial`: a blocking thread owns the port (the `serialport` crate), feeds
//! frames into the tokio channel and writes our outgoing frames between
//! reads. When the device goes away (USB unplugged, autopilot rebooting), it
//! is reopened with back-off; each state change is logged once.

use std::io::{ErrorKind, Read, Write};
use std::sync::atomic::Ordering;
use std::time::Duration;

use tokio::sync::mpsc;
use tokio::sync::mpsc::error::TryRecvError;

use super::transport::{Backoff, Outgoing, RxSide};
use super::url::LinkUrl;

/// Read timeout: also the longest an outgoing frame waits.
const READ_TIMEOUT: Duration = Duration::from_millis(10);

pub(super) fn spawn(
    url: &LinkUrl,
    device: String,
    baud: u32,
    rx: RxSide,
    out: mpsc::Receiver<Outgoing>,
) {
    let url = url.to_string();
    let spawned = std::thread::Builder::new()
        .name(format!("serial {device}"))
        .spawn(move || run(url, device, baud, rx, out));
    if let Err(e) = spawned {
        tracing::error!("cannot start the serial thread: {e}");
    }
}

fn run(url: String, device: String, baud: u32, mut rx: RxSide, mut out: mpsc::Receiver<Outgoing>) {
    let mut backoff = Backoff::new();
    let mut failing_logged = false;
    let mut buf = vec![0u8; 4096];
    loop {
        let mut port = match serialport::new(&device, baud).timeout(READ_TIMEOUT).open() {
            Ok(p) => p,
            Err(e) => {
                if !failing_logged {
                    failing_logged = true;
                    tracing::warn!(
                        "{url}: cannot open ({e}); retrying with back-off up to every 5 s (run `mavnav ports` to list devices)"
                    );
                }
                std::thread::sleep(backoff.next());
                // Drop what queued up meanwhile; stop when the Link is gone.
                loop {
                    match out.try_recv() {
                        Ok(_) => {
                            rx.shared.dropped_out.fetch_add(1, Ordering::Relaxed);
                        }
                        Err(TryRecvError::Empty) => break,
                        Err(TryRecvError::Disconnected) => return,
                    }
                }
                if rx.tx.is_closed() {
                    return;
                }
                continue;
            }
        };
        failing_logged = false;
        backoff.reset();
        rx.shared.connects.fetch_add(1, Ordering::Relaxed);
        tracing::info!("{url}: opened");
        let reason = 'conn: loop {
            match port.read(&mut buf) {
                Ok(0) => {}
                Ok(n) => {
                    rx.deframe(&buf[..n]);
                    if !rx.flush_blocking() {
                        return;
                    }
                }
                Err(e) if e.kind() == ErrorKind::TimedOut || e.kind() == ErrorKind::Interrupted => {
                }
                Err(e) => break e.to_string(),
            }
            loop {
                match out.try_recv() {
                    Ok(o) => {
                        if let Err(e) = port.write_all(o.bytes()) {
                            rx.shared.dropped_out.fetch_add(1, Ordering::Relaxed);
                            break 'conn e.to_string();
                        }
                    }
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => return,
                }
            }
        };
        rx.stream_ended();
        if !rx.flush_blocking() {
            return;
        }
        tracing::warn!("{url}: device lost ({reason}); reopening with back-off");
    }
}
