//! The decoded samples as CSV (what `mavnav decode` writes), one row per
//! sample, the contract between the decoder and everything downstream.
//!
//! Header (exactly): [`HEADER`]. `sensor` is `imu`, `mag`, `baro` or `gps`
//! (the autopilot's armed flag and landed state are not sensor rows: the
//! summary counts them as `vehicle`);
//! `time_usec` is on the autopilot's boot clock; SI units except the magnetic
//! field (gauss); body FRD; cells a sensor does not fill are empty (also
//! `temperature_c` when unknown, `vn`/`ve` when ground speed or course is
//! unknown, accuracies reported as 0 = unknown, satellites 255 = unknown).
//!
//! Numbers are written with a fixed number of decimals per column, chosen
//! below the resolution of the source fields, so output is byte-identical for
//! identical input on every platform (Rust's float formatting is exact and
//! platform-independent) and `-0` never appears:
//!
//! | columns | decimals | resolution |
//! |---|---|---|
//! | ax ay az (m/s²) | 6 | 1 µm/s² |
//! | gx gy gz (rad/s) | 7 | 0.1 µrad/s |
//! | mx my mz (gauss) | 6 | 1 µG (mgauss inputs are exact) |
//! | pressure_pa | 2 | 0.01 Pa (~1 mm) |
//! | temperature_c | 2 | cdegC inputs are exact |
//! | lat_deg lon_deg | 8 | ~1 mm (degE7 inputs are exact) |
//! | alt_m | 3 | mm inputs are exact |
//! | vn ve (m/s) | 4 | from cm/s and cdeg |
//! | h_acc_m v_acc_m vel_acc_mps | 3 | mm, mm/s inputs are exact |

use std::fmt::Write as _;
use std::io::Write;

use crate::sample::Sample;

/// The header line, without the newline.
pub const HEADER: &str = "time_usec,sensor,ax,ay,az,gx,gy,gz,mx,my,mz,pressure_pa,temperature_c,lat_deg,lon_deg,alt_m,vn,ve,h_acc_m,v_acc_m,vel_acc_mps,fix_type,satellites";

/// Writes sample rows; one reused line buffer, no allocation per row.
pub struct SamplesCsv<W: Write> {
    w: W,
    line: String,
}

impl<W: Write> SamplesCsv<W> {
    /// Start a file: writes the header.
    pub fn new(mut w: W) -> std::io::Result<Self> {
        writeln!(w, "{HEADER}")?;
        Ok(SamplesCsv {
            w,
            line: String::with_capacity(256),
        })
    }

    /// Write the row of a sensor sample (a vehicle-state sample has none).
    pub fn write(&mut self, s: &Sample) -> std::io::Result<()> {
        if let Sample::Vehicle(_) = s {
            return Ok(());
        }
        self.line.clear();
        format_row(&mut self.line, s);
        self.w.write_all(self.line.as_bytes())
    }

    pub fn finish(mut self) -> std::io::Result<W> {
        self.w.flush()?;
        Ok(self.w)
    }
}

/// `v` with `d` decimals, never `-0.000`.
fn num(out: &mut String, v: f64, d: usize) {
    let scale = 10f64.powi(d as i32);
    let v = if (v * scale).round() == 0.0 { 0.0 } else { v };
    let _ = write!(out, "{v:.d$}");
}

fn opt(out: &mut String, v: Option<f64>, d: usize) {
    if let Some(v) = v {
        num(out, v, d);
    }
}

/// One row (with newline) appended to `out`. 23 columns, 22 commas. A
/// vehicle-state sample is not a sensor row: nothing is appended.
pub fn format_row(out: &mut String, s: &Sample) {
    if let Sample::Vehicle(_) = s {
        return;
    }
    let _ = write!(out, "{},{},", s.time_us(), s.kind().name());
    match s {
        Sample::Vehicle(_) => {}
        Sample::Imu(m) => {
            for v in m.accel_mps2.iter() {
                num(out, *v, 6);
                out.push(',');
            }
            for v in m.gyro_radps.iter() {
                num(out, *v, 7);
                out.push(',');
            }
            out.push_str(",,,,"); // mx my mz pressure
            opt(out, m.temperature_c, 2);
            out.push_str(",,,,,,,,,,");
        }
        Sample::Mag(m) => {
            out.push_str(",,,,,,");
            for v in m.field_gauss.iter() {
                num(out, *v, 6);
                out.push(',');
            }
            out.push_str(",,,,,,,,,,,");
        }
        Sample::Baro(b) => {
            out.push_str(",,,,,,,,,");
            num(out, b.pressure_pa, 2);
            out.push(',');
            opt(out, b.temperature_c, 2);
            out.push_str(",,,,,,,,,,");
        }
        Sample::Gps(g) => {
            out.push_str(",,,,,,,,,,,");
            num(out, g.lat_deg, 8);
            out.push(',');
            num(out, g.lon_deg, 8);
            out.push(',');
            num(out, g.alt_msl_m, 3);
            out.push(',');
            if g.vel_valid {
                num(out, g.vel_n_mps, 4);
                out.push(',');
                num(out, g.vel_e_mps, 4);
            } else {
                out.push(',');
            }
            out.push(',');
            opt(out, g.h_acc_m, 3);
            out.push(',');
            opt(out, g.v_acc_m, 3);
            out.push(',');
            opt(out, g.vel_acc_mps, 3);
            let _ = write!(out, ",{},", g.fix_type);
            if let Some(n) = g.satellites {
                let _ = write!(out, "{n}");
            }
        }
    }
    out.push('\n');
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::{BaroSample, GpsSample, ImuSample, MagSample};
    use nalgebra::Vector3;

    fn row(s: Sample) -> String {
        let mut o = String::new();
        format_row(&mut o, &s);
        assert_eq!(o.matches(',').count(), HEADER.matches(',').count(), "{o}");
        o
    }

    #[test]
    fn rows_have_every_column_and_fixed_decimals() {
        let imu = row(Sample::Imu(ImuSample {
            time_us: 10,
            accel_mps2: Vector3::new(0.1, -0.0000001, -9.80665),
            gyro_radps: Vector3::new(0.001, 0.0, -0.5),
            temperature_c: Some(31.5),
        }));
        assert_eq!(
            imu,
            "10,imu,0.100000,0.000000,-9.806650,0.0010000,0.0000000,-0.5000000,,,,,31.50,,,,,,,,,,\n"
        );
        let mag = row(Sample::Mag(MagSample {
            time_us: 11,
            field_gauss: Vector3::new(0.2, -0.1, 0.45),
        }));
        assert_eq!(
            mag,
            "11,mag,,,,,,,0.200000,-0.100000,0.450000,,,,,,,,,,,,\n"
        );
        let baro = row(Sample::Baro(BaroSample {
            time_us: 12,
            pressure_pa: 101325.0,
            temperature_c: None,
        }));
        assert_eq!(baro, "12,baro,,,,,,,,,,101325.00,,,,,,,,,,,\n");
        let gps = row(Sample::Gps(GpsSample {
            time_us: 13,
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_msl_m: 488.12,
            vel_n_mps: 0.0,
            vel_e_mps: 5.0,
            vel_valid: true,
            h_acc_m: Some(0.8),
            v_acc_m: None,
            vel_acc_mps: Some(0.25),
            fix_type: 3,
            satellites: Some(12),
        }));
        assert_eq!(
            gps,
            "13,gps,,,,,,,,,,,,47.39774200,8.54559400,488.120,0.0000,5.0000,0.800,,0.250,3,12\n"
        );
    }
}
