//! Reading the noise terms off one channel's Allan deviation curve.
//!
//! Model (IEEE Std 952-1997, Annex C, Table C.2), in Allan *variance*:
//!
//! ```text
//! σ²(τ) = 3 Q²/τ² + N²/τ  +  (2 ln 2 / π) B²  +  K² τ / 3
//!          ↑ quantization (−1)  ↑ white (−½ slope)  ↑ bias instability (flat)  ↑ rate random walk (+½ slope)
//! ```
//!
//! * `Q` (quantization noise, unit·s: slope −1) — angle/velocity
//!   quantization of integrating sensors, and high-frequency periodic content
//!   (vibration lines) also fall as 1/τ. It enters the fit only where the
//!   curve asks for it, so that such content does not inflate `N`. (Rounding
//!   each *rate* sample, e.g. SCALED_IMU's integer mrad/s, is white instead: it
//!   adds `q² τ0 / 12` to `N²`, and the filter does see it.)
//! * `N` (white noise density, angle/velocity random walk) is the value at
//!   τ = 1 s of the −½ line `σ = N/√τ`;
//! * `B` (bias instability) is the flat floor, `σ_flat = 0.664 B`; the plain
//!   textbook reading `σ_min / 0.664` is reported beside it (it also contains
//!   the white and random-walk variance present at the minimum, so it reads
//!   high when the flat part is short);
//! * `K` (rate random walk) is the +½ line `σ = K √(τ/3)` (its value at τ = 3 s).
//!
//! The three coefficients are fitted together, by weighted least squares in
//! variance with non-negative coefficients, over the octaves after the
//! low-pass prefix (autopilots filter the IMU, which flattens the first
//! octaves below the −½ line). Each point is weighted by its equivalent
//! degrees of freedom (`var σ̂² ≈ 2σ⁴/edf`, plus a 5 % model-error floor in
//! variance), with the simple edf formulas of
//! Howe, Allan & Barnes (1981), NIST SP 1065 §5.3, for the noise type the model
//! says dominates at that τ; two re-weighting passes. A term enters only when
//! it lowers χ² by more than 2 (Akaike). Fitting all three
//! together, rather than each on "its" slope, keeps the contamination of one
//! term by the others out of the estimates.
//!
//! Uncertainty: 1σ from the least-squares covariance, scaled up by the
//! reduced χ² when the model fits worse than the edf predict. Octaves of an
//! overlapping estimator share data, so treating them as independent makes
//! the figure optimistic by up to ~√2.

/// One fitted term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Term {
    /// The value, in the unit of the term (see [`ChannelFit`]).
    pub value: f64,
    /// 1σ uncertainty, same unit.
    pub sigma: f64,
    /// The τ range (s) over which this term dominates the fitted curve, i.e.
    /// where it was read from; `None` when it dominates nowhere on the curve
    /// (then `value` is constrained by the points only as an upper bound).
    pub tau_range_s: Option<(f64, f64)>,
}

/// The fit of one channel.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelFit {
    /// Quantization noise `Q`, unit·s (rad, m/s); 0 when the curve shows none.
    pub quantization: Term,
    /// White noise density `N`, unit/√Hz (rad/s/√Hz, m/s²/√Hz).
    pub white_noise: Term,
    /// Bias instability `B`, unit (rad/s, m/s²).
    pub bias_instability: Term,
    /// Rate random walk `K`, unit/√s (rad/s/√s, m/s²/√s).
    pub random_walk: Term,
    /// The plain reading: minimum of the curve, unit, and its τ, s.
    pub sigma_min: f64,
    pub tau_min_s: f64,
    /// τ range of the points used by the fit, s.
    pub fit_range_s: (f64, f64),
    /// Reduced χ² of the fit (≈ 1 when the model and the edf agree).
    pub reduced_chi2: f64,
}

/// `sqrt(2 ln 2 / π)`: flat Allan deviation of flicker noise per unit of B.
pub const FLICKER_FLOOR: f64 = 0.664_282_4;

/// A point of a curve as the fit sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    pub tau_s: f64,
    /// Cluster size (samples).
    pub m: u64,
    /// Overlapping terms summed.
    pub n_terms: u64,
    pub adev: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::enum_variant_names)] // the standard names: white FM, flicker FM, random-walk FM
enum NoiseType {
    WhitePm,
    WhiteFm,
    FlickerFm,
    RandomWalkFm,
}

/// Equivalent degrees of freedom of an overlapping Allan variance estimate,
/// simple formulas (NIST SP 1065 Table 5, Howe et al. 1981). `n` is the
/// number of phase points, `m` the cluster size.
fn edf(noise: NoiseType, n: f64, m: f64) -> f64 {
    let e = match noise {
        NoiseType::WhitePm => (n + 1.0) * (n - 2.0 * m) / (2.0 * (n - m)),
        NoiseType::WhiteFm => {
            (3.0 * (n - 1.0) / (2.0 * m) - 2.0 * (n - 2.0) / n) * (4.0 * m * m)
                / (4.0 * m * m + 5.0)
        }
        NoiseType::FlickerFm => {
            if m == 1.0 {
                2.0 * (n - 2.0) / (2.3 * n - 4.9)
            } else {
                5.0 * n * n / (4.0 * m * (n + 3.0 * m))
            }
        }
        NoiseType::RandomWalkFm => {
            (n - 2.0) / m * ((n - 1.0).powi(2) - 3.0 * m * (n - 1.0) + 4.0 * m * m)
                / (n - 3.0).powi(2)
        }
    };
    if e.is_finite() { e.max(1.0) } else { 1.0 }
}

/// Terms of the model: quantization, white, flat, random walk.
const TERMS: usize = 4;
const NOISE_OF_TERM: [NoiseType; TERMS] = [
    NoiseType::WhitePm,
    NoiseType::WhiteFm,
    NoiseType::FlickerFm,
    NoiseType::RandomWalkFm,
];

/// Basis functions of the variance model at τ (coefficients Q², N², σ_flat², K²).
fn basis(tau: f64) -> [f64; TERMS] {
    [3.0 / (tau * tau), 1.0 / tau, 1.0, tau / 3.0]
}

/// Fit one channel. Returns `None` with fewer than 3 usable points.
pub fn fit_channel(points: &[CurvePoint]) -> Option<ChannelFit> {
    let pts: Vec<CurvePoint> = points
        .iter()
        .copied()
        .filter(|p| p.adev.is_finite() && p.adev > 0.0 && p.n_terms > 0)
        .collect();
    if pts.len() < 3 {
        return None;
    }
    let start = fit_start(&pts);
    let used = &pts[start..];
    if used.len() < 3 {
        return None;
    }
    let v: Vec<f64> = used.iter().map(|p| p.adev * p.adev).collect();
    // First pass: white-FM edf and measured variances.
    let mut weights: Vec<f64> = used
        .iter()
        .zip(&v)
        .map(|(p, vk)| weight(NoiseType::WhiteFm, p, *vk))
        .collect();
    let mut sol = nnls3(used, &v, &weights)?;
    for _ in 0..2 {
        weights = used
            .iter()
            .map(|p| {
                let model = model_var(&sol.coef, p.tau_s).max(f64::MIN_POSITIVE);
                weight(dominant(&sol.coef, p.tau_s), p, model)
            })
            .collect();
        sol = nnls3(used, &v, &weights)?;
    }

    let (q, a, c, d) = (sol.coef[0], sol.coef[1], sol.coef[2], sol.coef[3]);
    let dof = (used.len() as f64 - sol.active as f64).max(1.0);
    let reduced_chi2 = sol.chi2 / dof;
    let scale = reduced_chi2.max(1.0).sqrt();
    let sd = |i: usize| sol.cov[i][i].max(0.0).sqrt() * scale;
    // Propagate: N = √a, B = √c / 0.664, K = √d (the basis carries the 1/3). For a coefficient at its
    // bound (0), quote the 1σ upper value of the root instead.
    // The upper 1σ distance of the root, which stays finite for a coefficient
    // at (or near) its bound 0, where it is the 1σ upper limit.
    let root = |x: f64, sx: f64, k: f64| -> (f64, f64) {
        let v = (k * x).sqrt();
        (v, (k * (x + sx)).sqrt() - v)
    };
    let (q_val, q_sd) = root(q, sd(0), 1.0);
    let (n_val, n_sd) = root(a, sd(1), 1.0);
    let (b_val, b_sd) = root(c, sd(2), 1.0 / (FLICKER_FLOOR * FLICKER_FLOOR));
    let (k_val, k_sd) = root(d, sd(3), 1.0);
    let ranges = dominance_ranges(&sol.coef, used);
    let (imin, pmin) = pts
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.adev.total_cmp(&y.1.adev))
        .expect("non-empty");
    let _ = imin;
    Some(ChannelFit {
        quantization: Term {
            value: q_val,
            sigma: q_sd,
            tau_range_s: ranges[0],
        },
        white_noise: Term {
            value: n_val,
            sigma: n_sd,
            tau_range_s: ranges[1],
        },
        bias_instability: Term {
            value: b_val,
            sigma: b_sd,
            tau_range_s: ranges[2],
        },
        random_walk: Term {
            value: k_val,
            sigma: k_sd,
            tau_range_s: ranges[3],
        },
        sigma_min: pmin.adev,
        tau_min_s: pmin.tau_s,
        fit_range_s: (used[0].tau_s, used[used.len() - 1].tau_s),
        reduced_chi2,
    })
}

/// Skip the low-pass prefix: start at the first octave from which the curve
/// falls at least as steeply as slope −¼ (half-way to white noise's −½), or
/// at the start when it never does (a curve without a white part).
fn fit_start(pts: &[CurvePoint]) -> usize {
    for i in 0..pts.len() - 1 {
        let s = (pts[i + 1].adev / pts[i].adev).ln() / (pts[i + 1].tau_s / pts[i].tau_s).ln();
        if s <= -0.25 {
            return i;
        }
        // A rising curve before any white part: nothing to skip.
        if s > 0.25 {
            return 0;
        }
    }
    0
}

/// Relative standard deviation of the model itself, in variance (5 %, i.e.
/// 2.5 % in σ):
/// real curves (and flicker noise near its low-frequency corner) are not
/// exactly the three-term model. Without this floor, the white-noise octaves,
/// whose edf run into the hundreds of thousands, would dictate the whole fit,
/// and any departure from the model there would be paid for by the bias and
/// random-walk terms.
const MODEL_REL_SD: f64 = 0.05;

fn weight(noise: NoiseType, p: &CurvePoint, var: f64) -> f64 {
    let n_phase = (p.n_terms + 2 * p.m) as f64;
    let rel_var = 2.0 / edf(noise, n_phase, p.m as f64) + MODEL_REL_SD * MODEL_REL_SD;
    1.0 / (rel_var * var * var)
}

fn model_var(coef: &[f64; TERMS], tau: f64) -> f64 {
    basis(tau).iter().zip(coef).map(|(b, c)| b * c).sum()
}

/// Index of the largest part of the model at τ.
fn dominant_term(coef: &[f64; TERMS], tau: f64) -> usize {
    let b = basis(tau);
    (0..TERMS)
        .max_by(|&x, &y| (coef[x] * b[x]).total_cmp(&(coef[y] * b[y])))
        .unwrap_or(1)
}

fn dominant(coef: &[f64; TERMS], tau: f64) -> NoiseType {
    NOISE_OF_TERM[dominant_term(coef, tau)]
}

/// For each term, the τ span of the used points where it is the largest part.
fn dominance_ranges(coef: &[f64; TERMS], used: &[CurvePoint]) -> [Option<(f64, f64)>; TERMS] {
    let mut out = [None; TERMS];
    for p in used {
        let i = dominant_term(coef, p.tau_s);
        if coef[i] <= 0.0 {
            continue;
        }
        out[i] = Some(match out[i] {
            None => (p.tau_s, p.tau_s),
            Some((lo, hi)) => (f64::min(lo, p.tau_s), f64::max(hi, p.tau_s)),
        });
    }
    out
}

struct Solution {
    coef: [f64; TERMS],
    cov: [[f64; TERMS]; TERMS],
    chi2: f64,
    active: usize,
}

/// Weighted least squares of `v ≈ Σ coef_j basis_j(τ)` with `coef ≥ 0`, by
/// trying every subset of the four terms (15 small solves) and keeping the
/// feasible one of least `χ² + 2·terms` (Akaike: a term must buy its place,
/// so a record without visible random walk fits none rather than a tiny one).
fn nnls3(pts: &[CurvePoint], v: &[f64], w: &[f64]) -> Option<Solution> {
    let mut best: Option<Solution> = None;
    for mask in 1u8..(1 << TERMS) {
        let idx: Vec<usize> = (0..TERMS).filter(|j| mask & (1 << j) != 0).collect();
        let k = idx.len();
        let mut ata = nalgebra::DMatrix::<f64>::zeros(k, k);
        let mut atb = nalgebra::DVector::<f64>::zeros(k);
        for ((p, vk), wk) in pts.iter().zip(v).zip(w) {
            let b = basis(p.tau_s);
            for (r, &jr) in idx.iter().enumerate() {
                atb[r] += wk * b[jr] * vk;
                for (s, &js) in idx.iter().enumerate() {
                    ata[(r, s)] += wk * b[jr] * b[js];
                }
            }
        }
        let Some(inv) = ata.clone().try_inverse() else {
            continue;
        };
        let x = &inv * &atb;
        if x.iter()
            .any(|&xi| xi.is_nan() || xi < 0.0 || !xi.is_finite())
        {
            continue;
        }
        let mut coef = [0.0; TERMS];
        let mut cov = [[0.0; TERMS]; TERMS];
        for (r, &jr) in idx.iter().enumerate() {
            coef[jr] = x[r];
            for (s, &js) in idx.iter().enumerate() {
                cov[jr][js] = inv[(r, s)];
            }
        }
        let chi2: f64 = pts
            .iter()
            .zip(v)
            .zip(w)
            .map(|((p, vk), wk)| wk * (vk - model_var(&coef, p.tau_s)).powi(2))
            .sum();
        let score = |chi2: f64, k: usize| chi2 + 2.0 * k as f64;
        if best
            .as_ref()
            .is_none_or(|b| score(chi2, k) < score(b.chi2, b.active))
        {
            best = Some(Solution {
                coef,
                cov,
                chi2,
                active: k,
            });
        }
    }
    let mut sol = best?;
    // Excluded terms (coef = 0): give them a variance from a one-term fit to
    // the points, so an upper bound can be quoted.
    for j in 0..TERMS {
        if sol.coef[j] == 0.0 {
            let mut ata = 0.0;
            for (p, wk) in pts.iter().zip(w) {
                ata += wk * basis(p.tau_s)[j].powi(2);
            }
            sol.cov[j][j] = if ata > 0.0 { 1.0 / ata } else { 0.0 };
        }
    }
    Some(sol)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A noiseless curve from known terms: the fit must return them exactly.
    fn model_curve(
        n: f64,
        b: f64,
        k: f64,
        tau0: f64,
        octaves: u32,
        n_samples: u64,
    ) -> Vec<CurvePoint> {
        (0..octaves)
            .map(|e| {
                let m = 1u64 << e;
                let tau = m as f64 * tau0;
                let var = n * n / tau + (FLICKER_FLOOR * b).powi(2) + k * k * tau / 3.0;
                CurvePoint {
                    tau_s: tau,
                    m,
                    n_terms: n_samples - 2 * m + 1,
                    adev: var.sqrt(),
                }
            })
            .collect()
    }

    #[test]
    fn exact_curve_gives_back_its_terms() {
        let c = model_curve(0.01, 0.002, 1e-4, 0.005, 20, 1_440_000);
        let f = fit_channel(&c).unwrap();
        assert!((f.white_noise.value / 0.01 - 1.0).abs() < 1e-6);
        assert!((f.bias_instability.value / 0.002 - 1.0).abs() < 1e-6);
        assert!((f.random_walk.value / 1e-4 - 1.0).abs() < 1e-6);
        let (lo, hi) = f.white_noise.tau_range_s.unwrap();
        assert!(lo < hi && hi < f.tau_min_s);
    }

    #[test]
    fn quantization_is_kept_out_of_the_white_noise() {
        // Integer-scaled stream: Q = 1e-3 rad/s · 0.02 s / √12 … slope −1 first.
        let (q, n) = (5e-6, 2e-4);
        let c: Vec<CurvePoint> = (0..14)
            .map(|e| {
                let m = 1u64 << e;
                let tau = m as f64 * 0.02;
                let var = 3.0 * q * q / (tau * tau) + n * n / tau;
                CurvePoint {
                    tau_s: tau,
                    m,
                    n_terms: 360_000 - 2 * m + 1,
                    adev: var.sqrt(),
                }
            })
            .collect();
        let f = fit_channel(&c).unwrap();
        assert!((f.quantization.value / q - 1.0).abs() < 1e-6, "{f:?}");
        assert!((f.white_noise.value / n - 1.0).abs() < 1e-6, "{f:?}");
        let exact = fit_channel(&model_curve(0.01, 0.002, 1e-4, 0.005, 20, 1_440_000)).unwrap();
        assert_eq!(exact.quantization.value, 0.0);
    }

    #[test]
    fn white_only_curve_reports_no_random_walk() {
        let c = model_curve(0.02, 0.0, 0.0, 0.01, 12, 100_000);
        let f = fit_channel(&c).unwrap();
        assert!((f.white_noise.value / 0.02 - 1.0).abs() < 1e-6);
        assert_eq!(f.random_walk.value, 0.0);
        assert!(f.random_walk.tau_range_s.is_none());
    }

    #[test]
    fn low_pass_prefix_is_skipped() {
        let mut c = model_curve(0.01, 0.001, 0.0, 0.001, 16, 3_600_000);
        // Filtered: the first three octaves sit flat below the −½ line.
        for p in c.iter_mut().take(3) {
            p.adev = 0.01 / (8.0 * 0.001f64).sqrt();
        }
        let f = fit_channel(&c).unwrap();
        assert!(
            (f.fit_range_s.0 - 0.008).abs() < 1e-12,
            "{:?}",
            f.fit_range_s
        );
        assert!((f.white_noise.value / 0.01 - 1.0).abs() < 0.02);
    }

    #[test]
    fn edf_decreases_with_cluster_size() {
        for t in [
            NoiseType::WhitePm,
            NoiseType::WhiteFm,
            NoiseType::FlickerFm,
            NoiseType::RandomWalkFm,
        ] {
            let e1 = edf(t, 1e5, 2.0);
            let e2 = edf(t, 1e5, 2048.0);
            assert!(e1 > e2 && e2 >= 1.0, "{t:?}: {e1} {e2}");
        }
    }
}
