//! PX4's HIGHRES_IMU carries the IMU **minus EKF2's bias estimates**
//! (`mavlink/streams/HIGHRES_IMU.hpp`: `accel − accel_bias`, `gyro −
//! gyro_bias`, `mag − mag_bias`, from `estimator_sensor_bias`), and its
//! SCALED_IMU the same `vehicle_imu` integrals without them (integer mg and
//! mrad/s; its magnetometer is the raw `sensor_mag`, before calibration).
//!
//! EKF2's bias estimates move while it flies: on PX4's SIH simulator, with
//! no bias simulated at all, its accelerometer bias went from 0 to +0.29
//! and −0.17 m/s² and its magnetometer bias by ±0.03 G within a 3-minute
//! flight. HIGHRES_IMU then feeds mavnav an IMU whose bias steps as EKF2
//! learns (a 0.3 m/s² step is 1.7° of tilt), and once EKF2 fuses mavnav's
//! estimate the two filters' errors chase each other in a loop.
//!
//! So, on a PX4, mavnav adds EKF2's bias back: the difference of the two
//! messages' low-passed values (time constant [`TAU_S`]) is EKF2's bias,
//! `b = LP(SCALED_IMU) − LP(HIGHRES_IMU)`, and HIGHRES_IMU + `b` is the IMU
//! as the sensor gave it, at full float resolution and its own sample time.
//! The low pass averages SCALED_IMU's truncation to whole mg and mrad/s
//! (what truncation leaves, ≤ 1 LSB, is a constant bias mavnav estimates).
//! A difference beyond [`MAX_ACCEL_DIFF_MPS2`] / [`MAX_GYRO_DIFF_RADPS`] is
//! a transient (the two messages sample a violent manoeuvre differently:
//! 2–10 m/s² for a second on SIH) while it lasts less than
//! [`NOT_ONE_IMU_AFTER_S`] — the last bias is held through it — and beyond
//! that not a bias but another IMU (SCALED_IMU is instance 0, HIGHRES_IMU
//! the selected one): from then on nothing is added for this boot (adding
//! it on and off would step the IMU), and it is logged and counted.
//!
//! The magnetometer only with `decode.restore_px4_mag_bias`: SCALED_IMU's
//! field is uncalibrated, so the difference is EKF2's bias *plus* the
//! calibration; what is added back is how the difference has moved since
//! it was first known (the calibration is constant, EKF2's bias moves) —
//! exact for an offset calibration (SIH has none), wrong by the scale part
//! of a soft-iron one as the vehicle turns.

use nalgebra::Vector3;

/// Low-pass time constant of both messages, s.
pub const TAU_S: f64 = 2.0;
/// Both low passes must have run this long before a bias is added, s.
pub const WARM_UP_S: f64 = 2.0 * TAU_S;
/// Beyond these the two messages are not one IMU.
pub const MAX_ACCEL_DIFF_MPS2: f64 = 1.5;
pub const MAX_GYRO_DIFF_RADPS: f64 = 0.1;
pub const MAX_MAG_DIFF_GAUSS: f64 = 0.3;
/// A difference beyond them this long is another IMU, s.
pub const NOT_ONE_IMU_AFTER_S: f64 = 5.0;

/// A first-order low pass of one message's accel, gyro and mag.
#[derive(Debug, Clone, Copy, Default)]
struct LowPass {
    accel: Vector3<f64>,
    gyro: Vector3<f64>,
    mag: Option<Vector3<f64>>,
    last_us: Option<u64>,
    /// Seconds of data in it.
    span_s: f64,
}

impl LowPass {
    fn push(&mut self, time_us: u64, accel: &Vector3<f64>, gyro: &Vector3<f64>) {
        let dt = match self.last_us {
            // A gap (or time going back: a reboot) restarts it.
            Some(t) if time_us > t && time_us - t < 500_000 => (time_us - t) as f64 * 1e-6,
            Some(t) if time_us == t => return,
            _ => {
                *self = LowPass {
                    accel: *accel,
                    gyro: *gyro,
                    mag: self.mag,
                    last_us: Some(time_us),
                    span_s: 0.0,
                };
                return;
            }
        };
        let a = (dt / TAU_S).min(1.0);
        self.accel += (accel - self.accel) * a;
        self.gyro += (gyro - self.gyro) * a;
        self.last_us = Some(time_us);
        self.span_s += dt;
    }

    fn push_mag(&mut self, field: &Vector3<f64>, dt_s: f64) {
        let a = (dt_s / TAU_S).min(1.0);
        self.mag = Some(self.mag.map_or(*field, |m| m + (field - m) * a));
    }
}

/// What is added to PX4's HIGHRES_IMU, and how often it could not be.
#[derive(Debug, Clone, Default)]
pub struct Px4BiasRestore {
    scaled: LowPass,
    highres: LowPass,
    last_scaled_mag_us: Option<u64>,
    last_highres_mag_us: Option<u64>,
    /// The mag difference when first known (the calibration part).
    mag_diff0: Option<Vector3<f64>>,
    restore_mag: bool,
    /// HIGHRES_IMU samples with EKF2's bias added back.
    pub restored: u64,
    /// Samples left as they came because the two messages differed by more
    /// than any bias (not one IMU): restoring stops for the boot.
    pub not_one_imu: u64,
    given_up: bool,
    /// The last bias within the limits, and since when (HIGHRES µs) the
    /// difference has been beyond them.
    last_good: Option<Ekf2Bias>,
    beyond_since_us: Option<u64>,
    /// Transients held through.
    pub held: u64,
}

/// EKF2's biases as estimated: what HIGHRES_IMU lacks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ekf2Bias {
    pub accel_mps2: Vector3<f64>,
    pub gyro_radps: Vector3<f64>,
}

impl Px4BiasRestore {
    pub fn new(restore_mag: bool) -> Px4BiasRestore {
        Px4BiasRestore {
            restore_mag,
            ..Default::default()
        }
    }

    /// Forget (an autopilot reboot: EKF2 starts anew).
    pub fn reset(&mut self) {
        *self = Px4BiasRestore {
            restored: self.restored,
            not_one_imu: self.not_one_imu,
            held: self.held,
            ..Px4BiasRestore::new(self.restore_mag)
        };
    }

    /// A SCALED_IMU sample (SI units), with its field when it has one.
    pub fn on_scaled(
        &mut self,
        time_us: u64,
        accel: &Vector3<f64>,
        gyro: &Vector3<f64>,
        mag: Option<&Vector3<f64>>,
    ) {
        self.scaled.push(time_us, accel, gyro);
        if let Some(f) = mag {
            let dt = mag_dt(&mut self.last_scaled_mag_us, time_us);
            self.scaled.push_mag(f, dt);
        }
    }

    /// A HIGHRES_IMU accel/gyro sample as it came (before anything is added).
    pub fn on_highres(&mut self, time_us: u64, accel: &Vector3<f64>, gyro: &Vector3<f64>) {
        self.highres.push(time_us, accel, gyro);
    }

    /// A HIGHRES_IMU field as it came.
    pub fn on_highres_mag(&mut self, time_us: u64, field: &Vector3<f64>) {
        let dt = mag_dt(&mut self.last_highres_mag_us, time_us);
        self.highres.push_mag(field, dt);
    }

    fn warm(&self) -> bool {
        self.scaled.span_s >= WARM_UP_S && self.highres.span_s >= WARM_UP_S
    }

    /// EKF2's bias now, once both messages have run [`WARM_UP_S`] and agree
    /// as one IMU's would.
    pub fn bias(&mut self) -> Option<Ekf2Bias> {
        if self.given_up {
            self.not_one_imu += 1;
            return None;
        }
        if !self.warm() {
            return None;
        }
        let b = Ekf2Bias {
            accel_mps2: self.scaled.accel - self.highres.accel,
            gyro_radps: self.scaled.gyro - self.highres.gyro,
        };
        let now_us = self.highres.last_us.unwrap_or(0);
        if b.accel_mps2.amax() <= MAX_ACCEL_DIFF_MPS2 && b.gyro_radps.amax() <= MAX_GYRO_DIFF_RADPS
        {
            self.beyond_since_us = None;
            self.last_good = Some(b);
            self.restored += 1;
            return Some(b);
        }
        let since = *self.beyond_since_us.get_or_insert(now_us);
        if (now_us.saturating_sub(since) as f64) * 1e-6 < NOT_ONE_IMU_AFTER_S {
            if let Some(held) = self.last_good {
                self.held += 1;
                self.restored += 1;
                return Some(held);
            }
            return None;
        }
        self.not_one_imu += 1;
        self.given_up = true;
        tracing::warn!(
            accel_diff_mps2 = b.accel_mps2.amax(),
            gyro_diff_radps = b.gyro_radps.amax(),
            "PX4 SCALED_IMU and HIGHRES_IMU differ by more than a bias for {NOT_ONE_IMU_AFTER_S} s \
             (not one IMU): HIGHRES_IMU is used as it comes for this boot (EKF2's bias estimates stay subtracted)"
        );
        None
    }

    /// What to add to a HIGHRES_IMU field: how EKF2's mag bias moved since
    /// the difference was first known (only with `restore_mag`).
    pub fn mag_correction(&mut self) -> Option<Vector3<f64>> {
        if !self.restore_mag || self.given_up || !self.warm() {
            return None;
        }
        let d = self.scaled.mag? - self.highres.mag?;
        if d.amax() > MAX_MAG_DIFF_GAUSS + self.mag_diff0.map_or(0.0, |d0| d0.amax()) {
            return None;
        }
        let d0 = *self.mag_diff0.get_or_insert(d);
        Some(d - d0)
    }
}

/// Seconds since the previous field of one message (its first: 0, which
/// starts the low pass at the value).
fn mag_dt(last: &mut Option<u64>, time_us: u64) -> f64 {
    let dt = last
        .filter(|&t| time_us > t && time_us - t < 1_000_000)
        .map_or(0.0, |t| (time_us - t) as f64 * 1e-6);
    *last = Some(time_us);
    if dt == 0.0 { TAU_S } else { dt }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 250 Hz of a manoeuvring IMU; SCALED_IMU truncated to whole mg and
    /// mrad/s (as PX4 casts), HIGHRES_IMU minus a bias that ramps as EKF2's
    /// does.
    #[test]
    fn ekf2s_moving_bias_is_recovered_through_scaled_imus_truncation() {
        let mut r = Px4BiasRestore::new(false);
        let g0 = 9.80665;
        let mut last_err = f64::NAN;
        for k in 0..5000u64 {
            let t = k as f64 * 0.004;
            let time_us = 1_000_000 + k * 4000;
            let accel = Vector3::new(
                1.5 * (0.7 * t).sin(),
                0.3 * (1.3 * t).cos(),
                -g0 + 0.2 * (0.4 * t).sin(),
            );
            let gyro = Vector3::new(0.2 * (0.9 * t).sin(), 0.1 * (0.5 * t).cos(), 0.05);
            let bias_a = Vector3::new(0.3 * (t / 10.0).min(1.0), -0.17 * (t / 10.0).min(1.0), 0.01);
            let bias_g = Vector3::new(0.0004, -0.0003, 0.0002 * (t / 10.0).min(1.0));
            let trunc_mg = |v: f64| ((v / g0 * 1000.0) as i16) as f64 / 1000.0 * g0;
            let trunc_mrad = |v: f64| ((v * 1000.0) as i16) as f64 / 1000.0;
            let sa = accel.map(trunc_mg);
            let sg = gyro.map(trunc_mrad);
            // SCALED_IMU at 50 Hz, HIGHRES_IMU at 125 Hz.
            if k % 5 == 0 {
                r.on_scaled(time_us, &sa, &sg, None);
            }
            if k % 2 == 0 {
                r.on_highres(time_us, &(accel - bias_a), &(gyro - bias_g));
                if let Some(b) = r.bias() {
                    last_err = (b.accel_mps2 - bias_a).amax();
                    assert!(
                        (b.gyro_radps - bias_g).amax() < 1.2e-3,
                        "{k}: {:?}",
                        b.gyro_radps - bias_g
                    );
                }
            }
        }
        // Within truncation (1 mg ≈ 0.0098 m/s²) and the low pass's lag of the ramp.
        assert!(last_err < 0.015, "accel bias error {last_err}");
        assert!(r.restored >= 1900, "{}", r.restored);
        assert_eq!(r.not_one_imu, 0);
    }

    #[test]
    fn two_different_imus_are_not_a_bias() {
        let mut r = Px4BiasRestore::new(false);
        let z = Vector3::zeros();
        for k in 0..2000u64 {
            let time_us = k * 4000;
            r.on_scaled(time_us, &Vector3::new(0.0, 0.0, -9.8), &z, None);
            // Another IMU, mounted upside down.
            r.on_highres(time_us, &Vector3::new(0.0, 0.0, 9.8), &z);
            if k >= 1000 {
                assert_eq!(r.bias(), None, "nothing good to hold");
            }
        }
        assert_eq!(r.not_one_imu, 0, "beyond the limits only 4 s so far");
        for k in 2000..2400u64 {
            r.on_scaled(k * 4000, &Vector3::new(0.0, 0.0, -9.8), &z, None);
            r.on_highres(k * 4000, &Vector3::new(0.0, 0.0, 9.8), &z);
        }
        assert_eq!(r.bias(), None);
        assert_eq!(r.not_one_imu, 1);
        // Given up for the boot, even if they came to agree.
        for k in 2000..4000u64 {
            r.on_scaled(k * 4000, &Vector3::new(0.0, 0.0, -9.8), &z, None);
            r.on_highres(k * 4000, &Vector3::new(0.0, 0.0, -9.8), &z);
        }
        assert_eq!(r.bias(), None);
        r.reset();
        for k in 4000..6000u64 {
            r.on_scaled(k * 4000, &Vector3::new(0.0, 0.0, -9.8), &z, None);
            r.on_highres(k * 4000, &Vector3::new(0.0, 0.0, -9.8), &z);
        }
        assert!(r.bias().is_some(), "a new boot tries again");
    }

    #[test]
    fn a_transient_is_held_through() {
        let mut r = Px4BiasRestore::new(false);
        let z = Vector3::zeros();
        let bias = Vector3::new(0.1, 0.0, 0.0);
        let g = Vector3::new(0.0, 0.0, -9.8);
        for k in 0..6000u64 {
            let t = k * 4000;
            // 0.5 s, 8 s in, where SCALED_IMU saw a 10 m/s² shock HIGHRES_IMU did not.
            let shock = if (2000..2125).contains(&k) {
                Vector3::new(0.0, 0.0, 10.0)
            } else {
                z
            };
            r.on_scaled(t, &(g + shock), &z, None);
            r.on_highres(t, &(g - bias), &z);
            if k > 1200 {
                let b = r.bias().expect("held or fresh");
                let err = (b.accel_mps2 - bias).amax();
                // Before it exact; through it held or within the limit; the
                // low pass forgets it over a few τ.
                assert!(k >= 2000 || err < 0.02, "{k}: {err}");
                assert!(err < MAX_ACCEL_DIFF_MPS2 + 0.1, "{k}: {err}");
                if k == 5999 {
                    assert!(err < 0.02, "{err}");
                }
            }
        }
        assert!(r.held > 0);
        assert_eq!(r.not_one_imu, 0);
    }

    #[test]
    fn mag_adds_back_only_how_the_difference_moved() {
        let mut r = Px4BiasRestore::new(true);
        let z = Vector3::zeros();
        let cal_offset = Vector3::new(0.05, -0.02, 0.01);
        for k in 0..4000u64 {
            let time_us = k * 4000;
            let t = k as f64 * 0.004;
            r.on_scaled(
                time_us,
                &z,
                &z,
                Some(&(Vector3::new(0.2, 0.0, 0.4) + cal_offset)),
            );
            let ekf2_mag_bias = Vector3::new(0.0, 0.03 * (t / 8.0).min(1.0), 0.0);
            r.on_highres(time_us, &z, &z);
            r.on_highres_mag(time_us, &(Vector3::new(0.2, 0.0, 0.4) - ekf2_mag_bias));
            if k == 1200 {
                // First known 4.8 s in: EKF2's bias was 0.018 G then.
                assert_eq!(r.mag_correction().map(|c| c.amax() < 1e-9), Some(true));
            }
        }
        // Then (4.8 s) the low pass showed EKF2's ramp 2 s late, 0.0105 G;
        // now its final 0.03 G.
        let c = r.mag_correction().unwrap();
        assert!((c.y - 0.0195).abs() < 2e-3, "{c:?}");
        assert!(c.x.abs() < 1e-6 && c.z.abs() < 1e-6);
    }
}
