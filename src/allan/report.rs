//! Writers of an [`AllanReport`]: the curve as CSV, the fitted terms as JSON
//! (the exact shape `mavnav allan --json` promises), the `[imu]` config
//! section, and a human summary. All output is deterministic (fixed order,
//! no clock).

use std::fmt::Write as _;

use super::analysis::AllanReport;
use super::fit::{ChannelFit, Term};
use super::sensor::AllanSensor;
use crate::noise::ImuNoise;

/// CSV: `tau_s`, one ADEV column per channel (`gyro_x_radps`, …), `n_clusters`
/// (the number of overlapping terms behind the point).
pub fn write_csv<W: std::io::Write>(report: &AllanReport, out: W) -> Result<(), csv::Error> {
    let mut w = csv::Writer::from_writer(out);
    let mut header = vec!["tau_s".to_string()];
    for g in report.sensor.groups() {
        for a in g.axes {
            header.push(format!("{}_{}_{}", g.name, a, g.suffix));
        }
    }
    header.push("n_clusters".to_string());
    w.write_record(&header)?;
    for p in &report.curve {
        let mut row = vec![fmt_num(p.tau_s)];
        row.extend(p.adev.iter().map(|v| fmt_num(*v)));
        row.push(p.n_terms.to_string());
        w.write_record(&row)?;
    }
    w.flush()?;
    Ok(())
}

fn fmt_num(v: f64) -> String {
    format!("{v:.9e}")
}

fn json_num(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => {
            serde_json::to_string(&x).unwrap_or_else(|_| "null".to_string())
        }
        _ => "null".to_string(),
    }
}

/// The fitted terms in SI, exactly
/// `{"gyro": {"x": {"white_noise": N, "bias_instability": B, "random_walk": K}, …}, "accel": {…}}`
/// (for `--sensor mag`: `{"mag": {…}}`, baro: `{"baro": {"pressure": {…}}}`).
/// A channel whose curve could not be fitted has `null` terms.
pub fn to_json(report: &AllanReport) -> String {
    let mut s = String::from("{");
    let mut i = 0;
    for (gi, g) in report.sensor.groups().iter().enumerate() {
        if gi > 0 {
            s.push_str(", ");
        }
        let _ = write!(s, "\"{}\": {{", g.name);
        for (ai, a) in g.axes.iter().enumerate() {
            if ai > 0 {
                s.push_str(", ");
            }
            let f = report.fits.get(i).and_then(|f| f.as_ref());
            let _ = write!(
                s,
                "\"{a}\": {{\"white_noise\": {}, \"bias_instability\": {}, \"random_walk\": {}}}",
                json_num(f.map(|f| f.white_noise.value)),
                json_num(f.map(|f| f.bias_instability.value)),
                json_num(f.map(|f| f.random_walk.value)),
            );
            i += 1;
        }
        s.push('}');
    }
    s.push('}');
    s
}

/// The four `[imu]` keys from an IMU report: per sensor, the largest value
/// over the three axes (the filter should not trust the best axis). A random
/// walk the record was too short to show (fitted as 0) is replaced by its 1σ
/// upper bound, so the filter still lets the bias move. `None` for non-IMU
/// reports or when an axis has no fit.
pub fn imu_noise(report: &AllanReport) -> Option<ImuNoise> {
    if report.sensor != AllanSensor::Imu {
        return None;
    }
    let worst = |group: &str, pick: fn(&ChannelFit) -> f64| -> Option<f64> {
        let mut m: f64 = 0.0;
        for a in ["x", "y", "z"] {
            m = m.max(pick(report.fit(group, a)?));
        }
        Some(m)
    };
    let n = |f: &ChannelFit| f.white_noise.value;
    let k = |f: &ChannelFit| walk_or_bound(&f.random_walk);
    Some(ImuNoise {
        gyro_noise_density: worst("gyro", n)?,
        gyro_bias_random_walk: worst("gyro", k)?,
        accel_noise_density: worst("accel", n)?,
        accel_bias_random_walk: worst("accel", k)?,
    })
}

fn walk_or_bound(t: &Term) -> f64 {
    if t.value > 0.0 { t.value } else { t.sigma }
}

/// The `[imu]` section ready to paste, with comments saying where it came from.
pub fn imu_config_section(report: &AllanReport) -> Option<String> {
    let imu = imu_noise(report)?;
    let mut notes = vec![format!(
        "mavnav allan: {:.0} s static record at {:.1} Hz; largest of the three axes",
        report.duration_s, report.rate_hz
    )];
    for g in ["gyro", "accel"] {
        let unobserved = ["x", "y", "z"]
            .iter()
            .filter(|a| report.fit(g, a).is_some_and(|f| f.random_walk.value <= 0.0))
            .count();
        if unobserved > 0 {
            notes.push(format!(
                "{g}: no rate random walk visible on {unobserved} axis/axes within τ ≤ {:.0} s: 1σ upper bound used",
                report.curve.last().map(|p| p.tau_s).unwrap_or(0.0)
            ));
        }
    }
    Some(imu.to_toml_section(&notes))
}

fn fmt_term(t: &Term, unit: &str) -> String {
    let range = match t.tau_range_s {
        Some((lo, hi)) => format!("τ {lo:.3}–{hi:.1} s"),
        None => "not dominant anywhere".to_string(),
    };
    format!("{:.4e} ± {:.1e} {unit} ({range})", t.value, t.sigma)
}

/// A human summary: record, timing, and per axis the three terms with their
/// uncertainty and τ range.
pub fn summary(report: &AllanReport) -> String {
    let mut s = String::new();
    let t = &report.timing;
    let _ = writeln!(
        s,
        "{}: {} samples, {:.1} s at {:.2} Hz; τ {:.4}–{:.1} s over {} octaves; phase ring {:.1} MiB",
        report.sensor.kind().name(),
        t.samples,
        report.duration_s,
        report.rate_hz,
        report.curve.first().map(|p| p.tau_s).unwrap_or(0.0),
        report.curve.last().map(|p| p.tau_s).unwrap_or(0.0),
        report.curve.len(),
        report.memory_bytes as f64 / (1024.0 * 1024.0)
    );
    let _ = writeln!(
        s,
        "sampling: {} gaps ({} samples filled, {} segment breaks, longest {:.3} s at {:.1} s), {} irregular intervals, {} not advancing, {} reboots",
        t.gaps,
        t.filled_samples,
        t.segment_breaks,
        t.largest_gap_s,
        t.largest_gap_at_s,
        t.irregular,
        t.not_advancing,
        t.reboots
    );
    if t.samples > 0 && t.irregular * 10 > t.samples {
        let _ = writeln!(
            s,
            "WARNING: {:.0} % of the intervals differ from 1/{:.2} Hz by more than 25 %: \
             the rate is wrong or the stream is uneven, and the curve's τ axis is not to be trusted \
             (pass the true rate, or record over a better link)",
            100.0 * t.irregular as f64 / t.samples as f64,
            report.rate_hz
        );
    }
    let mut i = 0;
    for g in report.sensor.groups() {
        for a in g.axes {
            match report.fits.get(i).and_then(|f| f.as_ref()) {
                Some(f) => {
                    let _ = writeln!(s, "{}.{a}:", g.name);
                    if f.quantization.value > 0.0 {
                        let _ = writeln!(
                            s,
                            "  quantization     Q = {}",
                            fmt_term(&f.quantization, &format!("{}·s", g.unit))
                        );
                    }
                    let _ = writeln!(
                        s,
                        "  white noise      N = {}",
                        fmt_term(&f.white_noise, &format!("{}/√Hz", g.unit))
                    );
                    let _ = writeln!(
                        s,
                        "  bias instability B = {}",
                        fmt_term(&f.bias_instability, g.unit)
                    );
                    let _ = writeln!(
                        s,
                        "                     (curve minimum {:.4e} {} at τ = {:.1} s, σ_min/0.664 = {:.4e})",
                        f.sigma_min,
                        g.unit,
                        f.tau_min_s,
                        f.sigma_min / super::fit::FLICKER_FLOOR
                    );
                    let _ = writeln!(
                        s,
                        "  rate random walk K = {}",
                        fmt_term(&f.random_walk, &format!("{}/√s", g.unit))
                    );
                    let _ = writeln!(
                        s,
                        "  fit over τ {:.4}–{:.1} s, reduced χ² {:.2}",
                        f.fit_range_s.0, f.fit_range_s.1, f.reduced_chi2
                    );
                }
                None => {
                    let _ = writeln!(s, "{}.{a}: too few octaves to fit", g.name);
                }
            }
            i += 1;
        }
    }
    s
}

/// Write `allan_<sensor>.csv` and `allan_<sensor>.svg` into `dir` (created
/// if missing); returns the paths written. Errors name the file.
pub fn write_outputs(
    report: &AllanReport,
    dir: &std::path::Path,
) -> Result<Vec<std::path::PathBuf>, String> {
    std::fs::create_dir_all(dir)
        .map_err(|e| format!("cannot create output folder {}: {e}", dir.display()))?;
    let name = report.sensor.kind().name();
    let csv_path = dir.join(format!("allan_{name}.csv"));
    let file = std::fs::File::create(&csv_path)
        .map_err(|e| format!("cannot write {}: {e}", csv_path.display()))?;
    write_csv(report, std::io::BufWriter::new(file))
        .map_err(|e| format!("cannot write {}: {e}", csv_path.display()))?;
    let svg_path = dir.join(format!("allan_{name}.svg"));
    let svg = super::plot::render_svg(report)
        .map_err(|e| format!("cannot draw {}: {e}", svg_path.display()))?;
    std::fs::write(&svg_path, svg)
        .map_err(|e| format!("cannot write {}: {e}", svg_path.display()))?;
    Ok(vec![csv_path, svg_path])
}
