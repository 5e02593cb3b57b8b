//! Offline scoring: an estimates CSV (the estimator's `replay --out` format)
//! against a truth CSV (ours), matched by `time_usec` with the truth
//! interpolated between its rows. Only rows whose `state` is `navigating` or
//! `dead_reckoning` count ("after alignment").
//!
//! Positions are compared through lat/lon/alt converted into the truth's NED
//! frame (the estimator's local origin differs from ours), not through x/y/z.
//! A reboot restarts both clocks: each file is split into boot epochs where
//! `time_usec` goes backwards, and epoch i of one is matched with epoch i of
//! the other. Empty cells mean unknown and leave that figure out for the row.

use std::fmt;
use std::path::Path;

use anyhow::{Context, bail};
use nalgebra::{UnitQuaternion, Vector3};

use crate::geodesy::Geodetic;
use crate::live_score::{attitude_errors_deg, wrap_deg};

/// Accuracy and consistency figures.
#[derive(Debug, Clone, PartialEq)]
pub struct ScoreReport {
    /// Estimate rows read.
    pub rows_total: u64,
    /// Rows scored (navigating / dead_reckoning, matched to truth).
    pub rows_scored: u64,
    /// Rows in a scored state whose time matched no truth.
    pub rows_unmatched: u64,
    /// Time of the first scored row, s after the first estimate row.
    pub first_scored_s: f64,
    /// Tilt error RMS and max, degrees.
    pub tilt_rms_deg: f64,
    /// Tilt error max, degrees.
    pub tilt_max_deg: f64,
    /// Yaw error RMS, degrees.
    pub yaw_rms_deg: f64,
    /// 3D velocity error RMS, m/s.
    pub vel_rms_mps: f64,
    /// Vertical velocity error RMS, m/s.
    pub vel_vert_rms_mps: f64,
    /// Horizontal position error RMS, m.
    pub pos_h_rms_m: f64,
    /// Horizontal position error max, m.
    pub pos_h_max_m: f64,
    /// Vertical position error RMS, m.
    pub pos_v_rms_m: f64,
    /// Fraction of rows with the error inside 2σ, per component:
    /// pos n/e/d, vel n/e/d, roll/pitch/yaw (NaN when the σ was never given).
    pub within_2sigma: [f64; 9],
    /// Fraction inside 2σ over every component that had a σ (the 90–99 % target).
    pub within_2sigma_all: f64,
    /// Fraction of rows with both horizontal position errors inside 3σ.
    pub within_3sigma_pos_h: f64,
    /// Largest horizontal position error in units of its σ (max over n and e).
    pub max_pos_h_sigmas: f64,
}

/// Names of the consistency components, in `within_2sigma` order.
pub const SIGMA_NAMES: [&str; 9] = [
    "pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "roll", "pitch", "yaw",
];

struct Table {
    path: String,
    header: Vec<String>,
    rows: Vec<Vec<String>>,
    /// (line number, cells)
    lines: Vec<usize>,
}

impl Table {
    fn read(path: &Path) -> anyhow::Result<Table> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let mut it = text.lines().enumerate();
        let Some((_, h)) = it.next() else {
            bail!("{}: empty file, expected a CSV header", path.display());
        };
        let header: Vec<String> = h.split(',').map(|s| s.trim().to_string()).collect();
        let mut rows = vec![];
        let mut lines = vec![];
        for (i, l) in it {
            if l.trim().is_empty() {
                continue;
            }
            rows.push(l.split(',').map(|s| s.trim().to_string()).collect());
            lines.push(i + 1);
        }
        Ok(Table {
            path: path.display().to_string(),
            header,
            rows,
            lines,
        })
    }

    fn col(&self, name: &str) -> anyhow::Result<usize> {
        self.header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: no column `{name}` in the header", self.path))
    }

    fn opt_col(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }
}

/// A number from a cell: `None` when empty or unparsable/non-finite.
fn num(row: &[String], c: usize) -> Option<f64> {
    row.get(c)
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|v| v.is_finite())
}

#[derive(Clone, Copy)]
struct TruthRow {
    t: u64,
    geo: Geodetic,
    vel: Vector3<f64>,
    q: UnitQuaternion<f64>,
    euler_deg: Vector3<f64>,
}

fn split_epochs<T>(items: Vec<T>, time: impl Fn(&T) -> u64) -> Vec<Vec<T>> {
    let mut out: Vec<Vec<T>> = vec![vec![]];
    let mut last = None;
    for it in items {
        let t = time(&it);
        if last.is_some_and(|l| t < l) {
            out.push(vec![]);
        }
        last = Some(t);
        if let Some(cur) = out.last_mut() {
            cur.push(it);
        }
    }
    out
}

fn read_truth(path: &Path) -> anyhow::Result<Vec<Vec<TruthRow>>> {
    let t = Table::read(path)?;
    let c: Vec<usize> = [
        "time_usec",
        "lat_deg",
        "lon_deg",
        "alt_m",
        "vn",
        "ve",
        "vd",
        "qw",
        "qx",
        "qy",
        "qz",
    ]
    .iter()
    .map(|n| t.col(n))
    .collect::<anyhow::Result<_>>()?;
    let mut rows = Vec::with_capacity(t.rows.len());
    for (r, line) in t.rows.iter().zip(&t.lines) {
        let v: Option<Vec<f64>> = c.iter().map(|&i| num(r, i)).collect();
        let Some(v) = v else {
            bail!("{}:{line}: truth row has an empty or bad cell", t.path);
        };
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(v[7], v[8], v[9], v[10]));
        let (ro, pi, ya) = q.euler_angles();
        rows.push(TruthRow {
            t: v[0] as u64,
            geo: Geodetic::from_deg(v[1], v[2], v[3]),
            vel: Vector3::new(v[4], v[5], v[6]),
            q,
            euler_deg: Vector3::new(ro.to_degrees(), pi.to_degrees(), ya.to_degrees()),
        });
    }
    if rows.is_empty() {
        bail!("{}: no truth rows", t.path);
    }
    Ok(split_epochs(rows, |r| r.t))
}

fn interp(rows: &[TruthRow], t: u64) -> Option<TruthRow> {
    let i = rows.partition_point(|r| r.t <= t);
    if i == 0 {
        return None;
    }
    let a = rows[i - 1];
    if a.t == t {
        return Some(a);
    }
    let b = *rows.get(i)?;
    let w = (t - a.t) as f64 / (b.t - a.t).max(1) as f64;
    let lerp = |x: f64, y: f64| x + (y - x) * w;
    let q = a.q.slerp(&b.q, w);
    let (ro, pi, ya) = q.euler_angles();
    Some(TruthRow {
        t,
        geo: Geodetic {
            lat_rad: lerp(a.geo.lat_rad, b.geo.lat_rad),
            lon_rad: lerp(a.geo.lon_rad, b.geo.lon_rad),
            height_m: lerp(a.geo.height_m, b.geo.height_m),
        },
        vel: a.vel.lerp(&b.vel, w),
        q,
        euler_deg: Vector3::new(ro.to_degrees(), pi.to_degrees(), ya.to_degrees()),
    })
}

#[derive(Default)]
struct Acc {
    sum: f64,
    n: u64,
    max: f64,
}
impl Acc {
    fn add(&mut self, e: f64) {
        self.sum += e * e;
        self.n += 1;
        self.max = self.max.max(e.abs());
    }
    fn rms(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            (self.sum / self.n as f64).sqrt()
        }
    }
}

/// Which rows to score beyond the state filter.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ScoreOptions {
    /// Only rows with `time_usec` ≥ this (first boot epoch only; e.g. a GPS outage window).
    pub from_time_usec: Option<u64>,
    /// Only rows with `time_usec` < this (first boot epoch only).
    pub to_time_usec: Option<u64>,
}

/// Score `estimates_csv` against `truth_csv` (every navigating/dead_reckoning row).
pub fn score_csv(estimates_csv: &Path, truth_csv: &Path) -> anyhow::Result<ScoreReport> {
    score_csv_with(estimates_csv, truth_csv, &ScoreOptions::default())
}

/// Score with a time window (see [`ScoreOptions`]).
pub fn score_csv_with(
    estimates_csv: &Path,
    truth_csv: &Path,
    opts: &ScoreOptions,
) -> anyhow::Result<ScoreReport> {
    let truth = read_truth(truth_csv)?;
    let origin = truth[0][0].geo;
    let t = Table::read(estimates_csv)?;
    let c_time = t.col("time_usec")?;
    let c_state = t.col("state")?;
    let opt = |n: &str| t.opt_col(n);
    let c_geo = [opt("lat_deg"), opt("lon_deg"), opt("alt_m")];
    let c_vel = [opt("vn"), opt("ve"), opt("vd")];
    let c_q = [opt("qw"), opt("qx"), opt("qy"), opt("qz")];
    let c_eul = [opt("roll_deg"), opt("pitch_deg"), opt("yaw_deg")];
    let sig: Vec<Option<usize>> = [
        "pos_std_n",
        "pos_std_e",
        "pos_std_d",
        "vel_std_n",
        "vel_std_e",
        "vel_std_d",
        "roll_std_deg",
        "pitch_std_deg",
        "yaw_std_deg",
    ]
    .iter()
    .map(|n| opt(n))
    .collect();
    let get = |r: &[String], c: Option<usize>| c.and_then(|c| num(r, c));

    let mut rows = vec![];
    for (r, line) in t.rows.iter().zip(&t.lines) {
        let Some(time) = num(r, c_time) else {
            bail!("{}:{line}: empty or bad time_usec", t.path);
        };
        rows.push((time as u64, r));
    }
    let total = rows.len() as u64;
    let t_first = rows.first().map_or(0, |r| r.0);
    let epochs = split_epochs(rows, |r| r.0);

    let (mut tilt, mut yaw, mut vel, mut vel_v, mut pos_h, mut pos_v) = (
        Acc::default(),
        Acc::default(),
        Acc::default(),
        Acc::default(),
        Acc::default(),
        Acc::default(),
    );
    let (mut in3, mut n3, mut max_sig) = (0u64, 0u64, 0.0f64);
    let mut inside = [0u64; 9];
    let mut counted = [0u64; 9];
    let (mut scored, mut unmatched) = (0u64, 0u64);
    let mut first_scored = None;
    for (ei, epoch) in epochs.iter().enumerate() {
        for (time, r) in epoch {
            let state = r.get(c_state).map(String::as_str).unwrap_or("");
            if state != "navigating" && state != "dead_reckoning" {
                continue;
            }
            let windowed = opts.from_time_usec.is_some() || opts.to_time_usec.is_some();
            if windowed
                && (ei > 0
                    || opts.from_time_usec.is_some_and(|f| *time < f)
                    || opts.to_time_usec.is_some_and(|t| *time >= t))
            {
                continue;
            }
            let Some(tr) = truth.get(ei).and_then(|e| interp(e, *time)) else {
                unmatched += 1;
                continue;
            };
            scored += 1;
            if ei == 0 {
                first_scored.get_or_insert(*time);
            }
            let mut err = [f64::NAN; 9];
            if let [Some(la), Some(lo), Some(al)] = c_geo.map(|c| get(r, c)) {
                let p_est = origin.ned_of(&Geodetic::from_deg(la, lo, al));
                let p_true = origin.ned_of(&tr.geo);
                let e = p_est - p_true;
                pos_h.add(e.xy().norm());
                pos_v.add(e.z);
                err[0] = e.x;
                err[1] = e.y;
                err[2] = e.z;
            }
            if let [Some(n), Some(e), Some(d)] = c_vel.map(|c| get(r, c)) {
                let ev = Vector3::new(n, e, d) - tr.vel;
                vel.add(ev.norm());
                vel_v.add(ev.z);
                err[3] = ev.x;
                err[4] = ev.y;
                err[5] = ev.z;
            }
            if let [Some(w), Some(x), Some(y), Some(z)] = c_q.map(|c| get(r, c)) {
                let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
                let (te, ye) = attitude_errors_deg(&tr.q, &q);
                tilt.add(te);
                yaw.add(ye);
                let (ro, pi, ya) = q.euler_angles();
                err[6] = wrap_deg(ro.to_degrees() - tr.euler_deg.x);
                err[7] = wrap_deg(pi.to_degrees() - tr.euler_deg.y);
                err[8] = wrap_deg(ya.to_degrees() - tr.euler_deg.z);
            } else if let [Some(ro), Some(pi), Some(ya)] = c_eul.map(|c| get(r, c)) {
                let q = UnitQuaternion::from_euler_angles(
                    ro.to_radians(),
                    pi.to_radians(),
                    ya.to_radians(),
                );
                let (te, ye) = attitude_errors_deg(&tr.q, &q);
                tilt.add(te);
                yaw.add(ye);
                err[6] = wrap_deg(ro - tr.euler_deg.x);
                err[7] = wrap_deg(pi - tr.euler_deg.y);
                err[8] = wrap_deg(ya - tr.euler_deg.z);
            }
            if let (Some(sn), Some(se)) = (get(r, sig[0]), get(r, sig[1]))
                && err[0].is_finite()
                && sn > 0.0
                && se > 0.0
            {
                let worst = (err[0].abs() / sn).max(err[1].abs() / se);
                max_sig = max_sig.max(worst);
                n3 += 1;
                if worst <= 3.0 {
                    in3 += 1;
                }
            }
            for k in 0..9 {
                if let Some(s) = get(r, sig[k])
                    && err[k].is_finite()
                {
                    counted[k] += 1;
                    if err[k].abs() <= 2.0 * s {
                        inside[k] += 1;
                    }
                }
            }
        }
    }
    let mut within = [f64::NAN; 9];
    for k in 0..9 {
        if counted[k] > 0 {
            within[k] = inside[k] as f64 / counted[k] as f64;
        }
    }
    Ok(ScoreReport {
        rows_total: total,
        rows_scored: scored,
        rows_unmatched: unmatched,
        first_scored_s: first_scored.map_or(f64::NAN, |f| f.saturating_sub(t_first) as f64 * 1e-6),
        tilt_rms_deg: tilt.rms(),
        tilt_max_deg: tilt.max,
        yaw_rms_deg: yaw.rms(),
        vel_rms_mps: vel.rms(),
        vel_vert_rms_mps: vel_v.rms(),
        pos_h_rms_m: pos_h.rms(),
        pos_h_max_m: pos_h.max,
        pos_v_rms_m: pos_v.rms(),
        within_2sigma: within,
        within_2sigma_all: {
            let (i, c): (u64, u64) = (inside.iter().sum(), counted.iter().sum());
            if c == 0 {
                f64::NAN
            } else {
                i as f64 / c as f64
            }
        },
        within_3sigma_pos_h: if n3 == 0 {
            f64::NAN
        } else {
            in3 as f64 / n3 as f64
        },
        max_pos_h_sigmas: if n3 == 0 { f64::NAN } else { max_sig },
    })
}

impl fmt::Display for ScoreReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "scored {} of {} rows (navigating/dead_reckoning; {} unmatched), from {:.1} s",
            self.rows_scored, self.rows_total, self.rows_unmatched, self.first_scored_s
        )?;
        writeln!(f, "{:<28} {:>10}", "figure", "value")?;
        let rows = [
            ("tilt RMS (deg)", self.tilt_rms_deg),
            ("tilt max (deg)", self.tilt_max_deg),
            ("yaw RMS (deg)", self.yaw_rms_deg),
            ("velocity RMS 3D (m/s)", self.vel_rms_mps),
            ("velocity RMS vertical (m/s)", self.vel_vert_rms_mps),
            ("position RMS horizontal (m)", self.pos_h_rms_m),
            ("position max horizontal (m)", self.pos_h_max_m),
            ("position RMS vertical (m)", self.pos_v_rms_m),
        ];
        for (n, v) in rows {
            writeln!(f, "{n:<28} {v:>10.3}")?;
        }
        writeln!(f, "{:<28} {:>10}", "inside 2σ", "fraction")?;
        for (n, v) in SIGMA_NAMES.iter().zip(self.within_2sigma) {
            if v.is_nan() {
                writeln!(f, "{n:<28} {:>10}", "—")?;
            } else {
                writeln!(f, "{n:<28} {:>9.1}%", v * 100.0)?;
            }
        }
        if !self.within_3sigma_pos_h.is_nan() {
            writeln!(
                f,
                "{:<28} {:>9.1}% (worst {:.2}σ)",
                "horizontal position in 3σ",
                self.within_3sigma_pos_h * 100.0,
                self.max_pos_h_sigmas
            )?;
        }
        if !self.within_2sigma_all.is_nan() {
            writeln!(
                f,
                "{:<28} {:>9.1}%",
                "all components",
                self.within_2sigma_all * 100.0
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Flavour;

    /// A perfect "estimate" derived from the truth scores zero; an offset
    /// estimator origin changes nothing (lat/lon are compared, not x/y/z); a
    /// known error is measured; σ columns give the expected consistency.
    #[test]
    fn scores_a_synthetic_estimate() {
        let dir = std::env::temp_dir().join(format!("mavnav-sitl-score-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut sc = crate::Scenario::load("figure8").unwrap();
        sc.duration_s = Some(40.0);
        let (tlog, truth) = (dir.join("a.tlog"), dir.join("truth.csv"));
        crate::record(&sc, Flavour::Px4, &tlog, &truth).unwrap();
        let text = std::fs::read_to_string(&truth).unwrap();
        let mut est = String::from(
            "time_usec,state,lat_deg,lon_deg,alt_m,x_m,y_m,z_m,vn,ve,vd,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg,gyro_bias_x,gyro_bias_y,gyro_bias_z,accel_bias_x,accel_bias_y,accel_bias_z,pos_std_n,pos_std_e,pos_std_d,vel_std_n,vel_std_e,vel_std_d,roll_std_deg,pitch_std_deg,yaw_std_deg\n",
        );
        for (i, l) in text.lines().skip(1).enumerate() {
            let c: Vec<&str> = l.split(',').collect();
            let state = if i < 1000 { "aligning" } else { "navigating" };
            // Velocity north off by 0.1 m/s; σ 0.05 → never inside 2σ; other σ generous.
            let vn: f64 = c[7].parse::<f64>().unwrap() + 0.1;
            est.push_str(&format!(
                "{},{state},{},{},{},{},{},{},{vn},{},{},{},{},{},{},{},{},{},,,,,,,1,1,1,0.04,1,1,1,1,1\n",
                c[0], c[1], c[2], c[3], 100.0, 200.0, 0.0, c[8], c[9], c[10], c[11], c[12], c[13], c[14], c[15], c[16]
            ));
        }
        let est_path = dir.join("est.csv");
        std::fs::write(&est_path, est).unwrap();
        let r = score_csv(&est_path, &truth).unwrap();
        assert_eq!(r.rows_scored, 40 * 200 + 1 - 1000);
        assert!(r.tilt_rms_deg < 1e-4 && r.yaw_rms_deg < 1e-4, "{r}");
        assert!(r.pos_h_rms_m < 0.01 && r.pos_v_rms_m < 0.01, "{r}");
        assert!((r.vel_rms_mps - 0.1).abs() < 1e-6, "{r}");
        assert_eq!(r.within_2sigma[3], 0.0);
        assert_eq!(r.within_2sigma[0], 1.0);
        assert!((r.within_2sigma_all - 8.0 / 9.0).abs() < 1e-9);
        assert_eq!(r.within_3sigma_pos_h, 1.0);
        // A window: only rows from 20 s of boot time on.
        let boot0 = sc.boot_time_us(0.0);
        let w = score_csv_with(
            &est_path,
            &truth,
            &ScoreOptions {
                from_time_usec: Some(boot0 + 20_000_000),
                to_time_usec: Some(boot0 + 30_000_000),
            },
        )
        .unwrap();
        assert_eq!(w.rows_scored, 10 * 200);
        assert!(r.to_string().contains("inside 2σ"));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn missing_columns_are_named() {
        let dir = std::env::temp_dir().join(format!("mavnav-sitl-score2-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("bad.csv");
        std::fs::write(&p, "time_usec,lat_deg\n1,2\n").unwrap();
        let e = score_csv(&p, &p).unwrap_err().to_string();
        assert!(e.contains("lon_deg") && e.contains("bad.csv"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
