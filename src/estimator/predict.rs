//! Prediction: strapdown integration of the nominal state on every IMU sample,
//! and propagation of the error covariance on IMU deltas accumulated over a
//! short period (as PX4 EKF2 does), exploiting the sparsity of `F`.
//!
//! Continuous error dynamics (global attitude error, see `state`), with
//! `R = R̂_nb` and `f̂ = f̃ − b̂_a` the bias-corrected specific force:
//!
//! ```text
//! δθ̇  = −R δb_g − R n_g
//! δv̇  = −[R f̂]× δθ − R δb_a − R n_a
//! δṗ  = δv
//! δḃ  = n_b            (every bias and magnetic state: random walks)
//! ```
//! (Solà 2017, eq. 281 in the global-error form; the earth-rate coupling
//! `−[ω_ie]× δθ` is below the noise of any MEMS gyro and neglected.)
//!
//! Discretization over the accumulation period `T` (notes §II): first order,
//! `F = I + A T` and `Q_d = Q_c T`, where the `R T` and `R f̂ T` products are the
//! sums of the per-sample values (exact for first order even while the
//! attitude turns); or exact, `F = e^{A T}` and `Q_d` by Van Loan's method on
//! the 15 coupled states (the random-walk states are exact in both).

use nalgebra::{Matrix3, SMatrix, UnitQuaternion, Vector3};

use super::state::{ATT, BA, BG, CORE, Cov, GPS_ERR, N, Nominal, POS, VEL, skew};

/// Continuous white-noise intensities (variances per second) per error state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessNoise {
    /// Q_c diagonal; attitude and velocity noise are isotropic so `R Q Rᵀ = Q`.
    /// For the Gauss–Markov GPS error states it is the stationary variance σ².
    pub qc_diag: [f64; N],
    /// Correlation time of the GPS error states, s (`ḃ = −b/τ + w`).
    pub gps_err_tau_s: f64,
}

/// How the covariance is discretized (`filter.discretization`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Discretization {
    FirstOrder,
    Exact,
}

/// One IMU step's inputs, already bias-corrected.
#[derive(Debug, Clone, Copy)]
pub struct ImuStep {
    /// Bias-corrected angular rate of body w.r.t. inertial space, body, rad/s.
    pub omega_ib_b: Vector3<f64>,
    /// Bias-corrected specific force, body, m/s².
    pub f_b: Vector3<f64>,
    pub dt_s: f64,
}

/// Integrate the nominal state over one IMU step (the exact exponential map
/// for attitude — the notes' warning about rotation discretization; velocity
/// with the mid-step attitude; position by the trapezoid rule).
///
/// `earth_rate_n` is ω_ie in NED, `gravity_n` the normal gravity vector (down).
/// Returns the mid-step rotation and the NED specific force, which the
/// covariance accumulator needs.
pub fn integrate_nominal(
    x: &mut Nominal,
    step: &ImuStep,
    earth_rate_n: &Vector3<f64>,
    gravity_n: &Vector3<f64>,
) -> (Matrix3<f64>, Vector3<f64>) {
    let dt = step.dt_s;
    let half_body = exp_small(&(step.omega_ib_b * (0.5 * dt)));
    // Exp(ω Δt) = Exp(ω Δt/2)²: one exponential map instead of two.
    let dq_body = half_body * half_body;
    let dq_nav = exp_small(&(-earth_rate_n * dt));
    let r_mid = (x.q_nb * half_body).to_rotation_matrix().into_inner();
    x.q_nb = dq_nav * x.q_nb * dq_body;
    // Re-normalize against round-off drift over millions of products.
    x.q_nb = UnitQuaternion::new_normalize(x.q_nb.into_inner());
    let f_n = r_mid * step.f_b;
    let coriolis = -2.0 * earth_rate_n.cross(&x.vel_ned_mps);
    let a_n = f_n + gravity_n + coriolis;
    let v0 = x.vel_ned_mps;
    x.vel_ned_mps += a_n * dt;
    x.pos_ned_m += (v0 + x.vel_ned_mps) * (0.5 * dt);
    (r_mid, f_n)
}

/// `Exp(v)` as a unit quaternion, `(cos(θ/2), v sin(θ/2)/θ)` with θ = |v|.
/// For θ < 0.1 rad (every IMU step: 0.1 rad over half a 200 Hz step is
/// 40 rad/s) by the Taylor series of both in t = θ², to the t⁴ terms:
/// `cos(θ/2) = Σ (−t/4)ᵏ / (2k)!` and `sin(θ/2)/θ = ½ Σ (−t/4)ᵏ / (2k+1)!`;
/// the first omitted terms, t⁵/(4⁵·10!) and t⁵/(2·4⁵·11!), are below 3e-20
/// there: exact in f64 (the test checks it against nalgebra's map), without
/// the square root and the sin/cos the general map costs on every sample.
pub fn exp_small(v: &Vector3<f64>) -> UnitQuaternion<f64> {
    let t = v.norm_squared();
    if t < 1e-2 {
        let w = 1.0 - t / 8.0 * (1.0 - t / 48.0 * (1.0 - t / 120.0 * (1.0 - t / 224.0)));
        let s = 0.5 * (1.0 - t / 24.0 * (1.0 - t / 80.0 * (1.0 - t / 168.0 * (1.0 - t / 288.0))));
        let xyz = v * s;
        UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(w, xyz.x, xyz.y, xyz.z))
    } else {
        UnitQuaternion::from_scaled_axis(*v)
    }
}

/// IMU quantities accumulated between two covariance propagations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CovAccumulator {
    /// Σ Δt, s.
    pub dt_s: f64,
    /// Σ R Δt.
    pub r_dt: Matrix3<f64>,
    /// Σ R f̂ Δt (the NED delta velocity from specific force), m/s.
    pub f_n_dt: Vector3<f64>,
}

impl Default for CovAccumulator {
    fn default() -> Self {
        CovAccumulator {
            dt_s: 0.0,
            r_dt: Matrix3::zeros(),
            f_n_dt: Vector3::zeros(),
        }
    }
}

impl CovAccumulator {
    pub fn add(&mut self, r_mid: &Matrix3<f64>, f_n: &Vector3<f64>, dt: f64) {
        self.dt_s += dt;
        self.r_dt += r_mid * dt;
        self.f_n_dt += f_n * dt;
    }
}

/// Propagate `P` over the accumulated period and clear the accumulator.
pub fn propagate_covariance(
    p: &mut Cov,
    acc: &mut CovAccumulator,
    noise: &ProcessNoise,
    disc: Discretization,
) {
    if acc.dt_s <= 0.0 {
        return;
    }
    match disc {
        Discretization::FirstOrder => propagate_first_order(p, acc, noise),
        Discretization::Exact => propagate_exact(p, acc, noise),
    }
    *acc = CovAccumulator::default();
}

/// `P ← F P Fᵀ + Q_c T` with `F = I + E`, computed block-wise:
/// `F P Fᵀ = M + M Eᵀ` with `M = P + E P`, touching only the rows/columns of
/// attitude, velocity and position (≈ 1000 flops instead of 2·25³).
///
/// `E P` changes 9 rows of every column (small 3×3 products on the
/// contiguous columns of the column-major storage); `M Eᵀ` then only needs
/// the 9×9 block computed, the rest of its 9 columns being `M`'s rows by
/// symmetry. Each block is updated before the blocks it reads, so it all
/// runs in place.
fn propagate_first_order(p: &mut Cov, acc: &CovAccumulator, noise: &ProcessNoise) {
    let e_att_bg = -acc.r_dt; // δθ ← −R T δb_g
    let e_vel_att = -skew(&acc.f_n_dt); // δv ← −[R f T]× δθ
    let e_vel_ba = -acc.r_dt; // δv ← −R T δb_a
    let t = acc.dt_s;
    let ps = p.as_mut_slice();

    // M = P + E P: rows ATT, VEL, POS of every column.
    for col in ps.chunks_exact_mut(N) {
        let v3 = |c: &[f64], at: usize| Vector3::new(c[at], c[at + 1], c[at + 2]);
        let (att, vel, bg, ba) = (v3(col, ATT), v3(col, VEL), v3(col, BG), v3(col, BA));
        let d_att = e_att_bg * bg;
        let d_vel = e_vel_att * att + e_vel_ba * ba;
        for k in 0..3 {
            col[POS + k] += t * vel[k];
            col[VEL + k] += d_vel[k];
            col[ATT + k] += d_att[k];
        }
    }

    // P' = M + M Eᵀ: columns ATT, VEL, POS. Rows 9.. of those columns are
    // rows of F P Fᵀ whose F row is the identity, i.e. (P Fᵀ)[r, c] =
    // (F P)[c, r] = M[c, r] (P symmetric): copied from the rows M already
    // holds. Only the 9×9 block of attitude, velocity and position is
    // computed, from the original columns of M (position first: it reads
    // the old velocity; velocity reads the old attitude).
    const AVP: usize = 9;
    let axpy = |ps: &mut [f64], dst: usize, a: f64, src: usize| {
        if a != 0.0 {
            for r in 0..AVP {
                ps[dst * N + r] += a * ps[src * N + r];
            }
        }
    };
    for k in 0..3 {
        axpy(ps, POS + k, t, VEL + k);
    }
    for k in 0..3 {
        for l in 0..3 {
            axpy(ps, VEL + k, e_vel_att[(k, l)], ATT + l);
            axpy(ps, VEL + k, e_vel_ba[(k, l)], BA + l);
        }
    }
    for k in 0..3 {
        for l in 0..3 {
            axpy(ps, ATT + k, e_att_bg[(k, l)], BG + l);
        }
    }
    for c in 0..AVP {
        for r in AVP..N {
            ps[c * N + r] = ps[r * N + c];
        }
    }

    for i in 0..GPS_ERR {
        p[(i, i)] += noise.qc_diag[i] * t;
    }
    propagate_gauss_markov(p, noise, t);
}

/// The GPS error states decay exactly: `Φ = e^{−T/τ}`, `Q_d = σ²(1 − e^{−2T/τ})`
/// (both discretizations: the scalar solution is closed-form).
fn propagate_gauss_markov(p: &mut Cov, noise: &ProcessNoise, t: f64) {
    let phi = (-t / noise.gps_err_tau_s).exp();
    // Rows GPS_ERR.. of every column, then the (contiguous) columns GPS_ERR..:
    // the block of both gets φ², as Φ P Φᵀ requires.
    let ps = p.as_mut_slice();
    for col in ps.chunks_exact_mut(N) {
        for v in &mut col[GPS_ERR..] {
            *v *= phi;
        }
    }
    for v in &mut ps[GPS_ERR * N..] {
        *v *= phi;
    }
    for i in GPS_ERR..N {
        p[(i, i)] += noise.qc_diag[i] * (1.0 - phi * phi);
    }
}

/// The continuous `A` of the 15 coupled states, from period averages.
pub fn core_a(acc: &CovAccumulator) -> SMatrix<f64, CORE, CORE> {
    let t = acc.dt_s;
    let r = acc.r_dt / t;
    let f_n = acc.f_n_dt / t;
    let mut a = SMatrix::<f64, CORE, CORE>::zeros();
    a.fixed_view_mut::<3, 3>(ATT, BG).copy_from(&(-r));
    a.fixed_view_mut::<3, 3>(VEL, ATT).copy_from(&(-skew(&f_n)));
    a.fixed_view_mut::<3, 3>(VEL, BA).copy_from(&(-r));
    a.fixed_view_mut::<3, 3>(POS, VEL)
        .copy_from(&Matrix3::identity());
    a
}

/// Van Loan (1978): with `M = [[−A, Q_c], [0, Aᵀ]] T`, `e^M = [[·, F⁻¹Q_d], [0, Fᵀ]]`,
/// so `F = (e^M)₂₂ᵀ` and `Q_d = F (e^M)₁₂`.
pub fn van_loan(
    a: &SMatrix<f64, CORE, CORE>,
    qc: &SMatrix<f64, CORE, CORE>,
    t: f64,
) -> (SMatrix<f64, CORE, CORE>, SMatrix<f64, CORE, CORE>) {
    let mut m = SMatrix::<f64, { 2 * CORE }, { 2 * CORE }>::zeros();
    m.fixed_view_mut::<CORE, CORE>(0, 0).copy_from(&(-a * t));
    m.fixed_view_mut::<CORE, CORE>(0, CORE).copy_from(&(qc * t));
    m.fixed_view_mut::<CORE, CORE>(CORE, CORE)
        .copy_from(&(a.transpose() * t));
    let em = m.exp();
    let f = em.fixed_view::<CORE, CORE>(CORE, CORE).transpose();
    let qd = f * em.fixed_view::<CORE, CORE>(0, CORE);
    (f, 0.5 * (qd + qd.transpose()))
}

fn propagate_exact(p: &mut Cov, acc: &CovAccumulator, noise: &ProcessNoise) {
    let t = acc.dt_s;
    let a = core_a(acc);
    let mut qc = SMatrix::<f64, CORE, CORE>::zeros();
    for i in 0..CORE {
        qc[(i, i)] = noise.qc_diag[i];
    }
    let (f, qd) = van_loan(&a, &qc, t);
    // Only the core block has dynamics: P_cc ← F P_cc Fᵀ + Q_d, P_co ← F P_co.
    let pcc = p.fixed_view::<CORE, CORE>(0, 0) * 1.0;
    let pco = p.fixed_view::<CORE, { N - CORE }>(0, CORE) * 1.0;
    let new_cc = f * pcc * f.transpose() + qd;
    let new_co = f * pco;
    p.fixed_view_mut::<CORE, CORE>(0, 0).copy_from(&new_cc);
    p.fixed_view_mut::<CORE, { N - CORE }>(0, CORE)
        .copy_from(&new_co);
    p.fixed_view_mut::<{ N - CORE }, CORE>(CORE, 0)
        .copy_from(&new_co.transpose());
    for i in CORE..GPS_ERR {
        p[(i, i)] += noise.qc_diag[i] * t;
    }
    propagate_gauss_markov(p, noise, t);
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn test_p() -> Cov {
        // A dense SPD matrix with varied scales.
        let mut l = Cov::zeros();
        for i in 0..N {
            for j in 0..=i {
                l[(i, j)] = ((i * 7 + j * 3) % 11) as f64 * 0.01 + if i == j { 0.5 } else { 0.0 };
            }
        }
        l * l.transpose()
    }

    fn test_acc(t: f64) -> CovAccumulator {
        let r = UnitQuaternion::from_euler_angles(0.2, -0.1, 1.3)
            .to_rotation_matrix()
            .into_inner();
        let mut acc = CovAccumulator::default();
        acc.add(&r, &Vector3::new(0.8, -0.5, -9.81), t);
        acc
    }

    fn test_noise() -> ProcessNoise {
        let mut q = [0.0; N];
        for (i, v) in q.iter_mut().enumerate() {
            *v = 1e-4 * (1.0 + i as f64);
        }
        ProcessNoise {
            qc_diag: q,
            gps_err_tau_s: 1e9,
        }
    }

    #[test]
    fn structured_first_order_equals_dense_f_p_ft() {
        let p0 = test_p();
        let acc = test_acc(0.01);
        let noise = test_noise();
        let mut f = Cov::identity();
        let a = core_a(&acc);
        for i in 0..CORE {
            for j in 0..CORE {
                f[(i, j)] += a[(i, j)] * acc.dt_s;
            }
        }
        let mut dense = f * p0 * f.transpose();
        for i in 0..GPS_ERR {
            dense[(i, i)] += noise.qc_diag[i] * acc.dt_s;
        }
        propagate_gauss_markov(&mut dense, &noise, acc.dt_s);
        let mut p = p0;
        propagate_first_order(&mut p, &acc, &noise);
        assert!(
            (p - dense).abs().max() < 1e-12,
            "{}",
            (p - dense).abs().max()
        );
    }

    #[test]
    fn gauss_markov_decay_equals_dense_phi_p_phi_t() {
        let p0 = test_p();
        let mut noise = test_noise();
        noise.gps_err_tau_s = 0.5;
        let t = 0.01;
        let phi = (-t / noise.gps_err_tau_s).exp();
        let mut f = Cov::identity();
        for i in GPS_ERR..N {
            f[(i, i)] = phi;
        }
        let mut dense = f * p0 * f.transpose();
        for i in GPS_ERR..N {
            dense[(i, i)] += noise.qc_diag[i] * (1.0 - phi * phi);
        }
        let mut p = p0;
        propagate_gauss_markov(&mut p, &noise, t);
        assert!((p - dense).abs().max() < 1e-15);
        assert!(p[(GPS_ERR, GPS_ERR + 1)] < p0[(GPS_ERR, GPS_ERR + 1)]);
    }

    /// The two discretizations agree to O(Δt²): halving Δt quarters the gap;
    /// and at large Δt they differ by the second-order terms (e.g. the
    /// position–attitude coupling ½ [f]× Δt² that first order lacks).
    #[test]
    fn exact_and_first_order_agree_as_dt_shrinks_and_differ_at_large_dt() {
        let noise = test_noise();
        let p0 = test_p();
        let gap = |t: f64| {
            let acc = test_acc(t);
            let mut p1 = p0;
            propagate_first_order(&mut p1, &acc, &noise);
            let mut p2 = p0;
            propagate_exact(&mut p2, &acc, &noise);
            (p1 - p2).abs().max()
        };
        let g1 = gap(0.02);
        let g2 = gap(0.01);
        let g3 = gap(0.005);
        assert!((g1 / g2 - 4.0).abs() < 0.4, "ratio {}", g1 / g2);
        assert!((g2 / g3 - 4.0).abs() < 0.4, "ratio {}", g2 / g3);
        // At Δt = 1 s the second-order terms are large.
        assert!(gap(1.0) > 0.1);
        // The exact F has the second-order block F_pθ = −½[f_n]× T².
        let acc = test_acc(0.5);
        let a = core_a(&acc);
        let (f, _) = van_loan(&a, &SMatrix::zeros(), 0.5);
        let expected = -skew(&(acc.f_n_dt / 0.5)) * (0.5 * 0.25);
        let got = f.fixed_view::<3, 3>(POS, ATT);
        assert!((got - expected).abs().max() < 1e-9);
    }

    #[test]
    fn van_loan_matches_closed_form_for_a_random_walk_integrator() {
        // ẋ = v, v̇ = w: Q_d = q [[T³/3, T²/2], [T²/2, T]] (the notes' exact Q_d).
        let t = 0.7;
        let q = 0.3;
        let mut a = SMatrix::<f64, CORE, CORE>::zeros();
        a[(POS, VEL)] = 1.0;
        let mut qc = SMatrix::<f64, CORE, CORE>::zeros();
        qc[(VEL, VEL)] = q;
        let (f, qd) = van_loan(&a, &qc, t);
        assert!((f[(POS, VEL)] - t).abs() < 1e-12);
        assert!((qd[(POS, POS)] - q * t.powi(3) / 3.0).abs() < 1e-12);
        assert!((qd[(POS, VEL)] - q * t * t / 2.0).abs() < 1e-12);
        assert!((qd[(VEL, VEL)] - q * t).abs() < 1e-12);
    }

    /// A precession at a constant body rate: `q(t) = Exp(u_z νt) ⊗ Exp(u_x β)`
    /// (a body axis tilted by β turning about z at ν) has the constant body
    /// rate `ω_b = ν (0, sin β, cos β)`, for which one exponential map per
    /// step is exact (to rounding); first-order Euler is not. (A constant
    /// rate is not coning: see the rotating-rate test below.)
    #[test]
    fn quaternion_integration_is_exact_for_a_constant_rate_precession() {
        let beta: f64 = 0.3;
        let nu = 2.0 * PI * 1.5; // 1.5 Hz precession
        let q0 = UnitQuaternion::from_scaled_axis(Vector3::new(beta, 0.0, 0.0));
        let omega_b = Vector3::new(0.0, beta.sin(), beta.cos()) * nu;
        let mut x = Nominal {
            q_nb: q0,
            ..Nominal::default()
        };
        let dt = 0.005;
        let steps = 2000; // 10 s
        for _ in 0..steps {
            let step = ImuStep {
                omega_ib_b: omega_b,
                f_b: Vector3::zeros(),
                dt_s: dt,
            };
            integrate_nominal(&mut x, &step, &Vector3::zeros(), &Vector3::zeros());
        }
        let t = dt * steps as f64;
        let truth = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, nu * t)) * q0;
        let err = (truth.inverse() * x.q_nb).angle();
        assert!(err < 1e-9, "coning error {err} rad");
        // First-order Euler on the quaternion, for contrast, drifts visibly.
        let mut q = q0.into_inner();
        for _ in 0..steps {
            let w = nalgebra::Quaternion::new(0.0, omega_b.x, omega_b.y, omega_b.z);
            q += q * w * (0.5 * dt);
            q = q.normalize();
        }
        let euler_err = (truth.inverse() * UnitQuaternion::new_normalize(q)).angle();
        assert!(euler_err > 100.0 * err.max(1e-12), "euler {euler_err}");
    }

    /// Classical coning: a body axis tilted by β sweeps a cone at Ω,
    /// `q(t) = (cos β/2, sin β/2 · cos Ωt, sin β/2 · sin Ωt, 0)`, whose body
    /// rate, `ω_b = 2 vec(q* ⊗ q̇)`, rotates:
    /// `ω_b(t) = Ω (−sin β sin Ωt, sin β cos Ωt, −(1 − cos β))`.
    /// The rate vector turns, so successive steps do not commute and a
    /// rate-sampled integration drifts (the coning error). Fed the rate at
    /// each step's midpoint, one exponential map per step is second order:
    /// the error after 10 s falls by ≈ 4 when the step is halved, and the
    /// integrated attitude converges on the closed form.
    #[test]
    fn quaternion_integration_converges_on_a_closed_form_rotating_coning_motion() {
        let (beta, big_omega): (f64, f64) = (0.1, 2.0 * PI * 2.0); // 0.1 rad cone at 2 Hz
        let truth = |t: f64| {
            let (c, s) = ((0.5 * beta).cos(), (0.5 * beta).sin());
            UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
                c,
                s * (big_omega * t).cos(),
                s * (big_omega * t).sin(),
                0.0,
            ))
        };
        let rate = |t: f64| {
            Vector3::new(
                -beta.sin() * (big_omega * t).sin(),
                beta.sin() * (big_omega * t).cos(),
                -(1.0 - beta.cos()),
            ) * big_omega
        };
        // The closed-form rate is the derivative of the closed-form attitude.
        let (t0, h) = (0.37, 1e-6);
        let dq = truth(t0).inverse() * truth(t0 + h);
        assert!((dq.scaled_axis() / h - rate(t0 + 0.5 * h)).norm() < 1e-6);
        let error_after_10_s = |dt: f64| {
            let mut x = Nominal {
                q_nb: truth(0.0),
                ..Nominal::default()
            };
            let steps = (10.0 / dt).round() as usize;
            for k in 0..steps {
                let step = ImuStep {
                    omega_ib_b: rate((k as f64 + 0.5) * dt),
                    f_b: Vector3::zeros(),
                    dt_s: dt,
                };
                integrate_nominal(&mut x, &step, &Vector3::zeros(), &Vector3::zeros());
            }
            (truth(steps as f64 * dt).inverse() * x.q_nb).angle()
        };
        let (e5, e2_5) = (error_after_10_s(0.005), error_after_10_s(0.0025));
        // 200 Hz: the coning drift over 10 s is a few µrad.
        println!("coning error after 10 s: {e5:e} rad at 200 Hz, {e2_5:e} rad at 400 Hz");
        // The non-commutativity a one-sample step leaves out is
        // (Δt³/12) ω × ω̇ per step (Bortz; the (1/12) Δθ_{k−1} × Δθ_k coning
        // correction), a drift of Ω³ sin²β Δt² / 12 about the cone axis:
        // 4.1e-4 rad over 10 s at 200 Hz. Measured: 2.1e-4 rad.
        let bound = big_omega.powi(3) * beta.sin().powi(2) * 0.005f64.powi(2) / 12.0 * 10.0;
        assert!(e5 < bound, "200 Hz: {e5} rad, bound {bound}");
        assert!((3.0..5.0).contains(&(e5 / e2_5)), "order: {e5} / {e2_5}");
    }

    #[test]
    fn small_angle_exponential_equals_the_general_map() {
        // |v| from 1e-16 up to the series' limit, 0.1 rad, in every
        // direction.
        let mut rng = crate::test_rng::XorShift64::new(0x9E37_79B9_7F4A_7C15);
        for k in 0..20_000 {
            let theta = if k % 2 == 0 {
                10f64.powf(-16.0 + 15.0 * rng.uniform())
            } else {
                0.0999 * rng.uniform()
            };
            let dir = Vector3::new(
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
                rng.uniform() - 0.5,
            );
            let v = dir.normalize() * theta;
            let (a, b) = (exp_small(&v), UnitQuaternion::from_scaled_axis(v));
            assert!((a.coords - b.coords).amax() < 3e-16, "{theta:e}");
            assert!((a.norm() - 1.0).abs() < 3e-16, "{theta:e}");
        }
        // The tolerance would catch the cosine's series one term short (its
        // t⁴ term at θ = 0.0995 rad); the sine's t⁴ term, ≤ 5e-17 on ½, is
        // at the last bit of f64 and kept for that bit, not tested.
        let t: f64 = 0.0995 * 0.0995;
        assert!(t.powi(4) / 10_321_920.0 > 3e-16);
        let v = Vector3::new(0.3, 0.2, -0.1);
        assert_eq!(exp_small(&v), UnitQuaternion::from_scaled_axis(v));
        assert_eq!(exp_small(&Vector3::zeros()), UnitQuaternion::identity());
    }

    #[test]
    fn at_rest_level_nominal_stays_put() {
        let g = 9.80665;
        let mut x = Nominal::default();
        for _ in 0..1000 {
            let step = ImuStep {
                omega_ib_b: Vector3::zeros(),
                f_b: Vector3::new(0.0, 0.0, -g),
                dt_s: 0.005,
            };
            integrate_nominal(&mut x, &step, &Vector3::zeros(), &Vector3::new(0.0, 0.0, g));
        }
        assert!(x.vel_ned_mps.norm() < 1e-12);
        assert!(x.pos_ned_m.norm() < 1e-12);
    }
}
