//! Which messages the mock autopilot streams, at what interval, and how
//! MAV_CMD_SET_MESSAGE_INTERVAL changes that: param2 > 0 is the interval in µs,
//! 0 restores the default, −1 (any negative) stops the stream. Only the
//! messages the real autopilot would stream by default start on (ArduPilot
//! sends no HIGHRES_IMU until asked). A reboot restores the defaults.

use mavlink::dialects::common::MavResult;

/// Message ids used here.
pub mod id {
    pub const HEARTBEAT: u32 = 0;
    pub const SYSTEM_TIME: u32 = 2;
    pub const GPS_RAW_INT: u32 = 24;
    pub const SCALED_IMU: u32 = 26;
    pub const RAW_IMU: u32 = 27;
    pub const SCALED_PRESSURE: u32 = 29;
    pub const ATTITUDE: u32 = 30;
    pub const ATTITUDE_QUATERNION: u32 = 31;
    pub const LOCAL_POSITION_NED: u32 = 32;
    pub const HIGHRES_IMU: u32 = 105;
    pub const TIMESYNC: u32 = 111;
    pub const SCALED_IMU2: u32 = 116;
    pub const EKF_STATUS_REPORT: u32 = 193;
    pub const ESTIMATOR_STATUS: u32 = 230;
    pub const EXTENDED_SYS_STATE: u32 = 245;
    pub const ODOMETRY: u32 = 331;
}

#[derive(Debug, Clone)]
struct Entry {
    id: u32,
    default_us: Option<u64>,
    interval_us: Option<u64>,
    next_due_us: u64,
    /// PX4's rule: when it was last sent (its `_last_sent`).
    last_sent_us: Option<u64>,
}

/// How a flavour decides that a stream is due.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Schedule {
    /// Due every interval, catching up within the slack: the average rate
    /// is the one asked whatever the tick (ArduPilot's scheduler, roughly).
    CatchUp,
    /// PX4's `MavlinkStream::update` rule, evaluated on the simulator's
    /// ticks as PX4's SITL does in lockstep: due once `dt > interval − 0.3 ×
    /// loop delay / 10`; then `last += interval` if `dt < 1.5 × interval`,
    /// else `last = now`. On a 4 ms tick a 5 ms interval (200 Hz) is sent
    /// every second tick: 125 Hz, as PX4's SITL grants.
    Px4Loop { loop_delay_us: u64 },
}

/// The stream schedule of one autopilot.
#[derive(Debug, Clone)]
pub struct StreamTable {
    entries: Vec<Entry>,
    schedule: Schedule,
}

/// The interval of a stream at `hz`, µs.
pub fn period_us(hz: f64) -> Option<u64> {
    Some((1e6 / hz).round() as u64)
}

impl StreamTable {
    /// A schedule starting from `defaults`, `(message id, interval µs)`
    /// (`None`: known but off until asked); a flavour's defaults come from
    /// [`crate::wire::FlavourBehaviour::default_streams`].
    pub fn new(defaults: Vec<(u32, Option<u64>)>, schedule: Schedule) -> Self {
        Self {
            entries: defaults
                .into_iter()
                .map(|(id, d)| Entry {
                    id,
                    default_us: d,
                    interval_us: d,
                    next_due_us: 0,
                    last_sent_us: None,
                })
                .collect(),
            schedule,
        }
    }

    /// Back to the defaults (reboot).
    pub fn reset(&mut self) {
        for e in &mut self.entries {
            e.interval_us = e.default_us;
            e.next_due_us = 0;
            e.last_sent_us = None;
        }
    }

    /// Whether message `id` may be sent at boot time `now_us` (with `tol_us`
    /// slack for data-driven messages); advances its schedule when it may.
    pub fn due(&mut self, id: u32, now_us: u64, tol_us: u64) -> bool {
        let Some(e) = self.entries.iter_mut().find(|e| e.id == id) else {
            return false;
        };
        let Some(iv) = e.interval_us else {
            return false;
        };
        if let Schedule::Px4Loop { loop_delay_us } = self.schedule {
            let Some(last) = e.last_sent_us else {
                e.last_sent_us = Some(now_us); // never sent: at once
                return true;
            };
            if last > now_us {
                return false;
            }
            let dt = now_us - last;
            if dt <= iv.saturating_sub(loop_delay_us / 10 * 3) {
                return false;
            }
            e.last_sent_us = Some(if 3 * iv > 2 * dt { last + iv } else { now_us });
            return true;
        }
        if now_us + tol_us < e.next_due_us {
            return false;
        }
        e.next_due_us = e.next_due_us.saturating_add(iv);
        if e.next_due_us + tol_us <= now_us || e.next_due_us > now_us + 2 * iv {
            e.next_due_us = now_us + iv;
        }
        true
    }

    /// Handle MAV_CMD_SET_MESSAGE_INTERVAL(param1 = id, param2 = interval µs).
    pub fn set_interval(&mut self, id: f32, interval_us: f32, now_us: u64) -> MavResult {
        if !(id.is_finite() && interval_us.is_finite()) || id < 0.0 {
            return MavResult::MAV_RESULT_DENIED;
        }
        let id = id as u32;
        let Some(e) = self.entries.iter_mut().find(|e| e.id == id) else {
            return MavResult::MAV_RESULT_DENIED;
        };
        e.interval_us = if interval_us < 0.0 {
            None
        } else if interval_us == 0.0 {
            e.default_us
        } else {
            Some((interval_us as u64).max(1000))
        };
        e.next_due_us = now_us;
        e.last_sent_us = None;
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// Current interval of `id`: `None` = not supported, `Some(None)` = off.
    pub fn interval_us(&self, id: u32) -> Option<Option<u64>> {
        self.entries
            .iter()
            .find(|e| e.id == id)
            .map(|e| e.interval_us)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flavour::Flavour;
    use crate::scenario::Scenario;
    use crate::wire::behaviour_of;

    fn defaults(flavour: Flavour) -> StreamTable {
        let sc = Scenario::load("survey").unwrap();
        let b = behaviour_of(flavour, &sc);
        StreamTable::new(b.default_streams(&sc), b.stream_schedule())
    }

    #[test]
    fn interval_semantics_follow_the_spec() {
        let mut t = defaults(Flavour::ArduPilot);
        assert_eq!(
            t.interval_us(id::HIGHRES_IMU),
            Some(None),
            "ArduPilot: off by default"
        );
        assert_eq!(
            t.set_interval(105.0, 10_000.0, 0),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(t.interval_us(id::HIGHRES_IMU), Some(Some(10_000)));
        t.set_interval(105.0, -1.0, 0);
        assert_eq!(t.interval_us(id::HIGHRES_IMU), Some(None));
        t.set_interval(26.0, 100_000.0, 0);
        t.set_interval(26.0, 0.0, 0);
        assert_eq!(
            t.interval_us(id::SCALED_IMU),
            Some(Some(20_000)),
            "0 = default"
        );
        assert_eq!(
            t.set_interval(9999.0, 1000.0, 0),
            MavResult::MAV_RESULT_DENIED
        );
        t.set_interval(26.0, 100_000.0, 0);
        t.reset();
        assert_eq!(t.interval_us(id::SCALED_IMU), Some(Some(20_000)));
    }

    #[test]
    fn due_keeps_the_requested_rate() {
        let mut t = defaults(Flavour::Px4);
        t.set_interval(105.0, 10_000.0, 0);
        // 200 Hz samples, 100 Hz requested: every other one.
        let sent = (0..200u64)
            .filter(|k| t.due(id::HIGHRES_IMU, k * 5000, 2500))
            .count();
        assert_eq!(sent, 100);
    }
}
