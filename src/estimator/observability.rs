//! Observability of the linearized error model (notes §II: "the sensors must
//! make every state kept in the filter's design model observable").
//!
//! For a piecewise-constant model `(Φ_k, H_k)` held over segments, the total
//! observability matrix stacks `H_k Φ_k^j Ψ_k` for `j = 0 … n−1`, where `Ψ_k`
//! is the transition from the first segment to segment `k`. The state is
//! observable iff it has full column rank (Goshen-Meskin & Bar-Itzhack, 1992).
//! A state is reported unobservable when it has a significant component in
//! the null space.
//!
//! `mavnav check` prints this analysis for the configured sensors, at rest
//! in motion and over a whole flight; `run`/`replay` freeze the states other
//! than attitude, velocity and position found unobservable over a flight.

use nalgebra::{DMatrix, Matrix3, UnitQuaternion, Vector3};

use super::aid::baro::baro_measurement;
use super::aid::gps::{gps_position_measurement, gps_velocity_measurement};
use super::aid::mag::{mag_3d_measurement, mag_heading_measurement};
use super::aid::tilt::tilt_measurement;
use super::aid::zero_rate::zero_rate_measurement;
use super::aid::zero_velocity::zero_velocity_measurement;
use super::init::{StartStd, initial_std};
use super::options::{EstimatorOptions, MagFusion};
use super::predict::{CovAccumulator, core_a};
use super::state::{BA, BBARO, CORE, GPS_ERR, MAG_B, MAG_N, N, Nominal, STATE_NAMES};

/// Result of one analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct Observability {
    pub rank: usize,
    pub dim: usize,
    /// Indices (into the analysed state list) with a significant null-space component.
    pub unobservable: Vec<usize>,
    /// Basis of the unobservable subspace (columns), for printing combinations.
    pub null_space: Vec<Vec<f64>>,
}

/// Analyse a sequence of segments `(Φ_k, H_k)`, every state on the same scale.
pub fn analyze(segments: &[(DMatrix<f64>, DMatrix<f64>)]) -> Observability {
    let n = segments[0].0.nrows();
    analyze_scaled(segments, &vec![1.0; n])
}

/// Analyse with each state measured in units of `scales[i]` (its typical
/// uncertainty): the model is that of `x̃ = D⁻¹ x`, `D = diag(scales)`, whose
/// observability matrix is `O D`. The rank does not change; the null-space
/// weights that name the unobservable states become comparable across units
/// (rad, m, gauss): the yaw / earth-field direction combination, for one,
/// is mostly field in rad-and-gauss units (0.2 G per rad) but an even mix
/// in units of the two states' uncertainties.
pub fn analyze_scaled(segments: &[(DMatrix<f64>, DMatrix<f64>)], scales: &[f64]) -> Observability {
    let n = segments[0].0.nrows();
    let mut rows: Vec<DMatrix<f64>> = Vec::new();
    let mut psi = DMatrix::<f64>::identity(n, n);
    for (phi, h) in segments {
        let mut m = psi.clone();
        for _ in 0..n {
            rows.push(h * &m);
            m = phi * m;
        }
        psi = m;
    }
    let total_rows: usize = rows.iter().map(|r| r.nrows()).sum();
    let mut o = DMatrix::<f64>::zeros(total_rows, n);
    let mut r0 = 0;
    for r in rows {
        o.view_mut((r0, 0), (r.nrows(), n)).copy_from(&r);
        r0 += r.nrows();
    }
    for (j, sc) in scales.iter().enumerate() {
        o.column_mut(j).scale_mut(*sc);
    }
    // Normalize rows so that growing powers of Φ do not swamp the rank test.
    for mut row in o.row_iter_mut() {
        let norm = row.norm();
        if norm > 0.0 {
            row /= norm;
        }
    }
    // O = Q R with Q's columns orthonormal: O and the n×n R have the same
    // singular values and right singular vectors, and R's SVD is far
    // cheaper than that of the (segments·n·m)×n stack.
    let r = if o.nrows() > n { o.qr().r() } else { o };
    let svd = r.svd(false, true);
    let v_t = svd.v_t.expect("requested V");
    let smax = svd.singular_values.iter().cloned().fold(0.0, f64::max);
    let tol = smax * 1e-7 * n as f64;
    let mut rank = 0;
    let mut null_space = Vec::new();
    for (i, s) in svd.singular_values.iter().enumerate() {
        if *s > tol {
            rank += 1;
        } else {
            null_space.push(v_t.row(i).iter().cloned().collect::<Vec<f64>>());
        }
    }
    let mut unobservable = Vec::new();
    for i in 0..n {
        let weight: f64 = null_space.iter().map(|v| v[i] * v[i]).sum();
        if weight > 0.05 {
            unobservable.push(i);
        }
    }
    Observability {
        rank,
        dim: n,
        unobservable,
        null_space,
    }
}

/// The notes' baro-inertial example (§II.3): state `[z, v_z, b_Az, b_z]`,
/// `ż = v_z`, `v̇_z = A_zm − b_Az − g`, baro `z_m = z + b_z`. With
/// `with_baro_bias = false` the state is `[z, v_z, b_Az]`.
pub fn baro_inertial_example(with_baro_bias: bool) -> Observability {
    let n = if with_baro_bias { 4 } else { 3 };
    let dt = 0.1;
    let mut phi = DMatrix::<f64>::identity(n, n);
    phi[(0, 1)] = dt;
    phi[(0, 2)] = -0.5 * dt * dt;
    phi[(1, 2)] = -dt;
    let mut h = DMatrix::<f64>::zeros(1, n);
    h[(0, 0)] = 1.0;
    if with_baro_bias {
        h[(0, 3)] = 1.0;
    }
    analyze(&[(phi, h)])
}

/// The operating condition analysed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Condition {
    AtRest,
    InMotion,
    /// A whole flight: at rest, in motion, then at rest at another heading
    /// (the rest updates at both ends). What `run`/`replay` freeze by.
    Flight,
}

/// One line of the report for the configured filter.
#[derive(Debug, Clone, PartialEq)]
pub struct ConfiguredReport {
    pub condition: Condition,
    pub analysed_states: Vec<&'static str>,
    pub rank: usize,
    pub unobservable: Vec<&'static str>,
}

fn state_at(roll: f64, pitch: f64, yaw: f64) -> Nominal {
    Nominal {
        q_nb: UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        mag_earth_ned_gauss: Vector3::new(0.21, 0.01, 0.43),
        ..Nominal::default()
    }
}

/// The scale each state is analysed in: its initial σ ([`initial_std`]),
/// with round figures for what a start sets (attitude 0.1 rad, the
/// alignment's yaw limit; velocity and position the GPS's default
/// accuracies; the gyro bias by the 3σ rule on its turn-on maximum).
fn typical_uncertainty(o: &EstimatorOptions) -> [f64; N] {
    let start = StartStd {
        tilt: 0.1,
        yaw: 0.1,
        vel: o.gps.default_vel_acc_mps,
        pos: o.gps.default_h_acc_m,
        gyro_bias: o.imu.gyro_turn_on_bias_max / 3.0,
    };
    initial_std(o, &start).map(|v| if v.is_finite() && v > 0.0 { v } else { 1.0 })
}

/// Analyse the full error model with the sensors the options enable.
pub fn analyze_configured(o: &EstimatorOptions, condition: Condition) -> ConfiguredReport {
    // States kept: drop the ones the configuration freezes or disables.
    let mut keep: Vec<usize> = (0..GPS_ERR).collect();
    if !o.imu.estimate_accel_bias {
        keep.retain(|i| !(BA..BA + 3).contains(i));
    }
    if !(o.baro.enabled && o.baro.estimate_bias) {
        keep.retain(|&i| i != BBARO);
    }
    if !o.mag.estimate_earth_field {
        keep.retain(|i| !(MAG_N..MAG_N + 3).contains(i));
    }
    if !o.mag.estimate_bias {
        keep.retain(|i| !(MAG_B..MAG_B + 3).contains(i));
    }
    // Heading-only fusion never estimates the earth field or the body bias.
    let heading_only = o.mag.fusion == MagFusion::Heading;
    if !o.mag.enabled || heading_only {
        keep.retain(|i| !(MAG_N..MAG_B + 3).contains(i));
    }
    let g = 9.81;
    let gravity = Vector3::new(0.0, 0.0, g);
    // (roll, pitch, yaw, NED acceleration, at rest) per segment.
    let rest_start = (0.02, -0.01, 0.5, Vector3::zeros(), true);
    // The accelerations sum to zero over the equal segments, so the vehicle
    // is at rest again when the flight's final rest begins (a zero-velocity
    // update on a vehicle still moving would be an impossible flight, and
    // made heading look observable with no heading sensor at all).
    let motion = [
        (0.1, -0.05, 0.3, Vector3::new(1.0, 0.0, 0.0), false),
        (-0.15, 0.1, 1.9, Vector3::new(0.0, -1.5, 0.3), false),
        (0.05, 0.2, -2.4, Vector3::new(-1.0, 1.0, -0.5), false),
        (0.2, -0.1, -0.9, Vector3::new(0.0, 0.5, 0.2), false),
    ];
    let rest_end = (-0.01, 0.03, -2.0, Vector3::zeros(), true);
    let poses: Vec<(f64, f64, f64, Vector3<f64>, bool)> = match condition {
        Condition::AtRest => vec![rest_start],
        Condition::InMotion => motion.to_vec(),
        Condition::Flight => std::iter::once(rest_start)
            .chain(motion)
            .chain(std::iter::once(rest_end))
            .collect(),
    };
    let dt = 0.5;
    let mut segments = Vec::new();
    for (roll, pitch, yaw, acc_n, at_rest) in poses {
        let x = state_at(roll, pitch, yaw);
        let r: Matrix3<f64> = x.q_nb.to_rotation_matrix().into_inner();
        let f_n = acc_n - gravity;
        let acc = CovAccumulator {
            dt_s: dt,
            r_dt: r * dt,
            f_n_dt: f_n * dt,
        };
        let a = core_a(&acc);
        let mut a_full = DMatrix::<f64>::zeros(N, N);
        for i in 0..CORE {
            for j in 0..CORE {
                a_full[(i, j)] = a[(i, j)];
            }
        }
        let phi_full = (a_full * dt).exp();
        let mut h_rows: Vec<Vec<f64>> = Vec::new();
        let mut push = |h: &dyn Fn(usize, usize) -> f64, m: usize| {
            for r in 0..m {
                h_rows.push((0..N).map(|c| h(r, c)).collect());
            }
        };
        if o.gps.enabled {
            let m = gps_position_measurement(&Vector3::zeros(), &Vector3::zeros(), 1.0, 1.0);
            if o.gps.fuse_height {
                push(&|r, c| m.h[(r, c)], 3);
            } else {
                push(&|r, c| m.h[(r, c)], 2);
            }
            let m = gps_velocity_measurement(&nalgebra::Vector2::zeros(), &Vector3::zeros(), 1.0);
            push(&|r, c| m.h[(r, c)], 2);
        }
        if o.baro.enabled {
            let m = baro_measurement(0.0, &x, 0.0, 1.0);
            push(&|r, c| m.h[(r, c)], 1);
        }
        if o.mag.enabled {
            if heading_only {
                let m_b = x.q_nb.inverse() * x.mag_earth_ned_gauss;
                let m = mag_heading_measurement(&m_b, &x, 0.0, 1.0);
                push(&|r, c| m.h[(r, c)], 1);
            } else {
                let m = mag_3d_measurement(&Vector3::zeros(), &x, 1.0);
                push(&|r, c| m.h[(r, c)], 3);
            }
        }
        if at_rest {
            if o.zupt.enabled {
                let m = zero_velocity_measurement(&x, 1.0);
                push(&|r, c| m.h[(r, c)], 3);
                let m = zero_rate_measurement(&Vector3::zeros(), &x, &Vector3::zeros(), 1.0);
                push(&|r, c| m.h[(r, c)], 3);
            }
            if o.tilt.enabled {
                let m = tilt_measurement(&Vector3::zeros(), &x, &gravity, 1.0);
                push(&|r, c| m.h[(r, c)], 3);
            }
        }
        let k = keep.len();
        let phi = DMatrix::from_fn(k, k, |i, j| phi_full[(keep[i], keep[j])]);
        let h = DMatrix::from_fn(h_rows.len().max(1), k, |i, j| {
            h_rows.get(i).map(|row| row[keep[j]]).unwrap_or(0.0)
        });
        segments.push((phi, h));
    }
    let scale = typical_uncertainty(o);
    let scales: Vec<f64> = keep.iter().map(|&i| scale[i]).collect();
    let res = analyze_scaled(&segments, &scales);
    ConfiguredReport {
        condition,
        analysed_states: keep.iter().map(|&i| STATE_NAMES[i]).collect(),
        rank: res.rank,
        unobservable: res
            .unobservable
            .iter()
            .map(|&i| STATE_NAMES[keep[i]])
            .collect(),
    }
}

/// The states unobservable in motion with the configured sensors.
pub fn unobservable_in_motion(o: &EstimatorOptions) -> Vec<&'static str> {
    analyze_configured(o, Condition::InMotion).unobservable
}

/// The states unobservable over a whole flight (rest, motion, rest at
/// another heading) with the configured sensors: what `run`/`replay`
/// freeze. Motion alone is too strict a test: without GPS the horizontal
/// accelerometer biases are not observable in flight but are from two rests
/// at different headings (measured on the mock survey with GPS off: freezing
/// them by the in-motion test gave tilt 0.37° against 0.23°).
pub fn unobservable_over_a_flight(o: &EstimatorOptions) -> Vec<&'static str> {
    analyze_configured(o, Condition::Flight).unobservable
}

impl std::fmt::Display for ConfiguredReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let cond = match self.condition {
            Condition::AtRest => "at rest",
            Condition::InMotion => "in motion",
            Condition::Flight => {
                "over a flight (rest, motion, rest at another heading; frozen in run/replay)"
            }
        };
        writeln!(
            f,
            "{cond}: rank {} of {} states",
            self.rank,
            self.analysed_states.len()
        )?;
        if self.unobservable.is_empty() {
            writeln!(f, "  every state is observable")
        } else {
            writeln!(f, "  not observable: {}", self.unobservable.join(", "))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::state::{BG, POS, VEL};

    fn options(edit: impl FnOnce(&mut EstimatorOptions)) -> EstimatorOptions {
        let mut o = crate::config::Config::embedded_default().estimator;
        edit(&mut o);
        o
    }

    #[test]
    fn the_default_sensors_make_every_state_observable_in_motion_and_over_a_flight() {
        let o = options(|_| {});
        assert!(
            analyze_configured(&o, Condition::InMotion)
                .unobservable
                .is_empty()
        );
        assert!(
            analyze_configured(&o, Condition::Flight)
                .unobservable
                .is_empty()
        );
        // At rest: heading, the horizontal accelerometer biases (against
        // tilt) and the magnetic states are not.
        let rest = analyze_configured(&o, Condition::AtRest).unobservable;
        for name in ["att_d", "accel_bias_x", "accel_bias_y", "mag_bias_x"] {
            assert!(rest.contains(&name), "{rest:?}");
        }
    }

    #[test]
    fn without_gps_the_baro_bias_is_unobservable_over_a_flight_and_frozen() {
        let o = options(|c| c.gps.enabled = false);
        let flight = unobservable_over_a_flight(&o);
        assert!(flight.contains(&"baro_bias"), "{flight:?}");
        // Two rests at different headings separate the horizontal
        // accelerometer biases from tilt, which motion alone does not.
        assert!(!flight.contains(&"accel_bias_x"), "{flight:?}");
        let motion = unobservable_in_motion(&o);
        assert!(motion.contains(&"accel_bias_x"), "{motion:?}");
        // In units of each state's uncertainty, the heading / earth-field
        // direction combination names both (in rad and gauss only the
        // heading carried weight).
        assert!(
            motion.contains(&"att_d") && motion.contains(&"mag_earth_e"),
            "{motion:?}"
        );
        let est = crate::estimator::Estimator::new(&o);
        assert!(est.unobservable_states().contains(&"baro_bias"));
    }

    #[test]
    fn the_full_model_repeats_the_notes_baro_inertial_example() {
        // No GPS: the baro bias and the height cannot be told apart …
        let o = options(|c| c.gps.enabled = false);
        let flight = unobservable_over_a_flight(&o);
        assert!(
            flight.contains(&"baro_bias") && flight.contains(&"pos_d"),
            "{flight:?}"
        );
        // … without the bias state the height is observable (§II.3).
        let o = options(|c| {
            c.gps.enabled = false;
            c.baro.estimate_bias = false;
        });
        let r = analyze_configured(&o, Condition::Flight);
        assert!(!r.analysed_states.contains(&"baro_bias"));
        assert!(!r.unobservable.contains(&"pos_d"), "{:?}", r.unobservable);
    }

    #[test]
    fn optional_states_switched_off_are_frozen_and_left_out_of_the_analysis() {
        let o = options(|c| {
            c.baro.estimate_bias = false;
            c.mag.estimate_earth_field = false;
            c.mag.estimate_bias = false;
            c.imu.estimate_accel_bias = false;
        });
        let est = crate::estimator::Estimator::new(&o);
        let mask = est.static_mask();
        for i in [BBARO, MAG_N, MAG_N + 2, MAG_B, MAG_B + 2, BA, BA + 2] {
            assert!(!mask.is_on(i), "{} estimated", STATE_NAMES[i]);
        }
        for i in [0, VEL, POS, BG] {
            assert!(mask.is_on(i), "{} frozen", STATE_NAMES[i]);
        }
        let r = analyze_configured(&o, Condition::InMotion);
        assert_eq!(r.analysed_states.len(), 12, "{:?}", r.analysed_states);
    }

    #[test]
    fn with_no_heading_sensor_heading_is_unobservable_even_over_a_flight() {
        // No GPS, no magnetometer: nothing in a flight that starts and ends
        // at rest can tell the heading (the model has no earth rate).
        let o = options(|c| {
            c.gps.enabled = false;
            c.mag.enabled = false;
        });
        let flight = unobservable_over_a_flight(&o);
        assert!(flight.contains(&"att_d"), "{flight:?}");
    }

    #[test]
    fn heading_only_fusion_is_analysed_with_its_own_model() {
        let o = options(|c| c.mag.fusion = MagFusion::Heading);
        let r = analyze_configured(&o, Condition::InMotion);
        // No earth-field or body-bias states (never estimated that way) …
        assert!(!r.analysed_states.iter().any(|n| n.starts_with("mag_")));
        // … and the heading measurement makes yaw observable even at rest.
        assert!(r.unobservable.is_empty(), "{:?}", r.unobservable);
        let rest = analyze_configured(&o, Condition::AtRest);
        assert!(
            !rest.unobservable.contains(&"att_d"),
            "{:?}",
            rest.unobservable
        );
    }

    #[test]
    fn notes_baro_inertial_example_needs_the_bias_dropped() {
        let with = baro_inertial_example(true);
        assert_eq!(with.rank, 3);
        // z and b_z cannot be told apart.
        assert_eq!(with.unobservable, vec![0, 3]);
        let without = baro_inertial_example(false);
        assert_eq!(without.rank, 3);
        assert!(without.unobservable.is_empty());
    }
}
