//! The estimates CSV written by `replay --out`: one row per IMU sample once
//! initialized. The first columns are fixed (the estimator issue's contract);
//! cells the estimator cannot fill yet (position before the first GPS fix)
//! are empty, never 0. Fixed decimal formatting keeps the output
//! byte-identical across runs and machines.

use std::io::{self, Write};

use crate::estimator::Estimate;

pub const HEADER: &str = "time_usec,state,lat_deg,lon_deg,alt_m,x_m,y_m,z_m,vn,ve,vd,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,gyro_bias_x,gyro_bias_y,gyro_bias_z,accel_bias_x,accel_bias_y,accel_bias_z,pos_std_n,pos_std_e,pos_std_d,vel_std_n,vel_std_e,vel_std_d,roll_std_deg,pitch_std_deg,yaw_std_deg,reset_counter";

/// Writes estimates as CSV rows.
pub struct EstimatesCsv<W: Write> {
    out: W,
    rows: u64,
    line: Vec<u8>,
}

/// Append `v` with exactly `decimals` digits after the point (round half
/// away from zero on the scaled value; no `-0`). Much faster than `{:.N}`,
/// and just as deterministic. Non-finite values (never produced by the
/// estimator) are written as `nan`.
pub fn push_fixed(buf: &mut Vec<u8>, v: f64, decimals: u32) {
    let scale = 10f64.powi(decimals as i32);
    let scaled = (v * scale).round();
    if !scaled.is_finite() || scaled.abs() >= 9.0e18 {
        buf.extend_from_slice(b"nan");
        return;
    }
    let mut n = scaled as i64;
    if n < 0 {
        buf.push(b'-');
        n = -n;
    }
    let pow = 10i64.pow(decimals);
    let int = n / pow;
    let frac = n % pow;
    let mut tmp = itoa_buf(int as u64);
    buf.extend_from_slice(tmp.as_bytes());
    if decimals > 0 {
        buf.push(b'.');
        tmp = itoa_buf(frac as u64);
        for _ in tmp.len()..decimals as usize {
            buf.push(b'0');
        }
        buf.extend_from_slice(tmp.as_bytes());
    }
}

/// Decimal digits of `n` in a stack buffer.
fn itoa_buf(mut n: u64) -> DigitBuf {
    let mut d = DigitBuf {
        b: [0; 20],
        start: 20,
    };
    loop {
        d.start -= 1;
        d.b[d.start] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    d
}

struct DigitBuf {
    b: [u8; 20],
    start: usize,
}

impl DigitBuf {
    fn as_bytes(&self) -> &[u8] {
        &self.b[self.start..]
    }
    fn len(&self) -> usize {
        20 - self.start
    }
}

impl<W: Write> EstimatesCsv<W> {
    pub fn new(mut out: W) -> io::Result<EstimatesCsv<W>> {
        writeln!(out, "{HEADER}")?;
        Ok(EstimatesCsv {
            out,
            rows: 0,
            line: Vec::with_capacity(512),
        })
    }

    pub fn rows(&self) -> u64 {
        self.rows
    }

    pub fn write(&mut self, e: &Estimate) -> io::Result<()> {
        let b = &mut self.line;
        b.clear();
        let f = |b: &mut Vec<u8>, v: f64, d: u32| {
            push_fixed(b, v, d);
            b.push(b',');
        };
        b.extend_from_slice(itoa_buf(e.time_us).as_bytes());
        b.push(b',');
        b.extend_from_slice(e.mode.name().as_bytes());
        b.push(b',');
        match e.lat_lon_alt() {
            Some((lat, lon, alt)) => {
                f(b, lat, 9);
                f(b, lon, 9);
                f(b, alt, 4);
            }
            None => b.extend_from_slice(b",,,"),
        }
        match e.pos_ned_m {
            Some(p) => {
                for k in 0..3 {
                    f(b, p[k], 4);
                }
            }
            None => b.extend_from_slice(b",,,"),
        }
        for k in 0..3 {
            f(b, e.vel_ned_mps[k], 4);
        }
        // Keep qw ≥ 0 (q and −q are the same attitude) for readable output.
        let q = e.q_nb.quaternion();
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        for c in [q.w, q.i, q.j, q.k] {
            f(b, s * c, 7);
        }
        let (r, p, y) = e.euler_rad();
        for a in [r, p, y] {
            f(b, a.to_degrees(), 4);
        }
        for k in 0..3 {
            f(b, e.gyro_bias_radps[k], 7);
        }
        for k in 0..3 {
            f(b, e.accel_bias_mps2[k], 5);
        }
        if e.pos_ned_m.is_some() {
            for k in 0..3 {
                f(b, e.pos_std_ned_m[k], 4);
            }
        } else {
            b.extend_from_slice(b",,,");
        }
        for k in 0..3 {
            f(b, e.vel_std_ned_mps[k], 4);
        }
        for k in 0..3 {
            f(b, e.att_std_rpy_rad[k].to_degrees(), 4);
        }
        b.extend_from_slice(itoa_buf(e.reset_counter as u64).as_bytes());
        b.push(b'\n');
        self.out.write_all(b)?;
        self.rows += 1;
        Ok(())
    }

    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::push_fixed;

    fn fx(v: f64, d: u32) -> String {
        let mut b = Vec::new();
        push_fixed(&mut b, v, d);
        String::from_utf8(b).unwrap()
    }

    #[test]
    fn fixed_formatting() {
        assert_eq!(fx(1.5, 4), "1.5000");
        assert_eq!(fx(-0.00001, 4), "0.0000");
        assert_eq!(fx(-2.25, 1), "-2.3");
        assert_eq!(fx(47.397742123, 9), "47.397742123");
        assert_eq!(fx(-0.0123, 4), "-0.0123");
        assert_eq!(fx(0.0, 0), "0");
        assert_eq!(fx(123456.789, 2), "123456.79");
        assert_eq!(fx(f64::NAN, 3), "nan");
    }
}
