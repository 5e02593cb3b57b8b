//! Reader of the decoded-samples CSV (the `mavnav decode` format): one sensor
//! sample per row, SI units, in time order. A malformed row is an error that
//! names its line and column; the caller counts and skips it.

use std::fmt;
use std::io::BufRead;

use mavnav::sample::{BaroSample, GpsSample, ImuSample, MagSample, Sample};
use nalgebra::Vector3;

pub const HEADER: &str = "time_usec,sensor,ax,ay,az,gx,gy,gz,mx,my,mz,pressure_pa,temperature_c,lat_deg,lon_deg,alt_m,vn,ve,h_acc_m,v_acc_m,vel_acc_mps,fix_type,satellites";
const COLUMNS: usize = 23;

/// Column indices (see [`HEADER`]).
const AX: usize = 2;
const GX: usize = 5;
const MX: usize = 8;
const PRESSURE: usize = 11;
const TEMPERATURE: usize = 12;
const LAT: usize = 13;
const LON: usize = 14;
const ALT: usize = 15;
const VN: usize = 16;
const VE: usize = 17;
const H_ACC: usize = 18;
const V_ACC: usize = 19;
const VEL_ACC: usize = 20;
const FIX_TYPE: usize = 21;
const SATELLITES: usize = 22;

/// A row that could not be read, with its 1-based line number.
#[derive(Debug, Clone, PartialEq)]
pub struct RowError {
    pub line: u64,
    pub message: String,
}

impl fmt::Display for RowError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}: {}", self.line, self.message)
    }
}

/// What a whole file gave: the samples, and the rows skipped with why.
#[derive(Debug, Default)]
pub struct Samples {
    pub samples: Vec<Sample>,
    pub skipped: Vec<RowError>,
}

/// Reads every row; a wrong header is fatal (it is not this format), a bad row is skipped.
pub fn read(input: impl BufRead) -> anyhow::Result<Samples> {
    let mut lines = input.lines();
    let header = lines
        .next()
        .ok_or_else(|| anyhow::anyhow!("empty file: expected the header `{HEADER}`"))??;
    if header.trim_end() != HEADER {
        anyhow::bail!(
            "line 1: header `{header}` is not the decoded-samples header `{HEADER}` \
             (make the file with `mavnav decode` or tlog2samples.py)"
        );
    }
    let mut out = Samples::default();
    for (i, line) in lines.enumerate() {
        let line_no = i as u64 + 2;
        let line = line.map_err(|e| anyhow::anyhow!("line {line_no}: read error: {e}"))?;
        if line.trim().is_empty() {
            continue;
        }
        match parse_row(&line) {
            Ok(s) => out.samples.push(s),
            Err(message) => out.skipped.push(RowError {
                line: line_no,
                message,
            }),
        }
    }
    Ok(out)
}

/// One row → one sample, or why not (naming the column).
pub fn parse_row(line: &str) -> Result<Sample, String> {
    let c: Vec<&str> = line.trim_end().split(',').collect();
    if c.len() != COLUMNS {
        return Err(format!("{} columns, expected {COLUMNS}", c.len()));
    }
    let time_us: u64 = c[0]
        .parse()
        .map_err(|_| format!("time_usec `{}` is not an unsigned integer", c[0]))?;
    let num = |i: usize| -> Result<f64, String> {
        let v: f64 = c[i]
            .parse()
            .map_err(|_| format!("column {} `{}` is not a number", name(i), c[i]))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(format!("column {} is not finite", name(i)))
        }
    };
    let opt = |i: usize| -> Result<Option<f64>, String> {
        if c[i].is_empty() {
            Ok(None)
        } else {
            num(i).map(Some)
        }
    };
    let vec3 = |i: usize| -> Result<Vector3<f64>, String> {
        Ok(Vector3::new(num(i)?, num(i + 1)?, num(i + 2)?))
    };
    let sample =
        match c[1] {
            "imu" => Sample::Imu(ImuSample {
                time_us,
                accel_mps2: vec3(AX)?,
                gyro_radps: vec3(GX)?,
                temperature_c: opt(TEMPERATURE)?,
            }),
            "mag" => Sample::Mag(MagSample {
                time_us,
                field_gauss: vec3(MX)?,
            }),
            "baro" => Sample::Baro(BaroSample {
                time_us,
                pressure_pa: num(PRESSURE)?,
                temperature_c: opt(TEMPERATURE)?,
            }),
            "gps" => {
                let (vn, ve) = (opt(VN)?, opt(VE)?);
                Sample::Gps(GpsSample {
                    time_us,
                    lat_deg: num(LAT)?,
                    lon_deg: num(LON)?,
                    alt_msl_m: num(ALT)?,
                    vel_n_mps: vn.unwrap_or(0.0),
                    vel_e_mps: ve.unwrap_or(0.0),
                    vel_valid: vn.is_some() && ve.is_some(),
                    h_acc_m: opt(H_ACC)?,
                    v_acc_m: opt(V_ACC)?,
                    vel_acc_mps: opt(VEL_ACC)?,
                    fix_type: c[FIX_TYPE]
                        .parse()
                        .map_err(|_| format!("fix_type `{}` is not 0..=255", c[FIX_TYPE]))?,
                    satellites: if c[SATELLITES].is_empty() {
                        None
                    } else {
                        Some(c[SATELLITES].parse().map_err(|_| {
                            format!("satellites `{}` is not 0..=255", c[SATELLITES])
                        })?)
                    },
                })
            }
            other => return Err(format!("unknown sensor `{other}` (imu, mag, baro, gps)")),
        };
    Ok(sample)
}

fn name(i: usize) -> &'static str {
    HEADER.split(',').nth(i).unwrap_or("?")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_each_sensor_and_skips_bad_rows_naming_the_line() {
        let text = format!(
            "{HEADER}\n\
             1000,imu,0.1,0.2,-9.8,0.01,0.02,0.03,,,,,,,,,,,,,,,\n\
             2000,mag,,,,,,,0.2,0.0,0.4,,,,,,,,,,,,\n\
             3000,baro,,,,,,,,,,94499.5,,,,,,,,,,,\n\
             4000,gps,,,,,,,,,,,,-35.36,149.16,584.0,1.0,-2.0,0.8,1.2,0.3,3,10\n\
             5000,imu,0.1,x,-9.8,0.01,0.02,0.03,,,,,,,,,,,,,,,\n\
             6000,lidar,,,,,,,,,,,,,,,,,,,,,\n"
        );
        let s = read(text.as_bytes()).expect("readable");
        assert_eq!(s.samples.len(), 4);
        let Sample::Gps(g) = s.samples[3] else {
            panic!("gps expected")
        };
        assert_eq!((g.fix_type, g.satellites, g.vel_valid), (3, Some(10), true));
        assert_eq!(g.h_acc_m, Some(0.8));
        assert_eq!(s.skipped.len(), 2);
        assert_eq!(s.skipped[0].line, 6);
        assert!(s.skipped[0].message.contains("ay"), "{}", s.skipped[0]);
        assert_eq!(s.skipped[1].line, 7);
    }

    #[test]
    fn a_wrong_header_is_refused() {
        assert!(read("t,sensor\n".as_bytes()).is_err());
        assert!(read("".as_bytes()).is_err());
    }
}
