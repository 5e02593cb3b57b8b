//! The one measurement-update routine every aiding source goes through:
//! innovation covariance, chi-square gate on the normalized innovation,
//! Kalman gain (zeroed for frozen states), Joseph-form covariance update
//! (valid for any gain, so freezing states stays consistent), symmetrization
//! and variance floors. Each source fills the same [`AidStatus`].

use nalgebra::{SMatrix, SVector};

use super::state::{Cov, ErrVec, N, StateMask};

/// A linearized measurement of dimension `M`.
#[derive(Debug, Clone, Copy)]
pub struct Measurement<const M: usize> {
    /// Innovation `z − h(x̂)`.
    pub innovation: SVector<f64, M>,
    /// Jacobian of `h` with respect to the error state.
    pub h: SMatrix<f64, M, N>,
    /// Measurement noise covariance.
    pub r: SMatrix<f64, M, M>,
}

/// What happened to one measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Fused,
    /// Failed the innovation gate.
    Rejected,
    /// Numerically unusable (singular or non-finite innovation covariance).
    Invalid,
}

/// Per-source status, the same record for every aiding source (PX4 EKF2's
/// `estimator_aid_source` idea): what tuning and logs read.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AidStatus {
    pub name: &'static str,
    /// Last innovation and its variance (up to 3 components).
    pub innovation: [f64; 3],
    pub innovation_var: [f64; 3],
    /// Normalized innovation squared over the gate threshold (> 1: rejected).
    pub test_ratio: f64,
    pub fused: u64,
    pub rejected: u64,
    pub invalid: u64,
    /// Boot time of the last fused / rejected measurement, µs.
    pub last_fused_us: Option<u64>,
    pub last_rejected_us: Option<u64>,
    /// Start of the current run of consecutive rejections, µs.
    pub rejecting_since_us: Option<u64>,
}

impl AidStatus {
    pub fn new(name: &'static str) -> AidStatus {
        AidStatus {
            name,
            ..AidStatus::default()
        }
    }

    pub fn record(&mut self, outcome: Outcome, time_us: u64) {
        match outcome {
            Outcome::Fused => {
                self.fused += 1;
                self.last_fused_us = Some(time_us);
                self.rejecting_since_us = None;
            }
            Outcome::Rejected => {
                self.rejected += 1;
                self.last_rejected_us = Some(time_us);
                self.rejecting_since_us.get_or_insert(time_us);
            }
            Outcome::Invalid => self.invalid += 1,
        }
    }

    /// Seconds since the last fused measurement (∞ if never).
    pub fn since_fused_s(&self, now_us: u64) -> f64 {
        match self.last_fused_us {
            Some(t) => now_us.saturating_sub(t) as f64 * 1e-6,
            None => f64::INFINITY,
        }
    }

    /// Seconds of the current run of consecutive rejections (0 if none).
    pub fn rejecting_for_s(&self, now_us: u64) -> f64 {
        self.rejecting_since_us
            .map_or(0.0, |t| now_us.saturating_sub(t) as f64 * 1e-6)
    }
}

/// Gate thresholds on the normalized innovation squared `yᵀS⁻¹y`, for 1–3
/// dimensions, at the tail probability of a 1-D `gate_sigma` gate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gate {
    pub threshold: [f64; 3],
}

impl Gate {
    pub fn from_sigma(gate_sigma: f64) -> Gate {
        let alpha = erfc(gate_sigma / std::f64::consts::SQRT_2);
        Gate {
            threshold: [
                gate_sigma * gate_sigma,
                chi2_quantile_upper(2, alpha),
                chi2_quantile_upper(3, alpha),
            ],
        }
    }

    pub fn for_dim(&self, m: usize) -> f64 {
        self.threshold[m.clamp(1, 3) - 1]
    }
}

/// Fuse one measurement into `(P, dx)`: on success `P` is updated and the
/// returned correction must be injected into the nominal state.
///
/// Cost O(N²M) with small constants, exploiting the sparsity of `H` (aiding
/// Jacobians touch 1–9 of the 25 states). With `s = P Hᵀ` (N×M),
/// `S = H s + R`, `K = s S⁻¹` with the rows of frozen states zeroed, the
/// Joseph form expands exactly (for *any* `K`) to
///
/// ```text
/// (I−KH) P (I−KH)ᵀ + K R Kᵀ = P − K sᵀ − s Kᵀ + K S Kᵀ = P + W Kᵀ − K sᵀ,
/// W = K S − s
/// ```
///
/// (`W` is zero up to rounding on the estimated rows, `−s` on the frozen
/// ones), which is what is computed here, on the upper triangle only and
/// mirrored, so `P` stays exactly symmetric.
///
/// Being the same polynomial in `K`, it is exact for any gain, the zeroed
/// rows of frozen states included, and keeps what the Joseph form is for
/// against rounding: an error δK in the computed gain enters `P'` only at
/// second order. It is not, like the factored form, a
/// sum of positive semi-definite products, so an update that removes nearly
/// all of a variance (posterior / prior near machine ε) could lose
/// definiteness by cancellation; here the smallest ratios are ≈ 1e-4
/// (zero-velocity σ 0.02 m/s against a velocity σ of metres per second) in
/// double precision, and the variance floors and the guard on a negative
/// diagonal (`Estimator::guard_finite`) back it up.
pub fn fuse<const M: usize>(
    p: &mut Cov,
    meas: &Measurement<M>,
    gate: &Gate,
    mask: &StateMask,
    floors: &[f64; N],
    status: &mut AidStatus,
    time_us: u64,
) -> (Outcome, ErrVec) {
    let zero = ErrVec::zeros();
    // The columns of H that are not zero (NaN counts as non-zero, so it
    // propagates into S and is caught below).
    let mut cols = [0usize; N];
    let mut nnz = 0;
    for j in 0..N {
        if (0..M).any(|m| meas.h[(m, j)] != 0.0) {
            cols[nnz] = j;
            nnz += 1;
        }
    }
    let cols = &cols[..nnz];
    // s = P Hᵀ, from the non-zero columns of H only.
    let mut s = SMatrix::<f64, N, M>::zeros();
    for &j in cols {
        let pj = p.column(j);
        for m in 0..M {
            let h = meas.h[(m, j)];
            if h != 0.0 {
                s.column_mut(m).axpy(h, &pj, 1.0);
            }
        }
    }
    // S = H s + R.
    let mut s_mat = meas.r;
    for a in 0..M {
        for b in 0..M {
            let mut v = 0.0;
            for &j in cols {
                v += meas.h[(a, j)] * s[(j, b)];
            }
            s_mat[(a, b)] += v;
        }
    }
    for i in 0..M.min(3) {
        status.innovation[i] = meas.innovation[i];
        status.innovation_var[i] = s_mat[(i, i)];
    }
    let Some(s_inv) = s_mat.try_inverse() else {
        status.record(Outcome::Invalid, time_us);
        return (Outcome::Invalid, zero);
    };
    let nis = (meas.innovation.transpose() * s_inv * meas.innovation)[(0, 0)];
    if !nis.is_finite() || nis < 0.0 {
        status.record(Outcome::Invalid, time_us);
        return (Outcome::Invalid, zero);
    }
    status.test_ratio = nis / gate.for_dim(M);
    if status.test_ratio > 1.0 {
        status.record(Outcome::Rejected, time_us);
        return (Outcome::Rejected, zero);
    }
    let mut k = s * s_inv; // N×M
    for i in 0..N {
        if !mask.is_on(i) {
            k.row_mut(i).fill(0.0);
        }
    }
    let dx = k * meas.innovation;
    let w = k * s_mat - s;
    if !(update_is_safe(p, &k, &s, &w) && dx.iter().all(|v| v.is_finite())) {
        status.record(Outcome::Invalid, time_us);
        return (Outcome::Invalid, zero);
    }
    joseph_upper_mirrored(p, &k, &s, &w, floors);
    status.record(Outcome::Fused, time_us);
    (Outcome::Fused, dx)
}

/// Whether `P' = P + W Kᵀ − K sᵀ` is certainly finite: every input
/// finite and bounded so that no sum can overflow (|P|, and each of the M
/// products of the update terms, below 1e300). Checked before `P` is
/// touched, so the update can run in place and a rejected update leaves `P`
/// exactly as it was (NaN anywhere in `P`, `H` or `R` ends here).
fn update_is_safe<const M: usize>(
    p: &Cov,
    k: &SMatrix<f64, N, M>,
    s: &SMatrix<f64, N, M>,
    w: &SMatrix<f64, N, M>,
) -> bool {
    // `|x| < limit` is false for NaN and ±∞; a product of two values below
    // 1e150 is below 1e300.
    let below = |v: &[f64], limit: f64| v.iter().fold(true, |ok, x| ok & (x.abs() < limit));
    below(p.as_slice(), 1e300)
        && below(k.as_slice(), 1e150)
        && below(s.as_slice(), 1e150)
        && below(w.as_slice(), 1e150)
}

/// `P ← P + W Kᵀ − K sᵀ` in place on the upper triangle, mirrored, with the
/// variance floors applied (see [`fuse`]). `P` is read from its upper
/// triangle only (the lower one is its mirror after every update; the
/// covariance step's rounding may leave them a few ulps apart, and averaging
/// the two, as this did before, changed no output digit on any flight).
/// Column `j` of the upper triangle is
/// `P[0..=j, j] + Σ_m (W[0..=j, m] K[j, m] − K[0..=j, m] s[j, m])`:
/// contiguous AXPYs over the column-major storage. In place is safe: step
/// `j` reads column `j` above the diagonal, `P[0..=j, j]`; step `j' < j`
/// wrote only column `j'` and row `j'` (`P[0..=j', j']`, `P[j', 0..=j']`).
fn joseph_upper_mirrored<const M: usize>(
    p: &mut Cov,
    k: &SMatrix<f64, N, M>,
    s: &SMatrix<f64, N, M>,
    w: &SMatrix<f64, N, M>,
    floors: &[f64; N],
) {
    const { assert!(M >= 1, "a measurement has at least one row") };
    let (ks, ss, ws) = (k.as_slice(), s.as_slice(), w.as_slice());
    let ps = p.as_mut_slice();
    // One scratch column for all j: each step overwrites its 0..=j before
    // reading it.
    let mut scratch = [0.0f64; N];
    for j in 0..N {
        let col = &mut scratch[..=j];
        // m = 0 starts from P's column (no separate copy: a slice copy is a
        // libc memcpy call per column).
        let (kj, sj) = (ks[j], ss[j]);
        let pc = &ps[j * N..j * N + j + 1];
        for (((c, &pi), &wi), &ki) in col.iter_mut().zip(pc).zip(&ws[..=j]).zip(&ks[..=j]) {
            *c = pi + (wi * kj - ki * sj);
        }
        for m in 1..M {
            let (kj, sj) = (ks[m * N + j], ss[m * N + j]);
            let wc = &ws[m * N..m * N + j + 1];
            let kc = &ks[m * N..m * N + j + 1];
            for ((c, &wi), &ki) in col.iter_mut().zip(wc).zip(kc) {
                *c += wi * kj - ki * sj;
            }
        }
        // Column j and row j in one pass (a slice copy here is a libc
        // memcpy call per column, for 1–25 values).
        for (i, &c) in col.iter().enumerate() {
            ps[j * N + i] = c;
            ps[i * N + j] = c;
        }
    }
    for (j, floor) in floors.iter().enumerate() {
        if ps[j * N + j] < *floor {
            ps[j * N + j] = *floor;
        }
    }
}

/// Complementary error function (W. J. Cody's rational approximation via
/// Numerical Recipes' `erfcc`, fractional error < 1.2e-7 everywhere).
pub fn erfc(x: f64) -> f64 {
    // The polynomial in `t`, by Horner's rule from the highest coefficient:
    // c₁ + t (c₂ + t (… + t c₉)). (Written as one nested expression it
    // took rustfmt half a minute.)
    const C: [f64; 9] = [
        1.000_023_68,
        0.374_091_96,
        0.096_784_18,
        -0.186_288_06,
        0.278_868_07,
        -1.135_203_98,
        1.488_515_87,
        -0.822_152_23,
        0.170_872_77,
    ];
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = C[..8].iter().rev().fold(C[8], |acc, &c| c + t * acc);
    let r = t * (-z * z - 1.265_512_23 + t * poly).exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// Upper tail of the chi-square distribution, `P(X > x)`, for 1–3 dof.
pub fn chi2_upper_tail(dof: usize, x: f64) -> f64 {
    let x = x.max(0.0);
    match dof {
        1 => erfc((x / 2.0).sqrt()),
        2 => (-x / 2.0).exp(),
        _ => erfc((x / 2.0).sqrt()) + (2.0 * x / std::f64::consts::PI).sqrt() * (-x / 2.0).exp(),
    }
}

/// `x` such that `P(X > x) = alpha` for a chi-square with 1–3 dof (bisection).
pub fn chi2_quantile_upper(dof: usize, alpha: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1000.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_upper_tail(dof, mid) > alpha {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi_square_quantiles_match_tables() {
        // 99 % quantiles: 6.635 (1 dof), 9.210 (2), 11.345 (3).
        assert!((chi2_quantile_upper(1, 0.01) - 6.635).abs() < 2e-3);
        assert!((chi2_quantile_upper(2, 0.01) - 9.210).abs() < 2e-3);
        assert!((chi2_quantile_upper(3, 0.01) - 11.345).abs() < 2e-3);
        let g = Gate::from_sigma(3.0);
        assert!((g.threshold[0] - 9.0).abs() < 1e-12);
        assert!((chi2_quantile_upper(1, erfc(3.0 / std::f64::consts::SQRT_2)) - 9.0).abs() < 1e-3);
    }

    fn scalar_meas(i: usize, y: f64, r: f64) -> Measurement<1> {
        let mut h = SMatrix::<f64, 1, N>::zeros();
        h[(0, i)] = 1.0;
        Measurement {
            innovation: SVector::<f64, 1>::new(y),
            h,
            r: SMatrix::<f64, 1, 1>::new(r),
        }
    }

    #[test]
    fn scalar_update_matches_textbook_and_gate_rejects_outliers() {
        let mut p = Cov::identity() * 4.0;
        let mut st = AidStatus::new("t");
        let gate = Gate::from_sigma(5.0);
        let (o, dx) = fuse(
            &mut p,
            &scalar_meas(3, 1.0, 1.0),
            &gate,
            &StateMask::all(),
            &[0.0; N],
            &mut st,
            1,
        );
        assert_eq!(o, Outcome::Fused);
        // K = 4/5, dx = 0.8, P = 4 − 16/5 = 0.8.
        assert!((dx[3] - 0.8).abs() < 1e-12);
        assert!((p[(3, 3)] - 0.8).abs() < 1e-12);
        assert!((p[(0, 0)] - 4.0).abs() < 1e-12);
        let (o, _) = fuse(
            &mut p,
            &scalar_meas(3, 100.0, 1.0),
            &gate,
            &StateMask::all(),
            &[0.0; N],
            &mut st,
            2,
        );
        assert_eq!(o, Outcome::Rejected);
        assert_eq!(st.rejected, 1);
        assert_eq!(st.rejecting_since_us, Some(2));
    }

    #[test]
    fn a_run_of_rejections_is_timed_from_its_first_and_ends_with_a_fusion() {
        let mut st = AidStatus::new("t");
        assert_eq!(st.rejecting_for_s(5_000_000), 0.0);
        st.record(Outcome::Rejected, 1_000_000);
        st.record(Outcome::Rejected, 3_000_000);
        assert_eq!(st.rejecting_for_s(4_500_000), 3.5);
        st.record(Outcome::Fused, 5_000_000);
        assert_eq!(st.rejecting_for_s(6_000_000), 0.0);
    }

    /// Deterministic uniform numbers in [−0.5, 0.5).
    fn rng(seed: u64) -> impl FnMut() -> f64 {
        let mut r = crate::test_rng::XorShift64::new(seed);
        move || r.uniform() - 0.5
    }

    fn random_spd(next: &mut impl FnMut() -> f64) -> Cov {
        let a = Cov::from_fn(|_, _| next());
        a * a.transpose() * 0.2 + Cov::identity() * 0.05
    }

    /// The textbook Joseph form with dense matrices, for reference.
    fn dense_joseph<const M: usize>(p: &Cov, m: &Measurement<M>, mask: &StateMask) -> Cov {
        let s = m.h * p * m.h.transpose() + m.r;
        let mut k = p * m.h.transpose() * s.try_inverse().unwrap();
        for i in 0..N {
            if !mask.is_on(i) {
                k.row_mut(i).fill(0.0);
            }
        }
        let i_kh = Cov::identity() - k * m.h;
        let out = i_kh * p * i_kh.transpose() + k * m.r * k.transpose();
        0.5 * (out + out.transpose())
    }

    fn check_against_dense<const M: usize>(seed: u64, sparse_cols: Option<&[usize]>) {
        let mut next = rng(seed);
        let p0 = random_spd(&mut next);
        let mut h = SMatrix::<f64, M, N>::from_fn(|_, _| next());
        if let Some(cols) = sparse_cols {
            for j in 0..N {
                if !cols.contains(&j) {
                    h.column_mut(j).fill(0.0);
                }
            }
        }
        let a = SMatrix::<f64, M, M>::from_fn(|_, _| next());
        let r = a * a.transpose() + SMatrix::<f64, M, M>::identity() * 0.1;
        // A tiny innovation: the gate must pass.
        let m = Measurement {
            innovation: SVector::<f64, M>::from_fn(|_, _| 1e-3 * next()),
            h,
            r,
        };
        let mut mask = StateMask::all();
        for i in [2, 9, 15, 17, 24] {
            mask.0[i] = false;
        }
        let mut p = p0;
        let mut st = AidStatus::new("t");
        let (o, dx) = fuse(
            &mut p,
            &m,
            &Gate::from_sigma(5.0),
            &mask,
            &[0.0; N],
            &mut st,
            0,
        );
        assert_eq!(o, Outcome::Fused);
        let want = dense_joseph(&p0, &m, &mask);
        let err = (p - want).abs().max();
        assert!(
            err < 1e-12,
            "M={M} seed {seed}: |P − dense Joseph| = {err:e}"
        );
        assert_eq!(p, p.transpose(), "exactly symmetric");
        for i in [2, 9, 15, 17, 24] {
            assert_eq!(dx[i], 0.0, "frozen state {i} corrected");
        }
    }

    #[test]
    fn structured_joseph_equals_dense_joseph_with_a_masked_gain() {
        for seed in 1..20u64 {
            check_against_dense::<1>(seed * 7919, None);
            check_against_dense::<2>(seed * 104_729, None);
            check_against_dense::<3>(seed * 1_299_709, None);
            check_against_dense::<1>(seed * 31, Some(&[8, 15]));
            check_against_dense::<3>(seed * 37, Some(&[0, 1, 2, 16, 17, 18, 19, 20, 21]));
            check_against_dense::<3>(seed * 41, Some(&[6, 7, 8, 22, 23, 24]));
        }
    }

    #[test]
    fn floors_apply_and_non_finite_input_leaves_p_untouched() {
        let mut next = rng(99);
        let p0 = random_spd(&mut next);
        let mut floors = [0.0; N];
        floors[3] = 10.0;
        let mut p = p0;
        let mut st = AidStatus::new("t");
        let (o, _) = fuse(
            &mut p,
            &scalar_meas(3, 0.01, 1.0),
            &Gate::from_sigma(5.0),
            &StateMask::all(),
            &floors,
            &mut st,
            0,
        );
        assert_eq!(o, Outcome::Fused);
        assert_eq!(p[(3, 3)], 10.0);
        let mut p = p0;
        p[(5, 20)] = f64::NAN;
        let before = p;
        let (o, _) = fuse(
            &mut p,
            &scalar_meas(3, 0.01, 1.0),
            &Gate::from_sigma(5.0),
            &StateMask::all(),
            &[0.0; N],
            &mut st,
            1,
        );
        assert_eq!(o, Outcome::Invalid);
        assert!(
            p.iter()
                .zip(before.iter())
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
        let mut m = scalar_meas(3, 0.01, 1.0);
        m.h[(0, 7)] = f64::NAN;
        let mut p = p0;
        let (o, _) = fuse(
            &mut p,
            &m,
            &Gate::from_sigma(5.0),
            &StateMask::all(),
            &[0.0; N],
            &mut st,
            2,
        );
        assert_eq!(o, Outcome::Invalid);
        assert_eq!(p, p0);
    }

    #[test]
    fn frozen_state_is_not_corrected_but_its_uncertainty_counts() {
        let mut p = Cov::identity();
        p[(0, 1)] = 0.5;
        p[(1, 0)] = 0.5;
        let mut mask = StateMask::all();
        mask.0[1] = false;
        let mut h = SMatrix::<f64, 1, N>::zeros();
        h[(0, 0)] = 1.0;
        h[(0, 1)] = 1.0; // measures x0 + x1, like baro altitude + baro bias
        let m = Measurement {
            innovation: SVector::<f64, 1>::new(1.0),
            h,
            r: SMatrix::<f64, 1, 1>::new(1.0),
        };
        let mut st = AidStatus::new("t");
        let (o, dx) = fuse(
            &mut p,
            &m,
            &Gate::from_sigma(5.0),
            &mask,
            &[0.0; N],
            &mut st,
            0,
        );
        assert_eq!(o, Outcome::Fused);
        assert_eq!(dx[1], 0.0);
        assert!(dx[0] > 0.0);
        assert!((p[(1, 1)] - 1.0).abs() < 1e-12, "frozen variance unchanged");
        // Symmetric and positive definite.
        assert!((p - p.transpose()).abs().max() < 1e-15);
        assert!(p.cholesky().is_some());
    }
}
