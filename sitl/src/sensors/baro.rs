//! Barometer model: static pressure of the International Standard Atmosphere
//! (troposphere, ISO 2533) at the true altitude plus a slowly drifting altitude
//! bias (random walk), white pressure noise, and optional spikes (the
//! `baro_spikes` fault).

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::noise::gauss;
use crate::scenario::BaroConfig;

const P0_PA: f64 = 101_325.0;
const T0_K: f64 = 288.15;
const LAPSE_K_PER_M: f64 = 0.0065;
/// g₀ M / (R L) for dry air.
const EXPONENT: f64 = 5.255_877;

/// ISA static pressure at geopotential altitude `alt_m`, Pa.
pub fn isa_pressure_pa(alt_m: f64) -> f64 {
    P0_PA * (1.0 - LAPSE_K_PER_M * alt_m / T0_K).powf(EXPONENT)
}

/// ISA temperature at `alt_m`, °C.
pub fn isa_temperature_c(alt_m: f64) -> f64 {
    T0_K - LAPSE_K_PER_M * alt_m - 273.15
}

/// ISA altitude of pressure `p_pa` (inverse of [`isa_pressure_pa`]), m.
pub fn isa_altitude_m(p_pa: f64) -> f64 {
    T0_K / LAPSE_K_PER_M * (1.0 - (p_pa / P0_PA).powf(1.0 / EXPONENT))
}

/// One barometer output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaroReading {
    /// Static pressure, Pa.
    pub pressure_pa: f64,
    /// Temperature, °C.
    pub temperature_c: f64,
}

/// State of the simulated barometer.
#[derive(Debug, Clone)]
pub struct BaroModel {
    rng: ChaCha8Rng,
    noise_pa: f64,
    rw_m_rts: f64,
    /// True altitude bias now, m.
    pub bias_m: f64,
}

impl BaroModel {
    /// A new barometer.
    pub fn new(cfg: &BaroConfig, rng: ChaCha8Rng) -> Self {
        Self {
            rng,
            noise_pa: cfg.noise_pa,
            rw_m_rts: cfg.bias_rw_m_rts,
            bias_m: cfg.initial_bias_m,
        }
    }

    /// Measure at true altitude `alt_m`, with `offset_m` of altitude error
    /// from the environment (ground effect); advance the bias by `dt_s`.
    pub fn sample(
        &mut self,
        alt_m: f64,
        offset_m: f64,
        dt_s: f64,
        spikes: Option<(f64, f64)>,
    ) -> BaroReading {
        let mut p =
            isa_pressure_pa(alt_m + offset_m + self.bias_m) + gauss(&mut self.rng) * self.noise_pa;
        if let Some((mag, prob)) = spikes
            && self.rng.random_bool(prob)
        {
            p += if self.rng.random_bool(0.5) { mag } else { -mag };
        }
        self.bias_m += gauss(&mut self.rng) * self.rw_m_rts * dt_s.sqrt();
        BaroReading {
            pressure_pa: p,
            temperature_c: isa_temperature_c(alt_m) + 5.0,
        }
    }
}

/// Rotor-wash ground effect: the baro altitude error at height `agl_m` above
/// the ground, −`at_ground_m` at the ground fading linearly to 0 at
/// `height_m` (the pressure under a hovering rotor rises near the ground).
pub fn ground_effect_m(agl_m: f64, at_ground_m: f64, height_m: f64) -> f64 {
    if at_ground_m <= 0.0 || height_m <= 0.0 || agl_m >= height_m {
        return 0.0;
    }
    -at_ground_m * (1.0 - agl_m.max(0.0) / height_m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ground_effect_reads_low_at_the_ground_and_fades_out() {
        assert_eq!(ground_effect_m(0.0, 2.0, 1.5), -2.0);
        assert!((ground_effect_m(0.75, 2.0, 1.5) + 1.0).abs() < 1e-12);
        assert_eq!(ground_effect_m(1.5, 2.0, 1.5), 0.0);
        assert_eq!(ground_effect_m(0.0, 0.0, 1.5), 0.0);
    }

    #[test]
    fn isa_matches_the_standard_table() {
        assert!((isa_pressure_pa(0.0) - 101_325.0).abs() < 1e-9);
        // ISA table: 1000 m → 89 874.6 Pa, 2000 m → 79 495.2 Pa.
        assert!((isa_pressure_pa(1000.0) - 89_874.6).abs() < 2.0);
        assert!((isa_pressure_pa(2000.0) - 79_495.2).abs() < 2.0);
        assert!((isa_altitude_m(isa_pressure_pa(488.0)) - 488.0).abs() < 1e-6);
    }

    /// White pressure noise has the configured σ; the bias walks as √t.
    #[test]
    fn noise_and_drift_match_the_configuration() {
        let cfg = BaroConfig {
            bias_rw_m_rts: 0.0,
            initial_bias_m: 0.0,
            ..BaroConfig::default()
        };
        let mut b = BaroModel::new(&cfg, crate::sensors::rng(5, crate::sensors::Stream::Baro));
        let p0 = isa_pressure_pa(300.0);
        let n = 20_000;
        let var: f64 = (0..n)
            .map(|_| (b.sample(300.0, 0.0, 0.02, None).pressure_pa - p0).powi(2))
            .sum::<f64>()
            / n as f64;
        assert!(
            (var.sqrt() / cfg.noise_pa - 1.0).abs() < 0.03,
            "{}",
            var.sqrt()
        );
        let cfg = BaroConfig::default();
        let mut spread = 0.0;
        for seed in 0..100 {
            let mut b = BaroModel::new(
                &cfg,
                crate::sensors::rng(seed, crate::sensors::Stream::Baro),
            );
            for _ in 0..5000 {
                b.sample(0.0, 0.0, 0.02, None);
            }
            spread += (b.bias_m - cfg.initial_bias_m).powi(2);
        }
        let sigma = (spread / 100.0).sqrt();
        let want = cfg.bias_rw_m_rts * 100f64.sqrt();
        assert!((sigma / want - 1.0).abs() < 0.2, "{sigma} vs {want}");
    }

    #[test]
    fn spikes_appear_only_when_asked() {
        let cfg = BaroConfig {
            noise_pa: 0.0,
            bias_rw_m_rts: 0.0,
            initial_bias_m: 0.0,
            ..BaroConfig::default()
        };
        let mut b = BaroModel::new(&cfg, crate::sensors::rng(3, crate::sensors::Stream::Baro));
        let p0 = isa_pressure_pa(100.0);
        for _ in 0..100 {
            assert!((b.sample(100.0, 0.0, 0.02, None).pressure_pa - p0).abs() < 1e-6);
        }
        let spiked = (0..100)
            .filter(|_| {
                (b.sample(100.0, 0.0, 0.02, Some((300.0, 0.5))).pressure_pa - p0).abs() > 299.0
            })
            .count();
        assert!((25..75).contains(&spiked), "{spiked}");
    }
}
