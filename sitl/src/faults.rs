//! Scripted faults: sensor faults (acting on the simulated samples), autopilot
//! faults (reboot) and link faults (acting on the frames on their way to the
//! companion). Each has a time window in scenario time (s from the start).

use anyhow::bail;
use serde::Deserialize;

/// One scripted fault.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Fault {
    /// No GNSS fix (GPS_RAW_INT still sent, with fix_type NO_FIX).
    GpsOutage { start_s: f64, end_s: f64 },
    /// The reported position jumps by `offset_ned_m` (a glitch; accuracies unchanged).
    GpsJump {
        start_s: f64,
        end_s: f64,
        offset_ned_m: [f64; 3],
    },
    /// Barometer spikes of ±`magnitude_pa` on a fraction `probability` of samples.
    BaroSpikes {
        start_s: f64,
        end_s: f64,
        magnitude_pa: f64,
        #[serde(default = "half")]
        probability: f64,
    },
    /// The barometer's altitude off by `offset_m` (a pressure step: weather,
    /// a door opening on an indoor flight, a sensor fault).
    BaroStep {
        start_s: f64,
        end_s: f64,
        offset_m: f64,
    },
    /// An extra magnetic field in body axes (e.g. motor currents), gauss.
    MagDisturbance {
        start_s: f64,
        end_s: f64,
        field_body_gauss: [f64; 3],
    },
    /// No IMU messages (HIGHRES_IMU / SCALED_IMU*) at all.
    ImuDropout { start_s: f64, end_s: f64 },
    /// The accelerometer saturates at ±`range_mps2`.
    AccelClip {
        start_s: f64,
        end_s: f64,
        range_mps2: f64,
    },
    /// The autopilot reboots at `at_s`: silent for `down_s`, its boot clock
    /// restarts from 0 at `at_s`, sequence numbers and requested message
    /// intervals are forgotten, TIMESYNC restarts.
    Reboot {
        at_s: f64,
        #[serde(default = "two")]
        down_s: f64,
    },
    /// Each frame is lost with `probability`.
    PacketLoss {
        start_s: f64,
        end_s: f64,
        probability: f64,
    },
    /// Each frame is sent twice with `probability`.
    Duplication {
        start_s: f64,
        end_s: f64,
        probability: f64,
    },
    /// Each frame is held back behind the next `depth` frames with `probability`.
    Reorder {
        start_s: f64,
        end_s: f64,
        probability: f64,
        #[serde(default = "one")]
        depth: u32,
    },
    /// Each frame is delayed by a uniform 0..`max_ms` (order kept: a FIFO link).
    DelayJitter {
        start_s: f64,
        end_s: f64,
        max_ms: f64,
    },
}

fn half() -> f64 {
    0.5
}
fn two() -> f64 {
    2.0
}
fn one() -> u32 {
    1
}

impl Fault {
    /// The window `[start, end)` in scenario seconds.
    pub fn window(&self) -> (f64, f64) {
        match *self {
            Fault::GpsOutage { start_s, end_s }
            | Fault::GpsJump { start_s, end_s, .. }
            | Fault::BaroSpikes { start_s, end_s, .. }
            | Fault::BaroStep { start_s, end_s, .. }
            | Fault::MagDisturbance { start_s, end_s, .. }
            | Fault::ImuDropout { start_s, end_s }
            | Fault::AccelClip { start_s, end_s, .. }
            | Fault::PacketLoss { start_s, end_s, .. }
            | Fault::Duplication { start_s, end_s, .. }
            | Fault::Reorder { start_s, end_s, .. }
            | Fault::DelayJitter { start_s, end_s, .. } => (start_s, end_s),
            Fault::Reboot { at_s, down_s } => (at_s, at_s + down_s),
        }
    }

    /// Whether the fault acts at scenario time `t_s`.
    pub fn active(&self, t_s: f64) -> bool {
        let (a, b) = self.window();
        t_s >= a && t_s < b
    }

    pub(crate) fn validate(&self) -> anyhow::Result<()> {
        let (a, b) = self.window();
        if !(a.is_finite() && b.is_finite() && a >= 0.0 && b > a) {
            bail!("fault {self:?}: the window must satisfy 0 ≤ start < end");
        }
        let p = match *self {
            Fault::BaroSpikes { probability, .. }
            | Fault::PacketLoss { probability, .. }
            | Fault::Duplication { probability, .. }
            | Fault::Reorder { probability, .. } => probability,
            _ => 0.0,
        };
        if !(0.0..=1.0).contains(&p) {
            bail!("fault {self:?}: probability must be within 0..1");
        }
        if let Fault::AccelClip { range_mps2, .. } = *self
            && (range_mps2.is_nan() || range_mps2 <= 0.0)
        {
            bail!("fault {self:?}: range_mps2 must be positive");
        }
        if let Fault::BaroStep { offset_m, .. } = *self
            && !offset_m.is_finite()
        {
            bail!("fault {self:?}: offset_m must be finite");
        }
        if let Fault::DelayJitter { max_ms, .. } = *self
            && !(0.0..10_000.0).contains(&max_ms)
        {
            bail!("fault {self:?}: max_ms must be within 0..10000");
        }
        Ok(())
    }
}

/// The sensor-side faults in force at one instant, gathered once per tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SensorFaults {
    /// GNSS has no fix.
    pub gps_outage: bool,
    /// Added to the reported GNSS position, NED m.
    pub gps_offset_ned_m: [f64; 3],
    /// Barometer spikes `(magnitude_pa, probability)`.
    pub baro_spikes: Option<(f64, f64)>,
    /// Added to the barometer's altitude, m.
    pub baro_offset_m: f64,
    /// Extra field, body gauss.
    pub mag_disturbance_gauss: [f64; 3],
    /// No IMU messages.
    pub imu_dropout: bool,
    /// Accelerometer saturation, m/s² (smallest of the active ones).
    pub accel_clip_mps2: Option<f64>,
}

/// Gather the sensor faults active at `t_s`.
pub fn sensor_faults_at(faults: &[Fault], t_s: f64) -> SensorFaults {
    let mut s = SensorFaults::default();
    for f in faults.iter().filter(|f| f.active(t_s)) {
        match *f {
            Fault::GpsOutage { .. } => s.gps_outage = true,
            Fault::GpsJump { offset_ned_m, .. } => {
                for (acc, d) in s.gps_offset_ned_m.iter_mut().zip(offset_ned_m) {
                    *acc += d;
                }
            }
            Fault::BaroSpikes {
                magnitude_pa,
                probability,
                ..
            } => s.baro_spikes = Some((magnitude_pa, probability)),
            Fault::BaroStep { offset_m, .. } => s.baro_offset_m += offset_m,
            Fault::MagDisturbance {
                field_body_gauss, ..
            } => {
                for (acc, d) in s.mag_disturbance_gauss.iter_mut().zip(field_body_gauss) {
                    *acc += d;
                }
            }
            Fault::ImuDropout { .. } => s.imu_dropout = true,
            Fault::AccelClip { range_mps2, .. } => {
                s.accel_clip_mps2 =
                    Some(s.accel_clip_mps2.map_or(range_mps2, |r| r.min(range_mps2)))
            }
            _ => {}
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_are_half_open_and_combine() {
        let faults = vec![
            Fault::GpsJump {
                start_s: 10.0,
                end_s: 20.0,
                offset_ned_m: [5.0, 0.0, 0.0],
            },
            Fault::AccelClip {
                start_s: 15.0,
                end_s: 16.0,
                range_mps2: 30.0,
            },
            Fault::AccelClip {
                start_s: 15.0,
                end_s: 17.0,
                range_mps2: 12.0,
            },
        ];
        assert_eq!(sensor_faults_at(&faults, 9.99), SensorFaults::default());
        let s = sensor_faults_at(&faults, 15.5);
        assert_eq!(s.gps_offset_ned_m, [5.0, 0.0, 0.0]);
        assert_eq!(s.accel_clip_mps2, Some(12.0));
        assert_eq!(sensor_faults_at(&faults, 20.0), SensorFaults::default());
    }

    #[test]
    fn bad_windows_are_refused() {
        let f = Fault::GpsOutage {
            start_s: 5.0,
            end_s: 5.0,
        };
        assert!(f.validate().is_err());
        let f = Fault::PacketLoss {
            start_s: 0.0,
            end_s: 1.0,
            probability: 1.5,
        };
        assert!(f.validate().is_err());
    }
}
