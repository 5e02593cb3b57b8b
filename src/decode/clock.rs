//! One time base: the autopilot's boot clock, µs.
//!
//! Two mappings are kept, both as offsets `other − boot`:
//! - UNIX → boot from `SYSTEM_TIME` (`time_unix_usec − time_boot_ms·1000`),
//!   held steady: it only moves when a new pairing disagrees by more than
//!   [`UNIX_RESYNC_US`] (SYSTEM_TIME's 1 ms resolution and send jitter would
//!   otherwise make the two copies of one ArduPilot GPS fix land on different
//!   boot times; a reboot or clock step moves it by far more);
//! - arrival → boot from the latest boot-stamped message and the time it
//!   arrived (tlog record time or wall clock), the fallback when nothing
//!   better is known.
//!
//! GPS `time_usec` is boot time on PX4 and UNIX time on ArduPilot. A boot
//! clock never reaches [`UNIX_THRESHOLD_US`] (1e15 µs ≈ 31.7 years of uptime;
//! as UNIX time it is 2001-09-09), so anything above is UNIX time.

/// `time_usec` at or above this is UNIX time, below is boot time.
pub const UNIX_THRESHOLD_US: u64 = 1_000_000_000_000_000;
/// A new SYSTEM_TIME pairing that moves the UNIX offset by more than this re-syncs it.
pub const UNIX_RESYNC_US: i64 = 10_000;

/// Where a GPS boot time came from (reported in the summary).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum GpsTimeSource {
    /// `time_usec` was already boot time (PX4).
    Boot,
    /// UNIX `time_usec` mapped with SYSTEM_TIME (ArduPilot).
    UnixViaSystemTime,
    /// Boot time at arrival: no usable stamp or no SYSTEM_TIME yet.
    Arrival,
}

/// Boot-time mappings of one autopilot.
#[derive(Debug, Clone, Default)]
pub struct Clock {
    unix_minus_boot_us: Option<i64>,
    arrival_minus_boot_us: Option<i64>,
    /// The latest boot time a message carried, µs.
    latest_boot_us: Option<u64>,
    /// How many times the UNIX offset was re-synced (after the first).
    pub unix_resyncs: u64,
}

impl Clock {
    /// Forget both mappings (after an autopilot reboot); counters stay.
    pub fn reset(&mut self) {
        self.unix_minus_boot_us = None;
        self.arrival_minus_boot_us = None;
        self.latest_boot_us = None;
    }

    /// A message stamped `boot_us` arrived at `arrival_unix_us`.
    pub fn saw_boot_time(&mut self, boot_us: u64, arrival_unix_us: Option<u64>) {
        self.latest_boot_us = Some(boot_us);
        if let Some(a) = arrival_unix_us {
            self.arrival_minus_boot_us = Some(a as i64 - boot_us as i64);
        }
    }

    /// A SYSTEM_TIME pairing. `time_unix_usec == 0` means the autopilot does
    /// not know UNIX time yet.
    pub fn system_time(
        &mut self,
        time_unix_usec: u64,
        time_boot_ms: u32,
        arrival_unix_us: Option<u64>,
    ) {
        let boot_us = time_boot_ms as u64 * 1000;
        self.saw_boot_time(boot_us, arrival_unix_us);
        if time_unix_usec < UNIX_THRESHOLD_US {
            return;
        }
        let off = time_unix_usec as i64 - boot_us as i64;
        match self.unix_minus_boot_us {
            None => {
                tracing::debug!("SYSTEM_TIME: UNIX − boot = {off} µs");
                self.unix_minus_boot_us = Some(off);
            }
            Some(cur) if (off - cur).abs() > UNIX_RESYNC_US => {
                self.unix_resyncs += 1;
                tracing::info!(
                    "SYSTEM_TIME: UNIX − boot offset moved by {} µs; re-synced",
                    off - cur
                );
                self.unix_minus_boot_us = Some(off);
            }
            Some(_) => {}
        }
    }

    /// Boot time of a GPS `time_usec`, or `None` when it cannot be mapped yet.
    pub fn gps_to_boot(
        &self,
        time_usec: u64,
        arrival_unix_us: Option<u64>,
    ) -> Option<(u64, GpsTimeSource)> {
        if time_usec != 0 && time_usec < UNIX_THRESHOLD_US {
            return Some((time_usec, GpsTimeSource::Boot));
        }
        if time_usec != 0
            && let Some(off) = self.unix_minus_boot_us
        {
            let boot = time_usec as i64 - off;
            if boot >= 0 {
                return Some((boot as u64, GpsTimeSource::UnixViaSystemTime));
            }
        }
        let boot = arrival_unix_us? as i64 - self.arrival_minus_boot_us?;
        (boot >= 0).then_some((boot as u64, GpsTimeSource::Arrival))
    }

    /// The boot time of the latest time-stamped message (what a message
    /// without a time of its own is stamped with: the same in a tlog, a raw
    /// stream and on a link), `None` before any.
    pub fn latest_boot_us(&self) -> Option<u64> {
        self.latest_boot_us
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boot_stamped_gps_passes_through() {
        let c = Clock::default();
        assert_eq!(
            c.gps_to_boot(5_000_000, None),
            Some((5_000_000, GpsTimeSource::Boot))
        );
    }

    #[test]
    fn unix_gps_is_mapped_with_system_time() {
        let mut c = Clock::default();
        // Boot 10 s ↔ UNIX 1_700_000_000 s.
        c.system_time(1_700_000_000_000_000, 10_000, None);
        let (boot, src) = c.gps_to_boot(1_700_000_002_500_000, None).unwrap();
        assert_eq!((boot, src), (12_500_000, GpsTimeSource::UnixViaSystemTime));
        // 1 ms of jitter does not move the mapping.
        c.system_time(1_700_000_001_001_000, 11_000, None);
        assert_eq!(
            c.gps_to_boot(1_700_000_002_500_000, None).unwrap().0,
            12_500_000
        );
    }

    #[test]
    fn unix_gps_without_system_time_uses_arrival() {
        let mut c = Clock::default();
        c.saw_boot_time(3_000_000, Some(1_700_000_000_000_000));
        let got = c.gps_to_boot(1_699_999_999_000_000, Some(1_700_000_000_200_000));
        assert_eq!(got, Some((3_200_000, GpsTimeSource::Arrival)));
        assert_eq!(
            Clock::default().gps_to_boot(1_699_999_999_000_000, None),
            None
        );
    }
}
