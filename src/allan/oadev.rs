//! Streaming overlapping Allan deviation on octave-spaced cluster sizes, for
//! any number of channels sampled together (3 gyro axes + 3 accel axes, …).
//!
//! For a rate signal `y_k` sampled every `τ0`, the phase (integrated signal)
//! is `x_i = τ0 Σ_{j<i} y_j` and the overlapping Allan variance at
//! `τ = m τ0` is (IEEE Std 952-1997 Annex C; Riley, *Handbook of Frequency
//! Stability Analysis*, NIST SP 1065, eq. 14)
//!
//! ```text
//! σ²(τ) = 1 / (2 τ² (n − 2m)) · Σ_{i=0}^{n−2m−1} (x_{i+2m} − 2 x_{i+m} + x_i)²
//! ```
//!
//! over the `n + 1` phase points of a record of `n` samples, i.e. `n − 2m + 1`
//! terms (we count terms; the sum runs over every start `i`, stride 1).
//!
//! Streaming: every new phase point closes exactly one new term per octave,
//! `x_h − 2 x_{h−m} + x_{h−2m}`, so it is enough to keep the last `2 m_max + 1`
//! phase points in one ring buffer per channel (shared by all octaves) and
//! one running sum of squares per octave and channel. Memory per channel is
//! `8 · (2 m_max + 1)` bytes (m_max = 2^20 → 16 MiB), and the ring only grows
//! to that size when the record is long enough to need it. Cost per sample
//! and channel: one term per octave (~20 multiply-adds at 1 kHz for τ up to
//! 17 min). The ring grows by doubling (a handful of allocations per record);
//! once grown the per-sample path allocates nothing.
//!
//! Phase is accumulated in sample units (`Σ y`, without `τ0`) after removing
//! the first sample's value (`offset`), so a large constant (gravity on an
//! accelerometer axis) does not eat the f64 precision of the running sum over
//! hours; neither changes the second differences.
//!
//! Gaps: [`OverlappingAdev::break_segment`] starts a new segment; a term is only
//! counted when its three phase points lie in the same segment, so no term
//! spans a gap (short gaps are filled upstream, see `intake`).

/// The streaming estimator. `C` is fixed at construction (channel count).
#[derive(Debug, Clone)]
pub struct OverlappingAdev {
    channels: usize,
    /// Octave exponents: m = 2^k for k in 0..octaves.
    octaves: usize,
    /// Ring of the last phase points, channel-interleaved: `ring[slot * channels + c]`.
    ring: Vec<f64>,
    /// Ring capacity in phase points once fully grown (`2 m_max + 1`).
    ring_cap_points: usize,
    /// Current ring length in phase points (grows up to `ring_cap_points`).
    ring_points: usize,
    /// Running phase per channel (sample units, offset removed).
    phase: Vec<f64>,
    /// First sample per channel, subtracted before accumulating.
    offset: Vec<f64>,
    /// Σ of squared second differences, `sums[k * channels + c]`.
    sums: Vec<f64>,
    /// Number of terms per octave (same for all channels).
    terms: Vec<u64>,
    /// Index of the newest phase point (0 = the point before the first sample).
    head: u64,
    /// Index of the first phase point of the current segment.
    segment_start: u64,
    samples: u64,
    started: bool,
}

/// One octave of the result.
#[derive(Debug, Clone, PartialEq)]
pub struct AdevPoint {
    /// Cluster size, samples.
    pub m: u64,
    /// Averaging time τ = m·τ0, s.
    pub tau_s: f64,
    /// Number of overlapping terms (second differences) summed.
    pub n_terms: u64,
    /// Allan deviation per channel, in the channel's unit.
    pub adev: Vec<f64>,
}

impl OverlappingAdev {
    /// An estimator for `channels` channels and cluster sizes `m = 1, 2, 4, …, ≤ m_max`.
    pub fn new(channels: usize, m_max: u64) -> OverlappingAdev {
        assert!(channels > 0, "at least one channel");
        let m_max = m_max.max(1);
        let octaves = (63 - m_max.leading_zeros()) as usize + 1;
        let m_top = 1u64 << (octaves - 1);
        let ring_cap_points = (2 * m_top + 1) as usize;
        let initial = ring_cap_points.min(1024);
        OverlappingAdev {
            channels,
            octaves,
            ring: vec![0.0; initial * channels],
            ring_cap_points,
            ring_points: initial,
            phase: vec![0.0; channels],
            offset: vec![0.0; channels],
            sums: vec![0.0; octaves * channels],
            terms: vec![0; octaves],
            head: 0,
            segment_start: 0,
            samples: 0,
            started: false,
        }
    }

    /// Number of channels.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Samples pushed so far.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Largest cluster size tracked.
    pub fn m_max(&self) -> u64 {
        1u64 << (self.octaves - 1)
    }

    /// Bytes held by the phase ring now, and at most.
    pub fn ring_bytes(&self) -> (usize, usize) {
        let b = std::mem::size_of::<f64>() * self.channels;
        (self.ring_points * b, self.ring_cap_points * b)
    }

    /// Add one sample (one value per channel, `y.len() == channels`).
    #[inline]
    pub fn push(&mut self, y: &[f64]) {
        debug_assert_eq!(y.len(), self.channels);
        let ch = self.channels;
        if !self.started {
            self.offset.copy_from_slice(&y[..ch]);
            self.started = true;
            // Phase point 0 (before the first sample) is 0 in every channel.
        }
        self.samples += 1;
        self.head += 1;
        let h = self.head;
        if (h as usize) >= self.ring_points && self.ring_points < self.ring_cap_points {
            self.grow();
        }
        let len = self.ring_points as u64;
        let slot = (h % len) as usize;
        let row = &mut self.ring[slot * ch..(slot + 1) * ch];
        for (((x, r), yc), off) in self.phase.iter_mut().zip(row).zip(y).zip(&self.offset) {
            *x += yc - off;
            *r = *x;
        }
        // One new term per octave whose 2m-span fits inside the segment.
        let avail = h - self.segment_start;
        for k in 0..self.octaves {
            let m = 1u64 << k;
            if 2 * m > avail {
                break;
            }
            // m < 2m < len: one conditional wrap instead of a division.
            let s1 = wrap_back(slot, m as usize, len as usize);
            let s2 = wrap_back(slot, 2 * m as usize, len as usize);
            let row = &mut self.sums[k * ch..(k + 1) * ch];
            for (c, acc) in row.iter_mut().enumerate() {
                let d = self.ring[slot * ch + c] - 2.0 * self.ring[s1 * ch + c]
                    + self.ring[s2 * ch + c];
                *acc += d * d;
            }
            self.terms[k] += 1;
        }
    }

    /// Start a new segment: no term will combine phase points before and after
    /// this call (used at a gap too long to fill).
    pub fn break_segment(&mut self) {
        self.segment_start = self.head;
    }

    /// Double the ring (up to its cap), keeping the phase points at their
    /// slots `index mod len` for the new length.
    #[cold]
    fn grow(&mut self) {
        let old_len = self.ring_points;
        let new_len = (old_len * 2).min(self.ring_cap_points);
        let ch = self.channels;
        let mut ring = vec![0.0; new_len * ch];
        // Copy the live window (at most old_len points ending at head-1).
        let newest = self.head - 1;
        let oldest = newest.saturating_sub(old_len as u64 - 1);
        for i in oldest..=newest {
            let from = (i % old_len as u64) as usize;
            let to = (i % new_len as u64) as usize;
            ring[to * ch..(to + 1) * ch].copy_from_slice(&self.ring[from * ch..(from + 1) * ch]);
        }
        self.ring = ring;
        self.ring_points = new_len;
    }

    /// The current curve: every octave with at least `min_terms` terms.
    /// `tau0_s` is the sample period.
    pub fn curve(&self, tau0_s: f64, min_terms: u64) -> Vec<AdevPoint> {
        let ch = self.channels;
        (0..self.octaves)
            .filter(|&k| self.terms[k] >= min_terms.max(1))
            .map(|k| {
                let m = 1u64 << k;
                let n = self.terms[k] as f64;
                let mf = m as f64;
                let adev = (0..ch)
                    .map(|c| (self.sums[k * ch + c] / (2.0 * mf * mf * n)).sqrt())
                    .collect();
                AdevPoint {
                    m,
                    tau_s: mf * tau0_s,
                    n_terms: self.terms[k],
                    adev,
                }
            })
            .collect()
    }
}

/// `(slot − back) mod len` for `back < len`.
#[inline(always)]
fn wrap_back(slot: usize, back: usize, len: usize) -> usize {
    if slot >= back {
        slot - back
    } else {
        slot + len - back
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Direct (batch) overlapping ADEV of frequency data, the textbook formula.
    fn batch_oadev(y: &[f64], m: usize) -> (f64, usize) {
        let mut x = vec![0.0];
        for v in y {
            x.push(x.last().unwrap() + v);
        }
        let n = x.len() - 1;
        let mut s = 0.0;
        let mut terms = 0;
        for i in 0..=(n - 2 * m) {
            let d = x[i + 2 * m] - 2.0 * x[i + m] + x[i];
            s += d * d;
            terms += 1;
        }
        ((s / (2.0 * (m * m) as f64 * terms as f64)).sqrt(), terms)
    }

    fn lcg_series(n: usize) -> Vec<f64> {
        let mut state = 12345u64;
        (0..n)
            .map(|i| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) + 1e-4 * i as f64 + 9.81
            })
            .collect()
    }

    #[test]
    fn streaming_matches_batch_formula_across_ring_growth() {
        let y = lcg_series(5000);
        let mut est = OverlappingAdev::new(1, 1024);
        for v in &y {
            est.push(&[*v]);
        }
        let curve = est.curve(1.0, 1);
        assert_eq!(curve.len(), 11);
        for p in &curve {
            let (want, terms) = batch_oadev(&y, p.m as usize);
            assert_eq!(p.n_terms as usize, terms, "m = {}", p.m);
            assert!(
                (p.adev[0] - want).abs() <= 1e-9 * want,
                "m = {}: {} vs {}",
                p.m,
                p.adev[0],
                want
            );
        }
    }

    #[test]
    fn white_noise_adev_falls_as_one_over_sqrt_tau() {
        let y: Vec<f64> = lcg_series(1 << 16)
            .iter()
            .enumerate()
            .map(|(i, v)| v - 1e-4 * i as f64)
            .collect();
        let mut est = OverlappingAdev::new(1, 64);
        for v in &y {
            est.push(&[*v]);
        }
        let c = est.curve(1.0, 1);
        // Uniform(-0.5, 0.5) has σ = 1/√12; white FM: σ(m) = σ/√m.
        for p in &c {
            let want = (1.0f64 / 12.0).sqrt() / (p.m as f64).sqrt();
            assert!((p.adev[0] / want - 1.0).abs() < 0.08, "m = {}", p.m);
        }
    }

    #[test]
    fn no_term_spans_a_segment_break() {
        let mut est = OverlappingAdev::new(2, 4);
        for i in 0..10 {
            est.push(&[i as f64, 1.0]);
        }
        let before: Vec<u64> = est.curve(1.0, 0).iter().map(|p| p.n_terms).collect();
        est.break_segment();
        est.push(&[1000.0, 1.0]);
        let after: Vec<u64> = est.curve(1.0, 0).iter().map(|p| p.n_terms).collect();
        assert_eq!(before, after, "one sample after a break closes no term");
        est.push(&[1001.0, 1.0]);
        assert_eq!(est.curve(1.0, 0)[0].n_terms, before[0] + 1);
    }

    #[test]
    fn memory_is_bounded_by_m_max() {
        let mut est = OverlappingAdev::new(6, 256);
        for _ in 0..100_000 {
            est.push(&[0.0; 6]);
        }
        let (now, cap) = est.ring_bytes();
        assert_eq!(now, cap);
        assert_eq!(cap, 8 * 6 * 513);
    }
}
