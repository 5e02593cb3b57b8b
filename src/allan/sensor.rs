//! Which sensor an analysis reads, its channels and their names.

use crate::allan::intake;
use crate::sample::{Sample, SensorKind};

/// Which sensor to analyse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AllanSensor {
    /// Gyroscope and accelerometer (6 channels).
    #[default]
    Imu,
    /// Barometric pressure (1 channel, Pa).
    Baro,
    /// Magnetometer (3 channels, gauss).
    Mag,
}

impl AllanSensor {
    /// The sample kind it reads.
    pub fn kind(self) -> SensorKind {
        match self {
            AllanSensor::Imu => SensorKind::Imu,
            AllanSensor::Baro => SensorKind::Baro,
            AllanSensor::Mag => SensorKind::Mag,
        }
    }

    /// Channel groups: name, unit (as in CSV column suffixes), axis names.
    pub fn groups(self) -> &'static [Group] {
        match self {
            AllanSensor::Imu => &[
                Group {
                    name: "gyro",
                    unit: "rad/s",
                    suffix: "radps",
                    axes: &["x", "y", "z"],
                },
                Group {
                    name: "accel",
                    unit: "m/s²",
                    suffix: "mps2",
                    axes: &["x", "y", "z"],
                },
            ],
            AllanSensor::Mag => &[Group {
                name: "mag",
                unit: "gauss",
                suffix: "gauss",
                axes: &["x", "y", "z"],
            }],
            AllanSensor::Baro => &[Group {
                name: "baro",
                unit: "Pa",
                suffix: "pa",
                axes: &["pressure"],
            }],
        }
    }

    /// Number of channels.
    pub fn channels(self) -> usize {
        self.groups().iter().map(|g| g.axes.len()).sum()
    }

    /// The channel values of a sample of this sensor, or `None` for other kinds.
    pub(crate) fn channels_of(self, s: &Sample, out: &mut [f64; 6]) -> Option<u64> {
        match (self, s) {
            (AllanSensor::Imu, Sample::Imu(i)) => {
                out[..3].copy_from_slice(i.gyro_radps.as_slice());
                out[3..6].copy_from_slice(i.accel_mps2.as_slice());
                Some(i.time_us)
            }
            (AllanSensor::Mag, Sample::Mag(m)) => {
                out[..3].copy_from_slice(m.field_gauss.as_slice());
                Some(m.time_us)
            }
            (AllanSensor::Baro, Sample::Baro(b)) => {
                out[0] = b.pressure_pa;
                Some(b.time_us)
            }
            _ => None,
        }
    }

    pub(crate) fn motion_check(self) -> intake::MotionCheck {
        match self {
            AllanSensor::Imu => intake::MotionCheck::Imu,
            AllanSensor::Mag => intake::MotionCheck::Mag,
            AllanSensor::Baro => intake::MotionCheck::None,
        }
    }
}

/// A group of channels reported together (`gyro`, `accel`, …).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Group {
    pub name: &'static str,
    pub unit: &'static str,
    /// Unit as an identifier, for CSV column names (`gyro_x_radps`).
    pub suffix: &'static str,
    pub axes: &'static [&'static str],
}
