//! The autopilot's outgoing frames: encoded with its sequence counter,
//! counted in its stats, handed to the sink as `(scenario time, bytes)`.

use mavlink::Message;
use mavlink::dialects::common::MavMessage;

use super::stats::AutopilotStats;
use crate::wire::{FrameWriter, Outbox};

/// The encoder and its buffer.
#[derive(Debug, Clone)]
pub struct Sender {
    writer: FrameWriter,
    buf: Vec<u8>,
}

impl Sender {
    /// A fresh sequence counter.
    pub fn new() -> Sender {
        Sender {
            writer: FrameWriter::default(),
            buf: Vec::with_capacity(300),
        }
    }

    /// Restart the sequence (a reboot).
    pub fn reset(&mut self) {
        self.writer.reset();
    }

    /// The outbox at scenario time `t_s`: frames to `out`, counted in `stats`.
    pub fn at<'a, F: FnMut(f64, &[u8])>(
        &'a mut self,
        stats: &'a mut AutopilotStats,
        t_s: f64,
        out: &'a mut F,
    ) -> Out<'a, F> {
        Out {
            sender: self,
            stats,
            t_s,
            out,
        }
    }
}

/// The outbox at one moment.
pub struct Out<'a, F> {
    sender: &'a mut Sender,
    stats: &'a mut AutopilotStats,
    t_s: f64,
    out: &'a mut F,
}

impl<F: FnMut(f64, &[u8])> Out<'_, F> {
    /// Count the frame in the buffer as `name` and hand it on.
    fn flush(&mut self, name: &'static str) {
        let buf = &self.sender.buf;
        *self.stats.sent_by_name.entry(name).or_default() += 1;
        self.stats.frames_sent += 1;
        self.stats.bytes_sent += buf.len() as u64;
        (self.out)(self.t_s, buf);
    }
}

impl<F: FnMut(f64, &[u8])> Outbox for Out<'_, F> {
    fn send(&mut self, msg: &MavMessage) {
        self.sender.buf.clear();
        self.sender.writer.encode_into(msg, &mut self.sender.buf);
        self.flush(msg.message_name());
    }

    fn send_raw(&mut self, name: &'static str, msgid: u32, crc_extra: u8, payload: &[u8]) {
        let s = &mut *self.sender;
        s.buf.clear();
        s.writer
            .encode_raw_into(msgid, crc_extra, payload, &mut s.buf);
        self.flush(name);
    }
}
