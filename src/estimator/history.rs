//! A short history of the nominal state, so that a delayed measurement (GPS,
//! and the magnetometer, whose reading is older than the IMU sample it rides
//! with) is compared with the state at its time of validity, not "now".
//! Fixed capacity, allocated once: no allocation per IMU sample.

use nalgebra::{UnitQuaternion, Vector3};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PastState {
    pub time_us: u64,
    /// Attitude, body FRD → NED.
    pub q_nb: UnitQuaternion<f64>,
    pub vel_ned_mps: Vector3<f64>,
    pub pos_ned_m: Vector3<f64>,
}

/// Ring buffer of past states, oldest first. A correction applied to every
/// stored state (`shift`) is kept as one running offset: entries are stored
/// minus the offset and read plus it, so `shift` is O(1). The attitude
/// offset is a rotation applied on the left, as the filter injects its global
/// attitude error (`q ← exp(δθ) q`): stored `q = C⁻¹ q_true`, read `C q`.
#[derive(Debug, Clone)]
pub struct History {
    buf: Box<[PastState]>,
    head: usize,
    len: usize,
    offset_pos: Vector3<f64>,
    offset_vel: Vector3<f64>,
    offset_att: UnitQuaternion<f64>,
}

impl History {
    pub fn with_capacity(cap: usize) -> History {
        let empty = PastState {
            time_us: 0,
            q_nb: UnitQuaternion::identity(),
            vel_ned_mps: Vector3::zeros(),
            pos_ned_m: Vector3::zeros(),
        };
        History {
            buf: vec![empty; cap.max(2)].into_boxed_slice(),
            head: 0,
            len: 0,
            offset_pos: Vector3::zeros(),
            offset_vel: Vector3::zeros(),
            offset_att: UnitQuaternion::identity(),
        }
    }

    pub fn clear(&mut self) {
        self.len = 0;
        self.head = 0;
        self.offset_pos = Vector3::zeros();
        self.offset_vel = Vector3::zeros();
        self.offset_att = UnitQuaternion::identity();
    }

    pub fn push(&mut self, s: PastState) {
        let cap = self.buf.len();
        let idx = self.ring(self.len);
        self.buf[idx] = PastState {
            time_us: s.time_us,
            q_nb: self.offset_att.inverse() * s.q_nb,
            vel_ned_mps: s.vel_ned_mps - self.offset_vel,
            pos_ned_m: s.pos_ned_m - self.offset_pos,
        };
        if self.len < cap {
            self.len += 1;
        } else {
            self.head = self.ring(1);
        }
    }

    /// Ring index of entry `i` (`head`, `i` < capacity: a conditional
    /// subtraction instead of an integer division on every IMU sample).
    fn ring(&self, i: usize) -> usize {
        let k = self.head + i;
        if k >= self.buf.len() {
            k - self.buf.len()
        } else {
            k
        }
    }

    /// Entry `i` as stored (without the running offset).
    fn get(&self, i: usize) -> &PastState {
        &self.buf[self.ring(i)]
    }

    fn corrected(&self, s: &PastState) -> PastState {
        PastState {
            time_us: s.time_us,
            q_nb: self.offset_att * s.q_nb,
            vel_ned_mps: s.vel_ned_mps + self.offset_vel,
            pos_ned_m: s.pos_ned_m + self.offset_pos,
        }
    }

    /// Apply a correction to every stored state (after a measurement update,
    /// so later delayed measurements see corrected history).
    pub fn shift(&mut self, dpos: &Vector3<f64>, dvel: &Vector3<f64>) {
        self.offset_pos += dpos;
        self.offset_vel += dvel;
    }

    /// Apply an attitude correction `δθ` (global, NED) to every stored state.
    pub fn rotate(&mut self, dtheta: &Vector3<f64>) {
        if dtheta.norm_squared() > 0.0 {
            self.offset_att = UnitQuaternion::from_scaled_axis(*dtheta) * self.offset_att;
        }
    }

    /// Re-express every stored state in a new frame: `p ← C (p − p₀)`,
    /// `v ← C v`, `q ← C q` (the origin moved to `p₀`, axes rotated by `C`).
    /// O(n), once per re-anchoring.
    pub fn reframe(&mut self, c: &nalgebra::Rotation3<f64>, p0: &Vector3<f64>) {
        let cq = UnitQuaternion::from_rotation_matrix(c);
        for i in 0..self.len {
            let idx = (self.head + i) % self.buf.len();
            let s = self.corrected(&self.buf[idx]);
            self.buf[idx] = PastState {
                time_us: s.time_us,
                q_nb: cq * s.q_nb,
                vel_ned_mps: c * s.vel_ned_mps,
                pos_ned_m: c * (s.pos_ned_m - p0),
            };
        }
        self.offset_pos = Vector3::zeros();
        self.offset_vel = Vector3::zeros();
        self.offset_att = UnitQuaternion::identity();
    }

    /// The state at `time_us`, linearly interpolated; clamped to the stored span.
    pub fn at(&self, time_us: u64) -> Option<PastState> {
        if self.len == 0 {
            return None;
        }
        let first = self.get(0);
        if time_us <= first.time_us {
            return Some(self.corrected(first));
        }
        let last = self.get(self.len - 1);
        if time_us >= last.time_us {
            return Some(self.corrected(last));
        }
        // Binary search for the bracketing pair.
        let (mut lo, mut hi) = (0, self.len - 1);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.get(mid).time_us <= time_us {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let a = self.get(lo);
        let b = self.get(hi);
        let span = (b.time_us - a.time_us) as f64;
        let w = if span > 0.0 {
            (time_us - a.time_us) as f64 / span
        } else {
            0.0
        };
        Some(self.corrected(&PastState {
            time_us,
            q_nb: a.q_nb.nlerp(&b.q_nb, w),
            vel_ned_mps: a.vel_ned_mps.lerp(&b.vel_ned_mps, w),
            pos_ned_m: a.pos_ned_m.lerp(&b.pos_ned_m, w),
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_and_wraps() {
        let mut h = History::with_capacity(4);
        for i in 0..6u64 {
            h.push(PastState {
                time_us: i * 10,
                q_nb: UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1 * i as f64),
                vel_ned_mps: Vector3::new(i as f64, 0.0, 0.0),
                pos_ned_m: Vector3::zeros(),
            });
        }
        // Holds 20, 30, 40, 50.
        assert_eq!(h.at(0).unwrap().time_us, 20);
        assert!((h.at(35).unwrap().vel_ned_mps.x - 3.5).abs() < 1e-12);
        assert!((h.at(99).unwrap().vel_ned_mps.x - 5.0).abs() < 1e-12);
        // A shift moves every stored state, and later pushes are unaffected.
        h.shift(&Vector3::new(1.0, 0.0, 0.0), &Vector3::new(0.5, 0.0, 0.0));
        assert!((h.at(35).unwrap().vel_ned_mps.x - 4.0).abs() < 1e-12);
        assert!((h.at(35).unwrap().pos_ned_m.x - 1.0).abs() < 1e-12);
        h.push(PastState {
            time_us: 60,
            q_nb: UnitQuaternion::identity(),
            vel_ned_mps: Vector3::new(9.0, 0.0, 0.0),
            pos_ned_m: Vector3::zeros(),
        });
        assert!((h.at(60).unwrap().vel_ned_mps.x - 9.0).abs() < 1e-12);
    }

    #[test]
    fn attitude_interpolates_and_rotates_with_corrections() {
        let mut h = History::with_capacity(8);
        for i in 0..4u64 {
            h.push(PastState {
                time_us: i * 10,
                q_nb: UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1 * i as f64),
                vel_ned_mps: Vector3::zeros(),
                pos_ned_m: Vector3::zeros(),
            });
        }
        let yaw = |t| h.at(t).unwrap().q_nb.euler_angles().2;
        assert!((yaw(15) - 0.15).abs() < 1e-4, "{}", yaw(15));
        // A yaw correction of 0.01 rad about NED down reaches every stored attitude…
        h.rotate(&Vector3::new(0.0, 0.0, 0.01));
        let yaw = |t| h.at(t).unwrap().q_nb.euler_angles().2;
        assert!((yaw(20) - 0.21).abs() < 1e-12, "{}", yaw(20));
        // … and a state pushed afterwards is stored as given.
        let q = UnitQuaternion::from_euler_angles(0.1, 0.0, 0.5);
        h.push(PastState {
            time_us: 40,
            q_nb: q,
            vel_ned_mps: Vector3::zeros(),
            pos_ned_m: Vector3::zeros(),
        });
        assert!(h.at(40).unwrap().q_nb.angle_to(&q) < 1e-12);
    }
}
