//! The link between the autopilot and the companion, as a shaper of frames in
//! time: each frame enters at its send time and leaves at its arrival time,
//! after the scripted link faults (loss, duplication, reordering, delay
//! jitter) with their own seeded random stream. Used the same way for
//! recording (the tlog holds what arrived, stamped at arrival) and live UDP.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::faults::Fault;
use crate::sensors::{Stream, rng};

/// What the link did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Frames that entered.
    pub frames_in: u64,
    /// Frames lost.
    pub lost: u64,
    /// Extra copies sent.
    pub duplicated: u64,
    /// Frames held back behind later ones.
    pub reordered: u64,
    /// Frames delayed by jitter.
    pub delayed: u64,
}

/// Frames in flight.
#[derive(Debug)]
pub struct LinkShaper {
    faults: Vec<Fault>,
    rng: ChaCha8Rng,
    queue: BinaryHeap<Reverse<(u64, u64, Vec<u8>)>>,
    held: VecDeque<(u32, Vec<u8>)>,
    seq: u64,
    last_fifo_arrival_ns: u64,
    /// Counters.
    pub stats: LinkStats,
}

fn ns(t_s: f64) -> u64 {
    (t_s.max(0.0) * 1e9).round() as u64
}

impl LinkShaper {
    /// A link with the link faults among `faults`.
    pub fn new(faults: &[Fault], seed: u64) -> Self {
        let faults = faults
            .iter()
            .filter(|f| {
                matches!(
                    f,
                    Fault::PacketLoss { .. }
                        | Fault::Duplication { .. }
                        | Fault::Reorder { .. }
                        | Fault::DelayJitter { .. }
                )
            })
            .cloned()
            .collect();
        Self {
            faults,
            rng: rng(seed, Stream::Link),
            queue: BinaryHeap::new(),
            held: VecDeque::new(),
            seq: 0,
            last_fifo_arrival_ns: 0,
            stats: LinkStats::default(),
        }
    }

    fn enqueue(&mut self, arrival_ns: u64, bytes: Vec<u8>) {
        self.seq += 1;
        self.queue.push(Reverse((arrival_ns, self.seq, bytes)));
    }

    /// A frame sent at scenario time `t_s`.
    pub fn push(&mut self, t_s: f64, bytes: &[u8]) {
        self.stats.frames_in += 1;
        let (mut loss, mut dup, mut reorder, mut jitter) = (0.0, 0.0, None, 0.0);
        for f in self.faults.iter().filter(|f| f.active(t_s)) {
            match *f {
                Fault::PacketLoss { probability, .. } => loss = f64::max(loss, probability),
                Fault::Duplication { probability, .. } => dup = f64::max(dup, probability),
                Fault::Reorder {
                    probability, depth, ..
                } => reorder = Some((probability, depth.max(1))),
                Fault::DelayJitter { max_ms, .. } => jitter = f64::max(jitter, max_ms),
                _ => {}
            }
        }
        let mut arrival = ns(t_s);
        if jitter > 0.0 {
            arrival += ns(self.rng.random_range(0.0..=jitter) * 1e-3);
            self.stats.delayed += 1;
        }
        // The link is a FIFO except where reordering is scripted.
        arrival = arrival.max(self.last_fifo_arrival_ns);
        self.last_fifo_arrival_ns = arrival;
        if loss > 0.0 && self.rng.random_bool(loss) {
            self.stats.lost += 1;
            return;
        }
        if let Some((p, depth)) = reorder
            && self.rng.random_bool(p)
        {
            self.stats.reordered += 1;
            self.held.push_back((depth, bytes.to_vec()));
            return;
        }
        self.enqueue(arrival, bytes.to_vec());
        if dup > 0.0 && self.rng.random_bool(dup) {
            self.stats.duplicated += 1;
            self.enqueue(arrival, bytes.to_vec());
        }
        // Held frames leave after `depth` later frames.
        for h in self.held.iter_mut() {
            h.0 -= 1;
        }
        while self.held.front().is_some_and(|h| h.0 == 0) {
            if let Some((_, b)) = self.held.pop_front() {
                self.enqueue(arrival, b);
            }
        }
    }

    /// Arrival time of the next frame, s.
    pub fn next_arrival_s(&self) -> Option<f64> {
        self.queue.peek().map(|Reverse((a, _, _))| *a as f64 * 1e-9)
    }

    /// The next frame that has arrived by `t_s`: `(arrival_s, bytes)`.
    pub fn pop_due(&mut self, t_s: f64) -> Option<(f64, Vec<u8>)> {
        if self
            .queue
            .peek()
            .is_some_and(|Reverse((a, _, _))| *a <= ns(t_s))
        {
            self.queue
                .pop()
                .map(|Reverse((a, _, b))| (a as f64 * 1e-9, b))
        } else {
            None
        }
    }

    /// Release everything still held or queued (end of a recording).
    pub fn flush(&mut self) -> Vec<(f64, Vec<u8>)> {
        let last = self.last_fifo_arrival_ns;
        while let Some((_, b)) = self.held.pop_front() {
            self.enqueue(last, b);
        }
        let mut out = Vec::with_capacity(self.queue.len());
        while let Some(Reverse((a, _, b))) = self.queue.pop() {
            out.push((a as f64 * 1e-9, b));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(faults: &[Fault]) -> (Vec<u8>, LinkStats) {
        let mut l = LinkShaper::new(faults, 5);
        let mut got = vec![];
        for i in 0..=255u8 {
            l.push(i as f64 * 0.01, &[i]);
            while let Some((_, b)) = l.pop_due(i as f64 * 0.01) {
                got.push(b[0]);
            }
        }
        got.extend(l.flush().into_iter().map(|(_, b)| b[0]));
        (got, l.stats)
    }

    #[test]
    fn clean_link_passes_everything_in_order() {
        let (got, s) = run(&[]);
        assert_eq!(got, (0..=255).collect::<Vec<u8>>());
        assert_eq!(s.lost + s.duplicated + s.reordered, 0);
    }

    #[test]
    fn faults_act_only_inside_their_window() {
        let w = |p| (0.5, 1.5, p);
        let (s, e, p) = w(0.3);
        let (got, st) = run(&[Fault::PacketLoss {
            start_s: s,
            end_s: e,
            probability: p,
        }]);
        assert!(st.lost > 10 && st.lost < 60, "{}", st.lost);
        assert_eq!(got.len() as u64, 256 - st.lost);
        assert!(
            got.iter()
                .all(|&b| (50..150).contains(&b) || got.contains(&b))
        );
        assert!((0..50u8).all(|b| got.contains(&b)) && (150..=255u8).all(|b| got.contains(&b)));

        let (got, st) = run(&[Fault::Duplication {
            start_s: 0.0,
            end_s: 3.0,
            probability: 0.5,
        }]);
        assert_eq!(got.len() as u64, 256 + st.duplicated);
        assert!(st.duplicated > 60);

        let (got, st) = run(&[Fault::Reorder {
            start_s: 0.0,
            end_s: 3.0,
            probability: 0.2,
            depth: 2,
        }]);
        assert_eq!(got.len(), 256);
        assert!(st.reordered > 20);
        assert!(got.windows(2).any(|w| w[0] > w[1]));

        let (got, st) = run(&[Fault::DelayJitter {
            start_s: 0.0,
            end_s: 3.0,
            max_ms: 50.0,
        }]);
        assert_eq!(
            got,
            (0..=255).collect::<Vec<u8>>(),
            "jitter keeps FIFO order"
        );
        assert_eq!(st.delayed, 256);
    }
}
