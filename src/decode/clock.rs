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
//! An autopilot reboot forgets both. The reorder buffer confirms a reboot
//! only at the sample after the first one of the new boot
//! (`crate::timeline`); what came in between (a SYSTEM_TIME of the new
//! boot, typically) is learned aside while the reboot is suspected, and is
//! what the reboot keeps.
//!
//! GPS `time_usec` is boot time on PX4 and UNIX time on ArduPilot. A boot
//! clock never reaches [`UNIX_THRESHOLD_US`] (1e15 µs ≈ 31.7 years of uptime;
//! as UNIX time it is 2001-09-09), so anything above is UNIX time — up to
//! [`UNIX_MAX_US`] (2100-01-01): beyond it a stamp is garbage (a corrupt or
//! uninitialised field), not a time, and is never mapped.
//!
//! Every field is a `u64` from the wire, so any value can arrive: the
//! offsets and their differences are computed in `i128` (no `u64`
//! difference overflows it), and a boot time that does not fit a `u64` is
//! no boot time.

use super::check::Rejected;

/// `time_usec` at or above this is UNIX time, below is boot time.
pub const UNIX_THRESHOLD_US: u64 = 1_000_000_000_000_000;
/// UNIX time beyond this (2100-01-01T00:00:00Z, µs) is not a time but garbage.
pub const UNIX_MAX_US: u64 = 4_102_444_800_000_000;
/// A new SYSTEM_TIME pairing that moves the UNIX offset by more than this re-syncs it.
pub const UNIX_RESYNC_US: i64 = 10_000;
/// Re-syncs are logged at most this often (boot time, µs).
const RESYNC_LOG_EVERY_US: u64 = 60_000_000;

/// Why a SYSTEM_TIME's UNIX time was not used.
pub const UNIX_TIME_BEYOND_2100: Rejected = Rejected {
    field: "time_unix_usec",
    why: "beyond 2100-01-01: not a UNIX time",
};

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

/// The mappings of one boot.
#[derive(Debug, Clone, Copy, Default)]
struct Mappings {
    unix_minus_boot_us: Option<i128>,
    arrival_minus_boot_us: Option<i128>,
    /// The latest boot time a message carried, µs.
    latest_boot_us: Option<u64>,
}

impl Mappings {
    /// `fresh`: the message was sent as soon as it was stamped (an IMU
    /// sample, SYSTEM_TIME), so its arrival maps onto boot time; an older
    /// stamp (a baro sample PX4's SIH sends 150 ms after its time, an
    /// estimate) only starts the mapping when there is none.
    fn saw_boot_time(&mut self, boot_us: u64, arrival_unix_us: Option<u64>, fresh: bool) {
        self.latest_boot_us = Some(boot_us);
        if let Some(a) = arrival_unix_us
            && (fresh || self.arrival_minus_boot_us.is_none())
        {
            self.arrival_minus_boot_us = Some(a as i128 - boot_us as i128);
        }
    }

    /// A UNIX − boot pairing `off`: taken when none is known or it moved by
    /// more than [`UNIX_RESYNC_US`]; returns how far it moved a known one.
    fn pair(&mut self, off: i128) -> Option<i128> {
        match self.unix_minus_boot_us {
            Some(cur) if (off - cur).abs() <= UNIX_RESYNC_US as i128 => None,
            cur => {
                self.unix_minus_boot_us = Some(off);
                cur.map(|c| off - c)
            }
        }
    }
}

/// Boot-time mappings of one autopilot.
#[derive(Debug, Clone, Default)]
pub struct Clock {
    now: Mappings,
    /// Learned since a reboot was suspected: what a confirmed one keeps.
    since_suspect: Option<Mappings>,
    /// How many times the UNIX offset was re-synced (after the first).
    pub unix_resyncs: u64,
    /// When a re-sync was last logged (boot µs), and the count then.
    resync_said_at_boot_us: Option<u64>,
    resyncs_said: u64,
}

impl Clock {
    /// Forget every mapping (another autopilot took over); counters stay.
    pub fn reset(&mut self) {
        self.now = Mappings::default();
        self.since_suspect = None;
        self.resync_said_at_boot_us = None;
    }

    /// The autopilot rebooted: the old boot's mappings are gone, what was
    /// learned since the reboot was suspected stays.
    pub fn reboot(&mut self) {
        self.now = self.since_suspect.take().unwrap_or_default();
        self.resync_said_at_boot_us = None;
    }

    /// Whether a reboot is suspected (a stamp far behind, not yet
    /// confirmed): from its start, what comes in is also learned aside.
    pub fn suspect_reboot(&mut self, suspected: bool) {
        match (suspected, self.since_suspect.is_some()) {
            (true, false) => self.since_suspect = Some(Mappings::default()),
            (false, true) => self.since_suspect = None,
            _ => {}
        }
    }

    /// A message stamped `boot_us` as it was sent (an IMU sample,
    /// SYSTEM_TIME) arrived at `arrival_unix_us`: the arrival mapping
    /// follows it.
    pub fn saw_boot_time(&mut self, boot_us: u64, arrival_unix_us: Option<u64>) {
        self.saw(boot_us, arrival_unix_us, true);
    }

    /// A message whose stamp may be older than its sending (a baro sample,
    /// an attitude or position estimate) arrived: its boot time is the
    /// latest seen, but the arrival mapping stays the fresh messages'. On
    /// PX4's SIH the baro comes 150 ms after its stamp: mapping a GPS fix
    /// stamped 0 (arrival time) from it put the fix 150 ms early after
    /// every baro sample and on time after every IMU sample.
    pub fn saw_sample_time(&mut self, boot_us: u64, arrival_unix_us: Option<u64>) {
        self.saw(boot_us, arrival_unix_us, false);
    }

    fn saw(&mut self, boot_us: u64, arrival_unix_us: Option<u64>, fresh: bool) {
        self.now.saw_boot_time(boot_us, arrival_unix_us, fresh);
        if let Some(m) = self.since_suspect.as_mut() {
            m.saw_boot_time(boot_us, arrival_unix_us, fresh);
        }
    }

    /// A SYSTEM_TIME pairing. `time_unix_usec == 0` means the autopilot does
    /// not know UNIX time yet; one beyond [`UNIX_MAX_US`] is garbage: not
    /// used, and the caller counts the [`Rejected`] (its boot time is still
    /// a boot time).
    pub fn system_time(
        &mut self,
        time_unix_usec: u64,
        time_boot_ms: u32,
        arrival_unix_us: Option<u64>,
    ) -> Result<(), Rejected> {
        let boot_us = time_boot_ms as u64 * 1000;
        self.saw_boot_time(boot_us, arrival_unix_us);
        if time_unix_usec < UNIX_THRESHOLD_US {
            return Ok(());
        }
        if time_unix_usec > UNIX_MAX_US {
            return Err(UNIX_TIME_BEYOND_2100);
        }
        let off = time_unix_usec as i128 - boot_us as i128;
        if let Some(m) = self.since_suspect.as_mut() {
            // Likely the new boot's pairing: kept aside, not a re-sync of
            // the old boot's (if the reboot is refuted, the next one is).
            m.pair(off);
            return Ok(());
        }
        let first = self.now.unix_minus_boot_us.is_none();
        match self.now.pair(off) {
            Some(moved) => {
                self.unix_resyncs += 1;
                // An autopilot whose boot clock runs at another rate than its
                // UNIX clock (PX4's SITL: the simulated boot clock is a few
                // per cent slow) re-syncs every few seconds: said once a
                // minute of boot time, with the count, not each time.
                let due = self
                    .resync_said_at_boot_us
                    .is_none_or(|t| boot_us.saturating_sub(t) >= RESYNC_LOG_EVERY_US);
                if due {
                    let since = self.unix_resyncs - self.resyncs_said;
                    tracing::info!(
                        "SYSTEM_TIME: UNIX − boot offset moved by {moved} µs; re-synced ({since} re-syncs since the last said; \
                         steady re-syncs mean the autopilot's UNIX and boot clocks run at different rates)"
                    );
                    self.resync_said_at_boot_us = Some(boot_us);
                    self.resyncs_said = self.unix_resyncs;
                }
            }
            None if first => tracing::debug!("SYSTEM_TIME: UNIX − boot = {off} µs"),
            None => {}
        }
        Ok(())
    }

    /// Boot time of a GPS `time_usec`, or `None` when it cannot be mapped yet.
    /// A `time_usec` beyond [`UNIX_MAX_US`] is no stamp (as 0 is): the fix
    /// is put at its arrival.
    pub fn gps_to_boot(
        &self,
        time_usec: u64,
        arrival_unix_us: Option<u64>,
    ) -> Option<(u64, GpsTimeSource)> {
        if time_usec != 0 && time_usec < UNIX_THRESHOLD_US {
            return Some((time_usec, GpsTimeSource::Boot));
        }
        if time_usec != 0
            && time_usec <= UNIX_MAX_US
            && let Some(off) = self.now.unix_minus_boot_us
            && let Some(boot) = boot_time(time_usec, off)
        {
            return Some((boot, GpsTimeSource::UnixViaSystemTime));
        }
        let boot = boot_time(arrival_unix_us?, self.now.arrival_minus_boot_us?)?;
        Some((boot, GpsTimeSource::Arrival))
    }

    /// The boot time of the latest time-stamped message (what a message
    /// without a time of its own is stamped with: the same in a tlog, a raw
    /// stream and on a link), `None` before any.
    pub fn latest_boot_us(&self) -> Option<u64> {
        self.now.latest_boot_us
    }
}

/// `other − (other − boot)`: the boot time of a time on another clock, when
/// it is one (not before boot, and within a `u64`).
fn boot_time(other_us: u64, other_minus_boot_us: i128) -> Option<u64> {
    u64::try_from(other_us as i128 - other_minus_boot_us).ok()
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
        c.system_time(1_700_000_000_000_000, 10_000, None).unwrap();
        let (boot, src) = c.gps_to_boot(1_700_000_002_500_000, None).unwrap();
        assert_eq!((boot, src), (12_500_000, GpsTimeSource::UnixViaSystemTime));
        // 1 ms of jitter does not move the mapping.
        c.system_time(1_700_000_001_001_000, 11_000, None).unwrap();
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

    #[test]
    fn garbage_unix_time_is_rejected_without_overflow() {
        let mut c = Clock::default();
        // Beyond 2100: not a UNIX time; nothing mapped, no overflow (this
        // runs with overflow checks on).
        for garbage in [u64::MAX, 1 << 63, UNIX_MAX_US + 1] {
            assert_eq!(
                c.system_time(garbage, 10_000, Some(garbage)),
                Err(UNIX_TIME_BEYOND_2100)
            );
            assert_eq!(c.unix_resyncs, 0);
            assert_eq!(c.gps_to_boot(1_700_000_002_500_000, None), None);
        }
        // The boot time of such a message is still a boot time.
        assert_eq!(c.latest_boot_us(), Some(10_000_000));
        // A normal value maps as before.
        c.system_time(1_700_000_000_000_000, 10_000, None).unwrap();
        assert_eq!(
            c.gps_to_boot(1_700_000_002_500_000, None),
            Some((12_500_000, GpsTimeSource::UnixViaSystemTime))
        );
        assert_eq!(c.unix_resyncs, 0);
    }

    #[test]
    fn garbage_stamps_never_overflow_the_mappings() {
        let mut c = Clock::default();
        c.system_time(1_700_000_000_000_000, 10_000, Some(0))
            .unwrap();
        for t in [u64::MAX, 1 << 63, (1 << 63) - 1, 0, 1] {
            for a in [u64::MAX, 1 << 63, 0, 1] {
                c.saw_boot_time(t, Some(a));
                for g in [u64::MAX, 1 << 63, UNIX_MAX_US, 1] {
                    let _ = c.gps_to_boot(g, Some(a));
                }
            }
        }
        // A GPS time beyond 2100 is no stamp: the fix is put at its arrival.
        c.saw_boot_time(3_000_000, Some(1_700_000_000_000_000));
        assert_eq!(
            c.gps_to_boot(u64::MAX, Some(1_700_000_000_200_000)),
            Some((3_200_000, GpsTimeSource::Arrival))
        );
        // An arrival before boot on the mapping: no boot time.
        assert_eq!(c.gps_to_boot(0, Some(1)), None);
    }

    #[test]
    fn a_reboot_keeps_what_was_learned_since_it_was_suspected() {
        let mut c = Clock::default();
        c.system_time(1_700_000_000_000_000, 600_000, None).unwrap();
        // The first sample of the new boot is held: a reboot is suspected;
        // the new boot's SYSTEM_TIME comes before the confirmation.
        c.suspect_reboot(true);
        c.system_time(1_700_000_002_000_000, 1_000, None).unwrap();
        assert_eq!(c.unix_resyncs, 0, "not a re-sync of the old boot");
        c.suspect_reboot(true);
        c.reboot();
        c.suspect_reboot(false);
        assert_eq!(
            c.gps_to_boot(1_700_000_002_500_000, None),
            Some((1_500_000, GpsTimeSource::UnixViaSystemTime))
        );
        // Refuted: the mapping stays, what was learned aside is dropped.
        c.suspect_reboot(true);
        c.system_time(1_800_000_000_000_000, 2_000, None).unwrap();
        c.suspect_reboot(false);
        assert_eq!(
            c.gps_to_boot(1_700_000_002_500_000, None),
            Some((1_500_000, GpsTimeSource::UnixViaSystemTime))
        );
        // A reboot never suspected forgets everything.
        c.reboot();
        assert_eq!(c.gps_to_boot(1_700_000_002_500_000, None), None);
    }
}
