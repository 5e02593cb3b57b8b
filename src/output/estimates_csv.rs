//! The estimates CSV written by `replay --out`: one row per IMU sample once
//! initialized. The first columns are fixed (the estimator issue's contract);
//! cells the estimator cannot fill yet (position before the first GPS fix)
//! are empty, never 0. Fixed decimal formatting (`super::csv_number`) keeps
//! the output byte-identical across runs and machines.

use std::io::{self, Write};

use super::csv_number::{CellMemo, Cells, MAX_ROW, ROW_BUF};
use crate::estimator::Estimate;

pub const HEADER: &str = "time_usec,state,lat_deg,lon_deg,alt_m,x_m,y_m,z_m,vn,ve,vd,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,gyro_bias_x,gyro_bias_y,gyro_bias_z,accel_bias_x,accel_bias_y,accel_bias_z,pos_std_n,pos_std_e,pos_std_d,vel_std_n,vel_std_e,vel_std_d,roll_std_deg,pitch_std_deg,yaw_std_deg,reset_counter";

/// Bytes collected before one write to the underlying writer (rows are
/// formatted straight into this buffer: no per-cell or per-row calls).
const OUT_CAPACITY: usize = 256 * 1024;
/// Every row fits the room the formatter keeps for one: 34 cells of at
/// most 21 characters and a comma (sign, 19 digits, point), and the state name.
const _: () = assert!(34 * 22 + 20 < MAX_ROW);

/// Writes estimates as CSV rows.
pub struct EstimatesCsv<W: Write> {
    /// `None` only after [`EstimatesCsv::finish`] took it.
    out: Option<W>,
    rows: u64,
    buf: Vec<u8>,
    len: usize,
    memo: Memos,
}

/// The memoized columns, in groups of three: gyro bias, accelerometer
/// bias, position σ, velocity σ, attitude σ.
type Memos = [[CellMemo; 3]; 5];

impl<W: Write> EstimatesCsv<W> {
    pub fn new(mut out: W) -> io::Result<EstimatesCsv<W>> {
        writeln!(out, "{HEADER}")?;
        Ok(EstimatesCsv {
            out: Some(out),
            rows: 0,
            buf: vec![0; OUT_CAPACITY + ROW_BUF],
            len: 0,
            memo: [[CellMemo::EMPTY; 3]; 5],
        })
    }

    pub fn rows(&self) -> u64 {
        self.rows
    }

    pub fn write(&mut self, e: &Estimate) -> io::Result<()> {
        // The buffer is flushed once `len` reaches OUT_CAPACITY: a row's
        // room always follows (an error, never a panic, if that ever broke).
        let Some(row) = self.buf[self.len..].first_chunk_mut::<ROW_BUF>() else {
            return Err(io::Error::other("estimates CSV: row buffer overrun"));
        };
        let mut b = Cells { b: row, pos: 0 };
        b.uint(e.time_us);
        b.byte(b',');
        b.bytes(e.mode.name().as_bytes());
        b.byte(b',');
        match e.lat_lon_alt() {
            Some((lat, lon, alt)) => {
                b.cell::<9>(lat);
                b.cell::<9>(lon);
                b.cell::<4>(alt);
            }
            None => b.bytes(b",,,"),
        }
        match e.pos_ned_m {
            Some(p) => {
                for k in 0..3 {
                    b.cell::<4>(p[k]);
                }
            }
            None => b.bytes(b",,,"),
        }
        for k in 0..3 {
            b.cell::<4>(e.vel_ned_mps[k]);
        }
        // Keep qw ≥ 0 (q and −q are the same attitude) for readable output.
        let q = e.q_nb.quaternion();
        let s = if q.w < 0.0 { -1.0 } else { 1.0 };
        for c in [q.w, q.i, q.j, q.k] {
            b.cell::<7>(s * c);
        }
        let (r, p, y) = e.euler_rad();
        for a in [r, p, y] {
            b.cell::<4>(a.to_degrees());
        }
        let [gb, ab, ps, vs, atts] = &mut self.memo;
        for (v, m) in e.gyro_bias_radps.as_slice().iter().zip(gb) {
            b.cell_memo::<7>(*v, m);
        }
        for (v, m) in e.accel_bias_mps2.as_slice().iter().zip(ab) {
            b.cell_memo::<5>(*v, m);
        }
        if e.pos_ned_m.is_some() {
            for (v, m) in e.pos_std_ned_m.as_slice().iter().zip(ps) {
                b.cell_memo::<4>(*v, m);
            }
        } else {
            b.bytes(b",,,");
        }
        for (v, m) in e.vel_std_ned_mps.as_slice().iter().zip(vs) {
            b.cell_memo::<4>(*v, m);
        }
        for (v, m) in e.att_std_rpy_rad.as_slice().iter().zip(atts) {
            b.cell_memo::<4>(v.to_degrees(), m);
        }
        b.uint(u64::from(e.reset_counter));
        b.byte(b'\n');
        // The const assertion bounds every row below MAX_ROW; should a
        // column or a state name outgrow it, the masked cursor would have
        // wrapped: refuse the row (not kept: `len` is not advanced).
        if b.pos >= MAX_ROW {
            return Err(io::Error::other(format!(
                "estimates CSV: a row of {} bytes exceeds the {MAX_ROW} reserved (a bug: please report it)",
                b.pos
            )));
        }
        self.len += b.pos;
        self.rows += 1;
        if self.len >= OUT_CAPACITY {
            self.flush_buf()?;
        }
        Ok(())
    }

    fn flush_buf(&mut self) -> io::Result<()> {
        if self.len > 0
            && let Some(out) = self.out.as_mut()
        {
            // Cleared first: on an error the rows are not written twice.
            let n = std::mem::take(&mut self.len);
            out.write_all(&self.buf[..n])?;
        }
        Ok(())
    }

    pub fn finish(mut self) -> io::Result<W> {
        self.flush_buf()?;
        let mut out = self.out.take().expect("taken only here");
        out.flush()?;
        Ok(out)
    }
}

impl<W: Write> Drop for EstimatesCsv<W> {
    /// Rows still buffered reach the writer even on an early return (the
    /// error, if any, surfaces on the writer's own flush or not at all, as
    /// with `BufWriter`).
    fn drop(&mut self) {
        let _ = self.flush_buf();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_reach_the_writer_across_buffer_flushes_and_on_drop() {
        use crate::estimator::{Estimate, NavMode};
        use nalgebra::{SMatrix, UnitQuaternion, Vector3};
        let e = Estimate {
            time_us: 123_456_789,
            mode: NavMode::Navigating,
            q_nb: UnitQuaternion::from_euler_angles(0.1, -0.2, 2.5),
            vel_ned_mps: Vector3::new(1.25, -0.5, 0.01),
            pos_ned_m: None,
            pos_rel_start_ned_m: Vector3::zeros(),
            frame: None,
            gyro_bias_radps: Vector3::new(1e-3, -2e-3, 3e-4),
            accel_bias_mps2: Vector3::new(0.01, 0.02, -0.03),
            angular_rate_body_radps: Vector3::zeros(),
            gyro_bias_std_radps: Vector3::zeros(),
            pos_std_ned_m: Vector3::new(1.0, 1.0, 2.0),
            vel_std_ned_mps: Vector3::new(0.1, 0.1, 0.2),
            att_std_rpy_rad: Vector3::new(0.01, 0.01, 0.05),
            cov_att_vel_pos: SMatrix::zeros(),
            reset_counter: 3,
            at_rest: false,
        };
        let want = "123456789,navigating,,,,,,,1.2500,-0.5000,0.0100,";
        let rows = 5000; // ~150 bytes each: several buffer flushes
        let mut w = EstimatesCsv::new(Vec::new()).unwrap();
        for _ in 0..rows {
            w.write(&e).unwrap();
        }
        let out = String::from_utf8(w.finish().unwrap()).unwrap();
        let lines: Vec<&str> = out.lines().collect();
        assert_eq!(lines.len(), rows + 1);
        assert_eq!(lines[0], HEADER);
        assert!(lines[1].starts_with(want), "{}", lines[1]);
        assert!(
            lines[1].ends_with(",,,0.1000,0.1000,0.2000,0.5730,0.5730,2.8648,3"),
            "{}",
            lines[1]
        );
        assert!(lines.iter().skip(1).all(|l| *l == lines[1]));
        assert_eq!(lines[1].split(',').count(), HEADER.split(',').count());

        // Dropped without finish (an early return): the buffered rows still arrive.
        let mut sink = Vec::new();
        {
            let mut w = EstimatesCsv::new(&mut sink).unwrap();
            w.write(&e).unwrap();
        }
        assert_eq!(String::from_utf8(sink).unwrap().lines().count(), 2);
    }

    #[test]
    fn the_widest_row_fits_the_room_kept_for_it() {
        // Every cell at its widest: a 20-digit time, the longest state name,
        // values just inside the formatter's range (19 digits, sign, point),
        // lat/lon from a position far out, and a 3-digit reset counter.
        use crate::estimator::earth::{Geodetic, LocalFrame};
        use crate::estimator::{Estimate, NavMode};
        use nalgebra::{SMatrix, UnitQuaternion, Vector3};
        let wide = |d: i32| -8.9e18 / 10f64.powi(d);
        let e = Estimate {
            time_us: u64::MAX,
            mode: NavMode::DeadReckoning,
            q_nb: UnitQuaternion::from_euler_angles(-3.0, -1.5, -3.0),
            vel_ned_mps: Vector3::repeat(wide(4)),
            pos_ned_m: Some(Vector3::repeat(wide(4))),
            pos_rel_start_ned_m: Vector3::zeros(),
            frame: Some(LocalFrame::new(Geodetic::from_deg(-89.9, -179.9, -400.0))),
            gyro_bias_radps: Vector3::repeat(wide(7)),
            accel_bias_mps2: Vector3::repeat(wide(5)),
            angular_rate_body_radps: Vector3::zeros(),
            gyro_bias_std_radps: Vector3::zeros(),
            pos_std_ned_m: Vector3::repeat(-wide(4)),
            vel_std_ned_mps: Vector3::repeat(-wide(4)),
            att_std_rpy_rad: Vector3::repeat(-wide(4).to_radians()),
            cov_att_vel_pos: SMatrix::zeros(),
            reset_counter: u8::MAX,
            at_rest: false,
        };
        let mut w = EstimatesCsv::new(Vec::new()).unwrap();
        w.write(&e).unwrap();
        let out = String::from_utf8(w.finish().unwrap()).unwrap();
        let row = out.lines().nth(1).unwrap();
        assert_eq!(row.split(',').count(), HEADER.split(',').count(), "{row}");
        // 593 bytes: the quaternion, the angles, lat and lon cannot be wide
        // (alt overflows the formatter here: `nan`).
        assert!(
            row.len() > 550,
            "not the widest row: {} bytes: {row}",
            row.len()
        );
        assert!(row.len() < MAX_ROW);
    }
}
