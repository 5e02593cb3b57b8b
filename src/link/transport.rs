//! What every transport task shares with the [`Link`](super::Link): the
//! frames received, the frames to send, the counters, the receive side
//! (bytes → frames → channel, with ArduPilot's `EKF_STATUS_REPORT` picked
//! from the bytes the deframer skipped), the retry back-off and the errors.

use std::sync::atomic::AtomicU64;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use tokio::sync::mpsc;

use super::url::LinkUrlError;
use crate::wire::ekf_status::{EKF_STATUS_REPORT_ID, EkfStatusReport, scan_ekf_status_reports};
use crate::wire::frame::{Deframer, Frame, FrameStats, MAX_FRAME_LEN};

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
    pub(super) len: usize,
    pub(super) buf: [u8; MAX_FRAME_LEN],
}

impl Outgoing {
    pub(crate) fn bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }
}

/// Counters shared between the transport task and the [`Link`].
#[derive(Default)]
pub(crate) struct Shared {
    pub(super) stats: Mutex<FrameStats>,
    pub(super) dropped_out: AtomicU64,
    pub(super) connects: AtomicU64,
    /// The latest ArduPilot EKF_STATUS_REPORT and how many have arrived.
    pub(super) ekf_status: Mutex<(u64, Option<EkfStatusSeen>)>,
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
    pub(super) deframer: Deframer,
    pub(super) pending: Vec<Received>,
    pub(super) tx: mpsc::Sender<Received>,
    pub(super) shared: Arc<Shared>,
    pub(super) last_snapshot: Instant,
    pub(super) tail: [u8; TAIL],
    pub(super) tail_len: usize,
}

pub(super) const CHANNEL: usize = 4096;
const SNAPSHOT_EVERY: Duration = Duration::from_millis(500);

pub(crate) fn unix_now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

impl RxSide {
    pub(super) fn new(name: String, tx: mpsc::Sender<Received>, shared: Arc<Shared>) -> RxSide {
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
    pub(super) fn deframe(&mut self, b: &[u8]) {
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
    pub(super) fn stream_ended(&mut self) {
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
    pub(super) async fn flush(&mut self) -> bool {
        for r in self.pending.drain(..) {
            if self.tx.send(r).await.is_err() {
                return false;
            }
        }
        true
    }

    pub(super) fn flush_blocking(&mut self) -> bool {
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

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{HEARTBEAT_DATA, MavMessage};
    use mavlink::{MavHeader, MavlinkVersion};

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
