//! What the mock autopilot says of its vehicle: the armed flag (HEARTBEAT
//! `base_mode`) and its land detector's verdict (EXTENDED_SYS_STATE
//! `landed_state`), from the flight plan's lift-off and touchdown with each
//! autopilot's delays:
//! - armed [`ARM_BEFORE_LIFTOFF_S`] before lift-off; disarmed after
//!   touchdown by the autopilot's auto-disarm (PX4 `COM_DISARM_LAND` 2 s,
//!   ArduCopter `DISARM_DELAY` 10 s);
//! - in the air from lift-off, on the ground again
//!   [`LAND_DETECT_S`] after touchdown (PX4's land detector, ArduCopter's
//!   `land_complete`, both ≈ 1 s). A fixed wing rolls on the ground first:
//!   in the air once its ground speed passes [`FW_FLYING_SPEED_MPS`] (PX4's
//!   `LNDFW_VEL_XY_MAX`), on the ground [`LAND_DETECT_S`] after it falls
//!   below it at the end of a flight that lands.
//!
//! The scenario's `autopilot_state` says how much of it is sent: `full`
//! (both; ArduPilot sends EXTENDED_SYS_STATE only when asked, as the real
//! one does), `armed` (no EXTENDED_SYS_STATE) or `none` (every HEARTBEAT
//! disarmed, as a log converted without the flag): the rotors spin
//! whatever is said.

use mavlink::dialects::common::MavLandedState;

use crate::flavour::Flavour;
pub use crate::scenario::AutopilotState;
use crate::scenario::Scenario;
use crate::trajectory::Trajectory;

/// Armed this long before lift-off, s.
pub const ARM_BEFORE_LIFTOFF_S: f64 = 2.0;
/// The land detector confirms a touchdown this long after it, s.
pub const LAND_DETECT_S: f64 = 1.0;
/// A fixed wing flies above this ground speed, m/s.
pub const FW_FLYING_SPEED_MPS: f64 = 5.0;

/// The armed window and the land detector's verdict over the flight.
#[derive(Debug, Clone)]
pub struct VehicleState {
    report: AutopilotState,
    /// Rotors on from, s (0 for a flight that starts in the air).
    armed_from_s: f64,
    /// Auto-disarm after the touchdown, s.
    disarm_at_s: Option<f64>,
    /// When the land detector sees flight begin, and the touchdown it
    /// confirms [`LAND_DETECT_S`] later, s.
    liftoff_s: Option<f64>,
    landed_at_s: Option<f64>,
}

impl VehicleState {
    pub fn new(sc: &Scenario, flavour: Flavour) -> VehicleState {
        let tr = Trajectory::new(sc).ok();
        let liftoff_s = tr.as_ref().and_then(|t| t.liftoff_s);
        let touchdown_s = tr.as_ref().and_then(|t| t.touchdown_s);
        let (flying_s, landed_s) = match (&tr, sc.vehicle == "fixed_wing") {
            (Some(tr), true) => fixed_wing_flight(tr, sc.duration_s(), liftoff_s, touchdown_s),
            _ => (liftoff_s, touchdown_s),
        };
        let disarm_delay_s = match flavour {
            Flavour::Px4 => 2.0,
            Flavour::ArduPilot => 10.0,
        };
        VehicleState {
            report: sc.autopilot_state,
            armed_from_s: liftoff_s.map_or(0.0, |t| (t - ARM_BEFORE_LIFTOFF_S).max(0.0)),
            disarm_at_s: touchdown_s.map(|t| t + disarm_delay_s),
            liftoff_s: flying_s,
            landed_at_s: landed_s.map(|t| t + LAND_DETECT_S),
        }
    }

    /// Whether the motors run at scenario time `t_s` (what the baro's rotor
    /// wash needs), whatever the autopilot says.
    pub fn rotors_on(&self, t_s: f64) -> bool {
        t_s >= self.armed_from_s && self.disarm_at_s.is_none_or(|d| t_s < d)
    }

    /// The HEARTBEAT's armed flag at `t_s`.
    pub fn armed_flag(&self, t_s: f64) -> bool {
        self.report != AutopilotState::None && self.rotors_on(t_s)
    }

    /// Whether EXTENDED_SYS_STATE is sent at all.
    pub fn sends_landed_state(&self) -> bool {
        self.report == AutopilotState::Full
    }

    /// The land detector at `t_s`.
    pub fn landed_state(&self, t_s: f64) -> MavLandedState {
        let up = self.liftoff_s.is_none_or(|l| t_s >= l);
        let down = self.landed_at_s.is_some_and(|l| t_s >= l);
        if up && !down {
            MavLandedState::MAV_LANDED_STATE_IN_AIR
        } else {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND
        }
    }
}

/// A fixed wing's flight as its land detector sees it: from the first time
/// its ground speed passes [`FW_FLYING_SPEED_MPS`] after the lift-off to
/// the last time it falls below it before the touchdown (sampled at 0.05 s).
fn fixed_wing_flight(
    tr: &Trajectory,
    duration_s: f64,
    liftoff_s: Option<f64>,
    touchdown_s: Option<f64>,
) -> (Option<f64>, Option<f64>) {
    let Some(up) = liftoff_s else {
        return (None, touchdown_s);
    };
    let fast = |t: f64| tr.eval(t).vel_ned_mps.xy().norm() > FW_FLYING_SPEED_MPS;
    let steps = ((duration_s - up) / 0.05).ceil() as usize;
    let times: Vec<f64> = (0..=steps).map(|k| up + k as f64 * 0.05).collect();
    let flying = times.iter().copied().find(|&t| fast(t)).unwrap_or(up);
    let landed = touchdown_s.map(|down| {
        times
            .iter()
            .copied()
            .rfind(|&t| t <= down && fast(t))
            .map_or(down, |t| t + 0.05)
    });
    (Some(flying), landed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn survey_arms_flies_lands_and_disarms() {
        let sc = Scenario::load("survey").unwrap();
        let v = VehicleState::new(&sc, Flavour::Px4);
        let tr = Trajectory::new(&sc).unwrap();
        let (up, down) = (tr.liftoff_s.unwrap(), tr.touchdown_s.unwrap());
        assert!((up - 20.0).abs() < 1e-9, "{up}");
        assert!((down - (sc.duration_s() - 30.0)).abs() < 1e-9, "{down}");
        let ground = MavLandedState::MAV_LANDED_STATE_ON_GROUND;
        let air = MavLandedState::MAV_LANDED_STATE_IN_AIR;
        assert!(!v.armed_flag(up - 2.5) && v.armed_flag(up - 1.5));
        assert_eq!(
            (v.landed_state(up - 0.1), v.landed_state(up)),
            (ground, air)
        );
        assert_eq!(v.landed_state(down + 0.5), air);
        assert_eq!(v.landed_state(down + 1.0), ground);
        assert!(v.armed_flag(down + 1.9) && !v.armed_flag(down + 2.0));
        // ArduCopter disarms later; `none` never says armed, the rotors spin.
        let ap = VehicleState::new(&sc, Flavour::ArduPilot);
        assert!(ap.armed_flag(down + 9.9) && !ap.armed_flag(down + 10.0));
        let mut quiet = sc.clone();
        quiet.autopilot_state = AutopilotState::None;
        let n = VehicleState::new(&quiet, Flavour::Px4);
        assert!(!n.armed_flag(up) && n.rotors_on(up) && !n.sends_landed_state());
    }

    #[test]
    fn a_fixed_wing_rolls_on_the_ground_before_it_flies() {
        let sc = Scenario::load("cruise").unwrap();
        let v = VehicleState::new(&sc, Flavour::Px4);
        // 15 s at rest, then the roll: 5 m/s after ≈ 8 s.
        let ground = MavLandedState::MAV_LANDED_STATE_ON_GROUND;
        assert_eq!(v.landed_state(20.0), ground);
        assert_eq!(
            v.landed_state(30.0),
            MavLandedState::MAV_LANDED_STATE_IN_AIR
        );
        assert_eq!(v.landed_state(sc.duration_s() - 1.0), ground);
    }

    #[test]
    fn a_flight_starting_in_the_air_is_in_the_air() {
        let sc = Scenario::load("air_start").unwrap();
        let v = VehicleState::new(&sc, Flavour::Px4);
        assert!(v.armed_flag(0.0));
        assert_eq!(v.landed_state(0.0), MavLandedState::MAV_LANDED_STATE_IN_AIR);
    }
}
