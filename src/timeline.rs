//! The reorder buffer: samples from different messages arrive slightly out of
//! boot-time order; this small buffer, keyed on boot time, releases them in
//! time order once they are `reorder_window_ms` older than the newest sample.
//!
//! - a duplicate (same sensor, same `time_us`, buffered or just released) is
//!   dropped and counted (not for vehicle states, which carry no time of their own);
//! - a sample older than the last released one is counted and dropped (it
//!   came too late for the window);
//! - an IMU or baro sample more than `reboot_jump_ms` behind the newest time
//!   is an autopilot reboot: everything buffered is released, a
//!   [`TimelineEvent::Reboot`] follows, and the buffer starts over. (GPS times
//!   are mapped, not stamped by the boot clock, so they never signal a reboot.)
//! - but one stamp is no proof: a sample that far behind, or more than
//!   [`SUSPECT_AHEAD_US`] ahead of the newest time, is held as a suspect
//!   (with whatever else comes at its very stamp: the other samples of its
//!   message, a vehicle state stamped with it) until a later sample says
//!   where the stream is. One more independently stamped sample nearer the
//!   suspect than the old stream confirms it: the held samples go on as
//!   above (a gap, or a reboot). A sample of a held sensor that continues
//!   the old stream refutes it: the held samples are dropped and counted (a corrupt stamp
//!   would otherwise cost an estimator reset for the gap and another for the
//!   "reboot" back, and seconds of estimates). Samples of other sensors in
//!   the old stream pass meanwhile, as they would have.
//!
//! The buffer is preallocated ([`CAPACITY`] samples); a full buffer releases
//! its oldest sample early (counted) rather than grow. No allocation per sample.

use std::collections::VecDeque;

use crate::sample::{PerKind, Sample, SensorKind};

/// Samples held at most (2 s at ~1 kHz of IMU, plus the slower sensors).
pub const CAPACITY: usize = 4096;
/// A stamp more than this ahead of the newest one is a suspect, µs: the
/// estimator's `MAX_IMU_GAP_S` (a shorter gap it integrates, a longer one
/// resets it, so only those need confirming).
pub const SUSPECT_AHEAD_US: u64 = 1_000_000;
/// Samples held with a suspect at most (its message's other samples and
/// vehicle states at its stamp); more at that one stamp confirm it.
const HELD_CAPACITY: usize = 16;

/// What comes out, in order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimelineEvent {
    Sample(Sample),
    /// The autopilot rebooted: boot time jumped back from `last_us` to `new_us`.
    Reboot {
        last_us: u64,
        new_us: u64,
    },
}

/// Counters per sensor (index order: [`SensorKind::ALL`]).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TimelineStats {
    pub released: PerKind<u64>,
    pub duplicates: PerKind<u64>,
    pub late: PerKind<u64>,
    /// GPS fixes and baro samples that came after later samples were
    /// released and were passed on at once (the estimator fuses them
    /// against its state history), per kind.
    pub late_passed: PerKind<u64>,
    /// Released before their window ran out because the buffer was full.
    pub forced: u64,
    pub reboots: u64,
    /// Dropped: their stamp jumped ahead or back of the stream and the
    /// samples after them did not confirm it.
    pub unconfirmed_jumps: PerKind<u64>,
}

impl TimelineStats {
    /// `(sensor, count)` pairs for one counter.
    pub fn per_kind(counts: &PerKind<u64>) -> impl Iterator<Item = (SensorKind, u64)> + '_ {
        SensorKind::ALL.iter().map(move |&k| (k, counts[k.index()]))
    }
}

/// A stamp away from the stream, awaiting the samples after it.
#[derive(Debug, Clone, Copy)]
struct Suspect {
    time_us: u64,
    /// Behind the stream (a reboot when confirmed), else ahead (a gap).
    behind: bool,
}

/// What a sample says about the suspect.
enum Verdict {
    /// At the suspect's very stamp (its own message, or stamped with it):
    /// held with it, no evidence either way.
    Hold,
    /// Nearer the suspect than the old stream: the stream moved.
    Confirmed,
    /// A held sensor continues the old stream: the suspect was a bad stamp.
    Refuted,
    /// Another sensor in the old stream: passes, the question stays open.
    Undecided,
}

pub struct Timeline {
    window_us: u64,
    reboot_jump_us: u64,
    /// How late a sample of each kind may come and still be passed on (µs;
    /// 0: dropped). Only kinds fused against the state history: GPS, baro.
    late_us: PerKind<u64>,
    buf: VecDeque<Sample>,
    newest_us: Option<u64>,
    last_released_us: Option<u64>,
    last_released_per_kind: PerKind<Option<u64>>,
    logged_late: PerKind<bool>,
    suspect: Option<Suspect>,
    /// The suspect and the samples held with it, in arrival order
    /// (preallocated: [`HELD_CAPACITY`]).
    held: Vec<Sample>,
    /// The unconfirmed jump was logged: [ahead, behind].
    logged_unconfirmed: [bool; 2],
    stats: TimelineStats,
}

impl Timeline {
    pub fn new(reorder_window_ms: u32, reboot_jump_ms: u32) -> Timeline {
        Timeline::with_lateness(reorder_window_ms, reboot_jump_ms, 0, 0)
    }

    /// As [`Timeline::new`], passing GPS fixes up to `gps_late_ms` and baro
    /// samples up to `baro_late_ms` behind the released samples straight on
    /// instead of dropping them.
    pub fn with_lateness(
        reorder_window_ms: u32,
        reboot_jump_ms: u32,
        gps_late_ms: u32,
        baro_late_ms: u32,
    ) -> Timeline {
        let mut late_us = [0; SensorKind::COUNT];
        late_us[SensorKind::Gps.index()] = gps_late_ms as u64 * 1000;
        late_us[SensorKind::Baro.index()] = baro_late_ms as u64 * 1000;
        Timeline {
            window_us: reorder_window_ms as u64 * 1000,
            reboot_jump_us: reboot_jump_ms as u64 * 1000,
            late_us,
            buf: VecDeque::with_capacity(CAPACITY),
            newest_us: None,
            last_released_us: None,
            last_released_per_kind: [None; SensorKind::COUNT],
            logged_late: [false; SensorKind::COUNT],
            suspect: None,
            held: Vec::with_capacity(HELD_CAPACITY),
            logged_unconfirmed: [false; 2],
            stats: TimelineStats::default(),
        }
    }

    pub fn stats(&self) -> &TimelineStats {
        &self.stats
    }

    /// A stamp far behind is held: the autopilot may have rebooted (what
    /// is learned from now on may belong to its new boot).
    pub fn reboot_suspected(&self) -> bool {
        self.suspect.is_some_and(|s| s.behind)
    }

    /// Add one sample; whatever is due is released to `out`.
    pub fn push(&mut self, s: Sample, out: &mut impl FnMut(TimelineEvent)) {
        if let Some(suspect) = self.suspect {
            match self.verdict(suspect, &s) {
                Verdict::Hold => return self.held.push(s),
                Verdict::Confirmed => self.accept_held(out),
                Verdict::Refuted => self.drop_held(suspect),
                Verdict::Undecided => {}
            }
        }
        if let Some(suspect) = self.suspicion(&s) {
            self.suspect = Some(suspect);
            self.held.push(s);
            return;
        }
        self.accept(s, out);
    }

    /// Whether `s` is a suspect: away from the stream by more than a gap
    /// the estimator integrates, or behind it by a reboot's jump.
    fn suspicion(&self, s: &Sample) -> Option<Suspect> {
        let newest = self.newest_us?;
        let t = s.time_us();
        let behind = self.is_reboot_jump(s, newest);
        (behind || t > newest.saturating_add(SUSPECT_AHEAD_US))
            .then_some(Suspect { time_us: t, behind })
    }

    /// An IMU or baro sample (stamped by the boot clock) that far behind.
    fn is_reboot_jump(&self, s: &Sample, newest_us: u64) -> bool {
        matches!(s.kind(), SensorKind::Imu | SensorKind::Baro)
            && s.time_us().saturating_add(self.reboot_jump_us) < newest_us
    }

    fn verdict(&self, suspect: Suspect, s: &Sample) -> Verdict {
        let t = s.time_us();
        if t == suspect.time_us {
            // Held beyond the capacity only if confirmed: that many at one
            // stamp is the stream, and memory stays bounded.
            return if self.held.len() < HELD_CAPACITY {
                Verdict::Hold
            } else {
                Verdict::Confirmed
            };
        }
        // Nearer the suspect than the old stream: the stream is there (a
        // sample of the new time, maybe of another message a few µs off; a
        // suspect just over the threshold must not be refuted by its own
        // neighbours).
        let newest = self.newest_us.unwrap_or(suspect.time_us);
        if t.abs_diff(suspect.time_us) < t.abs_diff(newest) {
            return Verdict::Confirmed;
        }
        if self.held.iter().any(|h| h.kind() == s.kind()) {
            Verdict::Refuted
        } else {
            Verdict::Undecided
        }
    }

    /// The stream did move: the held samples go on as if they had just come.
    fn accept_held(&mut self, out: &mut impl FnMut(TimelineEvent)) {
        self.suspect = None;
        // Taken and put back, so the preallocated buffer is kept.
        let mut held = std::mem::take(&mut self.held);
        for h in held.drain(..) {
            self.accept(h, out);
        }
        self.held = held;
    }

    /// The suspect was a bad stamp: it and what came at its stamp are dropped.
    fn drop_held(&mut self, suspect: Suspect) {
        self.suspect = None;
        let kind = self.held.first().map_or("", |h| h.kind().name());
        for h in self.held.drain(..) {
            self.stats.unconfirmed_jumps[h.kind().index()] += 1;
        }
        let first = &mut self.logged_unconfirmed[suspect.behind as usize];
        if !std::mem::replace(first, true) {
            let (t, newest) = (secs(suspect.time_us), secs(self.newest_us.unwrap_or(0)));
            let (way, not) = if suspect.behind {
                ("back", "an autopilot reboot")
            } else {
                ("ahead", "a gap")
            };
            tracing::warn!(
                "{kind} stamp jumped {way}, not confirmed: dropped ({t:.6} s while the stream was at {newest:.6} s, and no sample after it confirmed that time): a bad stamp, not {not}; further ones counted in the summary"
            );
        }
    }

    /// A sample that continues the stream (or starts a new one, confirmed).
    fn accept(&mut self, s: Sample, out: &mut impl FnMut(TimelineEvent)) {
        let t = s.time_us();
        let k = s.kind().index();
        if let Some(newest) = self.newest_us
            && self.is_reboot_jump(&s, newest)
        {
            self.release_all(out);
            self.stats.reboots += 1;
            tracing::warn!(
                "boot time jumped back from {:.3} s to {:.3} s: autopilot reboot; buffer flushed",
                newest as f64 * 1e-6,
                t as f64 * 1e-6
            );
            out(TimelineEvent::Reboot {
                last_us: newest,
                new_us: t,
            });
            self.newest_us = None;
            self.last_released_us = None;
            self.last_released_per_kind = [None; SensorKind::COUNT];
        }
        // A vehicle state carries no time of its own (it is stamped with the
        // latest message's): two at one time are two messages, not a copy.
        let dedup = s.kind() != SensorKind::Vehicle;
        if dedup && self.last_released_per_kind[k] == Some(t) {
            self.stats.duplicates[k] += 1;
            return;
        }
        if let Some(lr) = self.last_released_us
            && t < lr
        {
            // A GPS fix arrives after its time of validity by the receiver
            // latency plus the stream period, and some baros long after
            // their stamp (PX4's SIH: 150 ms); holding every IMU sample that
            // long would delay the estimate. The estimator fuses both
            // against its state history at the sample's time, so a late one
            // is passed on at once (still in order among its kind).
            if lr - t <= self.late_us[k] && self.last_released_per_kind[k].is_none_or(|p| t > p) {
                self.stats.late_passed[k] += 1;
                self.last_released_per_kind[k] = Some(t);
                out(TimelineEvent::Sample(s));
                return;
            }
            self.stats.late[k] += 1;
            if !self.logged_late[k] {
                self.logged_late[k] = true;
                tracing::warn!(
                    "{} sample at {:.6} s came after {:.6} s was released (beyond the {} ms reorder window); dropped, further ones counted",
                    s.kind().name(),
                    t as f64 * 1e-6,
                    lr as f64 * 1e-6,
                    self.window_us / 1000
                );
            }
            return;
        }
        // Insert after every sample with time <= t (stable for equal times);
        // almost always at the back, so scan from there.
        let mut pos = self.buf.len();
        while pos > 0 && self.buf[pos - 1].time_us() > t {
            pos -= 1;
        }
        let mut j = pos;
        while dedup && j > 0 && self.buf[j - 1].time_us() == t {
            if self.buf[j - 1].kind() == s.kind() {
                self.stats.duplicates[k] += 1;
                return;
            }
            j -= 1;
        }
        if self.buf.len() == CAPACITY {
            self.stats.forced += 1;
            self.release_front(out);
            pos = pos.saturating_sub(1);
        }
        self.buf.insert(pos, s);
        let newest = self.newest_us.map_or(t, |n| n.max(t));
        self.newest_us = Some(newest);
        while let Some(front) = self.buf.front()
            && front.time_us().saturating_add(self.window_us) <= newest
        {
            self.release_front(out);
        }
    }

    /// Release everything still buffered (end of input). A suspect still
    /// held was never confirmed: dropped.
    pub fn finish(&mut self, out: &mut impl FnMut(TimelineEvent)) {
        if let Some(suspect) = self.suspect {
            self.drop_held(suspect);
        }
        self.release_all(out);
    }

    fn release_all(&mut self, out: &mut impl FnMut(TimelineEvent)) {
        while !self.buf.is_empty() {
            self.release_front(out);
        }
    }

    fn release_front(&mut self, out: &mut impl FnMut(TimelineEvent)) {
        if let Some(s) = self.buf.pop_front() {
            let k = s.kind().index();
            self.stats.released[k] += 1;
            self.last_released_us = Some(s.time_us());
            self.last_released_per_kind[k] = Some(s.time_us());
            out(TimelineEvent::Sample(s));
        }
    }
}

fn secs(us: u64) -> f64 {
    us as f64 * 1e-6
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::{BaroSample, ImuSample};
    use nalgebra::Vector3;

    fn imu(t: u64) -> Sample {
        Sample::Imu(ImuSample {
            time_us: t,
            accel_mps2: Vector3::zeros(),
            gyro_radps: Vector3::zeros(),
            temperature_c: None,
        })
    }
    fn baro(t: u64) -> Sample {
        Sample::Baro(BaroSample {
            time_us: t,
            pressure_pa: 1e5,
            temperature_c: None,
        })
    }

    fn run(tl: &mut Timeline, input: &[Sample]) -> Vec<TimelineEvent> {
        let mut out = Vec::new();
        for s in input {
            tl.push(*s, &mut |e| out.push(e));
        }
        tl.finish(&mut |e| out.push(e));
        out
    }

    fn times(ev: &[TimelineEvent]) -> Vec<u64> {
        ev.iter()
            .filter_map(|e| match e {
                TimelineEvent::Sample(s) => Some(s.time_us()),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn releases_in_time_order_within_window() {
        let mut tl = Timeline::new(50, 1000);
        let ev = run(
            &mut tl,
            &[imu(1000), baro(30_000), imu(5000), imu(20_000), imu(10_000)],
        );
        assert_eq!(times(&ev), vec![1000, 5000, 10_000, 20_000, 30_000]);
    }

    #[test]
    fn duplicates_and_late_samples_are_dropped_and_counted() {
        let mut tl = Timeline::new(10, 1000);
        let input = [
            imu(0),
            imu(0),
            baro(0),
            imu(50_000),
            imu(60_000),
            imu(40_000),
            imu(60_000),
        ];
        let ev = run(&mut tl, &input);
        assert_eq!(times(&ev), vec![0, 0, 50_000, 60_000]);
        assert_eq!(tl.stats().duplicates, [2, 0, 0, 0, 0]);
        assert_eq!(tl.stats().late, [1, 0, 0, 0, 0]);
    }

    #[test]
    fn backwards_jump_is_a_reboot() {
        let mut tl = Timeline::new(50, 1000);
        let ev = run(
            &mut tl,
            &[imu(10_000_000), imu(10_010_000), imu(20_000), imu(30_000)],
        );
        assert_eq!(
            ev[2],
            TimelineEvent::Reboot {
                last_us: 10_010_000,
                new_us: 20_000
            }
        );
        assert_eq!(times(&ev), vec![10_000_000, 10_010_000, 20_000, 30_000]);
        assert_eq!(tl.stats().reboots, 1);
        // A small step back is only a late sample.
        let mut tl = Timeline::new(0, 1000);
        run(&mut tl, &[imu(2_000_000), imu(1_500_000)]);
        assert_eq!((tl.stats().reboots, tl.stats().late[0]), (0, 1));
    }

    #[test]
    fn full_buffer_releases_early_instead_of_growing() {
        let mut tl = Timeline::new(2000, 60_000);
        let input: Vec<Sample> = (0..CAPACITY as u64 + 10).map(|i| imu(i * 10)).collect();
        let ev = run(&mut tl, &input);
        assert_eq!(times(&ev).len(), input.len());
        assert_eq!(tl.stats().forced, 10);
    }

    fn mag(t: u64) -> Sample {
        Sample::Mag(crate::sample::MagSample {
            time_us: t,
            field_gauss: Vector3::zeros(),
        })
    }

    /// IMU at 100 Hz from `from_us`, `n` samples.
    fn imu_run(from_us: u64, n: u64) -> Vec<Sample> {
        (0..n).map(|i| imu(from_us + i * 10_000)).collect()
    }

    #[test]
    fn a_lone_stamp_far_ahead_is_one_counted_drop_not_a_gap_and_a_reboot() {
        let mut tl = Timeline::new(50, 1000);
        let mut input = imu_run(10_000_000, 50);
        // One IMU sample (and the mag of its message) an hour ahead, then
        // the stream goes on where it was.
        input.push(imu(3_610_500_000));
        input.push(mag(3_610_500_000));
        input.extend(imu_run(10_500_000, 50));
        let ev = run(&mut tl, &input);
        assert!(ev.iter().all(|e| matches!(e, TimelineEvent::Sample(_))));
        let want: Vec<u64> = (0..100).map(|i| 10_000_000 + i * 10_000).collect();
        assert_eq!(times(&ev), want);
        assert_eq!(tl.stats().reboots, 0);
        assert_eq!(tl.stats().unconfirmed_jumps, [1, 1, 0, 0, 0]);
        assert_eq!(tl.stats().late, [0; SensorKind::COUNT]);
    }

    #[test]
    fn a_lone_stamp_far_back_is_one_counted_drop_not_a_reboot() {
        let mut tl = Timeline::new(50, 1000);
        let mut input = imu_run(600_000_000, 50);
        input.push(imu(1_000_000));
        // Another sensor of the old stream passes while it is held.
        input.push(baro(600_495_000));
        input.extend(imu_run(600_500_000, 50));
        let ev = run(&mut tl, &input);
        assert!(ev.iter().all(|e| matches!(e, TimelineEvent::Sample(_))));
        assert_eq!(times(&ev).len(), 101);
        assert_eq!(tl.stats().reboots, 0);
        assert_eq!(tl.stats().unconfirmed_jumps, [1, 0, 0, 0, 0]);
    }

    #[test]
    fn a_confirmed_jump_is_a_gap_or_a_reboot_as_before() {
        // Ahead: a real gap of 5 s; every sample comes out in order.
        let mut tl = Timeline::new(50, 1000);
        let mut input = imu_run(10_000_000, 10);
        input.extend(imu_run(15_000_000, 10));
        let ev = run(&mut tl, &input);
        let want: Vec<u64> = input.iter().map(|s| s.time_us()).collect();
        assert_eq!(times(&ev), want);
        assert_eq!(tl.stats().unconfirmed_jumps, [0; SensorKind::COUNT]);
        // Back: a reboot, flushed before the new boot's first sample.
        let mut tl = Timeline::new(50, 1000);
        let mut input = imu_run(600_000_000, 10);
        input.extend(imu_run(1_000_000, 10));
        let ev = run(&mut tl, &input);
        assert_eq!(
            ev[10],
            TimelineEvent::Reboot {
                last_us: 600_090_000,
                new_us: 1_000_000
            }
        );
        assert_eq!(times(&ev).len(), 20);
        assert_eq!(tl.stats().reboots, 1);
    }

    #[test]
    fn a_gap_just_over_the_threshold_is_confirmed_by_a_neighbour_a_little_before_it() {
        // A slow IMU (and mag of another message) with a 1.000068 s gap: the
        // mag stamped 68 µs before the suspect is of the new time.
        let mut tl = Timeline::new(50, 1000);
        let input = [
            imu(9_740_000),
            imu(10_000_000),
            imu(11_000_068),
            mag(11_000_000),
            imu(11_300_000),
        ];
        let ev = run(&mut tl, &input);
        assert_eq!(
            times(&ev),
            vec![9_740_000, 10_000_000, 11_000_000, 11_000_068, 11_300_000]
        );
        assert_eq!(tl.stats().unconfirmed_jumps, [0; SensorKind::COUNT]);
    }

    #[test]
    fn a_bad_stamp_then_a_real_gap_drops_the_one_and_keeps_the_other() {
        let mut tl = Timeline::new(50, 1000);
        let mut input = imu_run(10_000_000, 10);
        input.push(imu(3_610_000_000));
        input.extend(imu_run(12_000_000, 10));
        let ev = run(&mut tl, &input);
        assert_eq!(times(&ev).len(), 20);
        assert_eq!(tl.stats().unconfirmed_jumps, [1, 0, 0, 0, 0]);
    }

    #[test]
    fn a_suspect_never_confirmed_by_the_end_is_dropped() {
        let mut tl = Timeline::new(50, 1000);
        let mut input = imu_run(10_000_000, 10);
        input.push(imu(20_000_000));
        let ev = run(&mut tl, &input);
        assert_eq!(times(&ev).len(), 10);
        assert_eq!(tl.stats().unconfirmed_jumps[0], 1);
    }

    #[test]
    fn the_suspect_threshold_is_the_estimators_imu_gap() {
        assert_eq!(
            SUSPECT_AHEAD_US as f64 * 1e-6,
            crate::estimator::MAX_IMU_GAP_S
        );
    }
}
