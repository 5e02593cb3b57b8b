//! What GPS_RAW_INT `vel` means, and how a fix's velocity is read from it.
//! MAVLink defines `vel` as ground speed, and ArduPilot and PX4 with a serial
//! receiver send that; PX4 with a DroneCAN GNSS sends the 3-D speed |v| (its
//! uavcan driver sets `vel_m_s = √(vn² + ve² + vd²)` and the stream forwards
//! it). Here: the detector that tells the two apart from the fixes
//! themselves ("auto"), the horizontal velocity a fix gives for either
//! reading (and their mixture while undecided), and the measurement model of
//! a speed known to be 3-D. Used by `gps.rs`.

use nalgebra::{SMatrix, SVector, Vector2, Vector3};

use crate::estimator::earth::WGS84_A;
use crate::estimator::options::{GpsOptions, GpsSpeed};
use crate::estimator::state::{N, VEL};
use crate::estimator::update::Measurement;

/// What GPS_RAW_INT `vel` measures; `cog` is the horizontal course either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpeedMeaning {
    /// Ground speed |v_NE|, as MAVLink defines it (ArduPilot; PX4 with a
    /// serial u-blox).
    Horizontal,
    /// 3-D speed |v_NED| (PX4 with a DroneCAN GNSS).
    ThreeD,
}

impl SpeedMeaning {
    pub fn describe(self) -> &'static str {
        match self {
            SpeedMeaning::Horizontal => "ground speed",
            SpeedMeaning::ThreeD => "3-D speed |v| (PX4 DroneCAN GNSS)",
        }
    }
}

/// Only fixes where the two readings of `vel` differ by this much are evidence.
const DETECT_MIN_DIFFERENCE_MPS: f64 = 0.1;
/// The vertical velocity must be known this well for a fix to be evidence, m/s.
const DETECT_MAX_VD_STD_MPS: f64 = 0.3;
/// Prior log-odds of the 3-D reading (even odds: the `ardupilot` preset, whose
/// firmware always sends ground speed, configures "horizontal" instead).
const PRIOR_LOG_ODDS_3D: f64 = 0.0;
/// One fix moves the log-odds by at most this much (an outlier cannot decide).
const MAX_LOG_ODDS_STEP: f64 = 3.0;
/// Decided at odds of 100:1, after at least this many evidence fixes.
const DECIDE_LOG_ODDS: f64 = 4.605_170_185_988_091;
const DECIDE_MIN_FIXES: u32 = 5;

/// Fixes kept for the position-track velocity.
const TRACK_LEN: usize = 16;
/// The track velocity spans about this long, s (between 1 and 3 s).
const TRACK_SPAN_S: f64 = 2.0;

/// One fix as the detector keeps it.
#[derive(Debug, Clone, Copy, Default)]
struct TrackPoint {
    /// Time of validity, µs.
    t_us: u64,
    lat_rad: f64,
    lon_rad: f64,
    /// `vel` and its σ (NaN when the fix had no velocity).
    speed_mps: f64,
    speed_sigma_mps: f64,
    /// Estimated vertical velocity at the fix's time, and its σ.
    vd_mps: f64,
    vd_std_mps: f64,
}

/// Decides [`SpeedMeaning`] from the fixes ("auto"), by a sequential
/// likelihood-ratio test. The reference is independent of `vel` itself (the
/// estimate is not: it has fused the speed being judged): the horizontal
/// velocity of the fixes' own position track over ≈ 2 s, and the
/// baro-inertial vertical velocity v̂_D. The track's mean velocity over
/// [t_a, t] is the velocity at the interval's midpoint (exactly, under
/// constant acceleration), so it is compared with the fix nearest that
/// midpoint: its speed `s` and its v̂_D. Where the two readings then differ
/// (a climb or descent: |v_ref| − |v_ref,NE| ≥ 0.1 m/s, v̂_D known to 0.3
/// m/s), each fix adds `(e_h² − e_3d²) / 2σ²` to the log-odds of the 3-D
/// reading, with `e_h = s − |v_ref,NE|`, `e_3d = s − |v_ref|`, and σ² the
/// speed noise plus the track's (white position noise at both ends and the
/// change of the correlated GPS error over Δt, divided by Δt²) plus σ_D².
/// Level flight is no evidence (the readings agree there). Until decided,
/// [`horizontal_velocity`] fuses the mixture of both readings with the
/// current probabilities.
#[derive(Debug, Clone)]
pub struct SpeedMeaningDetector {
    pub decided: Option<SpeedMeaning>,
    /// Set when decided from the data (not configured).
    pub decided_at_us: Option<u64>,
    pub evidence_fixes: u32,
    log_odds_3d: f64,
    /// Time of the last evidence fix, µs.
    last_evidence_us: Option<u64>,
    /// The fixes' time-correlated position error (Gauss–Markov σ, m, and
    /// correlation time, s): it moves the track as well.
    correlated_error_std_m: f64,
    correlated_error_time_s: f64,
    track: [TrackPoint; TRACK_LEN],
    track_count: usize,
    track_next: usize,
}

impl SpeedMeaningDetector {
    pub fn configured(meaning: Option<SpeedMeaning>) -> SpeedMeaningDetector {
        SpeedMeaningDetector {
            decided: meaning,
            decided_at_us: None,
            evidence_fixes: 0,
            log_odds_3d: PRIOR_LOG_ODDS_3D,
            last_evidence_us: None,
            correlated_error_std_m: 0.0,
            correlated_error_time_s: 1.0,
            track: [TrackPoint::default(); TRACK_LEN],
            track_count: 0,
            track_next: 0,
        }
    }

    /// Counts the fixes' correlated position error in the track's noise.
    pub fn with_correlated_error(mut self, std_m: f64, time_s: f64) -> SpeedMeaningDetector {
        self.correlated_error_std_m = std_m;
        self.correlated_error_time_s = time_s.max(1e-3);
        self
    }

    /// Probability that `vel` is the 3-D speed.
    pub fn p_3d(&self) -> f64 {
        match self.decided {
            Some(SpeedMeaning::Horizontal) => 0.0,
            Some(SpeedMeaning::ThreeD) => 1.0,
            None => 1.0 / (1.0 + (-self.log_odds_3d).exp()),
        }
    }

    /// The kept fix whose age at `t_us` is nearest `age_s`, among those
    /// `min_age_s..=max_age_s` old.
    fn nearest(&self, t_us: u64, age_s: f64, min_age_s: f64, max_age_s: f64) -> Option<TrackPoint> {
        let mut best: Option<(f64, TrackPoint)> = None;
        for p in &self.track[..self.track_count] {
            let age = t_us.saturating_sub(p.t_us) as f64 * 1e-6;
            if !(min_age_s..=max_age_s).contains(&age) {
                continue;
            }
            if best.is_none_or(|(b, _)| (age - age_s).abs() < (b - age_s).abs()) {
                best = Some((age, *p));
            }
        }
        best.map(|(_, p)| p)
    }

    /// The evidence `now` gives: the track velocity NE over ≈ 2 s before it,
    /// the time it spans, the fix nearest the span's midpoint, and the change
    /// of the track velocity between the span's two halves.
    fn reference(&self, now: &TrackPoint) -> Option<(Vector2<f64>, f64, TrackPoint, f64)> {
        let old = self.nearest(now.t_us, TRACK_SPAN_S, 1.0, 3.0)?;
        let dt = now.t_us.saturating_sub(old.t_us) as f64 * 1e-6;
        let mid = self.nearest(now.t_us, 0.5 * dt, 0.3 * dt, 0.7 * dt)?;
        let v_full = track_velocity(&old, now);
        let change = (track_velocity(&mid, now) - track_velocity(&old, &mid)).norm();
        Some((v_full, dt, mid, change))
    }

    /// One fix: time of validity, position (σ per axis of its white noise)
    /// and `speed_mps` (σ `speed_sigma_mps`; NaN when the fix has none), with
    /// the estimated vertical velocity at its time. Returns the meaning when
    /// this fix decided it.
    #[allow(clippy::too_many_arguments)]
    pub fn observe(
        &mut self,
        t_us: u64,
        lat_rad: f64,
        lon_rad: f64,
        pos_sigma_m: f64,
        speed_mps: f64,
        speed_sigma_mps: f64,
        vd_mps: f64,
        vd_std_mps: f64,
    ) -> Option<SpeedMeaning> {
        if self.decided.is_some() || !(lat_rad.is_finite() && lon_rad.is_finite()) {
            return None;
        }
        let now = TrackPoint {
            t_us,
            lat_rad,
            lon_rad,
            speed_mps,
            speed_sigma_mps,
            vd_mps,
            vd_std_mps,
        };
        let reference = self.reference(&now);
        self.track[self.track_next] = now;
        self.track_next = (self.track_next + 1) % TRACK_LEN;
        self.track_count = (self.track_count + 1).min(TRACK_LEN);
        let (v_ne, dt, mid, change) = reference?;
        let usable = mid.speed_mps.is_finite()
            && mid.vd_mps.is_finite()
            && mid.vd_std_mps <= DETECT_MAX_VD_STD_MPS;
        if !usable {
            return None;
        }
        let v_ne = v_ne.norm();
        let v_3d = v_ne.hypot(mid.vd_mps);
        if v_3d - v_ne < DETECT_MIN_DIFFERENCE_MPS {
            return None;
        }
        // Track noise: the white position noise at both ends, and the change
        // of the Gauss–Markov error over dt, Var = 2σ²(1 − e^(−dt/τ)).
        let drift_var = 2.0
            * self.correlated_error_std_m.powi(2)
            * (1.0 - (-dt / self.correlated_error_time_s).exp());
        let track_var = (2.0 * pos_sigma_m * pos_sigma_m + drift_var) / (dt * dt);
        // The mean velocity is the midpoint's only under constant
        // acceleration: a changing one (seen as the halves' velocities
        // differing) counts as model error, a quarter of that change.
        let var = mid.speed_sigma_mps.powi(2)
            + track_var
            + mid.vd_std_mps.powi(2)
            + (0.25 * change).powi(2);
        self.evidence_fixes += 1;
        let (e_h, e_3d) = (mid.speed_mps - v_ne, mid.speed_mps - v_3d);
        let step = (e_h * e_h - e_3d * e_3d) / (2.0 * var);
        // Consecutive tracks overlap (a 2 s span, a fix every 0.2 s): each
        // fix counts only for the part of its span that is new since the last
        // evidence, so correlated evidence is not counted ten times.
        let new_fraction = self.last_evidence_us.map_or(1.0, |last| {
            (t_us.saturating_sub(last) as f64 * 1e-6 / dt).min(1.0)
        });
        self.last_evidence_us = Some(t_us);
        self.log_odds_3d += (new_fraction * step).clamp(-MAX_LOG_ODDS_STEP, MAX_LOG_ODDS_STEP);
        if self.evidence_fixes < DECIDE_MIN_FIXES || self.log_odds_3d.abs() < DECIDE_LOG_ODDS {
            return None;
        }
        let meaning = if self.log_odds_3d > 0.0 {
            SpeedMeaning::ThreeD
        } else {
            SpeedMeaning::Horizontal
        };
        self.decided = Some(meaning);
        self.decided_at_us = Some(t_us);
        Some(meaning)
    }

    pub fn describe(&self) -> String {
        match (self.decided, self.decided_at_us) {
            (Some(m), Some(t)) => format!(
                "{} (detected at {:.2} s from {} climbing/descending fixes)",
                m.describe(),
                t as f64 * 1e-6,
                self.evidence_fixes
            ),
            (Some(m), None) => format!("{} (configured)", m.describe()),
            (None, _) => format!(
                "undecided after {} climbing/descending fixes (P(3-D) = {:.2}; both readings mixed)",
                self.evidence_fixes,
                self.p_3d()
            ),
        }
    }
}

/// Mean horizontal velocity NE between two kept fixes (zero if simultaneous).
fn track_velocity(from: &TrackPoint, to: &TrackPoint) -> Vector2<f64> {
    let dt = to.t_us.saturating_sub(from.t_us) as f64 * 1e-6;
    if dt <= 0.0 {
        return Vector2::zeros();
    }
    let d_n = (to.lat_rad - from.lat_rad) * WGS84_A;
    let d_e = (to.lon_rad - from.lon_rad) * WGS84_A * to.lat_rad.cos();
    Vector2::new(d_n, d_e) / dt
}

/// The horizontal velocity a fix gives, and its σ per axis, when `vel` is
/// the 3-D speed with probability `p_3d`. `vel_ne_mps` is the decoded
/// `vel·(cos cog, sin cog)`; `vd_mps`/`vd_std_mps` the estimated vertical
/// velocity.
///
/// - ground speed (p = 0): as decoded.
/// - 3-D speed (p = 1): v_h = √(s² − v̂_D²) along the course, σ by
///   first-order propagation, `σ_h = (s σ_s + |v̂_D| σ_D) / v_h`. Near v_h = 0
///   the root amplifies the noise without bound, so where the 2σ upper bound
///   of v_h, `√((s + 2σ_s)² − (|v̂_D| − 2σ_D)²)`, is below 1 m/s the fix says
///   only "v_NE ≈ 0", with σ = half that bound.
/// - in between: the mixture of the two, mean `(1−p) z_h + p z_3d` and
///   variance `(1−p) σ_h² + p σ_3d² + p (1−p) |z_h − z_3d|²`.
pub fn horizontal_velocity(
    vel_ne_mps: &Vector2<f64>,
    sigma_mps: f64,
    p_3d: f64,
    vd_mps: f64,
    vd_std_mps: f64,
) -> (Vector2<f64>, f64) {
    if p_3d <= 0.0 {
        return (*vel_ne_mps, sigma_mps);
    }
    let (z_3d, sigma_3d) = horizontal_velocity_if_3d(vel_ne_mps, sigma_mps, vd_mps, vd_std_mps);
    if p_3d >= 1.0 {
        return (z_3d, sigma_3d);
    }
    let q = 1.0 - p_3d;
    let mean = vel_ne_mps * q + z_3d * p_3d;
    let var = q * sigma_mps * sigma_mps
        + p_3d * sigma_3d * sigma_3d
        + p_3d * q * (vel_ne_mps - z_3d).norm_squared();
    (mean, var.sqrt())
}

fn horizontal_velocity_if_3d(
    vel_ne_mps: &Vector2<f64>,
    sigma_mps: f64,
    vd_mps: f64,
    vd_std_mps: f64,
) -> (Vector2<f64>, f64) {
    let s = vel_ne_mps.norm();
    let vd = vd_mps.abs();
    let vd_low = (vd - 2.0 * vd_std_mps).max(0.0);
    let upper = ((s + 2.0 * sigma_mps).powi(2) - vd_low * vd_low)
        .max(0.0)
        .sqrt();
    if upper < 1.0 {
        return (Vector2::zeros(), sigma_mps.max(0.5 * upper));
    }
    let v_h = (s * s - vd * vd).max(0.0).sqrt();
    let sigma = ((s * sigma_mps + vd * vd_std_mps) / v_h.max(0.5)).max(sigma_mps);
    // s ≥ upper − 2σ_s > 0 here, so the course is defined.
    (vel_ne_mps * (v_h / s), sigma)
}

/// Below this estimated |v| the 3-D speed is converted to a horizontal
/// velocity instead (|v| is not differentiable at 0), m/s.
pub const SPEED_3D_MIN_MPS: f64 = 1.0;
/// Below this estimated horizontal speed the course says little (receivers
/// hold or smear it when nearly still), m/s.
const COURSE_MIN_MPS: f64 = 1.0;

/// A known 3-D speed `s = |v_NED|` (σ `sigma_mps`) with its horizontal course
/// `course_ne` (unit vector): two rows, `s − |v̂|` with `H = v̂ᵀ/|v̂|`, and the
/// velocity across the course, `0 − c⊥·v̂_NE` with `c⊥ = (−c_E, c_N)`. The
/// receiver's own velocity lies along its course, so the cross-course row has
/// the velocity noise; when the estimated horizontal speed is below
/// `COURSE_MIN_MPS` the course is noise-driven and the row gets σ = 10 m/s.
pub fn gps_speed_3d_measurement(
    speed_mps: f64,
    course_ne: &Vector2<f64>,
    predicted_vel_ned_mps: &Vector3<f64>,
    sigma_mps: f64,
) -> Measurement<2> {
    let v = predicted_vel_ned_mps;
    let norm = v.norm().max(1e-9);
    let across = Vector2::new(-course_ne.y, course_ne.x);
    let mut h = SMatrix::<f64, 2, N>::zeros();
    for k in 0..3 {
        h[(0, VEL + k)] = v[k] / norm;
    }
    h[(1, VEL)] = across.x;
    h[(1, VEL + 1)] = across.y;
    let sigma_across = if v.xy().norm() >= COURSE_MIN_MPS {
        sigma_mps
    } else {
        10.0
    };
    Measurement {
        innovation: SVector::<f64, 2>::new(speed_mps - norm, -across.dot(&v.xy())),
        h,
        r: SMatrix::<f64, 2, 2>::from_diagonal(&Vector2::new(
            sigma_mps * sigma_mps,
            sigma_across * sigma_across,
        )),
    }
}

/// `gps.speed`: "horizontal", "3d", or "auto" (`None`: detect).
pub fn configured_speed_meaning(o: &GpsOptions) -> Option<SpeedMeaning> {
    match o.speed {
        GpsSpeed::Horizontal => Some(SpeedMeaning::Horizontal),
        GpsSpeed::ThreeD => Some(SpeedMeaning::ThreeD),
        GpsSpeed::Auto => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::aid::jacobian_check::{check, generic_state};

    /// A 5 Hz receiver flying `vel_ned` (constant) for `seconds`, read by a
    /// detector that knows v̂_D to 0.02 m/s; `speed_3d`: `vel` is |v_NED|.
    /// Small deterministic noise on position (0.05 m) and speed (0.03 m/s).
    fn fly(
        det: &mut SpeedMeaningDetector,
        vel_ned: Vector3<f64>,
        seconds: f64,
        speed_3d: bool,
    ) -> Option<SpeedMeaning> {
        let (lat0, lon0) = (47.0f64.to_radians(), 8.0f64.to_radians());
        let mut decided = None;
        let mut seed = 12345u64;
        let mut noise = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let fixes = (seconds * 5.0) as u64;
        for k in 0..fixes {
            let t = k as f64 * 0.2;
            let (n, e) = (
                vel_ned.x * t + 0.05 * noise(),
                vel_ned.y * t + 0.05 * noise(),
            );
            let lat = lat0 + n / WGS84_A;
            let lon = lon0 + e / (WGS84_A * lat.cos());
            let truth = if speed_3d {
                vel_ned.norm()
            } else {
                vel_ned.xy().norm()
            };
            let speed = truth + 0.03 * noise();
            let vd = vel_ned.z + 0.02 * noise();
            if let Some(m) = det.observe(
                1_000_000 + k * 200_000,
                lat,
                lon,
                0.05,
                speed,
                0.05,
                vd,
                0.02,
            ) {
                decided = Some(m);
            }
        }
        decided
    }

    #[test]
    fn speed_meaning_is_told_apart_in_a_climb_either_way() {
        let climb = Vector3::new(0.3, 0.4, -2.0);
        let mut det = SpeedMeaningDetector::configured(None);
        assert_eq!(fly(&mut det, climb, 6.0, true), Some(SpeedMeaning::ThreeD));
        assert_eq!(det.p_3d(), 1.0);
        assert!(det.decided_at_us.is_some());
        let mut det = SpeedMeaningDetector::configured(None);
        assert_eq!(
            fly(&mut det, climb, 6.0, false),
            Some(SpeedMeaning::Horizontal)
        );
        assert_eq!(det.p_3d(), 0.0);
        // A fast cruise climb (the readings differ by only 0.21 m/s) still
        // decides, more slowly.
        let cruise_climb = Vector3::new(12.0, 9.0, -2.5);
        let mut det = SpeedMeaningDetector::configured(None);
        assert_eq!(
            fly(&mut det, cruise_climb, 60.0, false),
            Some(SpeedMeaning::Horizontal)
        );
        let mut det = SpeedMeaningDetector::configured(None);
        assert_eq!(
            fly(&mut det, cruise_climb, 60.0, true),
            Some(SpeedMeaning::ThreeD)
        );
    }

    #[test]
    fn speed_meaning_needs_evidence_and_is_not_decided_by_level_flight_or_one_fix() {
        // Level flight: both readings agree, no evidence, even odds.
        let mut det = SpeedMeaningDetector::configured(None);
        assert_eq!(
            fly(&mut det, Vector3::new(5.0, -3.0, 0.0), 30.0, true),
            None
        );
        assert_eq!(det.evidence_fixes, 0);
        assert_eq!(det.p_3d(), 0.5);
        // Overlapping tracks count once: 1.2 s of a strong climb (the first
        // evidence needs 1 s of track) is not yet a decision.
        let mut det = SpeedMeaningDetector::configured(None);
        assert_eq!(fly(&mut det, Vector3::new(0.0, 0.2, -3.0), 1.6, true), None);
        assert!(det.evidence_fixes >= 2, "{}", det.evidence_fixes);
        assert!(det.p_3d() > 0.9, "{}", det.p_3d());
        // A configured meaning is never overturned.
        let mut det = SpeedMeaningDetector::configured(Some(SpeedMeaning::Horizontal));
        assert_eq!(fly(&mut det, Vector3::new(0.3, 0.4, -2.0), 6.0, true), None);
        assert_eq!(det.p_3d(), 0.0);
        assert!(det.describe().contains("configured"));
    }

    #[test]
    fn horizontal_velocity_for_each_reading_and_their_mixture() {
        let decoded = Vector2::new(3.0, 4.0); // s = 5 m/s, course 53°
        // Ground speed: as decoded.
        assert_eq!(
            horizontal_velocity(&decoded, 0.1, 0.0, -3.0, 0.05),
            (decoded, 0.1)
        );
        // 3-D speed with v̂_D = −3: |v_NE| = 4 along the course, σ by first
        // order, (s σ_s + |v_D| σ_D) / v_h = (0.5 + 0.15) / 4.
        let (v, sigma) = horizontal_velocity(&decoded, 0.1, 1.0, -3.0, 0.05);
        assert!((v - Vector2::new(2.4, 3.2)).norm() < 1e-12, "{v}");
        assert!((sigma - 0.1625).abs() < 1e-12, "{sigma}");
        // A vertical climb read as 3-D: v_h is near 0 and the root would
        // amplify the noise, so only "v_NE ≈ 0" with σ = half the 2σ bound.
        let (v, sigma) = horizontal_velocity(&Vector2::new(0.0, 1.5), 0.1, 1.0, -1.5, 0.05);
        let bound = (1.7f64.powi(2) - 1.4f64.powi(2)).sqrt();
        assert!(bound < 1.0);
        assert_eq!(v, Vector2::zeros());
        assert!((sigma - 0.5 * bound).abs() < 1e-12, "{sigma}");
        // Even odds: the mean halfway, the spread of the two in the variance.
        let (v, sigma) = horizontal_velocity(&decoded, 0.1, 0.5, -3.0, 0.05);
        assert!((v - Vector2::new(2.7, 3.6)).norm() < 1e-12, "{v}");
        let var = 0.5 * 0.01 + 0.5 * 0.1625f64.powi(2) + 0.25 * 1.0;
        assert!((sigma - var.sqrt()).abs() < 1e-12, "{sigma}");
    }

    #[test]
    fn speed_3d_jacobian_matches_finite_differences() {
        let x = generic_state();
        let course = Vector2::new(0.6, 0.8);
        let m = gps_speed_3d_measurement(4.0, &course, &x.vel_ned_mps, 0.3);
        check(
            &x,
            |x| {
                let v = x.vel_ned_mps;
                Vector2::new(v.norm(), -course.y * v.x + course.x * v.y)
            },
            &m.h,
            1e-6,
        );
    }
}
