//! PX4-specific encoding: HIGHRES_IMU with honest `fields_updated` — the
//! accelerometer and gyro bits (0x3F) on every message, the magnetometer bits
//! (0x1C0) only when a new magnetometer sample arrived since the previous
//! HIGHRES_IMU, the barometer bits (abs pressure 0x200, pressure altitude
//! 0x800, temperature 0x1000) only with a new barometer sample; the held
//! (previous) values fill the fields otherwise, as PX4 does.

use mavlink::dialects::common::{HIGHRES_IMU_DATA, HighresImuUpdatedFlags, MavMessage};
use nalgebra::Vector3;

use crate::sensors::baro::{BaroReading, isa_altitude_m};
use crate::sensors::imu::ImuReading;

/// Accelerometer and gyro bits.
pub const UPDATED_IMU: u16 = 0x3F;
/// Magnetometer bits.
pub const UPDATED_MAG: u16 = 0x1C0;
/// Barometer bits: abs pressure, pressure altitude, temperature.
pub const UPDATED_BARO: u16 = 0x200 | 0x800 | 0x1000;

/// HIGHRES_IMU: m/s², rad/s, gauss, hPa, m, °C.
pub fn highres_imu(
    boot_us: u64,
    imu: &ImuReading,
    mag_gauss: &Vector3<f64>,
    baro: &BaroReading,
    new_mag: bool,
    new_baro: bool,
) -> MavMessage {
    let mut bits = UPDATED_IMU;
    if new_mag {
        bits |= UPDATED_MAG;
    }
    if new_baro {
        bits |= UPDATED_BARO;
    }
    MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
        time_usec: boot_us,
        xacc: imu.accel_mps2.x as f32,
        yacc: imu.accel_mps2.y as f32,
        zacc: imu.accel_mps2.z as f32,
        xgyro: imu.gyro_radps.x as f32,
        ygyro: imu.gyro_radps.y as f32,
        zgyro: imu.gyro_radps.z as f32,
        xmag: mag_gauss.x as f32,
        ymag: mag_gauss.y as f32,
        zmag: mag_gauss.z as f32,
        abs_pressure: (baro.pressure_pa / 100.0) as f32,
        diff_pressure: 0.0,
        pressure_alt: isa_altitude_m(baro.pressure_pa) as f32,
        temperature: baro.temperature_c as f32,
        fields_updated: HighresImuUpdatedFlags::from_bits_retain(bits),
        id: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{FrameWriter, RxStats, parse_datagram};

    #[test]
    fn highres_imu_round_trips_in_si_and_flags_only_new_samples() {
        let imu = ImuReading {
            gyro_radps: Vector3::new(0.01, -0.02, 0.03),
            accel_mps2: Vector3::new(0.1, 0.2, -9.81),
            clipped: false,
        };
        let baro = BaroReading {
            pressure_pa: 95_000.0,
            temperature_c: 20.0,
        };
        let mag = Vector3::new(0.21, 0.01, 0.43);
        for (nm, nb, want) in [
            (false, false, 0x3F),
            (true, false, 0x1FF),
            (false, true, 0x1A3F),
            (true, true, 0x1BFF),
        ] {
            let bytes = FrameWriter::default().encode(&highres_imu(7, &imu, &mag, &baro, nm, nb));
            let mut out = vec![];
            parse_datagram(&bytes, &mut RxStats::default(), &mut out);
            let MavMessage::HIGHRES_IMU(h) = &out[0].msg else {
                panic!()
            };
            assert_eq!(h.fields_updated.bits(), want);
            assert_eq!(h.time_usec, 7);
            assert!((h.zacc + 9.81).abs() < 1e-6 && (h.ygyro + 0.02).abs() < 1e-7);
            assert!((h.abs_pressure - 950.0).abs() < 1e-4, "hPa");
            assert!(
                (h.pressure_alt - 540.0).abs() < 1.0,
                "ISA altitude of 950 hPa ≈ 540 m"
            );
            assert!((h.xmag - 0.21).abs() < 1e-7, "gauss");
        }
    }
}
