//! Aiding sources, one file each (as PX4 EKF2's `aid_sources/`): each has a
//! *control* part (when to start, fuse, stop, reset) and a *measurement
//! model* — pure functions named after what they return (`*_measurement`,
//! the innovation and the Jacobian `H`). All of them fuse through
//! `Core::fuse`, the one shared update routine.

pub mod baro;
pub mod gps;
pub mod gps_speed;
pub mod mag;
pub mod tilt;
pub mod zero_velocity;

/// Lets a pseudo-measurement through at most once per period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RateLimit {
    period_us: u64,
    last_us: Option<u64>,
}

impl RateLimit {
    pub fn new(rate_hz: f64) -> RateLimit {
        RateLimit {
            period_us: (1e6 / rate_hz) as u64,
            last_us: None,
        }
    }

    /// True (and the period restarts) when a period has passed since the last `true`.
    pub fn ready(&mut self, time_us: u64) -> bool {
        if self
            .last_us
            .is_some_and(|t| time_us.saturating_sub(t) < self.period_us)
        {
            return false;
        }
        self.last_us = Some(time_us);
        true
    }

    pub fn clear(&mut self) {
        self.last_us = None;
    }
}

/// Averages a stream of samples down to a fusion rate (the magnetometer and
/// the barometer): each window's mean is fused once, valid at the mean of
/// its sample times.
///
/// A window closes with the sample after which the next one (expected one
/// sample interval later) would end more than half an interval past the
/// period: `t − t_start + 1.5·Δt ≥ period`. So at 50 Hz a 10 Hz window holds
/// 5 samples (100 ms), a 25 Hz window 2; a stream slower than the rate gives
/// one-sample windows, fused as they come (a rule on `t − t_start` alone
/// would hold each one for the next, halving a 10 Hz stream). `Δt` is the
/// interval to the previous sample (unknown for the very first one, which
/// waits for the second); time going backwards counts as Δt = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleWindow<T> {
    period_us: u64,
    zero: T,
    sum: T,
    /// Sum of the sample times relative to the window start, µs.
    sum_dt_us: u64,
    count: u32,
    start_us: Option<u64>,
    last_us: Option<u64>,
}

/// The mean of one closed window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowMean<T> {
    pub value: T,
    /// The mean of the sample times, µs.
    pub time_us: u64,
    pub count: u32,
}

impl<T> SampleWindow<T>
where
    T: Copy + std::ops::AddAssign + std::ops::Div<f64, Output = T>,
{
    /// `zero` is the additive identity of `T`.
    pub fn new(rate_hz: f64, zero: T) -> SampleWindow<T> {
        SampleWindow {
            period_us: (1e6 / rate_hz) as u64,
            zero,
            sum: zero,
            sum_dt_us: 0,
            count: 0,
            start_us: None,
            last_us: None,
        }
    }

    /// Add a sample; the window's mean when this sample closes it.
    pub fn push(&mut self, value: T, time_us: u64) -> Option<WindowMean<T>> {
        let start = *self.start_us.get_or_insert(time_us);
        self.sum += value;
        self.sum_dt_us += time_us.saturating_sub(start);
        self.count += 1;
        let interval_us = self.last_us.map_or(0, |t| time_us.saturating_sub(t));
        self.last_us = Some(time_us);
        let elapsed_us = time_us.saturating_sub(start);
        if elapsed_us + interval_us + interval_us / 2 < self.period_us {
            return None;
        }
        let mean = WindowMean {
            value: self.sum / self.count as f64,
            time_us: start + self.sum_dt_us / self.count as u64,
            count: self.count,
        };
        self.restart();
        Some(mean)
    }

    /// Drop the samples collected (keeps the interval to the last one).
    pub fn restart(&mut self) {
        self.sum = self.zero;
        self.sum_dt_us = 0;
        self.count = 0;
        self.start_us = None;
    }

    /// Forget everything (a reset of the estimator).
    pub fn clear(&mut self) {
        self.restart();
        self.last_us = None;
    }
}

/// Wrap an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

#[cfg(test)]
pub(crate) mod jacobian_check {
    //! Finite-difference check of a measurement Jacobian: perturb the nominal
    //! state by `±ε eᵢ` through the same injection the filter uses, and
    //! compare the central difference of the prediction `h(x)` with `H`'s column.
    use nalgebra::{SMatrix, SVector};

    use crate::estimator::state::{ErrVec, N, Nominal};

    pub fn check<const M: usize>(
        x: &Nominal,
        h_of: impl Fn(&Nominal) -> SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        tol: f64,
    ) {
        let eps = 1e-6;
        for i in 0..N {
            let mut plus = *x;
            let mut minus = *x;
            let mut d = ErrVec::zeros();
            d[i] = eps;
            plus.inject(&d);
            d[i] = -eps;
            minus.inject(&d);
            let col = (h_of(&plus) - h_of(&minus)) / (2.0 * eps);
            for r in 0..M {
                let err = (col[r] - h[(r, i)]).abs();
                assert!(
                    err < tol * (1.0 + h[(r, i)].abs()),
                    "H[{r},{i}] = {} but finite difference gives {}",
                    h[(r, i)],
                    col[r]
                );
            }
        }
    }

    /// A nominal state with every component non-trivial.
    pub fn generic_state() -> Nominal {
        use nalgebra::{UnitQuaternion, Vector3};
        Nominal {
            q_nb: UnitQuaternion::from_euler_angles(0.3, -0.2, 2.1),
            vel_ned_mps: Vector3::new(3.0, -1.0, 0.5),
            pos_ned_m: Vector3::new(10.0, 20.0, -30.0),
            gyro_bias_radps: Vector3::new(0.01, -0.02, 0.005),
            accel_bias_mps2: Vector3::new(0.1, 0.05, -0.1),
            baro_bias_m: 1.5,
            mag_earth_ned_gauss: Vector3::new(0.21, 0.01, 0.43),
            mag_bias_body_gauss: Vector3::new(0.02, -0.01, 0.03),
            gps_err_ned_m: Vector3::new(0.3, -0.4, 0.8),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The windows of a regular stream: (samples, mean time) of each closed one.
    fn windows(rate_hz: f64, stream_hz: f64, n: u64) -> Vec<(u32, u64)> {
        let mut w = SampleWindow::new(rate_hz, 0.0);
        let dt_us = (1e6 / stream_hz) as u64;
        (0..n)
            .filter_map(|i| w.push(1.0, 1_000_000 + i * dt_us))
            .map(|m| (m.count, m.time_us))
            .collect()
    }

    #[test]
    fn a_50_hz_stream_is_averaged_to_the_fusion_rate() {
        // 10 Hz: 5 samples (0, 20, … 80 ms), valid at their mean, 40 ms.
        let w = windows(10.0, 50.0, 500);
        assert!(w.iter().all(|&(n, _)| n == 5), "{w:?}");
        assert_eq!(w.len(), 100);
        assert_eq!(w[0].1, 1_040_000);
        assert_eq!(w[1].1, 1_140_000);
        // 25 Hz: pairs.
        let w = windows(25.0, 50.0, 500);
        assert!(w.iter().all(|&(n, _)| n == 2) && w.len() == 250, "{w:?}");
    }

    #[test]
    fn a_stream_slower_than_the_rate_is_fused_sample_by_sample() {
        // 10 Hz at a 25 Hz fusion rate: after the first (which waits for an
        // interval to be known) one sample per window, none held back.
        let w = windows(25.0, 10.0, 100);
        assert_eq!(w[0], (2, 1_050_000));
        assert!(w[1..].iter().all(|&(n, _)| n == 1), "{w:?}");
        assert_eq!(w.len(), 99);
        // 10 Hz at 10 Hz as well (the old rule on the window's span alone
        // fused pairs: 5 Hz).
        let w = windows(10.0, 10.0, 100);
        assert!(
            w[1..].iter().all(|&(n, _)| n == 1) && w.len() == 99,
            "{w:?}"
        );
    }

    #[test]
    fn the_mean_is_of_the_values_and_time_backwards_does_not_panic() {
        let mut w = SampleWindow::new(25.0, 0.0);
        assert!(w.push(1.0, 1_000_000).is_none());
        let m = w.push(3.0, 1_020_000).unwrap();
        assert_eq!((m.value, m.count, m.time_us), (2.0, 2, 1_010_000));
        // A time stamp before the window's start counts as no time at all.
        assert!(w.push(5.0, 1_040_000).is_none());
        assert!(w.push(7.0, 900_000).is_none());
        let m = w.push(9.0, 1_060_000).unwrap();
        assert_eq!((m.value, m.count, m.time_us), (7.0, 3, 1_046_666));
        w.clear();
        assert!(w.push(1.0, 5_000_000).is_none(), "cleared: waits again");
    }
}
