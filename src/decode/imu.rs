//! IMU messages → samples: `HIGHRES_IMU` (SI already: m/s², rad/s, gauss,
//! hPa, °C; respecting `fields_updated`) and the integer family `SCALED_IMU`,
//! `SCALED_IMU2`, `SCALED_IMU3`, `RAW_IMU` (mg, mrad/s, mgauss, cdegC).
//! Pure conversions; which message is used, and stale-copy detection, live in
//! the decoder state.

use mavlink::dialects::common::HIGHRES_IMU_DATA;
use nalgebra::Vector3;

use super::check::{Rejected, check_range, check_vec};
use crate::sample::{BaroSample, ImuSample, MagSample};

/// Standard gravity, m/s² per g (the "g" of MAVLink's mg).
pub const G0_MPS2: f64 = 9.80665;
/// `fields_updated` bits of HIGHRES_IMU.
pub const ACCEL_BITS: u16 = 0x0007;
pub const GYRO_BITS: u16 = 0x0038;
pub const MAG_BITS: u16 = 0x01C0;
pub const ABS_PRESSURE_BIT: u16 = 0x0200;
pub const TEMPERATURE_BIT: u16 = 0x1000;

/// Physical limits beyond which a field is corrupt, not a measurement.
pub const ACCEL_LIMIT_MPS2: f64 = 1000.0; // ~100 g; MEMS parts clip at 16–32 g
pub const GYRO_LIMIT_RADPS: f64 = 100.0;
pub const MAG_LIMIT_GAUSS: f64 = 20.0; // Earth ~0.25–0.65 G; generous for uncalibrated parts
/// ArduPilot's `GCS_MAVLINK::send_highres_imu` (master, 2026) multiplies the
/// compass field, which it keeps in mG, by 1000 where it means 0.001 ("convert
/// to gauss"): its HIGHRES_IMU mag is in µG. A field out of range as gauss
/// whose magnitude is a plausible field in µG (0.01–20 G) is read as such.
pub const MICROGAUSS_PER_GAUSS: f64 = 1e6;
const MICROGAUSS_FIELD_MIN: f64 = 0.01 * MICROGAUSS_PER_GAUSS;
pub const PRESSURE_MIN_PA: f64 = 500.0; // ~35 km altitude
pub const PRESSURE_MAX_PA: f64 = 120_000.0;
pub const TEMPERATURE_MIN_C: f64 = -100.0;
pub const TEMPERATURE_MAX_C: f64 = 150.0;

/// What one HIGHRES_IMU carries, each part checked on its own (a NaN in the
/// mag fields does not cost the IMU sample).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HighresParts {
    pub imu: Result<Option<ImuSample>, Rejected>,
    pub mag: Result<Option<MagSample>, Rejected>,
    /// The mag fields were in µG (ArduPilot's scaling), converted.
    pub mag_in_microgauss: bool,
    pub baro: Result<Option<BaroSample>, Rejected>,
}

/// HIGHRES_IMU → samples. Fields whose `fields_updated` bits are clear are
/// stale copies and produce nothing. The message's `temperature` is the
/// barometer's on PX4 (it is flagged together with the baro fields), so it
/// goes to the baro sample.
pub fn from_highres(m: &HIGHRES_IMU_DATA) -> HighresParts {
    let bits = m.fields_updated.bits();
    let time_us = m.time_usec;
    let has = |mask: u16| bits & mask == mask;
    let imu = if has(ACCEL_BITS | GYRO_BITS) {
        let accel = Vector3::new(m.xacc as f64, m.yacc as f64, m.zacc as f64);
        let gyro = Vector3::new(m.xgyro as f64, m.ygyro as f64, m.zgyro as f64);
        check_vec("acc", &accel, ACCEL_LIMIT_MPS2)
            .and(check_vec("gyro", &gyro, GYRO_LIMIT_RADPS))
            .map(|()| {
                Some(ImuSample {
                    time_us,
                    accel_mps2: accel,
                    gyro_radps: gyro,
                    temperature_c: None,
                })
            })
    } else {
        Ok(None)
    };
    let mut mag_in_microgauss = false;
    let mag = if has(MAG_BITS) {
        let mut field = Vector3::new(m.xmag as f64, m.ymag as f64, m.zmag as f64);
        if field.iter().any(|x| x.abs() > MAG_LIMIT_GAUSS)
            && (MICROGAUSS_FIELD_MIN..=MAG_LIMIT_GAUSS * MICROGAUSS_PER_GAUSS)
                .contains(&field.norm())
        {
            field /= MICROGAUSS_PER_GAUSS;
            mag_in_microgauss = true;
        }
        check_vec("mag", &field, MAG_LIMIT_GAUSS).map(|()| {
            Some(MagSample {
                time_us,
                field_gauss: field,
            })
        })
    } else {
        Ok(None)
    };
    let baro = if has(ABS_PRESSURE_BIT) {
        let pressure_pa = m.abs_pressure as f64 * 100.0; // hPa → Pa
        let temperature = m.temperature as f64;
        check_range(
            "abs_pressure",
            pressure_pa,
            PRESSURE_MIN_PA,
            PRESSURE_MAX_PA,
        )
        .and_then(|()| {
            let temperature_c = if has(TEMPERATURE_BIT) {
                check_range(
                    "temperature",
                    temperature,
                    TEMPERATURE_MIN_C,
                    TEMPERATURE_MAX_C,
                )?;
                Some(temperature)
            } else {
                None
            };
            Ok(Some(BaroSample {
                time_us,
                pressure_pa,
                temperature_c,
            }))
        })
    } else {
        Ok(None)
    };
    HighresParts {
        imu,
        mag,
        mag_in_microgauss,
        baro,
    }
}

/// The integer IMU messages, unpacked to one shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IntImu {
    pub time_us: u64,
    /// mg
    pub acc: [i16; 3],
    /// mrad/s
    pub gyro: [i16; 3],
    /// mgauss
    pub mag: [i16; 3],
    /// cdegC, 0 = the IMU gives no temperature (MAVLink: a real 0 °C is sent as 1).
    pub temperature_cdeg: i16,
}

/// mg, mrad/s → m/s², rad/s. Integers are always finite and an i16 of mg is
/// at most 32.8 g, so there is nothing to reject.
pub fn int_to_imu(m: &IntImu) -> ImuSample {
    ImuSample {
        time_us: m.time_us,
        accel_mps2: milli(m.acc) * G0_MPS2,
        gyro_radps: milli(m.gyro),
        temperature_c: (m.temperature_cdeg != 0).then_some(m.temperature_cdeg as f64 / 100.0),
    }
}

/// mgauss → gauss; `None` when all three are 0 (no magnetometer).
pub fn int_to_mag(m: &IntImu) -> Option<MagSample> {
    (m.mag != [0, 0, 0]).then(|| MagSample {
        time_us: m.time_us,
        field_gauss: milli(m.mag),
    })
}

/// Integer thousandths → units (division, so 450 → 0.45 exactly as written).
fn milli(a: [i16; 3]) -> Vector3<f64> {
    Vector3::new(
        a[0] as f64 / 1000.0,
        a[1] as f64 / 1000.0,
        a[2] as f64 / 1000.0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::HighresImuUpdatedFlags;

    fn highres(bits: u16) -> HIGHRES_IMU_DATA {
        HIGHRES_IMU_DATA {
            time_usec: 1_000_000,
            xacc: 0.5,
            yacc: -0.25,
            zacc: -9.75,
            xgyro: 0.01,
            ygyro: -0.02,
            zgyro: 0.03,
            xmag: 0.2,
            ymag: 0.0,
            zmag: 0.4,
            abs_pressure: 1013.25,
            diff_pressure: 0.0,
            pressure_alt: 10.0,
            temperature: 25.5,
            fields_updated: HighresImuUpdatedFlags::from_bits_retain(bits),
            id: 0,
        }
    }

    #[test]
    fn ardupilot_microgauss_mag_is_read_as_such_and_garbage_still_rejected() {
        // What ArduPilot master sends: mG × 1000 (the SITL's field, µG).
        let mut m = highres(0x1FFF);
        (m.xmag, m.ymag, m.zmag) = (224015.5, 80639.21, -528911.7);
        let p = from_highres(&m);
        assert!(p.mag_in_microgauss);
        let f = p.mag.unwrap().unwrap().field_gauss;
        assert!((f - Vector3::new(0.2240155, 0.08063921, -0.5289117)).norm() < 1e-6);
        // Gauss as the spec says: untouched.
        let p = from_highres(&highres(0x1FFF));
        assert!(!p.mag_in_microgauss);
        // Out of range either way: rejected, the IMU part kept.
        (m.xmag, m.ymag, m.zmag) = (5.0e8, 0.0, 0.0);
        let p = from_highres(&m);
        assert!(p.mag.is_err() && !p.mag_in_microgauss);
        assert!(p.imu.unwrap().is_some());
        (m.xmag, m.ymag, m.zmag) = (30.0, 0.0, 0.0);
        assert!(from_highres(&m).mag.is_err());
    }

    #[test]
    fn only_flagged_fields_become_samples() {
        let p = from_highres(&highres(0x003F));
        assert!(p.imu.unwrap().is_some());
        assert_eq!(p.mag, Ok(None));
        assert_eq!(p.baro, Ok(None));
        let p = from_highres(&highres(0x1FFF));
        assert_eq!(
            p.mag.unwrap().unwrap().field_gauss,
            Vector3::new(0.2f32 as f64, 0.0, 0.4f32 as f64)
        );
        let b = p.baro.unwrap().unwrap();
        assert_eq!(b.pressure_pa, 1013.25 * 100.0);
        assert_eq!(b.temperature_c, Some(25.5));
    }

    #[test]
    fn nan_mag_rejects_mag_only() {
        let mut m = highres(0x01FF);
        m.ymag = f32::NAN;
        let p = from_highres(&m);
        assert!(p.imu.unwrap().is_some());
        assert!(p.mag.is_err());
    }

    #[test]
    fn nan_in_unflagged_field_is_ignored() {
        let mut m = highres(0x003F);
        m.xmag = f32::NAN;
        m.abs_pressure = 0.0;
        let p = from_highres(&m);
        assert_eq!(p.mag, Ok(None));
        assert_eq!(p.baro, Ok(None));
    }

    #[test]
    fn scaled_units_one_g_is_9_80665() {
        let m = IntImu {
            time_us: 7,
            acc: [0, 0, -1000],
            gyro: [1000, 0, -500],
            mag: [200, -100, 450],
            temperature_cdeg: 0,
        };
        let s = int_to_imu(&m);
        assert_eq!(s.accel_mps2.z, -9.80665);
        assert_eq!(s.gyro_radps, Vector3::new(1.0, 0.0, -0.5));
        assert_eq!(s.temperature_c, None);
        assert_eq!(
            int_to_mag(&m).unwrap().field_gauss,
            Vector3::new(0.2, -0.1, 0.45)
        );
    }
}
