//! WGS-84 geodesy and normal gravity for the simulator's truth, written
//! independently of the estimator's (the point of the mock is that a bug cannot
//! hide in shared code).
//!
//! Conventions: geodetic latitude/longitude in radians inside, heights above
//! the ellipsoid in metres, NED = north-east-down tangent frame at an origin.

use nalgebra::{Matrix3, Vector3};

/// WGS-84 semi-major axis, m.
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS-84 first eccentricity squared, e² = f(2 − f).
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);
/// Earth rotation rate (WGS-84), rad/s.
pub const EARTH_RATE_RADPS: f64 = 7.292_115e-5;

/// Geodetic position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// Latitude, rad.
    pub lat_rad: f64,
    /// Longitude, rad.
    pub lon_rad: f64,
    /// Height, m (the simulator takes the geoid undulation as zero, so this is
    /// also the altitude above mean sea level).
    pub height_m: f64,
}

impl Geodetic {
    /// From degrees and metres.
    pub fn from_deg(lat_deg: f64, lon_deg: f64, height_m: f64) -> Self {
        Self {
            lat_rad: lat_deg.to_radians(),
            lon_rad: lon_deg.to_radians(),
            height_m,
        }
    }

    /// Earth-centred earth-fixed position, m.
    pub fn to_ecef(&self) -> Vector3<f64> {
        let (sl, cl) = self.lat_rad.sin_cos();
        let (so, co) = self.lon_rad.sin_cos();
        let n = WGS84_A_M / (1.0 - WGS84_E2 * sl * sl).sqrt();
        Vector3::new(
            (n + self.height_m) * cl * co,
            (n + self.height_m) * cl * so,
            (n * (1.0 - WGS84_E2) + self.height_m) * sl,
        )
    }

    /// Inverse of [`Geodetic::to_ecef`] (iterative, converged to < 1e-12 rad).
    pub fn from_ecef(p: &Vector3<f64>) -> Self {
        let lon = p.y.atan2(p.x);
        let r = (p.x * p.x + p.y * p.y).sqrt();
        let mut lat = p.z.atan2(r * (1.0 - WGS84_E2));
        let mut h = 0.0;
        for _ in 0..8 {
            let sl = lat.sin();
            let n = WGS84_A_M / (1.0 - WGS84_E2 * sl * sl).sqrt();
            h = r / lat.cos() - n;
            let new_lat = p.z.atan2(r * (1.0 - WGS84_E2 * n / (n + h)));
            let done = (new_lat - lat).abs() < 1e-13;
            lat = new_lat;
            if done {
                break;
            }
        }
        Self {
            lat_rad: lat,
            lon_rad: lon,
            height_m: h,
        }
    }

    /// Rotation from ECEF to the NED frame at this point.
    pub fn r_ne(&self) -> Matrix3<f64> {
        let (sl, cl) = self.lat_rad.sin_cos();
        let (so, co) = self.lon_rad.sin_cos();
        Matrix3::new(
            -sl * co,
            -sl * so,
            cl,
            -so,
            co,
            0.0,
            -cl * co,
            -cl * so,
            -sl,
        )
    }

    /// NED position of `other` relative to `self`, m (exact, via ECEF).
    pub fn ned_of(&self, other: &Geodetic) -> Vector3<f64> {
        self.r_ne() * (other.to_ecef() - self.to_ecef())
    }

    /// Geodetic position of the point at `ned_m` from `self` (exact, via ECEF).
    pub fn offset_ned(&self, ned_m: &Vector3<f64>) -> Geodetic {
        Geodetic::from_ecef(&(self.to_ecef() + self.r_ne().transpose() * ned_m))
    }

    /// Earth rotation vector expressed in this point's NED frame, rad/s:
    /// ω_ie^n = Ω [cos φ, 0, −sin φ].
    pub fn earth_rate_ned(&self) -> Vector3<f64> {
        let (sl, cl) = self.lat_rad.sin_cos();
        Vector3::new(EARTH_RATE_RADPS * cl, 0.0, -EARTH_RATE_RADPS * sl)
    }
}

/// WGS-84 normal gravity magnitude at latitude and height, m/s².
///
/// Somigliana's closed formula on the ellipsoid,
/// γ(φ) = γ_e (1 + k sin²φ) / √(1 − e² sin²φ),
/// with the second-order free-air height correction
/// γ(φ, h) = γ(φ) [1 − 2/a (1 + f + m − 2 f sin²φ) h + 3 h²/a²]
/// (NIMA TR8350.2, eqs. 4-1 and 4-3). It includes the centrifugal term, so it
/// is the "plumb-bob" gravity an accelerometer at rest on earth opposes.
pub fn normal_gravity_mps2(lat_rad: f64, height_m: f64) -> f64 {
    const GAMMA_E: f64 = 9.780_325_335_9;
    const K: f64 = 0.001_931_852_652_41;
    const M: f64 = 0.003_449_786_506_84;
    let s2 = lat_rad.sin().powi(2);
    let g0 = GAMMA_E * (1.0 + K * s2) / (1.0 - WGS84_E2 * s2).sqrt();
    let a = WGS84_A_M;
    g0 * (1.0 - 2.0 / a * (1.0 + WGS84_F + M - 2.0 * WGS84_F * s2) * height_m
        + 3.0 * height_m * height_m / (a * a))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_gravity_matches_published_values() {
        // Equator and pole values of WGS-84 normal gravity on the ellipsoid.
        assert!((normal_gravity_mps2(0.0, 0.0) - 9.780_325_3).abs() < 1e-6);
        assert!((normal_gravity_mps2(90f64.to_radians(), 0.0) - 9.832_184_9).abs() < 1e-6);
        // Free-air gradient ≈ −3.086e-6 s⁻² per metre.
        let d = normal_gravity_mps2(0.8, 1000.0) - normal_gravity_mps2(0.8, 0.0);
        assert!((d + 3.086e-3).abs() < 2e-5, "{d}");
    }

    #[test]
    fn ned_round_trip_is_exact() {
        let o = Geodetic::from_deg(47.397742, 8.545594, 488.0);
        let ned = Vector3::new(1234.5, -987.25, -120.0);
        let p = o.offset_ned(&ned);
        let back = o.ned_of(&p);
        assert!((back - ned).norm() < 1e-6, "{back}");
        // One arc-minute of latitude is about 1852 m.
        let q = Geodetic::from_deg(47.397742 + 1.0 / 60.0, 8.545594, 488.0);
        assert!((o.ned_of(&q).x - 1853.0).abs() < 5.0);
    }
}
