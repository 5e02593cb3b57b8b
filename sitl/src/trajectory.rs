//! The flight plan as a smooth kinematic profile in the origin's NED frame:
//! position, velocity, acceleration and commanded heading at any time.
//!
//! Every segment blends with the 9th-order smoothstep
//! s(u) = u⁵(126 − 420u + 540u² − 315u³ + 70u⁴), whose derivatives 1–4 vanish
//! at u = 0 and 1, so velocity is C⁴ and position C⁵ across segment joints.
//! `accel` segments integrate in closed form; `turn` segments (constant
//! horizontal speed, constant turn rate between smooth ramps, see
//! [`turn_profile`]) integrate position with a precomputed 8-point
//! Gauss–Legendre quadrature per panel.

use anyhow::bail;
use nalgebra::Vector3;

use crate::scenario::{Scenario, Segment};

/// 9th-order smoothstep s(u), clamped to [0, 1].
pub fn smoothstep9(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u.powi(5) * (126.0 + u * (-420.0 + u * (540.0 + u * (-315.0 + u * 70.0))))
}

/// ds/du = 630 u⁴ (1 − u)⁴.
pub fn smoothstep9_d1(u: f64) -> f64 {
    if !(0.0..=1.0).contains(&u) {
        return 0.0;
    }
    630.0 * (u * (1.0 - u)).powi(4)
}

/// ∫₀ᵘ s(x) dx = 21u⁶ − 60u⁷ + 67.5u⁸ − 35u⁹ + 7u¹⁰ (equals ½ at u = 1).
pub fn smoothstep9_integral(u: f64) -> f64 {
    if u <= 0.0 {
        return 0.0;
    }
    if u >= 1.0 {
        return 0.5 + (u - 1.0);
    }
    u.powi(6) * (21.0 + u * (-60.0 + u * (67.5 + u * (-35.0 + u * 7.0))))
}

/// Heading profile of a turn: a constant turn rate with smooth ramps over
/// the first and last `r` of the segment (r ≤ ½). The rate is
/// ρ(u) = s(u/r) on the ramp-in, 1 on the plateau, s((1 − u)/r) on the
/// ramp-out, normalised so the profile goes from 0 to 1; derivatives 1–4 of ρ
/// vanish at every joint, so the heading is C⁵.
/// Returns (profile, d profile / du).
pub fn turn_profile(u: f64, r: f64) -> (f64, f64) {
    let u = u.clamp(0.0, 1.0);
    let total = 1.0 - r;
    let (g, rho) = if u < r {
        (r * smoothstep9_integral(u / r), smoothstep9(u / r))
    } else if u <= 1.0 - r {
        (0.5 * r + (u - r), 1.0)
    } else {
        let w = (1.0 - u) / r;
        (
            0.5 * r + (1.0 - 2.0 * r) + r * (0.5 - smoothstep9_integral(w)),
            smoothstep9(w),
        )
    };
    (g / total, rho / total)
}

/// Kinematics at one instant, origin NED frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// Position from the origin, NED m.
    pub pos_ned_m: Vector3<f64>,
    /// Velocity relative to the earth, NED m/s.
    pub vel_ned_mps: Vector3<f64>,
    /// Acceleration relative to the earth, NED m/s².
    pub acc_ned_mps2: Vector3<f64>,
    /// Commanded heading (unwrapped), rad.
    pub yaw_rad: f64,
}

#[derive(Debug, Clone)]
enum Piece {
    Linear {
        dv: Vector3<f64>,
    },
    Turn {
        speed_h: f64,
        course0: f64,
        dcourse: f64,
        ramp: f64,
        vd: f64,
        /// Horizontal position at each panel boundary, relative to the piece start.
        cum: Vec<[f64; 2]>,
    },
}

#[derive(Debug, Clone)]
struct Span {
    t0: f64,
    dur: f64,
    p0: Vector3<f64>,
    v0: Vector3<f64>,
    yaw0: f64,
    dyaw: f64,
    piece: Piece,
}

const PANELS: usize = 64;
// 8-point Gauss–Legendre nodes and weights on [−1, 1].
const GL_X: [f64; 8] = [
    -0.960_289_856_497_536_3,
    -0.796_666_477_413_626_7,
    -0.525_532_409_916_329,
    -0.183_434_642_495_649_8,
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];
const GL_W: [f64; 8] = [
    0.101_228_536_290_376_3,
    0.222_381_034_453_374_5,
    0.313_706_645_877_887_3,
    0.362_683_783_378_362,
    0.362_683_783_378_362,
    0.313_706_645_877_887_3,
    0.222_381_034_453_374_5,
    0.101_228_536_290_376_3,
];

impl Span {
    fn turn_dir(course0: f64, dcourse: f64, ramp: f64, u: f64) -> [f64; 2] {
        let c = course0 + dcourse * turn_profile(u, ramp).0;
        [c.cos(), c.sin()]
    }

    /// ∫ of the unit course direction over u ∈ [a, b], times the duration.
    fn turn_quad(course0: f64, dcourse: f64, ramp: f64, dur: f64, a: f64, b: f64) -> [f64; 2] {
        let (m, h) = ((a + b) / 2.0, (b - a) / 2.0);
        let mut acc = [0.0; 2];
        for (x, w) in GL_X.iter().zip(GL_W.iter()) {
            let d = Self::turn_dir(course0, dcourse, ramp, m + h * x);
            acc[0] += w * d[0];
            acc[1] += w * d[1];
        }
        [acc[0] * h * dur, acc[1] * h * dur]
    }

    fn eval(&self, t: f64) -> Kinematics {
        let tau = t - self.t0;
        let u = (tau / self.dur).clamp(0.0, 1.0);
        let yaw = match &self.piece {
            Piece::Turn { ramp, .. } => self.yaw0 + self.dyaw * turn_profile(u, *ramp).0,
            Piece::Linear { .. } => self.yaw0 + self.dyaw * smoothstep9(u),
        };
        match &self.piece {
            Piece::Linear { dv } => {
                let after = (tau - self.dur).max(0.0);
                let pos =
                    self.p0 + self.v0 * tau + dv * (self.dur * smoothstep9_integral(u) + after);
                Kinematics {
                    pos_ned_m: pos,
                    vel_ned_mps: self.v0 + dv * smoothstep9(u),
                    acc_ned_mps2: dv * (smoothstep9_d1(u) / self.dur),
                    yaw_rad: yaw,
                }
            }
            Piece::Turn {
                speed_h,
                course0,
                dcourse,
                ramp,
                vd,
                cum,
            } => {
                let k = ((u * PANELS as f64).floor() as usize).min(PANELS - 1);
                let ua = k as f64 / PANELS as f64;
                let part = Self::turn_quad(*course0, *dcourse, *ramp, self.dur, ua, u);
                let (g, dg) = turn_profile(u, *ramp);
                let c = course0 + dcourse * g;
                let cdot = dcourse * dg / self.dur;
                let (s, co) = c.sin_cos();
                Kinematics {
                    pos_ned_m: self.p0
                        + Vector3::new(
                            speed_h * (cum[k][0] + part[0]),
                            speed_h * (cum[k][1] + part[1]),
                            vd * tau,
                        ),
                    vel_ned_mps: Vector3::new(speed_h * co, speed_h * s, *vd),
                    acc_ned_mps2: Vector3::new(-speed_h * cdot * s, speed_h * cdot * co, 0.0),
                    yaw_rad: yaw,
                }
            }
        }
    }
}

/// The whole flight plan, evaluated at any time (before 0: the initial
/// velocity held; after the end: the final velocity held).
#[derive(Debug, Clone)]
pub struct Trajectory {
    spans: Vec<Span>,
    /// Time the vehicle first moves (leaves the ground), s; `None` when it starts moving.
    pub liftoff_s: Option<f64>,
    /// Time it stops for good back at its lift-off height (within
    /// [`TOUCHDOWN_HEIGHT_M`]): the touchdown of a flight that lands where
    /// it took off; `None` otherwise.
    pub touchdown_s: Option<f64>,
}

/// A final stop this close to the lift-off height is a landing, m.
pub const TOUCHDOWN_HEIGHT_M: f64 = 0.5;

impl Trajectory {
    /// Build from a scenario's start state and segments.
    pub fn new(sc: &Scenario) -> anyhow::Result<Trajectory> {
        let mut spans = Vec::with_capacity(sc.segments.len() + 2);
        let mut t = 0.0;
        let mut p = Vector3::zeros();
        let mut v = Vector3::from(sc.start.velocity_ned_mps);
        let mut yaw = sc.start.yaw_deg.to_radians();
        let starts_at_rest = v.norm() < 1e-9;
        let mut liftoff = None;
        let mut last_motion_end = None;
        for (i, seg) in sc.segments.iter().enumerate() {
            let dur = seg.duration_s();
            let (piece, dyaw) = match seg {
                Segment::Hold { yaw_deg, .. } => (
                    Piece::Linear {
                        dv: Vector3::zeros(),
                    },
                    yaw_deg.map_or(0.0, |y| shortest(yaw, y.to_radians())),
                ),
                Segment::Accel {
                    velocity_ned_mps,
                    yaw_deg,
                    ..
                } => (
                    Piece::Linear {
                        dv: Vector3::from(*velocity_ned_mps) - v,
                    },
                    yaw_deg.map_or(0.0, |y| shortest(yaw, y.to_radians())),
                ),
                Segment::Turn {
                    turn_deg,
                    ramp_fraction,
                    ..
                } => {
                    let ramp = *ramp_fraction;
                    let speed_h = v.xy().norm();
                    if speed_h < 1.0 {
                        bail!(
                            "segment {} (turn): needs a horizontal speed ≥ 1 m/s at its start, has {speed_h:.2}",
                            i + 1
                        );
                    }
                    let course0 = v.y.atan2(v.x);
                    let dcourse = turn_deg.to_radians();
                    let mut cum = Vec::with_capacity(PANELS + 1);
                    let mut acc = [0.0, 0.0];
                    cum.push(acc);
                    for k in 0..PANELS {
                        let q = Span::turn_quad(
                            course0,
                            dcourse,
                            ramp,
                            dur,
                            k as f64 / PANELS as f64,
                            (k + 1) as f64 / PANELS as f64,
                        );
                        acc = [acc[0] + q[0], acc[1] + q[1]];
                        cum.push(acc);
                    }
                    (
                        Piece::Turn {
                            speed_h,
                            course0,
                            dcourse,
                            ramp,
                            vd: v.z,
                            cum,
                        },
                        dcourse,
                    )
                }
            };
            let moves = match &piece {
                Piece::Linear { dv } => dv.norm() > 1e-9,
                Piece::Turn { .. } => true,
            };
            if starts_at_rest && liftoff.is_none() && moves {
                liftoff = Some(t);
            }
            let moving = moves || v.norm() > 1e-9;
            let span = Span {
                t0: t,
                dur,
                p0: p,
                v0: v,
                yaw0: yaw,
                dyaw,
                piece,
            };
            let end = span.eval(t + dur);
            p = end.pos_ned_m;
            v = end.vel_ned_mps;
            yaw = end.yaw_rad;
            t += dur;
            if moving {
                last_motion_end = Some(t);
            }
            spans.push(span);
        }
        let touchdown = match (liftoff, last_motion_end) {
            (Some(_), Some(end)) if v.norm() < 1e-9 && p.z.abs() < TOUCHDOWN_HEIGHT_M => Some(end),
            _ => None,
        };
        // A final open-ended hold.
        spans.push(Span {
            t0: t,
            dur: 1.0,
            p0: p,
            v0: v,
            yaw0: yaw,
            dyaw: 0.0,
            piece: Piece::Linear {
                dv: Vector3::zeros(),
            },
        });
        Ok(Trajectory {
            spans,
            liftoff_s: liftoff,
            touchdown_s: touchdown,
        })
    }

    /// Kinematics at scenario time `t_s`.
    pub fn eval(&self, t_s: f64) -> Kinematics {
        // Spans are few (tens): a linear scan from the end is cheap and simple.
        let i = self.spans.iter().rposition(|s| s.t0 <= t_s).unwrap_or(0);
        if i == 0 && t_s < self.spans[0].t0 {
            let s = &self.spans[0];
            return Kinematics {
                pos_ned_m: s.p0 + s.v0 * (t_s - s.t0),
                vel_ned_mps: s.v0,
                acc_ned_mps2: Vector3::zeros(),
                yaw_rad: s.yaw0,
            };
        }
        self.spans[i].eval(t_s)
    }
}

/// `to − from` wrapped to (−π, π], added to `from`'s unwrapped value by the caller.
fn shortest(from: f64, to: f64) -> f64 {
    let d = (to - from).rem_euclid(std::f64::consts::TAU);
    if d > std::f64::consts::PI {
        d - std::f64::consts::TAU
    } else {
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turn_profile_is_a_smooth_plateau() {
        for r in [0.1, 0.2, 0.5] {
            assert_eq!(turn_profile(0.0, r).0, 0.0);
            assert!((turn_profile(1.0, r).0 - 1.0).abs() < 1e-12);
            assert!(turn_profile(0.0, r).1.abs() < 1e-12 && turn_profile(1.0, r).1.abs() < 1e-12);
            let h = 1e-6;
            for &u in &[0.05, r, 0.3, 0.5, 1.0 - r, 0.93] {
                let d = (turn_profile(u + h, r).0 - turn_profile(u - h, r).0) / (2.0 * h);
                assert!((d - turn_profile(u, r).1).abs() < 1e-5, "r={r} u={u}");
            }
        }
        // Constant rate on the plateau.
        assert_eq!(turn_profile(0.4, 0.2).1, turn_profile(0.6, 0.2).1);
    }

    #[test]
    fn smoothstep_has_flat_ends_and_integrates() {
        assert_eq!(smoothstep9(0.0), 0.0);
        assert!((smoothstep9(1.0) - 1.0).abs() < 1e-12);
        assert!((smoothstep9(0.5) - 0.5).abs() < 1e-12);
        // Numerical derivative and integral agree with the closed forms.
        for &u in &[0.1, 0.3, 0.77] {
            let h = 1e-6;
            let d = (smoothstep9(u + h) - smoothstep9(u - h)) / (2.0 * h);
            assert!((d - smoothstep9_d1(u)).abs() < 1e-6);
            let n = 2000;
            let integral: f64 = (0..n)
                .map(|k| smoothstep9((k as f64 + 0.5) * u / n as f64) * u / n as f64)
                .sum();
            assert!((integral - smoothstep9_integral(u)).abs() < 1e-7);
        }
        assert!((smoothstep9_integral(1.0) - 0.5).abs() < 1e-12);
    }

    /// Position, velocity and acceleration are consistent (v = ṗ, a = v̇) and
    /// the acceleration has no jumps at segment joints: the 4th derivative of
    /// position (2nd of acceleration) stays bounded under finite differences.
    #[test]
    fn trajectory_is_smooth_and_consistent() {
        for name in crate::list_scenarios() {
            let sc = Scenario::load(name).unwrap();
            let tr = Trajectory::new(&sc).unwrap();
            let h = 1e-3;
            let mut max_d2a: f64 = 0.0;
            let mut t = -1.0;
            while t < sc.duration_s() + 1.0 {
                let k = tr.eval(t);
                let dp = (tr.eval(t + h).pos_ned_m - tr.eval(t - h).pos_ned_m) / (2.0 * h);
                let dv = (tr.eval(t + h).vel_ned_mps - tr.eval(t - h).vel_ned_mps) / (2.0 * h);
                assert!((dp - k.vel_ned_mps).norm() < 1e-5, "{name} t={t}: v");
                assert!((dv - k.acc_ned_mps2).norm() < 1e-4, "{name} t={t}: a");
                let hh = 0.01;
                let d2a = (tr.eval(t + hh).acc_ned_mps2 - 2.0 * k.acc_ned_mps2
                    + tr.eval(t - hh).acc_ned_mps2)
                    / (hh * hh);
                max_d2a = max_d2a.max(d2a.norm());
                t += 0.0371;
            }
            // A jump in acceleration or jerk would show as ~1/hh² or 1/hh.
            assert!(max_d2a < 50.0, "{name}: p'''' up to {max_d2a}");
        }
    }

    /// Flights that take off from the ground come back down to it and stop.
    #[test]
    fn ground_flights_land_where_they_took_off_height() {
        for name in ["survey", "figure8", "cruise"] {
            let sc = Scenario::load(name).unwrap();
            let tr = Trajectory::new(&sc).unwrap();
            let end = tr.eval(sc.duration_s());
            assert!(
                end.pos_ned_m.z.abs() < 0.01,
                "{name}: ends at z = {}",
                end.pos_ned_m.z
            );
            assert!(end.vel_ned_mps.norm() < 1e-9, "{name}");
            if name == "survey" {
                assert!(
                    end.pos_ned_m.xy().norm() < 0.01,
                    "survey lands at home: {}",
                    end.pos_ned_m
                );
            }
            let lowest = (0..(sc.duration_s() * 10.0) as usize)
                .map(|k| tr.eval(k as f64 / 10.0).pos_ned_m.z)
                .fold(f64::MIN, f64::max);
            assert!(lowest < 0.01, "{name}: goes below ground ({lowest})");
        }
    }

    #[test]
    fn turn_keeps_speed_and_turns_the_course() {
        let sc = Scenario::from_toml_str(
            r#"
name = "t"
seed = 1
[location]
lat_deg = 45.0
lon_deg = 5.0
alt_m = 100.0
[start]
velocity_ned_mps = [10.0, 0.0, 0.0]
[[segment]]
kind = "turn"
duration_s = 20.0
turn_deg = 90.0
"#,
        )
        .unwrap();
        let tr = Trajectory::new(&sc).unwrap();
        let k = tr.eval(20.0);
        assert!((k.vel_ned_mps - Vector3::new(0.0, 10.0, 0.0)).norm() < 1e-9);
        assert!((k.yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert!((tr.eval(7.0).vel_ned_mps.norm() - 10.0).abs() < 1e-9);
        assert!(tr.liftoff_s.is_none());
    }
}
