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
//!
//! The buffer is preallocated ([`CAPACITY`] samples); a full buffer releases
//! its oldest sample early (counted) rather than grow. No allocation per sample.

use std::collections::VecDeque;

use crate::sample::{PerKind, Sample, SensorKind};

/// Samples held at most (2 s at ~1 kHz of IMU, plus the slower sensors).
pub const CAPACITY: usize = 4096;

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
    /// GPS fixes that came after later samples were released and were passed
    /// on at once (the estimator fuses them against its state history).
    pub late_passed: u64,
    /// Released before their window ran out because the buffer was full.
    pub forced: u64,
    pub reboots: u64,
}

impl TimelineStats {
    /// `(sensor, count)` pairs for one counter.
    pub fn per_kind(counts: &PerKind<u64>) -> impl Iterator<Item = (SensorKind, u64)> + '_ {
        SensorKind::ALL.iter().map(move |&k| (k, counts[k.index()]))
    }
}

pub struct Timeline {
    window_us: u64,
    reboot_jump_us: u64,
    gps_late_us: u64,
    buf: VecDeque<Sample>,
    newest_us: Option<u64>,
    last_released_us: Option<u64>,
    last_released_per_kind: PerKind<Option<u64>>,
    logged_late: PerKind<bool>,
    stats: TimelineStats,
}

impl Timeline {
    pub fn new(reorder_window_ms: u32, reboot_jump_ms: u32) -> Timeline {
        Timeline::with_gps_lateness(reorder_window_ms, reboot_jump_ms, 0)
    }

    /// As [`Timeline::new`], passing GPS fixes up to `gps_late_ms` behind the
    /// released samples straight on instead of dropping them.
    pub fn with_gps_lateness(
        reorder_window_ms: u32,
        reboot_jump_ms: u32,
        gps_late_ms: u32,
    ) -> Timeline {
        Timeline {
            window_us: reorder_window_ms as u64 * 1000,
            reboot_jump_us: reboot_jump_ms as u64 * 1000,
            gps_late_us: gps_late_ms as u64 * 1000,
            buf: VecDeque::with_capacity(CAPACITY),
            newest_us: None,
            last_released_us: None,
            last_released_per_kind: [None; SensorKind::COUNT],
            logged_late: [false; SensorKind::COUNT],
            stats: TimelineStats::default(),
        }
    }

    pub fn stats(&self) -> &TimelineStats {
        &self.stats
    }

    /// Add one sample; whatever is due is released to `out`.
    pub fn push(&mut self, s: Sample, out: &mut impl FnMut(TimelineEvent)) {
        let t = s.time_us();
        let k = s.kind().index();
        if let Some(newest) = self.newest_us
            && matches!(s.kind(), SensorKind::Imu | SensorKind::Baro)
            && t.saturating_add(self.reboot_jump_us) < newest
        {
            self.finish(out);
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
            // latency plus the stream period; holding every IMU sample that
            // long would delay the estimate. The estimator fuses a fix
            // against its state history at the fix's time, so a late fix is
            // passed on at once (still in order among fixes).
            if s.kind() == SensorKind::Gps
                && lr - t <= self.gps_late_us
                && self.last_released_per_kind[k].is_none_or(|p| t > p)
            {
                self.stats.late_passed += 1;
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

    /// Release everything still buffered (end of input).
    pub fn finish(&mut self, out: &mut impl FnMut(TimelineEvent)) {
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
}
