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
