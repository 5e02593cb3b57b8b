//! The true state of the vehicle at any instant: pose and motion from the
//! trajectory, attitude consistent with the motion, and what ideal inertial
//! sensors would read.
//!
//! Frames: NED is the tangent frame at the scenario origin (earth-fixed, so it
//! has no transport rate); body is FRD; `q_nb` rotates body vectors into NED.
//!
//! - Attitude: body −z along the specific force (thrust of a multicopter, lift
//!   of a coordinated fixed-wing), Euler yaw = the commanded heading. Before
//!   lift-off the vehicle rests on ground tilted by `ground_tilt_deg`; the tilt
//!   blends out with the smoothstep over `liftoff_s`, as q = q_thrust ⊗ q_tilt^w.
//! - Specific force (what accelerometers measure): f = a − g + 2 ω_ie × v in NED,
//!   rotated to body, with g the WGS-84 normal gravity at the point, pointing
//!   along the point's own vertical (expressed in the origin's NED).
//! - Angular rate (what gyros measure): ω_ib = ω_nb + R_nbᵀ ω_ie, where ω_nb is
//!   obtained by 5-point central differencing of q_nb (error O(h⁴), h = 2 ms,
//!   far below any gyro noise) and ω_ie is the earth rate in the origin's NED.

use nalgebra::{UnitQuaternion, Vector3};

use crate::geodesy::{Geodetic, WGS84_A_M, WGS84_E2, normal_gravity_mps2};
use crate::scenario::Scenario;
use crate::trajectory::{Kinematics, Trajectory, smoothstep9};

/// The true state at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthState {
    /// Scenario time, s.
    pub t_s: f64,
    /// Geodetic position (height = altitude MSL, geoid undulation 0).
    pub geo: Geodetic,
    /// Position from the origin, NED m.
    pub pos_ned_m: Vector3<f64>,
    /// Velocity, NED m/s.
    pub vel_ned_mps: Vector3<f64>,
    /// Acceleration relative to the earth, NED m/s².
    pub acc_ned_mps2: Vector3<f64>,
    /// Attitude, body FRD → NED.
    pub q_nb: UnitQuaternion<f64>,
    /// Body rate relative to NED, body FRD, rad/s.
    pub omega_nb_b_radps: Vector3<f64>,
    /// Body rate relative to inertial space (ideal gyro), body FRD, rad/s.
    pub omega_ib_b_radps: Vector3<f64>,
    /// Specific force (ideal accelerometer), body FRD, m/s².
    pub specific_force_b_mps2: Vector3<f64>,
}

/// Evaluates the truth of one scenario.
#[derive(Debug, Clone)]
pub struct TruthModel {
    traj: Trajectory,
    origin: Geodetic,
    earth_rate_n: Vector3<f64>,
    q_tilt: UnitQuaternion<f64>,
    liftoff: Option<(f64, f64)>,
}

const DIFF_STEP_S: f64 = 2e-3;

impl TruthModel {
    /// Build the truth of a scenario.
    pub fn new(sc: &Scenario) -> anyhow::Result<TruthModel> {
        let traj = Trajectory::new(sc)?;
        let origin =
            Geodetic::from_deg(sc.location.lat_deg, sc.location.lon_deg, sc.location.alt_m);
        let [roll, pitch] = sc.start.ground_tilt_deg;
        let q_tilt = UnitQuaternion::from_euler_angles(roll.to_radians(), pitch.to_radians(), 0.0);
        let liftoff = traj.liftoff_s.map(|t| (t, sc.start.liftoff_s));
        // A vehicle that starts moving has no ground to rest on.
        let q_tilt = if traj.liftoff_s.is_some() {
            q_tilt
        } else {
            UnitQuaternion::identity()
        };
        Ok(TruthModel {
            earth_rate_n: origin.earth_rate_ned(),
            traj,
            origin,
            q_tilt,
            liftoff,
        })
    }

    /// The scenario origin (start point).
    pub fn origin(&self) -> Geodetic {
        self.origin
    }

    /// Gravity vector at the point `pos_ned_m`, in the origin's NED frame, m/s².
    ///
    /// The point's own vertical, seen from the origin's frame, leans by the
    /// arc travelled over the earth's radii of curvature: down ≈
    /// [−n/(R_M + h), −e/(R_N + h), 1] normalized (first order in
    /// distance/radius: under 1e-7 rad of error within a kilometre), and the
    /// magnitude is the normal gravity at the point's latitude and height
    /// (height including the earth's curvature drop (n² + e²)/2R).
    pub fn gravity_ned(&self, pos_ned_m: &Vector3<f64>) -> Vector3<f64> {
        let o = &self.origin;
        let s2 = o.lat_rad.sin().powi(2);
        let w = (1.0 - WGS84_E2 * s2).sqrt();
        let r_n = WGS84_A_M / w;
        let r_m = r_n * (1.0 - WGS84_E2) / (w * w);
        let (n, e) = (pos_ned_m.x, pos_ned_m.y);
        let h = o.height_m - pos_ned_m.z + (n * n + e * e) / (2.0 * r_n);
        let lat = o.lat_rad + n / (r_m + o.height_m);
        Vector3::new(-n / (r_m + h), -e / (r_n + h), 1.0).normalize() * normal_gravity_mps2(lat, h)
    }

    fn specific_force_ned(&self, k: &Kinematics, g_n: &Vector3<f64>) -> Vector3<f64> {
        k.acc_ned_mps2 - g_n + 2.0 * self.earth_rate_n.cross(&k.vel_ned_mps)
    }

    fn attitude(&self, t_s: f64, k: &Kinematics) -> UnitQuaternion<f64> {
        let g_n = self.gravity_ned(&k.pos_ned_m);
        let f_n = self.specific_force_ned(k, &g_n);
        // Solve R = Rz(ψ) Ry(θ) Rx(φ) with Rᵀ f_n = [0, 0, −|f|].
        let (s, c) = k.yaw_rad.sin_cos();
        let f_h = Vector3::new(c * f_n.x + s * f_n.y, -s * f_n.x + c * f_n.y, f_n.z);
        let norm = f_h.norm().max(1e-6);
        let roll = (f_h.y / norm).clamp(-1.0, 1.0).asin();
        let pitch = (-f_h.x).atan2(-f_h.z);
        let q_thrust = UnitQuaternion::from_euler_angles(roll, pitch, k.yaw_rad);
        let w = match self.liftoff {
            Some((t0, dur)) => 1.0 - smoothstep9((t_s - t0) / dur),
            None => 0.0,
        };
        if w <= 0.0 {
            q_thrust
        } else {
            q_thrust * self.q_tilt.powf(w)
        }
    }

    /// The true state at scenario time `t_s`.
    pub fn at(&self, t_s: f64) -> TruthState {
        let k = self.traj.eval(t_s);
        let q = self.attitude(t_s, &k);
        let h = DIFF_STEP_S;
        let mut stencil = [UnitQuaternion::identity(); 4];
        for (i, dt) in [-2.0, -1.0, 1.0, 2.0].iter().enumerate() {
            let t = t_s + dt * h;
            stencil[i] = self.attitude(t, &self.traj.eval(t));
        }
        // Keep the stencil on q's hemisphere before differencing the components.
        let qv = q.into_inner();
        let comp = |u: &UnitQuaternion<f64>| {
            let v = u.into_inner();
            if v.dot(&qv) < 0.0 { -v } else { v }
        };
        let (qm2, qm1, qp1, qp2) = (
            comp(&stencil[0]),
            comp(&stencil[1]),
            comp(&stencil[2]),
            comp(&stencil[3]),
        );
        let qdot = (qm2 - qm1 * 8.0 + qp1 * 8.0 - qp2) / (12.0 * h);
        // q̇ = ½ q ⊗ [0, ω]  ⇒  ω = 2 (q* ⊗ q̇).vector
        let omega_nb = (qv.conjugate() * qdot).vector() * 2.0;
        let omega_nb = Vector3::new(omega_nb.x, omega_nb.y, omega_nb.z);
        let g_n = self.gravity_ned(&k.pos_ned_m);
        let f_n = self.specific_force_ned(&k, &g_n);
        let r_bn = q.inverse();
        TruthState {
            t_s,
            geo: self.origin.offset_ned(&k.pos_ned_m),
            pos_ned_m: k.pos_ned_m,
            vel_ned_mps: k.vel_ned_mps,
            acc_ned_mps2: k.acc_ned_mps2,
            q_nb: q,
            omega_nb_b_radps: omega_nb,
            omega_ib_b_radps: omega_nb + r_bn * self.earth_rate_n,
            specific_force_b_mps2: r_bn * f_n,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn at_rest_specific_force_is_minus_g_along_tilted_body_z() {
        let sc = Scenario::load("survey").unwrap();
        let truth = TruthModel::new(&sc).unwrap();
        let s = truth.at(5.0);
        assert!(s.vel_ned_mps.norm() < 1e-12);
        let g = normal_gravity_mps2(s.geo.lat_rad, s.geo.height_m);
        let [roll, pitch] = sc.start.ground_tilt_deg;
        let q_expected = UnitQuaternion::from_euler_angles(
            roll.to_radians(),
            pitch.to_radians(),
            sc.start.yaw_deg.to_radians(),
        );
        assert!(s.q_nb.angle_to(&q_expected) < 1e-9);
        let expected = q_expected.inverse() * Vector3::new(0.0, 0.0, -g);
        assert!(
            (s.specific_force_b_mps2 - expected).norm() < 1e-9,
            "{}",
            s.specific_force_b_mps2
        );
        // At rest the gyros see only the earth rate, rotated into the body.
        let earth = q_expected.inverse() * truth.origin().earth_rate_ned();
        assert!((s.omega_ib_b_radps - earth).norm() < 1e-10);
    }

    /// Integrating the truth's own angular rate with the exact exponential map
    /// reproduces its attitude: the rate and attitude are consistent.
    #[test]
    fn rate_integrates_to_attitude() {
        for name in crate::list_scenarios() {
            let sc = Scenario::load(name).unwrap();
            let truth = TruthModel::new(&sc).unwrap();
            let dt = 0.004;
            let t_end = sc.duration_s().min(60.0);
            let mut q = truth.at(0.0).q_nb;
            let mut t = 0.0;
            while t < t_end {
                // Midpoint rate over the step (second order, enough at 500 Hz).
                let w = truth.at(t + dt / 2.0).omega_nb_b_radps;
                q *= UnitQuaternion::from_scaled_axis(w * dt);
                t += dt;
            }
            let err = q.angle_to(&truth.at(t).q_nb).to_degrees();
            assert!(err < 0.01, "{name}: {err}° after {t} s");
        }
    }

    /// The cheap gravity model agrees with the exact one (ECEF round trip of the
    /// point's vertical) to well under a microradian within a few kilometres.
    #[test]
    fn gravity_direction_follows_the_local_vertical() {
        let sc = Scenario::load("survey").unwrap();
        let truth = TruthModel::new(&sc).unwrap();
        let o = truth.origin();
        for p in [
            Vector3::new(2000.0, -1500.0, -100.0),
            Vector3::new(-300.0, 800.0, 0.0),
        ] {
            let geo = o.offset_ned(&p);
            let exact_down = o.r_ne() * geo.r_ne().transpose() * Vector3::new(0.0, 0.0, 1.0);
            let g = truth.gravity_ned(&p);
            assert!(g.normalize().angle(&exact_down) < 1e-6, "{p}");
            let exact = normal_gravity_mps2(geo.lat_rad, geo.height_m);
            assert!((g.norm() - exact).abs() < 1e-6, "{p}");
        }
    }

    /// What an ideal strapdown system does with the ideal sensor outputs —
    /// remove the earth rate from the gyro, rotate the specific force into NED,
    /// add gravity and remove Coriolis — reproduces the truth's velocity and
    /// position: the inertial truth is self-consistent (signs included).
    #[test]
    fn ideal_strapdown_reproduces_the_motion() {
        for name in ["figure8", "cruise"] {
            let sc = Scenario::load(name).unwrap();
            let truth = TruthModel::new(&sc).unwrap();
            let w_ie = truth.origin().earth_rate_ned();
            let dt = 0.005;
            let s0 = truth.at(0.0);
            let (mut q, mut v, mut p) = (s0.q_nb, s0.vel_ned_mps, s0.pos_ned_m);
            let t_end = 90.0;
            let mut t = 0.0;
            while t < t_end - 1e-9 {
                let m = truth.at(t + dt / 2.0);
                let w_nb = m.omega_ib_b_radps - m.q_nb.inverse() * w_ie;
                let q_mid = q * UnitQuaternion::from_scaled_axis(w_nb * dt / 2.0);
                let v_mid = v; // Coriolis is tiny: first order in it is plenty.
                let a = q_mid * m.specific_force_b_mps2 + truth.gravity_ned(&m.pos_ned_m)
                    - 2.0 * w_ie.cross(&v_mid);
                q *= UnitQuaternion::from_scaled_axis(w_nb * dt);
                let v_new = v + a * dt;
                p += (v + v_new) * (dt / 2.0);
                v = v_new;
                t += dt;
            }
            let e = truth.at(t);
            // A wrong Coriolis sign alone would leave ~0.2 m/s, a missing earth rate metres/s.
            assert!(
                (v - e.vel_ned_mps).norm() < 1e-3,
                "{name}: velocity off by {}",
                (v - e.vel_ned_mps).norm()
            );
            assert!(
                (p - e.pos_ned_m).norm() < 0.02,
                "{name}: position off by {}",
                (p - e.pos_ned_m).norm()
            );
        }
    }

    #[test]
    fn hover_and_turns_bank_the_right_way() {
        let sc = Scenario::load("cruise").unwrap();
        let truth = TruthModel::new(&sc).unwrap();
        // Somewhere in a right turn the roll is positive (right wing down).
        let mut saw_right_bank = false;
        let mut t = 0.0;
        while t < sc.duration_s() {
            let s = truth.at(t);
            let (roll, _, _) = s.q_nb.euler_angles();
            let turning_right = s.vel_ned_mps.xy().perp(&s.acc_ned_mps2.xy()) > 0.5;
            if turning_right {
                assert!(roll > 0.0, "t={t}");
                saw_right_bank = true;
            }
            t += 0.5;
        }
        assert!(saw_right_bank);
    }
}
