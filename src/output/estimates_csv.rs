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
}

impl<W: Write> EstimatesCsv<W> {
    pub fn new(mut out: W) -> io::Result<EstimatesCsv<W>> {
        writeln!(out, "{HEADER}")?;
        Ok(EstimatesCsv { out, rows: 0 })
    }

    pub fn rows(&self) -> u64 {
        self.rows
    }

    pub fn write(&mut self, e: &Estimate) -> io::Result<()> {
        let o = &mut self.out;
        write!(o, "{},{},", e.time_us, e.mode.name())?;
        match e.lat_lon_alt() {
            Some((lat, lon, alt)) => write!(o, "{lat:.9},{lon:.9},{alt:.4},")?,
            None => write!(o, ",,,")?,
        }
        match e.pos_ned_m {
            Some(p) => write!(o, "{:.4},{:.4},{:.4},", p.x, p.y, p.z)?,
            None => write!(o, ",,,")?,
        }
        let v = e.vel_ned_mps;
        write!(o, "{:.4},{:.4},{:.4},", v.x, v.y, v.z)?;
        // Keep qw ≥ 0 (q and −q are the same attitude) for readable output.
        let q = e.q_nb.quaternion();
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        write!(
            o,
            "{:.7},{:.7},{:.7},{:.7},",
            s * q.w,
            s * q.i,
            s * q.j,
            s * q.k
        )?;
        let (r, p, y) = e.euler_rad();
        write!(
            o,
            "{:.4},{:.4},{:.4},",
            r.to_degrees(),
            p.to_degrees(),
            y.to_degrees()
        )?;
        let bg = e.gyro_bias_radps;
        let ba = e.accel_bias_mps2;
        write!(
            o,
            "{:.7},{:.7},{:.7},{:.5},{:.5},{:.5},",
            bg.x, bg.y, bg.z, ba.x, ba.y, ba.z
        )?;
        let ps = e.pos_std_ned_m;
        let vs = e.vel_std_ned_mps;
        if e.pos_ned_m.is_some() {
            write!(o, "{:.4},{:.4},{:.4},", ps.x, ps.y, ps.z)?;
        } else {
            write!(o, ",,,")?;
        }
        write!(o, "{:.4},{:.4},{:.4},", vs.x, vs.y, vs.z)?;
        let a = e.att_std_rpy_rad;
        writeln!(
            o,
            "{:.4},{:.4},{:.4},{}",
            a.x.to_degrees(),
            a.y.to_degrees(),
            a.z.to_degrees(),
            e.reset_counter
        )?;
        self.rows += 1;
        Ok(())
    }

    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}
