//! Rest detection from the IMU alone: statistics of the gyro and accelerometer
//! over a sliding window (running sums over a fixed ring buffer: O(1) per
//! sample, no allocation after construction). The window means also serve
//! coarse alignment, the zero-angular-rate update and the tilt update.

use nalgebra::Vector3;

use super::airborne::InAir;
use super::filter::Filter;
use super::options::EstimatorOptions;
use super::state::VEL;
use crate::sample::GpsSample;

/// Why a window the IMU's test found quiet was not taken as rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RestVeto {
    /// The vehicle flies (see `estimator::airborne`).
    InAir(InAir),
    /// A recent GPS fix is faster than `zupt.gps_speed_max_mps`.
    GpsSpeed,
    /// Once aligned: the bias-corrected rate or the horizontal specific
    /// force says it turns or accelerates.
    EstimatedMotion,
}

impl RestVeto {
    /// Every veto, in the order of the counters' arrays.
    pub const ALL: [RestVeto; 4] = [
        RestVeto::InAir(InAir::LandDetector),
        RestVeto::InAir(InAir::Height),
        RestVeto::GpsSpeed,
        RestVeto::EstimatedMotion,
    ];
    pub const COUNT: usize = RestVeto::ALL.len();

    pub fn index(self) -> usize {
        match self {
            RestVeto::InAir(a) => a.index(),
            RestVeto::GpsSpeed => InAir::ALL.len(),
            RestVeto::EstimatedMotion => InAir::ALL.len() + 1,
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            RestVeto::InAir(a) => a.describe(),
            RestVeto::GpsSpeed => "GPS speed",
            RestVeto::EstimatedMotion => "estimated rotation or acceleration",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    time_us: u64,
    gyro: Vector3<f64>,
    accel: Vector3<f64>,
}

/// Thresholds of the rest test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestThresholds {
    pub window_s: f64,
    pub gyro_max_radps: f64,
    pub gyro_std_max_radps: f64,
    pub accel_std_max_mps2: f64,
    pub accel_norm_tolerance_mps2: f64,
}

#[derive(Debug, Clone)]
pub struct RestDetector {
    th: RestThresholds,
    buf: Box<[Entry]>,
    head: usize,
    len: usize,
    sum_g: Vector3<f64>,
    sum_g2: Vector3<f64>,
    sum_a: Vector3<f64>,
    sum_a2: Vector3<f64>,
    pushes_since_recompute: usize,
    /// The IMU's noise floor: the lowest full-window std seen while the
    /// autopilot said the vehicle was on the ground (∞ until then).
    floor_gyro_std: f64,
    floor_accel_std: f64,
}

/// A window is quiet up to this multiple of the IMU's measured noise floor…
pub const NOISE_FLOOR_FACTOR: f64 = 2.0;
/// … but the thresholds rise to at most this multiple of the configured ones.
pub const NOISE_FLOOR_CAP: f64 = 4.0;

/// Window statistics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowStats {
    pub n: usize,
    pub span_s: f64,
    pub mean_gyro: Vector3<f64>,
    pub mean_accel: Vector3<f64>,
    /// √(Σ per-axis variance).
    pub gyro_std: f64,
    pub accel_std: f64,
}

impl RestDetector {
    pub fn new(th: RestThresholds, capacity: usize) -> RestDetector {
        let e = Entry {
            time_us: 0,
            gyro: Vector3::zeros(),
            accel: Vector3::zeros(),
        };
        RestDetector {
            th,
            buf: vec![e; capacity.max(8)].into_boxed_slice(),
            head: 0,
            len: 0,
            sum_g: Vector3::zeros(),
            sum_g2: Vector3::zeros(),
            sum_a: Vector3::zeros(),
            sum_a2: Vector3::zeros(),
            pushes_since_recompute: 0,
            floor_gyro_std: f64::INFINITY,
            floor_accel_std: f64::INFINITY,
        }
    }

    /// A window taken while the autopilot says the vehicle is on the ground
    /// (landed state, or disarmed): its std bounds the IMU's noise floor.
    /// A noisier IMU than the thresholds were set for (PX4's SIH: 0.12 m/s²
    /// and 0.012 rad/s per 125 Hz sample, 3-D, against 0.1 and 0.01) would
    /// otherwise never be quiet: no alignment at rest, no zero-velocity
    /// update on the ground. Only with the autopilot's word: a floor learnt
    /// in flight would let the flight's vibration pass as rest.
    pub fn observe_ground_window(&mut self, s: &WindowStats) {
        if s.span_s >= 0.8 * self.th.window_s && s.gyro_std.is_finite() && s.accel_std.is_finite() {
            self.floor_gyro_std = self.floor_gyro_std.min(s.gyro_std);
            self.floor_accel_std = self.floor_accel_std.min(s.accel_std);
        }
    }

    /// The std thresholds in use: the configured ones, raised to
    /// [`NOISE_FLOOR_FACTOR`] × the measured noise floor (at most
    /// [`NOISE_FLOOR_CAP`] × the configured ones).
    pub fn std_thresholds(&self) -> (f64, f64) {
        let raise = |cfg: f64, floor: f64| {
            if floor.is_finite() {
                cfg.max(NOISE_FLOOR_FACTOR * floor)
                    .min(NOISE_FLOOR_CAP * cfg)
            } else {
                cfg
            }
        };
        (
            raise(self.th.gyro_std_max_radps, self.floor_gyro_std),
            raise(self.th.accel_std_max_mps2, self.floor_accel_std),
        )
    }

    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
        self.recompute();
    }

    /// Ring index of the `i`-th entry (`head`, `i` < capacity: one
    /// conditional subtraction instead of an integer division per access).
    fn ring(&self, i: usize) -> usize {
        let k = self.head + i;
        if k >= self.buf.len() {
            k - self.buf.len()
        } else {
            k
        }
    }

    fn at(&self, i: usize) -> &Entry {
        &self.buf[self.ring(i)]
    }

    fn pop_front(&mut self) {
        let e = *self.at(0);
        self.sum_g -= e.gyro;
        self.sum_g2 -= e.gyro.component_mul(&e.gyro);
        self.sum_a -= e.accel;
        self.sum_a2 -= e.accel.component_mul(&e.accel);
        self.head = self.ring(1);
        self.len -= 1;
    }

    fn recompute(&mut self) {
        self.sum_g = Vector3::zeros();
        self.sum_g2 = Vector3::zeros();
        self.sum_a = Vector3::zeros();
        self.sum_a2 = Vector3::zeros();
        for i in 0..self.len {
            let e = *self.at(i);
            self.sum_g += e.gyro;
            self.sum_g2 += e.gyro.component_mul(&e.gyro);
            self.sum_a += e.accel;
            self.sum_a2 += e.accel.component_mul(&e.accel);
        }
        self.pushes_since_recompute = 0;
    }

    pub fn push(&mut self, time_us: u64, gyro: Vector3<f64>, accel: Vector3<f64>) {
        let window_us = (self.th.window_s * 1e6) as u64;
        while self.len > 0 && self.at(0).time_us + window_us < time_us {
            self.pop_front();
        }
        if self.len == self.buf.len() {
            self.pop_front();
        }
        let idx = self.ring(self.len);
        self.buf[idx] = Entry {
            time_us,
            gyro,
            accel,
        };
        self.len += 1;
        self.sum_g += gyro;
        self.sum_g2 += gyro.component_mul(&gyro);
        self.sum_a += accel;
        self.sum_a2 += accel.component_mul(&accel);
        self.pushes_since_recompute += 1;
        // Bound the round-off of the running sums.
        if self.pushes_since_recompute >= 100_000 {
            self.recompute();
        }
    }

    pub fn stats(&self) -> Option<WindowStats> {
        if self.len < 4 {
            return None;
        }
        let n = self.len as f64;
        let mg = self.sum_g / n;
        let ma = self.sum_a / n;
        let var = |s2: &Vector3<f64>, m: &Vector3<f64>| -> f64 {
            ((s2 / n) - m.component_mul(m))
                .iter()
                .map(|v| v.max(0.0))
                .sum::<f64>()
        };
        Some(WindowStats {
            n: self.len,
            span_s: (self.at(self.len - 1).time_us - self.at(0).time_us) as f64 * 1e-6,
            mean_gyro: mg,
            mean_accel: ma,
            gyro_std: var(&self.sum_g2, &mg).sqrt(),
            accel_std: var(&self.sum_a2, &ma).sqrt(),
        })
    }

    /// At rest over a (nearly) full window, given the local gravity magnitude.
    pub fn at_rest(&self, gravity_mps2: f64) -> bool {
        self.stats().is_some_and(|s| self.is_rest(&s, gravity_mps2))
    }

    /// The rest test on window statistics already computed (`stats`).
    pub fn is_rest(&self, s: &WindowStats, gravity_mps2: f64) -> bool {
        let (gyro_std_max, accel_std_max) = self.std_thresholds();
        s.span_s >= 0.8 * self.th.window_s
            && s.mean_gyro.norm() < self.th.gyro_max_radps
            && s.gyro_std < gyro_std_max
            && s.accel_std < accel_std_max
            && (s.mean_accel.norm() - gravity_mps2).abs() < self.th.accel_norm_tolerance_mps2
    }
}

/// What the rest vetoes read besides the window.
#[derive(Debug, Clone, Copy)]
pub struct VetoInputs<'a> {
    pub filter: &'a Filter,
    /// Initialized: the estimate can sharpen the test.
    pub aligned: bool,
    /// In the air, and on what evidence (`estimator::airborne`).
    pub in_air: Option<InAir>,
    pub last_gps: Option<&'a GpsSample>,
    pub opts: &'a EstimatorOptions,
}

/// Why a window the IMU's test found quiet is not rest, if it is not: the
/// vehicle flies, a recent fix is fast, or the estimate says it moves.
pub fn veto(st: &WindowStats, time_us: u64, v: &VetoInputs) -> Option<RestVeto> {
    v.in_air.map(RestVeto::InAir).or_else(|| {
        if gps_says_moving(v.last_gps, time_us, v.opts) {
            Some(RestVeto::GpsSpeed)
        } else if v.aligned && attitude_says_moving(v.filter, st, v.opts) {
            Some(RestVeto::EstimatedMotion)
        } else {
            None
        }
    })
}

/// A recent (≤ 1 s) 3-D fix with a valid velocity faster than
/// `zupt.gps_speed_max_mps` vetoes the IMU's rest detector.
fn gps_says_moving(last_gps: Option<&GpsSample>, time_us: u64, o: &EstimatorOptions) -> bool {
    let Some(g) = last_gps else {
        return false;
    };
    o.gps.enabled
        && g.vel_valid
        && g.fix_type >= 3
        && time_us.saturating_sub(g.time_us) < 1_000_000
        && g.vel_n_mps.hypot(g.vel_e_mps) > o.zupt.gps_speed_max_mps
}

/// Once aligned, the estimate sharpens the IMU's rest test: the window's
/// bias-corrected rate must be below `zupt.rate_max_aligned_radps`, and its
/// bias-corrected specific force, rotated to NED, must have a horizontal
/// part below `zupt.horizontal_accel_max_mps2` (and its vertical part
/// within that of gravity), and its vertical speed must not be clearly
/// (3σ) above `zupt.gps_speed_max_mps`. The raw test must allow
/// for the whole turn-on gyro bias (1 °/s) and only sees |f|, so a slow
/// pitch-up or a 2 m/s² take-off roll would otherwise pass as rest, and
/// the zero-rate update would corrupt the gyro bias with the rotation.
fn attitude_says_moving(filter: &Filter, st: &WindowStats, o: &EstimatorOptions) -> bool {
    let z = &o.zupt;
    let x = filter.x();
    let rate = st.mean_gyro - x.gyro_bias_radps;
    let f_ned = x.q_nb * (st.mean_accel - x.accel_bias_mps2);
    // At rest f = −g: vertically too (a lift-off's first 0.5 s, a
    // landing's flare), where the raw test allows |f| ± 0.5 m/s².
    let vertical_mps2 = (f_ned.z + filter.gravity_mps2()).abs();
    // The baro-inertial vertical speed, when clearly non-zero: a climb
    // at constant speed is quiet to the IMU.
    let v_d = x.vel_ned_mps.z;
    let climbing = v_d.abs() > z.gps_speed_max_mps && v_d * v_d > 9.0 * filter.variance(VEL + 2);
    rate.norm() > z.rate_max_aligned_radps
        || f_ned.xy().norm() > z.horizontal_accel_max_mps2
        || vertical_mps2 > z.horizontal_accel_max_mps2
        || climbing
}

/// Dead reckoning, not at rest: low dynamics (|f| within 0.3 m/s² of g, rate
/// below 0.2 rad/s) and no banked turn let a loose inclinometer keep tilt
/// bounded (the tilt source's condition).
pub fn low_dynamics_without_gps(filter: &Filter, st: &WindowStats, o: &EstimatorOptions) -> bool {
    (st.mean_accel.norm() - filter.gravity_mps2()).abs() < 0.3
        && st.mean_gyro.norm() < 0.2
        && !banked_turn(filter, st, o)
}

/// A sustained horizontal acceleration the |f| ≈ g test cannot see: a
/// coordinated turn at bank φ has |f| = g / cos φ (13° passes 0.3 m/s²)
/// and, at speed, a small rate; its specific force rotated to NED with
/// the estimated attitude has a horizontal part ≈ g tan φ. Allowed: the
/// rest test's `zupt.horizontal_accel_max_mps2` plus what a 3σ tilt
/// error alone would put there (3 g σ_tilt).
fn banked_turn(filter: &Filter, st: &WindowStats, o: &EstimatorOptions) -> bool {
    let x = filter.x();
    let sd = filter.att_std_rpy(&x.q_nb);
    let allowed = o.zupt.horizontal_accel_max_mps2 + 3.0 * filter.gravity_mps2() * sd.x.max(sd.y);
    // The horizontal part of the window's bias-corrected specific force,
    // rotated to NED with the estimated attitude, m/s².
    let horizontal = (x.q_nb * (st.mean_accel - x.accel_bias_mps2)).xy().norm();
    horizontal > allowed
}

#[cfg(test)]
mod tests {
    use super::*;

    fn th() -> RestThresholds {
        RestThresholds {
            window_s: 0.5,
            gyro_max_radps: 0.05,
            gyro_std_max_radps: 0.01,
            accel_std_max_mps2: 0.1,
            accel_norm_tolerance_mps2: 0.5,
        }
    }

    #[test]
    fn still_is_rest_and_shaking_is_not() {
        let mut d = RestDetector::new(th(), 512);
        for i in 0..200u64 {
            let wobble = if i % 2 == 0 { 1e-3 } else { -1e-3 };
            d.push(
                i * 5000,
                Vector3::new(0.01, wobble, 0.0),
                Vector3::new(0.0, 0.0, -9.81),
            );
        }
        assert!(d.at_rest(9.81));
        for i in 200..400u64 {
            let shake = if i % 2 == 0 { 1.0 } else { -1.0 };
            d.push(i * 5000, Vector3::zeros(), Vector3::new(shake, 0.0, -9.81));
        }
        assert!(!d.at_rest(9.81));
        let s = d.stats().unwrap();
        assert!((s.accel_std - 1.0).abs() < 1e-3);
        assert!(s.span_s <= 0.5 + 1e-9);
    }
}
