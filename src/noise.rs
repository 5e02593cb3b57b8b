//! Sizing the filter's noise terms from "largest error" figures — the notes'
//! 3σ rules (inertial-navigation-notes §II, "Sizing the noise terms") — and the
//! `[imu]` config keys both this route and the Allan route (`crate::allan`)
//! produce.
//!
//! A Gaussian error stays within ±3σ 99.7 % of the time, so a quoted maximum
//! error `ε_max` is taken as 3σ:
//!
//! * measurement noise `R = (ε_max / 3)²` ([`measurement_variance`]);
//! * sensor white noise: a high-frequency error `ε_HF` seen sample to sample
//!   at rate `f` is a discrete σ = ε_HF / 3, whose density is
//!   `N = σ / √f` ([`white_noise_density`]; the inverse is `σ = N √f`);
//! * bias random walk `ḃ = w_b`: the largest drift `Δb_max` over the horizon
//!   `T` gives `Q_b = (1/T)(Δb_max / 3)²` ((unit)²/s), `1/T` being the
//!   transition frequency between "low" (bias) and "high" (white) frequency;
//!   its density is `K = √Q_b` (unit/√s) ([`bias_random_walk_psd`]).
//!
//! Config keys (section `[imu]`, SI): `gyro_noise_density` rad/s/√Hz,
//! `gyro_bias_random_walk` rad/s/√s, `accel_noise_density` m/s²/√Hz,
//! `accel_bias_random_walk` m/s²/√s. A filter with step `dt` uses the
//! discrete variances `N²/dt` (white noise on a rate sample) — or `N²·dt` on the
//! integrated increment — and `K²·dt` per bias step.

use std::fmt::Write as _;

/// `R = (max_error / 3)²`: variance of a Gaussian error whose maximum is 3σ.
pub fn measurement_variance(max_error: f64) -> f64 {
    (max_error / 3.0).powi(2)
}

/// Discrete (per-sample) standard deviation from a density: `σ = N √rate`.
pub fn discrete_sigma_from_density(density: f64, rate_hz: f64) -> f64 {
    density * rate_hz.sqrt()
}

/// Density from a discrete (per-sample) standard deviation: `N = σ / √rate`.
pub fn density_from_discrete_sigma(sigma: f64, rate_hz: f64) -> f64 {
    sigma / rate_hz.sqrt()
}

/// Discrete variance from a density: `σ² = N² · rate`.
pub fn discrete_variance_from_density(density: f64, rate_hz: f64) -> f64 {
    density * density * rate_hz
}

/// White-noise density (unit/√Hz) from the largest high-frequency error seen
/// sample to sample at `rate_hz`: `N = (ε_HF / 3) / √rate`.
pub fn white_noise_density(max_hf_error: f64, rate_hz: f64) -> f64 {
    density_from_discrete_sigma(max_hf_error / 3.0, rate_hz)
}

/// Bias random-walk power spectral density `Q_b = (1/T)(Δb_max / 3)²`,
/// (unit)²/s, from the largest drift `Δb_max` over the horizon `T` (s).
pub fn bias_random_walk_psd(max_drift: f64, horizon_s: f64) -> f64 {
    (max_drift / 3.0).powi(2) / horizon_s
}

/// Bias random-walk density `K = √Q_b`, unit/√s.
pub fn bias_random_walk_density(max_drift: f64, horizon_s: f64) -> f64 {
    bias_random_walk_psd(max_drift, horizon_s).sqrt()
}

/// The four `[imu]` noise keys of the estimator config, SI. Serde-ready, so
/// the estimator config can embed it as its `[imu]` table (unknown keys are
/// the config's business, hence no `deny_unknown_fields` here).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ImuNoise {
    /// rad/s/√Hz.
    pub gyro_noise_density: f64,
    /// rad/s/√s.
    pub gyro_bias_random_walk: f64,
    /// m/s²/√Hz.
    pub accel_noise_density: f64,
    /// m/s²/√s.
    pub accel_bias_random_walk: f64,
}

impl ImuNoise {
    /// The `[imu]` TOML section, ready to paste. `notes` become comment lines
    /// above the section (where the numbers came from).
    pub fn to_toml_section(&self, notes: &[String]) -> String {
        let mut s = String::new();
        for n in notes {
            let _ = writeln!(s, "# {n}");
        }
        let _ = writeln!(s, "[imu]");
        let _ = writeln!(
            s,
            "gyro_noise_density = {:.6e}      # rad/s/√Hz",
            self.gyro_noise_density
        );
        let _ = writeln!(
            s,
            "gyro_bias_random_walk = {:.6e}   # rad/s/√s",
            self.gyro_bias_random_walk
        );
        let _ = writeln!(
            s,
            "accel_noise_density = {:.6e}     # m/s²/√Hz",
            self.accel_noise_density
        );
        let _ = writeln!(
            s,
            "accel_bias_random_walk = {:.6e}  # m/s²/√s",
            self.accel_bias_random_walk
        );
        s
    }
}

/// "Largest error" figures for `mavnav noise`, SI.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseInputs {
    /// IMU sample rate the high-frequency errors were seen at, Hz.
    pub rate_hz: f64,
    /// Largest sample-to-sample (high-frequency) gyro error, rad/s.
    pub gyro_max_hf_error_radps: f64,
    /// Largest gyro bias drift over `drift_horizon_s`, rad/s.
    pub gyro_max_drift_radps: f64,
    /// Largest sample-to-sample accel error, m/s².
    pub accel_max_hf_error_mps2: f64,
    /// Largest accel bias drift over `drift_horizon_s`, m/s².
    pub accel_max_drift_mps2: f64,
    /// Horizon `T` of the drift figures, s (1/T = transition frequency).
    pub drift_horizon_s: f64,
}

/// Why the inputs cannot be turned into noise terms.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("mavnav noise: `{name}` = {value} must be a finite number > 0 ({hint})")]
pub struct NoiseInputError {
    pub name: &'static str,
    pub value: f64,
    pub hint: &'static str,
}

/// The `mavnav noise` result: the config keys and the discrete variances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseReport {
    pub inputs: NoiseInputs,
    pub imu: ImuNoise,
    /// Per-sample variances at `rate_hz`: gyro (rad/s)², accel (m/s²)².
    pub gyro_sample_variance: f64,
    pub accel_sample_variance: f64,
    /// Bias PSDs `Q_b`, (rad/s)²/s and (m/s²)²/s.
    pub gyro_bias_psd: f64,
    pub accel_bias_psd: f64,
}

impl NoiseReport {
    /// The `[imu]` section with a comment naming the inputs.
    pub fn to_toml_section(&self) -> String {
        let i = &self.inputs;
        self.imu.to_toml_section(&[
            "mavnav noise (3σ rules: σ = max error / 3; Q_b = (1/T)(max drift / 3)²)".to_string(),
            format!(
                "inputs: rate {} Hz, gyro HF {} rad/s, gyro drift {} rad/s, accel HF {} m/s², accel drift {} m/s², over T = {} s",
                i.rate_hz,
                i.gyro_max_hf_error_radps,
                i.gyro_max_drift_radps,
                i.accel_max_hf_error_mps2,
                i.accel_max_drift_mps2,
                i.drift_horizon_s
            ),
        ])
    }
}

/// `mavnav noise`: turn maximum-error figures into the `[imu]` keys.
pub fn run_noise(inputs: NoiseInputs) -> Result<NoiseReport, NoiseInputError> {
    let checks: [(&'static str, f64, &'static str); 6] = [
        (
            "rate_hz",
            inputs.rate_hz,
            "the IMU rate the errors were seen at, e.g. 200",
        ),
        (
            "gyro_max_hf_error_radps",
            inputs.gyro_max_hf_error_radps,
            "largest sample-to-sample gyro error",
        ),
        (
            "gyro_max_drift_radps",
            inputs.gyro_max_drift_radps,
            "largest gyro bias change over the horizon",
        ),
        (
            "accel_max_hf_error_mps2",
            inputs.accel_max_hf_error_mps2,
            "largest sample-to-sample accel error",
        ),
        (
            "accel_max_drift_mps2",
            inputs.accel_max_drift_mps2,
            "largest accel bias change over the horizon",
        ),
        (
            "drift_horizon_s",
            inputs.drift_horizon_s,
            "the horizon T of the drift figures, s",
        ),
    ];
    for (name, value, hint) in checks {
        if !(value.is_finite() && value > 0.0) {
            return Err(NoiseInputError { name, value, hint });
        }
    }
    let imu = ImuNoise {
        gyro_noise_density: white_noise_density(inputs.gyro_max_hf_error_radps, inputs.rate_hz),
        gyro_bias_random_walk: bias_random_walk_density(
            inputs.gyro_max_drift_radps,
            inputs.drift_horizon_s,
        ),
        accel_noise_density: white_noise_density(inputs.accel_max_hf_error_mps2, inputs.rate_hz),
        accel_bias_random_walk: bias_random_walk_density(
            inputs.accel_max_drift_mps2,
            inputs.drift_horizon_s,
        ),
    };
    Ok(NoiseReport {
        inputs,
        imu,
        gyro_sample_variance: measurement_variance(inputs.gyro_max_hf_error_radps),
        accel_sample_variance: measurement_variance(inputs.accel_max_hf_error_mps2),
        gyro_bias_psd: bias_random_walk_psd(inputs.gyro_max_drift_radps, inputs.drift_horizon_s),
        accel_bias_psd: bias_random_walk_psd(inputs.accel_max_drift_mps2, inputs.drift_horizon_s),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * b.abs().max(1e-300)
    }

    #[test]
    fn gps_max_error_of_3_m_is_1_m2() {
        assert!(close(measurement_variance(3.0), 1.0));
        assert!(close(measurement_variance(15.0), 25.0));
    }

    #[test]
    fn density_and_discrete_sigma_round_trip() {
        let n = 2.4e-3;
        let s = discrete_sigma_from_density(n, 400.0);
        assert!(close(s, 2.4e-3 * 20.0));
        assert!(close(density_from_discrete_sigma(s, 400.0), n));
        assert!(close(discrete_variance_from_density(n, 400.0), s * s));
    }

    #[test]
    fn white_noise_from_hf_error() {
        // ±0.3 m/s² sample to sample at 100 Hz: σ = 0.1, N = 0.1/10.
        assert!(close(white_noise_density(0.3, 100.0), 0.01));
    }

    #[test]
    fn bias_walk_uses_the_transition_frequency() {
        // 0.03 m/s² drift over 100 s: σ = 0.01, Q = 1e-4 / 100 = 1e-6 (m/s²)²/s.
        assert!(close(bias_random_walk_psd(0.03, 100.0), 1e-6));
        assert!(close(bias_random_walk_density(0.03, 100.0), 1e-3));
        // A random walk of density K grows as K√T: the same drift over a
        // longer horizon is a smaller K.
        assert!(bias_random_walk_density(0.03, 400.0) < bias_random_walk_density(0.03, 100.0));
        // Consistency: the 1σ drift of a walk of density K over T is K√T = Δb_max/3.
        let k = bias_random_walk_density(0.09, 900.0);
        assert!(close(k * 900f64.sqrt(), 0.03));
    }

    #[test]
    fn run_noise_fills_the_same_keys_and_refuses_nonsense() {
        let inputs = NoiseInputs {
            rate_hz: 100.0,
            gyro_max_hf_error_radps: 0.03,
            gyro_max_drift_radps: 0.003,
            accel_max_hf_error_mps2: 0.3,
            accel_max_drift_mps2: 0.03,
            drift_horizon_s: 100.0,
        };
        let r = run_noise(inputs).unwrap();
        assert!(close(r.imu.gyro_noise_density, 0.001));
        assert!(close(r.imu.accel_bias_random_walk, 1e-3));
        assert!(close(r.gyro_sample_variance, 1e-4));
        let toml = r.to_toml_section();
        for key in [
            "gyro_noise_density",
            "gyro_bias_random_walk",
            "accel_noise_density",
            "accel_bias_random_walk",
        ] {
            assert!(toml.contains(&format!("\n{key} = ")), "{toml}");
        }
        let parsed: toml::Table = toml::from_str(&toml).unwrap();
        let v = parsed["imu"]["accel_noise_density"].as_float().unwrap();
        assert!(close(v, 0.01));
        // The section reads back into the same struct (to the printed 7 digits).
        let back: ImuNoise = parsed["imu"].clone().try_into().unwrap();
        assert!((back.gyro_bias_random_walk / r.imu.gyro_bias_random_walk - 1.0).abs() < 1e-6);
        let bad = run_noise(NoiseInputs {
            drift_horizon_s: 0.0,
            ..inputs
        })
        .unwrap_err();
        assert_eq!(bad.name, "drift_horizon_s");
        assert!(
            run_noise(NoiseInputs {
                rate_hz: f64::NAN,
                ..inputs
            })
            .is_err()
        );
    }
}
