//! Setting the filter up from the options: which states are estimated (by
//! configuration, then by observability), the process noise, the variance
//! floors, the rest detector, and the delays counted against the IMU's lag.

use tracing::warn;

use super::filter::Filter;
use super::observability;
use super::options::EstimatorOptions;
use super::predict::ProcessNoise;
use super::rest::{RestDetector, RestThresholds};
use super::state::{
    ATT, BA, BBARO, BG, GPS_ERR, MAG_B, MAG_N, N, POS, STATE_NAMES, StateMask, VEL,
};
use super::vibration;

/// The states estimated: the configured ones, less those found
/// unobservable over a flight (returned by name, and warned about).
pub fn estimated_states(o: &EstimatorOptions) -> (StateMask, Vec<&'static str>) {
    let unobservable = observability::unobservable_over_a_flight(o);
    let mut mask = configured_mask(o);
    // Attitude, velocity and position are the output and are propagated
    // whatever their observability; every other state found unobservable
    // (the biases, the field, the GPS error) is frozen: kept in P as a
    // consider state, never corrected (notes §II: a state the sensors do
    // not make observable must not be estimated).
    for name in &unobservable {
        if let Some(i) = STATE_NAMES.iter().position(|n| n == name)
            && i >= BG
        {
            mask.0[i] = false;
        }
    }
    if !unobservable.is_empty() {
        warn!(
            states = ?unobservable,
            "not observable with the configured sensors; all but attitude, velocity and position are frozen"
        );
    }
    (mask, unobservable)
}

/// States frozen by configuration (sensors disabled, optional states off).
fn configured_mask(o: &EstimatorOptions) -> StateMask {
    let mut m = StateMask::all();
    if !o.imu.estimate_accel_bias {
        m.set_block(BA, 3, false);
    }
    if !(o.baro.enabled && o.baro.estimate_bias) {
        m.set_block(BBARO, 1, false);
    }
    if !(o.mag.enabled && o.mag.estimate_earth_field) {
        m.set_block(MAG_N, 3, false);
    }
    if !(o.mag.enabled && o.mag.estimate_bias) {
        m.set_block(MAG_B, 3, false);
    }
    if !o.gps.enabled || o.gps.correlated_error_consider {
        m.set_block(GPS_ERR, 3, false);
    }
    m
}

pub fn new_rest(o: &EstimatorOptions) -> RestDetector {
    let z = &o.zupt;
    RestDetector::new(
        RestThresholds {
            window_s: z.window_s,
            gyro_max_radps: z.gyro_max_radps,
            gyro_std_max_radps: z.gyro_std_max_radps,
            accel_std_max_mps2: z.accel_std_max_mps2,
            accel_norm_tolerance_mps2: z.accel_norm_tolerance_mps2,
        },
        // Enough for the window at 2 kHz.
        (z.window_s * 2000.0).ceil() as usize + 8,
    )
}

/// Continuous process noise from the sensor figures (see `options`).
pub fn process_noise(o: &EstimatorOptions) -> ProcessNoise {
    let mut q = [0.0; N];
    let mut set = |start: usize, len: usize, v: f64| {
        for qi in q.iter_mut().skip(start).take(len) {
            *qi = v;
        }
    };
    set(ATT, 3, o.imu.gyro_noise_density.powi(2));
    set(VEL, 3, o.imu.accel_noise_density.powi(2));
    set(BG, 3, o.imu.gyro_bias_random_walk.powi(2));
    set(BA, 3, o.imu.accel_bias_random_walk.powi(2));
    set(BBARO, 1, o.baro.bias_random_walk.powi(2));
    set(MAG_N, 3, o.mag.earth_field_random_walk.powi(2));
    set(MAG_B, 3, o.mag.bias_random_walk.powi(2));
    set(GPS_ERR, 2, o.gps.correlated_error_std_m.powi(2));
    set(GPS_ERR + 2, 1, o.gps.correlated_error_std_v_m.powi(2));
    ProcessNoise {
        qc_diag: q,
        gps_err_tau_s: o.gps.correlated_error_time_s,
    }
}

/// A filter at its configured location, not started yet.
pub fn new_filter(o: &EstimatorOptions, mask: StateMask) -> Filter {
    let f = &o.filter;
    let mut floors = [0.0; N];
    for (i, fl) in floors.iter_mut().enumerate() {
        *fl = match i {
            ATT..=2 => f.min_att_std_deg.to_radians().powi(2),
            VEL..=5 => f.min_vel_std_mps.powi(2),
            POS..=8 => f.min_pos_std_m.powi(2),
            _ => 0.0,
        };
    }
    let disc = f.discretization;
    let filter = Filter::new(
        process_noise(o),
        disc,
        f.covariance_period_ms * 1e-3,
        floors,
        mask,
        f.default_lat_deg.to_radians(),
        f.default_alt_m,
    );
    if o.imu.vibration_adaptive {
        filter.with_vibration_meter(vibration::VibrationMeter::new(
            o.imu.vibration_time_constant_s,
        ))
    } else {
        filter
    }
}
