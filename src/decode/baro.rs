//! `SCALED_PRESSURE`, `SCALED_PRESSURE2`, `SCALED_PRESSURE3` → [`BaroSample`]:
//! `time_boot_ms` (milliseconds!) → µs, `press_abs` hPa → Pa, `temperature`
//! cdegC → °C.

use super::check::{Rejected, check_range};
use super::imu::{PRESSURE_MAX_PA, PRESSURE_MIN_PA, TEMPERATURE_MAX_C, TEMPERATURE_MIN_C};
use crate::sample::BaroSample;

/// One scaled-pressure message in SI units.
pub fn to_sample(
    time_boot_ms: u32,
    press_abs_hpa: f32,
    temperature_cdeg: i16,
) -> Result<BaroSample, Rejected> {
    let pressure_pa = press_abs_hpa as f64 * 100.0;
    check_range("press_abs", pressure_pa, PRESSURE_MIN_PA, PRESSURE_MAX_PA)?;
    let temperature_c = temperature_cdeg as f64 / 100.0;
    check_range(
        "temperature",
        temperature_c,
        TEMPERATURE_MIN_C,
        TEMPERATURE_MAX_C,
    )?;
    Ok(BaroSample {
        time_us: time_boot_ms as u64 * 1000,
        pressure_pa,
        temperature_c: Some(temperature_c),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn milliseconds_and_hectopascals() {
        let s = to_sample(12_345, 1000.5, 2150).unwrap();
        assert_eq!(s.time_us, 12_345_000);
        assert_eq!(s.pressure_pa, 100_050.0);
        assert_eq!(s.temperature_c, Some(21.5));
        assert!(to_sample(1, f32::NAN, 0).is_err());
        assert!(to_sample(1, 0.0, 0).is_err());
    }
}
