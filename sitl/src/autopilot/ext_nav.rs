//! Has the autopilot's EKF taken up the companion's estimate? Accepted
//! estimates with no gap beyond the rules' timeout, for long enough.

/// The current run of accepted estimates.
#[derive(Debug, Clone, Copy, Default)]
pub struct ExtNav {
    /// Boot time of the first accepted estimate of the current run, µs.
    since_us: Option<u64>,
    /// Boot time of the last accepted one, µs.
    last_us: u64,
}

impl ExtNav {
    /// Accepted estimates this long without a gap start fusion, µs.
    const START_US: u64 = 1_000_000;

    /// One more accepted estimate at `now_us`; whether it starts a new run
    /// (the first, or the previous run timed out).
    pub fn accepted(&mut self, now_us: u64, timeout_us: u64) -> bool {
        let new_run = self.since_us.is_none() || now_us.saturating_sub(self.last_us) > timeout_us;
        if new_run {
            self.since_us = Some(now_us);
        }
        self.last_us = now_us;
        new_run
    }

    /// Fused at `now_us` (data fresh and flowing for `START_US`).
    pub fn fused(&self, now_us: u64, timeout_us: u64) -> bool {
        self.since_us.is_some_and(|s| {
            now_us.saturating_sub(self.last_us) <= timeout_us
                && self.last_us.saturating_sub(s) >= Self::START_US
        })
    }
}
