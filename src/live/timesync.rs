//! Our side of MAVLink TIMESYNC, and the mapping from the companion's
//! monotonic clock to the autopilot's boot clock.
//!
//! Scheme: mavnav stamps everything it sends with the **autopilot's boot
//! time** (an estimate's `time_usec` is its IMU sample's boot time). So when
//! the autopilot asks (`TIMESYNC` with `tc1 = 0`), we answer with our best
//! estimate of *its* boot clock now; its offset filter (PX4: Timesync.cpp)
//! then converges to ≈ 0 and maps our stamps onto its clock unchanged.
//!
//! Boot clock now = local monotonic now − offset, where the offset is the
//! smallest `arrival_local − sample_boot_time` seen over a sliding window of
//! IMU samples: the least-delayed sample bounds the transport latency from
//! below (a minimum filter, robust to queueing jitter).

use mavlink::dialects::common::TIMESYNC_DATA;

/// Maps local monotonic microseconds to the autopilot's boot microseconds.
/// Two-bucket sliding minimum: the offset is the minimum over the current
/// and the previous window, so it follows slow clock drift.
#[derive(Debug, Clone)]
pub struct BootClock {
    window_us: u64,
    bucket_start_us: u64,
    current_min: Option<i64>,
    previous_min: Option<i64>,
}

impl BootClock {
    pub fn new(window_us: u64) -> BootClock {
        BootClock {
            window_us,
            bucket_start_us: 0,
            current_min: None,
            previous_min: None,
        }
    }

    /// A sample stamped `boot_us` arrived at local time `local_us`.
    pub fn observe(&mut self, local_us: u64, boot_us: u64) {
        let off = local_us as i64 - boot_us as i64;
        if local_us.saturating_sub(self.bucket_start_us) >= self.window_us {
            self.previous_min = self.current_min;
            self.current_min = None;
            self.bucket_start_us = local_us;
        }
        self.current_min = Some(self.current_min.map_or(off, |m| m.min(off)));
    }

    /// Forget everything (autopilot reboot).
    pub fn reset(&mut self) {
        self.current_min = None;
        self.previous_min = None;
    }

    fn offset(&self) -> Option<i64> {
        match (self.current_min, self.previous_min) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
    }

    /// The autopilot's boot time now, µs, once a sample has been seen.
    pub fn boot_now_us(&self, local_us: u64) -> Option<u64> {
        self.offset()
            .map(|off| (local_us as i64 - off).max(0) as u64)
    }
}

/// The answer to a TIMESYNC request, or `None` if `msg` is itself an answer.
pub fn answer(msg: &TIMESYNC_DATA, boot_now_us: u64) -> Option<TIMESYNC_DATA> {
    if msg.tc1 != 0 {
        return None;
    }
    Some(TIMESYNC_DATA {
        tc1: boot_now_us as i64 * 1000,
        ts1: msg.ts1,
        target_system: 0,
        target_component: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimum_delay_sample_sets_the_offset() {
        let mut c = BootClock::new(5_000_000);
        // Boot time 1000 s behind local; delays 3, 1, 7 ms.
        for (k, delay) in [3000u64, 1000, 7000].iter().enumerate() {
            let boot = 10_000 + k as u64 * 5000;
            c.observe(boot + 1_000_000_000 + delay, boot);
        }
        assert_eq!(c.boot_now_us(1_000_100_000), Some(100_000 - 1000));
    }

    #[test]
    fn answers_requests_only() {
        let req = TIMESYNC_DATA {
            tc1: 0,
            ts1: 42,
            target_system: 1,
            target_component: 1,
        };
        let a = answer(&req, 5).unwrap();
        assert_eq!((a.tc1, a.ts1), (5000, 42));
        assert!(answer(&a, 5).is_none());
    }
}
