//! Covariance surgery, in one place: a start, the resets of a state to a
//! measurement, and the changes of navigation frame (the origin set at the
//! first fix, re-anchoring on long flights). Each edits the nominal state,
//! `P` and the state history together, so that they stay one consistent
//! estimate; nothing else writes them but `predict` and `fuse`.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

use super::kalman::Filter;
use crate::estimator::earth::LocalFrame;
use crate::estimator::predict::CovAccumulator;
use crate::estimator::state::{ATT, BBARO, Cov, GPS_ERR, MAG_N, N, Nominal, POS, VEL};

/// Replace the rows/columns of `[start, start+len)` of `p` by a diagonal of
/// variance `var`: the states are reset, uncorrelated with the rest.
pub fn reset_block_of(p: &mut Cov, start: usize, len: usize, var: f64) {
    for i in start..start + len {
        for j in 0..N {
            p[(i, j)] = 0.0;
            p[(j, i)] = 0.0;
        }
        p[(i, i)] = var;
    }
}

impl Filter {
    /// Start the filter at `x` with covariance `p`, at `time_us`: pending
    /// propagation and the history are dropped.
    pub fn initialize(&mut self, x: Nominal, p: Cov, time_us: u64) {
        self.x = x;
        self.p = p;
        self.acc = CovAccumulator::default();
        self.history.clear();
        self.time_us = time_us;
    }

    /// Reset states `[start, start+len)` to variance `var`, uncorrelated
    /// (after bringing `P` up to date).
    pub fn reset_block(&mut self, start: usize, len: usize, var: f64) {
        self.flush_covariance();
        reset_block_of(&mut self.p, start, len, var);
    }

    /// Correct the position and velocity by a jump (a reset to a
    /// measurement): the state history moves with them, the frame does not.
    pub fn jump(&mut self, dpos: &Vector3<f64>, dvel: &Vector3<f64>) {
        self.x.pos_ned_m += dpos;
        self.x.vel_ned_mps += dvel;
        self.history.shift(dpos, dvel);
    }

    /// The GPS error states to zero, with these variances (horizontal, vertical).
    pub fn reset_gps_error(&mut self, var_h: f64, var_v: f64) {
        self.x.gps_err_ned_m = Vector3::zeros();
        self.reset_block(GPS_ERR, 2, var_h);
        self.reset_block(GPS_ERR + 2, 1, var_v);
    }

    /// The baro bias to `bias_m`, with variance `var`.
    pub fn reset_baro_bias(&mut self, bias_m: f64, var: f64) {
        self.x.baro_bias_m = bias_m;
        self.reset_block(BBARO, 1, var);
    }

    /// The earth field to `ned_gauss`, with variance `var` per axis.
    pub fn reset_earth_field(&mut self, ned_gauss: Vector3<f64>, var: f64) {
        self.x.mag_earth_ned_gauss = ned_gauss;
        self.reset_block(MAG_N, 3, var);
    }

    /// The plane z = 0 is at this altitude (the first baro reading, before
    /// any GPS fix); the baro bias starts at variance `bias_var` there.
    pub fn set_alt_ref(&mut self, alt_ref_m: f64, bias_var: f64) {
        self.alt_ref_m = Some(alt_ref_m);
        self.reset_block(BBARO, 1, bias_var);
    }

    /// The local frame is now `frame`, its plane z = 0 at `alt_ref_m`.
    pub fn set_frame(&mut self, frame: LocalFrame, alt_ref_m: f64) {
        self.frame = Some(frame);
        self.alt_ref_m = Some(alt_ref_m);
    }

    /// Move the origin by `-dpos` (every position, of the state, the
    /// history, the ground and the start, gains `dpos`); axes unchanged.
    pub fn shift_origin(&mut self, dpos: &Vector3<f64>) {
        self.x.pos_ned_m += dpos;
        if let Some(g) = &mut self.ground_down_m {
            *g += dpos.z;
        }
        self.history.shift(dpos, &Vector3::zeros());
        self.start_offset_ned_m -= dpos;
    }

    /// Re-express the navigation state in axes rotated by `c`, about `p0`:
    /// `q ← C q`, `v ← C v`, `p ← C (p − p₀)`, the earth field and GPS error
    /// likewise, the history too, and `P ← T P Tᵀ` with `T` = C on those
    /// blocks. The attitude error is global (NED), so it turns with the axes:
    /// `R' = C R` makes `I + [δθ']× = C (I + [δθ]×) Cᵀ`, i.e. `δθ' = C δθ`.
    /// Without the `P` part, the tilt ↔ accelerometer-bias correlation the
    /// zero-velocity updates built would point along the old axes.
    pub fn rotate_nav_frame(&mut self, c: &Rotation3<f64>, p0: &Vector3<f64>) {
        let cm = c.into_inner();
        let cq = UnitQuaternion::from_rotation_matrix(c);
        self.flush_covariance();
        let x = &mut self.x;
        x.q_nb = cq * x.q_nb;
        x.vel_ned_mps = cm * x.vel_ned_mps;
        x.pos_ned_m = cm * (x.pos_ned_m - p0);
        x.mag_earth_ned_gauss = cm * x.mag_earth_ned_gauss;
        x.gps_err_ned_m = cm * x.gps_err_ned_m;
        let mut t = Cov::identity();
        for b in [ATT, VEL, POS, MAG_N, GPS_ERR] {
            t.fixed_view_mut::<3, 3>(b, b).copy_from(&cm);
        }
        self.p = t * self.p * t.transpose();
        self.history.reframe(c, p0);
        self.start_offset_ned_m = cm * (self.start_offset_ned_m + p0);
        // The ground is a point below the vehicle; its depth changes with p₀.
        if let Some(g) = &mut self.ground_down_m {
            *g -= p0.z;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reset_block_leaves_its_states_uncorrelated() {
        let mut p = Cov::from_element(0.5);
        for i in 0..N {
            p[(i, i)] = 2.0;
        }
        reset_block_of(&mut p, POS, 3, 7.0);
        for i in POS..POS + 3 {
            assert_eq!(p[(i, i)], 7.0);
            for j in (0..N).filter(|&j| j != i) {
                assert_eq!((p[(i, j)], p[(j, i)]), (0.0, 0.0));
            }
        }
        assert_eq!(p[(ATT, VEL)], 0.5);
    }
}
