//! WGS-84 earth model: normal gravity, earth rotation, and exact conversions
//! between geodetic coordinates (lat, lon, altitude), ECEF and a local NED frame.
//!
//! Altitudes here are heights above the WGS-84 ellipsoid; GPS_RAW_INT reports
//! MSL altitude. Over one flight the geoid undulation is a constant offset, so
//! using MSL altitude as if it were ellipsoidal only shifts the local origin
//! vertically by that constant (it does not distort the local frame).

use nalgebra::{Matrix3, Vector3};

/// Semi-major axis, m.
pub const WGS84_A: f64 = 6_378_137.0;
/// Flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// First eccentricity squared, e² = f(2 − f).
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);
/// Earth rotation rate, rad/s.
pub const EARTH_RATE_RADPS: f64 = 7.292_115e-5;

/// WGS-84 normal gravity magnitude at latitude `lat_rad` and ellipsoidal
/// height `h_m`: Somigliana's closed formula on the ellipsoid, then the
/// second-order free-air correction (NIMA TR8350.2, eq. 4-1 and 4-3).
pub fn normal_gravity_mps2(lat_rad: f64, h_m: f64) -> f64 {
    const GAMMA_E: f64 = 9.780_325_335_9; // equatorial normal gravity
    const K: f64 = 0.001_931_852_652_41; // Somigliana constant
    const M: f64 = 0.003_449_786_506_84; // ω²a²b/GM
    let s2 = lat_rad.sin().powi(2);
    let g0 = GAMMA_E * (1.0 + K * s2) / (1.0 - WGS84_E2 * s2).sqrt();
    g0 * (1.0 - 2.0 / WGS84_A * (1.0 + WGS84_F + M - 2.0 * WGS84_F * s2) * h_m
        + 3.0 / (WGS84_A * WGS84_A) * h_m * h_m)
}

/// Earth rotation vector expressed in NED at latitude `lat_rad`, rad/s.
pub fn earth_rate_ned(lat_rad: f64) -> Vector3<f64> {
    Vector3::new(
        EARTH_RATE_RADPS * lat_rad.cos(),
        0.0,
        -EARTH_RATE_RADPS * lat_rad.sin(),
    )
}

/// A geodetic position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    pub lat_rad: f64,
    pub lon_rad: f64,
    pub alt_m: f64,
}

impl Geodetic {
    pub fn from_deg(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Geodetic {
        Geodetic {
            lat_rad: lat_deg.to_radians(),
            lon_rad: lon_deg.to_radians(),
            alt_m,
        }
    }

    /// Earth-centred earth-fixed coordinates, m.
    pub fn to_ecef(&self) -> Vector3<f64> {
        let (sl, cl) = self.lat_rad.sin_cos();
        let (so, co) = self.lon_rad.sin_cos();
        let n = WGS84_A / (1.0 - WGS84_E2 * sl * sl).sqrt();
        Vector3::new(
            (n + self.alt_m) * cl * co,
            (n + self.alt_m) * cl * so,
            (n * (1.0 - WGS84_E2) + self.alt_m) * sl,
        )
    }

    /// Inverse of [`Geodetic::to_ecef`], by Bowring's iteration (converges to
    /// sub-millimetre in 3 iterations for any height a drone reaches).
    ///
    /// The latitude is carried as the direction of the vector
    /// `(r (1 − e² N/(N+h)), z)` (`tan φ` is its slope), so `sin φ` and
    /// `cos φ` come from one square root instead of `atan2` + `sin` + `cos`
    /// per iteration (this runs once per estimates-CSV row); the height is
    /// `h = r cos φ + z sin φ − a √(1 − e² sin²φ)`, which, unlike `r / cos φ − N`,
    /// stays exact near the poles.
    pub fn from_ecef(p: &Vector3<f64>) -> Geodetic {
        let lon = p.y.atan2(p.x);
        let r = (p.x * p.x + p.y * p.y).sqrt();
        if r == 0.0 && p.z == 0.0 {
            // The earth's centre: no direction (the trig form gave this too).
            return Geodetic {
                lat_rad: 0.0,
                lon_rad: lon,
                alt_m: -WGS84_A,
            };
        }
        let (rho, alt) = bowring(p.z, r, 1.0 - WGS84_E2);
        Geodetic {
            lat_rad: p.z.atan2(rho),
            lon_rad: lon,
            alt_m: alt,
        }
    }

    /// Rotation from ECEF to the NED frame at this point.
    pub fn rot_ecef_to_ned(&self) -> Matrix3<f64> {
        let (sl, cl) = self.lat_rad.sin_cos();
        let (so, co) = self.lon_rad.sin_cos();
        Matrix3::new(
            -sl * co,
            -sl * so,
            cl, //
            -so,
            co,
            0.0, //
            -cl * co,
            -cl * so,
            -sl,
        )
    }
}

/// Bowring's iteration for the point at distance `r` from the axis and
/// height `z` above the equatorial plane, from `ρ = r k0`: returns ρ, where
/// the latitude is the direction of `(ρ, z)`, and the height (see
/// [`Geodetic::from_ecef`]). `k0 = 1 − e²` starts anywhere; `1 − e² N/(N+h)`
/// at a nearby point starts one or two iterations closer.
fn bowring(z: f64, r: f64, k0: f64) -> (f64, f64) {
    let mut rho = r * k0;
    let mut alt = 0.0;
    for _ in 0..5 {
        let inv = 1.0 / (rho * rho + z * z).sqrt();
        let (sl, cl) = (z * inv, rho * inv);
        let w = (1.0 - WGS84_E2 * sl * sl).sqrt();
        let n = WGS84_A / w;
        alt = r * cl + z * sl - WGS84_A * w;
        let next = r * (1.0 - WGS84_E2 * n / (n + alt));
        // Converged (to a few ulps; usually after 2–3 iterations).
        let done = (next - rho).abs() <= 1e-15 * rho;
        rho = next;
        if done {
            break;
        }
    }
    (rho, alt)
}

/// `atan2(y, x)` for a direction close to +x (the angle between a point and
/// a local frame's origin, seen from the earth's axis or centre): for
/// |y/x| < 2e-3 (13 km) by the series `t − t³/3 + t⁵/5` in t = y/x, whose
/// first omitted term, t⁷/7, is below 2e-20 rad there (1e-17 of the angle:
/// exact in f64); the library `atan2` otherwise.
fn atan2_near_x(y: f64, x: f64) -> f64 {
    if x > 0.0 && y.abs() < 2e-3 * x {
        let t = y / x;
        let t2 = t * t;
        t * (1.0 - t2 * (1.0 / 3.0 - t2 / 5.0))
    } else {
        y.atan2(x)
    }
}

/// A local NED frame anchored at a geodetic origin; the conversion is exact
/// (through ECEF), so it stays correct however far the vehicle goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    pub origin: Geodetic,
    origin_ecef: Vector3<f64>,
    r_en: Matrix3<f64>,
    /// sin, cos of the origin's latitude and longitude.
    sin_cos_lat: (f64, f64),
    sin_cos_lon: (f64, f64),
    /// Bowring's `1 − e² N/(N+h)` at the origin (its starting point nearby).
    k_origin: f64,
}

impl LocalFrame {
    pub fn new(origin: Geodetic) -> LocalFrame {
        let sin_cos_lat = origin.lat_rad.sin_cos();
        let n = WGS84_A / (1.0 - WGS84_E2 * sin_cos_lat.0 * sin_cos_lat.0).sqrt();
        LocalFrame {
            origin,
            origin_ecef: origin.to_ecef(),
            r_en: origin.rot_ecef_to_ned(),
            sin_cos_lat,
            sin_cos_lon: origin.lon_rad.sin_cos(),
            k_origin: 1.0 - WGS84_E2 * n / (n + origin.alt_m),
        }
    }

    /// Geodetic → local NED, m.
    pub fn to_ned(&self, g: &Geodetic) -> Vector3<f64> {
        self.r_en * (g.to_ecef() - self.origin_ecef)
    }

    /// Rotation from this frame's NED axes to `other`'s.
    pub fn rot_to(&self, other: &LocalFrame) -> Matrix3<f64> {
        other.r_en * self.r_en.transpose()
    }

    /// Local NED, m → geodetic: [`Geodetic::from_ecef`] (this runs once per
    /// estimates-CSV row), with Bowring's iteration started at the origin's
    /// value and the latitude and longitude as the origin's plus the angles
    /// from it, `atan2(z cos φ₀ − ρ sin φ₀, ρ cos φ₀ + z sin φ₀)` and
    /// `atan2(y cos λ₀ − x sin λ₀, x cos λ₀ + y sin λ₀)` (the vectors rotated
    /// back by φ₀ and λ₀), small near the origin: no `atan2` call there.
    pub fn to_geodetic(&self, ned: &Vector3<f64>) -> Geodetic {
        let p = self.origin_ecef + self.r_en.transpose() * ned;
        let r = (p.x * p.x + p.y * p.y).sqrt();
        if r == 0.0 {
            return Geodetic::from_ecef(&p); // on the axis: no longitude
        }
        let (rho, alt) = bowring(p.z, r, self.k_origin);
        let ((sl, cl), (so, co)) = (self.sin_cos_lat, self.sin_cos_lon);
        Geodetic {
            lat_rad: self.origin.lat_rad + atan2_near_x(p.z * cl - rho * sl, rho * cl + p.z * sl),
            lon_rad: wrap_pi(
                self.origin.lon_rad + atan2_near_x(p.y * co - p.x * so, p.x * co + p.y * so),
            ),
            alt_m: alt,
        }
    }
}

/// Wrap an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_50_km_apart_tilt_by_distance_over_radius() {
        let a = LocalFrame::new(Geodetic::from_deg(45.0, 7.0, 300.0));
        let far = a.to_geodetic(&Vector3::new(50_000.0, 0.0, 0.0));
        let b = LocalFrame::new(far);
        let c = a.rot_to(&b);
        // Down at b, seen in a's axes, leans towards +north by ≈ 50 km / 6371 km.
        let down_b_in_a = c.transpose() * Vector3::z();
        let lean = down_b_in_a.x.atan2(down_b_in_a.z);
        assert!((lean.abs() - 50_000.0 / 6.371e6).abs() < 5e-5, "{lean}");
        // The same ECEF point seen from both frames agrees through the rotation.
        let p_a = Vector3::new(50_100.0, 20.0, -10.0);
        let p_b = b.to_ned(&a.to_geodetic(&p_a));
        assert!((p_b - c * (p_a - a.to_ned(&far))).norm() < 1e-6);
    }

    #[test]
    fn normal_gravity_matches_published_values() {
        // NIMA TR8350.2 table: γ_e = 9.7803253359, γ_p = 9.8321849378 m/s².
        assert!((normal_gravity_mps2(0.0, 0.0) - 9.780_325_335_9).abs() < 1e-9);
        assert!(
            (normal_gravity_mps2(std::f64::consts::FRAC_PI_2, 0.0) - 9.832_184_937_8).abs() < 1e-8
        );
        // Free-air gradient ≈ −3.086e-6 s⁻² per metre.
        let d = normal_gravity_mps2(0.8, 1000.0) - normal_gravity_mps2(0.8, 0.0);
        assert!((d + 3.086e-3).abs() < 2e-5, "{d}");
    }

    #[test]
    fn ecef_round_trip_is_exact() {
        let g = Geodetic::from_deg(47.397742, 8.545594, 488.0);
        let back = Geodetic::from_ecef(&g.to_ecef());
        assert!((back.lat_rad - g.lat_rad).abs() < 1e-12);
        assert!((back.lon_rad - g.lon_rad).abs() < 1e-12);
        assert!((back.alt_m - g.alt_m).abs() < 1e-6);
    }

    /// The iteration this one replaced (`atan2`/`sin`/`cos` each step).
    fn from_ecef_trig(p: &Vector3<f64>) -> Geodetic {
        let lon = p.y.atan2(p.x);
        let r = (p.x * p.x + p.y * p.y).sqrt();
        let mut lat = p.z.atan2(r * (1.0 - WGS84_E2));
        let mut alt = 0.0;
        for _ in 0..5 {
            let sl = lat.sin();
            let n = WGS84_A / (1.0 - WGS84_E2 * sl * sl).sqrt();
            alt = r / lat.cos() - n;
            lat = p.z.atan2(r * (1.0 - WGS84_E2 * n / (n + alt)));
        }
        Geodetic {
            lat_rad: lat,
            lon_rad: lon,
            alt_m: alt,
        }
    }

    #[test]
    fn trig_free_inverse_equals_the_trig_iteration_and_round_trips() {
        for lat_deg in (-89..=89).step_by(2) {
            for alt in [-400.0, 0.0, 584.0, 3000.0, 12_000.0] {
                let g = Geodetic::from_deg(lat_deg as f64 + 0.123, 149.165, alt);
                let e = g.to_ecef();
                let (a, b) = (Geodetic::from_ecef(&e), from_ecef_trig(&e));
                assert!((a.lat_rad - b.lat_rad).abs() < 1e-14, "lat {lat_deg}");
                // (The trig form loses ~1e-7 m near the poles, r / cos φ.)
                assert!(
                    (a.alt_m - b.alt_m).abs() < 1e-6,
                    "alt at {lat_deg}: {}",
                    a.alt_m - b.alt_m
                );
                assert_eq!(a.lon_rad, b.lon_rad);
                assert!((a.lat_rad - g.lat_rad).abs() < 1e-14, "lat {lat_deg}");
                assert!((a.alt_m - alt).abs() < 1e-7, "alt {lat_deg} {alt}");
            }
        }
        // The centre of the earth stays finite.
        let c = Geodetic::from_ecef(&Vector3::zeros());
        assert!(c.lat_rad.is_finite() && c.alt_m.is_finite());
        // At a pole the height is still right (r / cos φ would be 0/0).
        let pole = Geodetic::from_deg(90.0, 0.0, 100.0);
        let back = Geodetic::from_ecef(&pole.to_ecef());
        assert!((back.alt_m - 100.0).abs() < 1e-6, "{}", back.alt_m);
    }

    #[test]
    fn local_frame_axes_point_north_east_down() {
        let f = LocalFrame::new(Geodetic::from_deg(45.0, 7.0, 100.0));
        let north = f.to_ned(&Geodetic::from_deg(45.0 + 1e-4, 7.0, 100.0));
        assert!(north.x > 11.0 && north.y.abs() < 1e-6, "{north}");
        let east = f.to_ned(&Geodetic::from_deg(45.0, 7.0 + 1e-4, 100.0));
        assert!(east.y > 7.0 && east.x.abs() < 1e-3, "{east}");
        let up = f.to_ned(&Geodetic::from_deg(45.0, 7.0, 110.0));
        assert!((up.z + 10.0).abs() < 1e-6, "{up}");
        let p = Vector3::new(1234.5, -876.25, -55.0);
        assert!((f.to_ned(&f.to_geodetic(&p)) - p).norm() < 1e-6);
    }

    #[test]
    fn local_inverse_equals_the_general_inverse_near_and_far() {
        // Origins at mid latitude, on the antimeridian, near a pole and on
        // the equator; points from 1 mm to 500 km out (past the series' 13 km
        // on both sides) and 1 km below to 10 km above.
        let mut rng = crate::test_rng::XorShift64::new(0x2545_F491_4F6C_DD1D);
        for (lat, lon) in [
            (47.4, 8.5),
            (-33.9, 180.0),
            (-12.0, -179.99),
            (89.9, 30.0),
            (0.0, 0.0),
        ] {
            let f = LocalFrame::new(Geodetic::from_deg(lat, lon, 450.0));
            for _ in 0..5_000 {
                let d = 10f64.powf(-3.0 + 8.7 * rng.uniform());
                let bearing = 2.0 * std::f64::consts::PI * rng.uniform();
                let ned = Vector3::new(
                    d * bearing.cos(),
                    d * bearing.sin(),
                    -10_000.0 + 11_000.0 * rng.uniform(),
                );
                let (a, b) = (
                    f.to_geodetic(&ned),
                    Geodetic::from_ecef(&(f.origin_ecef + f.r_en.transpose() * ned)),
                );
                assert!(
                    (a.lat_rad - b.lat_rad).abs() < 1e-15,
                    "lat at {lat} {lon} {ned}"
                );
                let dlon = (a.lon_rad - b.lon_rad).abs();
                assert!(
                    dlon < 1e-15 || (dlon - 2.0 * std::f64::consts::PI).abs() < 1e-15,
                    "lon at {lat} {lon} {ned}"
                );
                assert!((-std::f64::consts::PI..=std::f64::consts::PI).contains(&a.lon_rad));
                assert!((a.alt_m - b.alt_m).abs() < 1e-8, "alt at {lat} {lon} {ned}");
            }
        }
    }
}
