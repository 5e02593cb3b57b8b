//! Is the vehicle flying? Rest (the zero-velocity, zero-rate and tilt
//! pseudo-measurements) is only true on the ground, but to the IMU a calm
//! hover looks like rest: a simulator's rotors do not vibrate, and a hover or
//! a climb at constant speed has |f| = g and no rotation. Fused there,
//! "v = 0" holds the estimate while the vehicle drifts, GPS is then rejected
//! and reset, and an autopilot flying on the estimate circles off its
//! setpoint (issue: ArduCopter SITL hovers 6–14 m off).
//!
//! The evidence, strongest first:
//! 1. the autopilot's land detector (EXTENDED_SYS_STATE `landed_state`), while
//!    fresh: in the air (taking off, flying, landing) or on the ground;
//! 2. its armed flag (HEARTBEAT): a disarm after an armed HEARTBEAT means the
//!    vehicle is down. A vehicle never seen armed says nothing (a log
//!    converter may write every HEARTBEAT disarmed), and armed says nothing
//!    either (idling on the ground, or flying);
//! 3. without either, the height above where the vehicle last rested:
//!    it has taken off once `zupt.takeoff_height_m` above that ground, and
//!    stays in the air until back within `zupt.landed_height_m` of it. The
//!    height is the barometer's (pressure altitude smoothed over
//!    [`BARO_SMOOTHING_S`]): it is relative by nature, where the fused height
//!    follows the GPS height, whose error is metres over a flight (1.9 m
//!    on the mock survey's landing). Without a baro, the estimate's, while
//!    its σ is below `zupt.takeoff_height_m` (unaided, it says nothing).
//!
//!    The ground is taken at the first rest and then only follows the
//!    height at rest at up to [`GROUND_FOLLOW_MPS`] (a baro's weather
//!    drift), so a quiet climb the IMU takes for rest cannot carry the
//!    ground up with it; it is taken anew at the first rest after the
//!    autopilot says the vehicle is down (it may have landed elsewhere).
//!
//! An air start (no rest before the estimator started, and a GPS velocity
//! above `zupt.gps_speed_max_mps`) sets the latch with no ground known:
//! only the autopilot's word brings rest back.
//!
//! Each answer names its evidence, so the summary can say what vetoed rest.
//! What this cannot tell without the autopilot's word: a hover below
//! `zupt.takeoff_height_m` from a landing, and a landing at another height
//! (no rest until the autopilot disarms) — see the README.

use crate::estimator::options::ZuptOptions;
use crate::sample::{LandedState, VehicleStateSample};

/// The autopilot's word counts this long after its message, µs (both
/// messages stream at ≥ 1 Hz).
pub const STATE_FRESH_US: u64 = 3_000_000;
/// Averaging time of the baro altitude, s (50 Hz at 0.5 m σ → ≈ 0.07 m).
pub const BARO_SMOOTHING_S: f64 = 0.5;
/// A baro altitude older than this is not used, µs.
const BARO_FRESH_US: u64 = 1_000_000;
/// The ground follows the height at rest by at most this, m/s: a baro
/// drifts with the weather by ≈ 1 hPa/h ≈ 0.002 m/s; a climb is ≥ 0.1 m/s.
pub const GROUND_FOLLOW_MPS: f64 = 0.02;

/// A stamp `t` is fresh at `now` for `max_us` (a stamp from the future,
/// e.g. the old boot clock after a reboot, is not).
fn fresh(now: u64, t: u64, max_us: u64) -> bool {
    now >= t && now - t <= max_us
}

/// Why the vehicle is taken to be in the air.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InAir {
    /// The autopilot's land detector says so.
    LandDetector,
    /// It climbed above `zupt.takeoff_height_m` and has not come back down,
    /// or it started in the air (an air start) and has not been seen down.
    Height,
}

impl InAir {
    /// Every kind of evidence, in the order of the counters' arrays.
    pub const ALL: [InAir; 2] = [InAir::LandDetector, InAir::Height];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn describe(self) -> &'static str {
        match self {
            InAir::LandDetector => "autopilot says in the air",
            InAir::Height => "above the ground it rested on, or never seen on it",
        }
    }
}

/// One height source: its latest value and the ground's.
#[derive(Debug, Clone, Copy, Default)]
struct Height {
    /// Up, m, and when, µs.
    now: Option<(f64, u64)>,
    /// Up where the vehicle rests, m, and when it was last moved, µs.
    ground: Option<(f64, u64)>,
}

impl Height {
    fn above_ground_m(&self, time_us: u64) -> Option<f64> {
        let (up, t) = self.now?;
        fresh(time_us, t, BARO_FRESH_US).then_some(up - self.ground?.0)
    }

    /// At rest: the ground is here (`retake`, or below the ground: a quiet
    /// climb cannot go down), or moves up towards here at
    /// [`GROUND_FOLLOW_MPS`] at most.
    fn rest_here(&mut self, retake: bool) {
        let Some((up, t)) = self.now else {
            return;
        };
        self.ground = Some(match self.ground {
            Some((g, tg)) if !retake => {
                let max_m = GROUND_FOLLOW_MPS * t.saturating_sub(tg) as f64 * 1e-6;
                (g + (up - g).min(max_m), t)
            }
            _ => (up, t),
        });
    }
}

#[derive(Debug, Clone)]
pub struct Airborne {
    use_autopilot_state: bool,
    takeoff_height_m: f64,
    landed_height_m: f64,
    /// The latest landed state and when it came, µs.
    landed: Option<(LandedState, u64)>,
    /// The latest armed flag and when it came, µs.
    armed: Option<(bool, u64)>,
    /// An armed HEARTBEAT was seen (so a disarmed one means something).
    seen_armed: bool,
    /// Smoothed baro altitude and the estimate's height (up, m).
    baro: Height,
    estimate: Height,
    /// The height latch: taken off and not yet landed.
    took_off: bool,
    /// The autopilot said the vehicle is down: the next rest takes the
    /// ground anew.
    retake_ground: bool,
}

impl Airborne {
    pub fn new(z: &ZuptOptions) -> Airborne {
        Airborne {
            use_autopilot_state: z.use_autopilot_state,
            takeoff_height_m: z.takeoff_height_m,
            landed_height_m: z.landed_height_m,
            landed: None,
            armed: None,
            seen_armed: false,
            baro: Height::default(),
            estimate: Height::default(),
            took_off: false,
            retake_ground: false,
        }
    }

    /// After an estimator reset (an IMU gap, an autopilot reboot): the local
    /// frame is new, so the estimate's ground is gone, and the time stamps
    /// may be on a new boot clock, so what the autopilot said and the latest
    /// baro are forgotten until they come again. The baro's ground (an
    /// absolute pressure altitude) and the take-off latch stay: the vehicle
    /// is where it was.
    pub fn on_estimator_reset(&mut self) {
        self.estimate = Height::default();
        self.baro.now = None;
        self.landed = None;
        self.armed = None;
    }

    pub fn on_vehicle_state(&mut self, s: &VehicleStateSample) {
        if !self.use_autopilot_state {
            return;
        }
        if let Some(l) = s.landed {
            self.landed = Some((l, s.time_us));
            self.took_off = l.in_air();
            self.retake_ground |= !l.in_air();
        }
        if let Some(a) = s.armed {
            if self.seen_armed && !a && self.armed.is_some_and(|(was, _)| was) {
                // Disarmed after flying or idling: down.
                self.took_off = false;
                self.retake_ground = true;
            }
            self.seen_armed |= a;
            self.armed = Some((a, s.time_us));
        }
    }

    /// A barometer pressure altitude, m (first-order low-pass, τ =
    /// [`BARO_SMOOTHING_S`]; restarted after a gap).
    pub fn on_baro_altitude(&mut self, time_us: u64, alt_m: f64) {
        let smoothed = match self.baro.now {
            Some((_, t)) if time_us == t => return, // the same instant again
            Some((prev, t)) if time_us > t && time_us - t <= BARO_FRESH_US => {
                let dt = (time_us - t) as f64 * 1e-6;
                prev + dt / (BARO_SMOOTHING_S + dt) * (alt_m - prev)
            }
            _ => alt_m,
        };
        self.baro.now = Some((smoothed, time_us));
    }

    /// The estimate's height (up, m, in the estimator's local frame) and its
    /// σ, once per IMU sample before [`Airborne::in_air`]. Without baro or
    /// GPS the vertical channel is unaided and its height says nothing: with
    /// a σ above `zupt.takeoff_height_m` it is not used.
    pub fn on_estimate_height(&mut self, time_us: u64, up_m: f64, std_m: f64) {
        self.estimate.now = (std_m <= self.takeoff_height_m).then_some((up_m, time_us));
    }

    /// The estimator started in the air (no rest seen, GPS says it moves):
    /// flying, with no ground known, until the autopilot says it is down.
    pub fn on_air_start(&mut self) {
        self.took_off = true;
    }

    /// The vehicle rests here: the ground for the height test (see the
    /// module docs for how far it may move).
    pub fn on_rest(&mut self) {
        self.baro.rest_here(self.retake_ground);
        self.estimate.rest_here(self.retake_ground);
        self.retake_ground = false;
    }

    /// The autopilot says, freshly, that the vehicle is on the ground: its
    /// land detector (landed state ON_GROUND) or its HEARTBEAT (disarmed).
    pub fn autopilot_says_on_ground(&self, time_us: u64) -> bool {
        let fresh = |t: u64| fresh(time_us, t, STATE_FRESH_US);
        match (self.landed, self.armed) {
            (Some((l, t)), _) if fresh(t) => !l.in_air(),
            (_, Some((false, t))) => fresh(t),
            _ => false,
        }
    }

    /// In the air at `time_us`, and on what evidence; `None`: on the ground
    /// or not known to fly (the IMU's rest test decides).
    pub fn in_air(&mut self, time_us: u64) -> Option<InAir> {
        let fresh = |t: u64| fresh(time_us, t, STATE_FRESH_US);
        if let Some((l, t)) = self.landed
            && fresh(t)
        {
            return l.in_air().then_some(InAir::LandDetector);
        }
        if let Some((false, t)) = self.armed
            && self.seen_armed
            && fresh(t)
        {
            return None;
        }
        // No height above a known ground: the latch stays as it is.
        let h = self
            .baro
            .above_ground_m(time_us)
            .or_else(|| self.estimate.above_ground_m(time_us));
        match h {
            Some(h) if self.took_off && h < self.landed_height_m => self.took_off = false,
            Some(h) if !self.took_off && h > self.takeoff_height_m => self.took_off = true,
            _ => {}
        }
        self.took_off.then_some(InAir::Height)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det() -> Airborne {
        let z = crate::config::Config::embedded_default().estimator.zupt;
        Airborne::new(&z)
    }

    fn state(t_s: f64, armed: Option<bool>, landed: Option<LandedState>) -> VehicleStateSample {
        VehicleStateSample {
            time_us: (t_s * 1e6) as u64,
            armed,
            landed,
            nav_origin: None,
        }
    }

    /// Baro at `alt_m` for `secs` from `t0_s` at 50 Hz; returns the end time, µs.
    fn baro(a: &mut Airborne, t0_s: f64, secs: f64, alt_m: f64) -> u64 {
        let n = (secs * 50.0) as u64;
        let t0 = (t0_s * 1e6) as u64;
        for k in 0..n {
            a.on_baro_altitude(t0 + k * 20_000, alt_m);
        }
        t0 + n.saturating_sub(1) * 20_000
    }

    #[test]
    fn the_land_detector_decides_while_fresh() {
        let mut a = det();
        a.on_vehicle_state(&state(1.0, None, Some(LandedState::InAir)));
        assert_eq!(a.in_air(1_500_000), Some(InAir::LandDetector));
        a.on_vehicle_state(&state(2.0, None, Some(LandedState::OnGround)));
        assert_eq!(a.in_air(2_500_000), None);
        // On the ground at 100 m, then 10 m up: while the "on ground" is
        // fresh it wins; once stale the height test takes over.
        let t = baro(&mut a, 2.0, 1.0, 100.0);
        a.on_rest();
        assert_eq!(a.in_air(t), None);
        let t = baro(&mut a, 3.0, 1.5, 110.0);
        assert_eq!(a.in_air(t), None, "fresh word: on the ground");
        let t = baro(&mut a, 4.5, 1.0, 110.0);
        assert_eq!(a.in_air(t), Some(InAir::Height), "stale word: the height");
        // A stamp from the future (the old boot clock) is not fresh either.
        a.on_vehicle_state(&state(100.0, None, Some(LandedState::OnGround)));
        assert_eq!(a.in_air(t), Some(InAir::Height));
    }

    #[test]
    fn a_reboot_forgets_the_old_clocks_stamps() {
        let mut a = det();
        baro(&mut a, 300.0, 2.0, 100.0);
        a.on_rest();
        a.on_vehicle_state(&state(301.0, Some(true), Some(LandedState::OnGround)));
        a.on_estimator_reset();
        // The new boot: a climb to 10 m is seen (the baro's ground stays).
        let t = baro(&mut a, 1.0, 3.0, 110.0);
        assert_eq!(a.in_air(t), Some(InAir::Height));
    }

    #[test]
    fn the_latch_holds_without_a_height_and_the_ground_drops_at_once() {
        let mut a = det();
        let t = baro(&mut a, 0.0, 2.0, 100.0);
        a.on_rest();
        let t2 = baro(&mut a, 2.0, 3.0, 110.0);
        assert!(t2 > t);
        assert_eq!(a.in_air(t2), Some(InAir::Height));
        // The baro goes stale: still in the air.
        assert_eq!(a.in_air(t2 + 1_500_000), Some(InAir::Height));
        // A ground taken high (a roof) drops at once to a lower rest.
        let mut a = det();
        baro(&mut a, 0.0, 2.0, 120.0);
        a.on_rest();
        let t = baro(&mut a, 3.0, 2.0, 100.0);
        a.on_rest();
        let t = baro(&mut a, t as f64 * 1e-6 + 0.02, 1.0, 100.0);
        a.on_rest();
        assert_eq!(a.in_air(t), None);
        let t = baro(&mut a, t as f64 * 1e-6 + 10.0, 3.0, 110.0);
        assert_eq!(a.in_air(t), Some(InAir::Height));
    }

    #[test]
    fn a_stale_in_air_word_keeps_the_vehicle_in_the_air_until_it_comes_down() {
        let mut a = det();
        baro(&mut a, 0.0, 2.0, 500.0);
        a.on_rest();
        a.on_vehicle_state(&state(2.0, None, Some(LandedState::InAir)));
        let t = baro(&mut a, 2.0, 10.0, 500.7); // a hover 0.7 m up
        assert_eq!(
            a.in_air(t),
            Some(InAir::Height),
            "latched by the land detector"
        );
        let t = baro(&mut a, 12.0, 3.0, 500.05);
        assert_eq!(a.in_air(t), None, "back down");
    }

    #[test]
    fn disarm_after_armed_means_down_but_never_armed_means_nothing() {
        let mut a = det();
        baro(&mut a, 0.0, 2.0, 500.0);
        a.on_rest();
        // Never armed: a HEARTBEAT saying disarmed at 10 m does not count.
        a.on_vehicle_state(&state(2.0, Some(false), None));
        let t = baro(&mut a, 2.0, 5.0, 510.0);
        assert_eq!(a.in_air(t), Some(InAir::Height));
        a.on_vehicle_state(&state(7.0, Some(true), None));
        let t = baro(&mut a, 7.0, 1.1, 510.0);
        assert_eq!(a.in_air(t), Some(InAir::Height), "armed, 10 m up");
        // Landed on a roof 10 m up and disarmed: down.
        a.on_vehicle_state(&state(8.1, Some(false), None));
        let t = baro(&mut a, 8.1, 0.5, 510.0);
        assert_eq!(a.in_air(t), None);
    }

    #[test]
    fn height_latch_with_hysteresis() {
        let mut a = det();
        let t = baro(&mut a, 0.0, 2.0, 100.0);
        assert_eq!(a.in_air(t), None, "no ground yet");
        a.on_rest();
        let t = baro(&mut a, 2.0, 3.0, 100.8);
        assert_eq!(a.in_air(t), None, "below take-off height");
        let t = baro(&mut a, 5.0, 3.0, 110.0);
        assert_eq!(a.in_air(t), Some(InAir::Height));
        let t = baro(&mut a, 8.0, 3.0, 100.8);
        assert_eq!(a.in_air(t), Some(InAir::Height), "above the landed height");
        let t = baro(&mut a, 11.0, 3.0, 100.2);
        assert_eq!(a.in_air(t), None, "landed");
        // A stale baro: the estimate's height.
        a.on_estimate_height(20_000_000, 0.0, 0.05);
        a.on_rest();
        a.on_estimate_height(30_000_000, 5.0, 0.1);
        assert_eq!(a.in_air(30_000_000), Some(InAir::Height));
        // An unaided height (σ 2 m) says nothing: back on the ground at 0 m
        // is not seen, the latch holds; an aided one releases it.
        a.on_estimate_height(31_000_000, 0.0, 2.0);
        assert_eq!(a.in_air(31_000_000), Some(InAir::Height));
        a.on_estimate_height(32_000_000, 0.0, 0.1);
        assert_eq!(a.in_air(32_000_000), None);
    }

    #[test]
    fn a_quiet_climb_taken_for_rest_does_not_carry_the_ground_up() {
        let mut a = det();
        let t0 = baro(&mut a, 0.0, 2.0, 100.0);
        a.on_rest();
        // 1 m/s up, every sample "at rest" (the IMU cannot tell).
        let mut latched_at = None;
        for k in 1..500u64 {
            let t = t0 + k * 20_000;
            a.on_baro_altitude(t, 100.0 + k as f64 * 0.02);
            if a.in_air(t).is_some() {
                latched_at.get_or_insert(k as f64 * 0.02);
            } else {
                a.on_rest();
            }
        }
        let h = latched_at.expect("the climb latches");
        // 1 m, plus the smoothing's lag (τ × 1 m/s) and the ground's follow.
        assert!(h < 1.7, "latched {h:.2} m up");
        // A weather drift of 1 m over 10 min at rest moves the ground with it.
        let mut a = det();
        let t0 = baro(&mut a, 0.0, 2.0, 100.0);
        a.on_rest();
        for k in 1..30_000u64 {
            let t = t0 + k * 20_000;
            a.on_baro_altitude(t, 100.0 + k as f64 * (1.0 / 30_000.0));
            assert_eq!(a.in_air(t), None, "drift at {:.1} s", k as f64 * 0.02);
            a.on_rest();
        }
    }

    #[test]
    fn an_air_start_is_flying_until_the_autopilot_says_down() {
        let mut a = det();
        a.on_air_start();
        let t = baro(&mut a, 0.0, 5.0, 300.0);
        assert_eq!(a.in_air(t), Some(InAir::Height), "no ground known");
        a.on_vehicle_state(&state(5.0, Some(true), None));
        a.on_vehicle_state(&state(6.0, Some(false), None));
        assert_eq!(a.in_air(6_100_000), None);
    }

    #[test]
    fn baro_is_smoothed() {
        let mut a = det();
        let mut rng = crate::test_rng::XorShift64::new(7);
        let t0 = baro(&mut a, 0.0, 2.0, 0.0);
        a.on_rest();
        let mut worst = 0.0f64;
        for k in 1..5000u64 {
            let t = t0 + k * 20_000;
            // Uniform with σ = 0.5 m.
            a.on_baro_altitude(t, 0.5 * 3f64.sqrt() * (2.0 * rng.uniform() - 1.0));
            worst = worst.max(a.baro.above_ground_m(t).unwrap().abs());
        }
        // σ ≈ 0.5 √(Δt / 2τ) = 0.07 m: never near the 1 m take-off height.
        assert!(worst < 0.4, "{worst}");
    }
}
