//! The earth's magnetic field from the World Magnetic Model (the
//! `world_magnetic_model` crate, WMM2025), in NED and gauss.

use nalgebra::Vector3;
use world_magnetic_model::GeomagneticField;
use world_magnetic_model::time::{Date, Month};
use world_magnetic_model::uom::si::angle::degree;
use world_magnetic_model::uom::si::f32::{Angle, Length};
use world_magnetic_model::uom::si::length::meter;
use world_magnetic_model::uom::si::magnetic_flux_density::nanotesla;

/// The model field at one place and date.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EarthField {
    /// Field vector, NED, gauss.
    pub ned_gauss: Vector3<f64>,
    pub declination_rad: f64,
    pub inclination_rad: f64,
}

/// Parse `YYYY-MM-DD`.
pub fn parse_date(s: &str) -> Option<Date> {
    let mut it = s.split('-');
    let y: i32 = it.next()?.parse().ok()?;
    let m: u8 = it.next()?.parse().ok()?;
    let d: u8 = it.next()?.parse().ok()?;
    if it.next().is_some() {
        return None;
    }
    Date::from_calendar_date(y, Month::try_from(m).ok()?, d).ok()
}

/// Evaluate the WMM; `None` outside its validity (dates, heights).
pub fn wmm_field(lat_deg: f64, lon_deg: f64, alt_m: f64, date: Date) -> Option<EarthField> {
    let f = GeomagneticField::new(
        Length::new::<meter>(alt_m as f32),
        Angle::new::<degree>(lat_deg as f32),
        Angle::new::<degree>(lon_deg as f32),
        date,
    )
    .ok()?;
    let nt_to_gauss = 1e-5;
    let ned = Vector3::new(
        f.x().get::<nanotesla>() as f64,
        f.y().get::<nanotesla>() as f64,
        f.z().get::<nanotesla>() as f64,
    ) * nt_to_gauss;
    Some(EarthField {
        ned_gauss: ned,
        declination_rad: (f.declination().get::<degree>() as f64).to_radians(),
        inclination_rad: (f.inclination().get::<degree>() as f64).to_radians(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zurich_field_is_plausible() {
        // Zurich 2026: declination ≈ +3.5°, inclination ≈ 63.5°, |B| ≈ 0.48 G.
        let f = wmm_field(47.4, 8.5, 500.0, parse_date("2026-07-01").unwrap()).unwrap();
        assert!((f.declination_rad.to_degrees() - 3.5).abs() < 1.0, "{f:?}");
        assert!((f.inclination_rad.to_degrees() - 63.5).abs() < 1.0, "{f:?}");
        assert!((f.ned_gauss.norm() - 0.48).abs() < 0.02, "{f:?}");
        assert!((f.ned_gauss.y.atan2(f.ned_gauss.x) - f.declination_rad).abs() < 1e-4);
    }

    #[test]
    fn bad_dates_are_rejected() {
        assert!(parse_date("2026-13-01").is_none());
        assert!(parse_date("soon").is_none());
    }
}
