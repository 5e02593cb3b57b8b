//! Magnetometer model: the earth field of the world magnetic model (WMM, real
//! declination and inclination) at the scenario's origin and date, rotated into
//! the body, plus a residual hard-iron offset, white noise and an optional
//! disturbance (the `mag_disturbance` fault). Gauss, body FRD.

use anyhow::Context;
use nalgebra::{UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;
use world_magnetic_model::GeomagneticField;
use world_magnetic_model::time::Date;
use world_magnetic_model::uom::si::angle::degree;
use world_magnetic_model::uom::si::f32::{Angle, Length};
use world_magnetic_model::uom::si::length::meter;
use world_magnetic_model::uom::si::magnetic_flux_density::nanotesla;

use super::noise::gauss3;
use crate::scenario::{MagConfig, Scenario};

/// The WMM earth field at the scenario origin, NED, gauss.
pub fn earth_field_ned_gauss(sc: &Scenario) -> anyhow::Result<Vector3<f64>> {
    let (year, ordinal) = sc.date_ordinal()?;
    let date = Date::from_ordinal_date(year, ordinal)
        .with_context(|| format!("location.date {}", sc.location.date))?;
    let field = GeomagneticField::new(
        Length::new::<meter>(sc.location.alt_m as f32),
        Angle::new::<degree>(sc.location.lat_deg as f32),
        Angle::new::<degree>(sc.location.lon_deg as f32),
        date,
    )
    .map_err(|e| anyhow::anyhow!("world magnetic model at the scenario location: {e:?}"))?;
    let nt_to_gauss = 1e-5;
    Ok(Vector3::new(
        field.x().get::<nanotesla>() as f64,
        field.y().get::<nanotesla>() as f64,
        field.z().get::<nanotesla>() as f64,
    ) * nt_to_gauss)
}

/// State of the simulated magnetometer.
#[derive(Debug, Clone)]
pub struct MagModel {
    rng: ChaCha8Rng,
    earth_ned_gauss: Vector3<f64>,
    hard_iron_gauss: Vector3<f64>,
    noise_gauss: f64,
}

impl MagModel {
    /// A magnetometer in the earth field `earth_ned_gauss`.
    pub fn new(cfg: &MagConfig, earth_ned_gauss: Vector3<f64>, rng: ChaCha8Rng) -> Self {
        Self {
            rng,
            earth_ned_gauss,
            hard_iron_gauss: Vector3::from(cfg.hard_iron_gauss),
            noise_gauss: cfg.noise_gauss,
        }
    }

    /// The earth field, NED gauss.
    pub fn earth_field_ned_gauss(&self) -> Vector3<f64> {
        self.earth_ned_gauss
    }

    /// Measure at attitude `q_nb`, with an extra body-frame `disturbance_gauss`.
    pub fn sample(
        &mut self,
        q_nb: &UnitQuaternion<f64>,
        disturbance_gauss: &Vector3<f64>,
    ) -> Vector3<f64> {
        q_nb.inverse() * self.earth_ned_gauss
            + self.hard_iron_gauss
            + disturbance_gauss
            + gauss3(&mut self.rng) * self.noise_gauss
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Zürich, mid-2026: declination ≈ +3.5°, inclination ≈ 64°, |B| ≈ 0.48 G.
    #[test]
    fn earth_field_has_real_declination_and_inclination() {
        let sc = Scenario::load("survey").unwrap();
        let b = earth_field_ned_gauss(&sc).unwrap();
        let decl = b.y.atan2(b.x).to_degrees();
        let incl = b.z.atan2(b.xy().norm()).to_degrees();
        assert!((2.0..5.0).contains(&decl), "declination {decl}");
        assert!((60.0..68.0).contains(&incl), "inclination {incl}");
        assert!((0.44..0.52).contains(&b.norm()), "{}", b.norm());
    }

    #[test]
    fn reading_rotates_with_the_body() {
        let cfg = MagConfig {
            noise_gauss: 0.0,
            hard_iron_gauss: [0.0; 3],
            ..MagConfig::default()
        };
        let b_n = Vector3::new(0.2, 0.01, 0.43);
        let mut m = MagModel::new(
            &cfg,
            b_n,
            crate::sensors::rng(1, crate::sensors::Stream::Mag),
        );
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let r = m.sample(&q, &Vector3::zeros());
        // Nose east: the north component appears on body −y.
        assert!((r - Vector3::new(0.01, -0.2, 0.43)).norm() < 1e-12, "{r}");
    }
}
