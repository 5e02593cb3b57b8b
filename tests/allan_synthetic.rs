//! A static IMU with known noise terms, for the Allan tests: per axis,
//! white noise `N` + bias instability `B` + rate random walk `K`
//! (IEEE Std 952 model; σ²(τ) = N²/τ + (2 ln 2/π) B² + K² τ/3).
//!
//! Bias instability (flicker, one-sided PSD `B²/(π f)`) is approximated by a
//! sum of first-order Gauss–Markov processes with correlation times spaced by
//! a factor `r = 4` from 0.025 s to 26 214 s: a sum of Lorentzians
//! `4σ²T/(1+(2πfT)²)` with equal variance per `Δ = ln r` of `ln T` is
//! `σ²/(Δ f)`, hence `σ_j² = B² Δ / π`. Each starts in its stationary state.

use mavnav::sample::{ImuSample, Sample};
use nalgebra::Vector3;

/// Known terms of one channel: `n` unit/√Hz, `b` unit, `k` unit/√s.
#[derive(Debug, Clone, Copy)]
pub struct ChannelNoise {
    pub n: f64,
    pub b: f64,
    pub k: f64,
}

/// xoshiro256++ (Blackman & Vigna 2019), seeded through SplitMix64.
///
/// Not SplitMix64 alone: each channel reads every 78th normal of the shared
/// stream, and SplitMix64 sampled at a fixed stride is a Weyl sequence with
/// the increment `78 γ`, whose outputs came out negatively correlated at long
/// lags (block sums of 4096 normals had 0.78 of the expected variance) —
/// exactly what makes a rate random walk look quieter than it is.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
    spare: Option<f64>,
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl Rng {
    pub fn new(seed: u64) -> Rng {
        let mut st = seed;
        Rng {
            s: std::array::from_fn(|_| splitmix64(&mut st)),
            spare: None,
        }
    }

    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let out = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        out
    }

    /// Uniform in (0, 1).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller, both values used).
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let r = (-2.0 * self.uniform().ln()).sqrt();
        let th = std::f64::consts::TAU * self.uniform();
        self.spare = Some(r * th.sin());
        r * th.cos()
    }
}

const GM_COUNT: usize = 11;
const GM_T0_S: f64 = 0.025;
const GM_RATIO: f64 = 4.0;

#[derive(Debug, Clone)]
struct Channel {
    white_sd: f64,
    walk_sd: f64,
    walk: f64,
    gm_phi: [f64; GM_COUNT],
    gm_drive: [f64; GM_COUNT],
    gm: [f64; GM_COUNT],
}

impl Channel {
    fn new(t: ChannelNoise, tau0: f64, rng: &mut Rng) -> Channel {
        let delta = GM_RATIO.ln();
        let gm_sd = t.b * (delta / std::f64::consts::PI).sqrt();
        let mut c = Channel {
            white_sd: t.n / tau0.sqrt(),
            walk_sd: t.k * tau0.sqrt(),
            walk: 0.0,
            gm_phi: [0.0; GM_COUNT],
            gm_drive: [0.0; GM_COUNT],
            gm: [0.0; GM_COUNT],
        };
        for j in 0..GM_COUNT {
            let tc = GM_T0_S * GM_RATIO.powi(j as i32);
            let phi = (-tau0 / tc).exp();
            c.gm_phi[j] = phi;
            c.gm_drive[j] = gm_sd * (1.0 - phi * phi).sqrt();
            c.gm[j] = gm_sd * rng.normal();
        }
        c
    }

    fn next(&mut self, rng: &mut Rng) -> f64 {
        let mut v = self.white_sd * rng.normal() + self.walk;
        self.walk += self.walk_sd * rng.normal();
        for j in 0..GM_COUNT {
            v += self.gm[j];
            self.gm[j] = self.gm_phi[j] * self.gm[j] + self.gm_drive[j] * rng.normal();
        }
        v
    }
}

/// An endless static IMU (level, gravity on −z, small constant biases), as
/// decoded samples every `1/rate` s.
pub struct ImuGenerator {
    rng: Rng,
    channels: Vec<Channel>,
    i: u64,
    period_us: u64,
}

impl ImuGenerator {
    pub fn new(
        seed: u64,
        rate_hz: f64,
        gyro: [ChannelNoise; 3],
        accel: [ChannelNoise; 3],
    ) -> ImuGenerator {
        let mut rng = Rng::new(seed);
        let tau0 = 1.0 / rate_hz;
        let channels = gyro
            .iter()
            .chain(&accel)
            .map(|t| Channel::new(*t, tau0, &mut rng))
            .collect();
        ImuGenerator {
            rng,
            channels,
            i: 0,
            period_us: (1e6 / rate_hz).round() as u64,
        }
    }
}

impl Iterator for ImuGenerator {
    type Item = Sample;

    fn next(&mut self) -> Option<Sample> {
        let mut v = [0.0; 6];
        for (o, c) in v.iter_mut().zip(&mut self.channels) {
            *o = c.next(&mut self.rng);
        }
        let s = ImuSample {
            time_us: 2_000_000 + self.i * self.period_us,
            gyro_radps: Vector3::new(0.003 + v[0], -0.002 + v[1], 0.001 + v[2]),
            accel_mps2: Vector3::new(0.05 + v[3], -0.08 + v[4], -9.80665 + v[5]),
            temperature_c: Some(40.0),
        };
        self.i += 1;
        Some(Sample::Imu(s))
    }
}
