//! The log-log Allan deviation plot (SVG), one figure per channel group, with
//! the fitted −½ (white noise), flat (0.664·B) and +½ (rate random walk)
//! lines dashed over the measured points.

use plotters::prelude::*;

use super::analysis::AllanReport;
use super::fit::FLICKER_FLOOR;

const COLORS: [RGBColor; 3] = [
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
];

/// Render the report as SVG text: one panel per group (gyro above accel).
pub fn render_svg(report: &AllanReport) -> Result<String, String> {
    let groups = report.sensor.groups();
    let mut svg = String::new();
    {
        let height = 420 * groups.len() as u32;
        let root = SVGBackend::with_string(&mut svg, (900, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let panels = root.split_evenly((groups.len(), 1));
        let mut ch0 = 0;
        for (g, area) in groups.iter().zip(panels.iter()) {
            draw_group(report, g, ch0, area).map_err(|e| e.to_string())?;
            ch0 += g.axes.len();
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

fn draw_group<DB: DrawingBackend>(
    report: &AllanReport,
    g: &super::sensor::Group,
    ch0: usize,
    area: &DrawingArea<DB, plotters::coord::Shift>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let curve = &report.curve;
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for p in curve {
        for v in &p.adev[ch0..ch0 + g.axes.len()] {
            if *v > 0.0 && v.is_finite() {
                lo = lo.min(*v);
                hi = hi.max(*v);
            }
        }
    }
    if !(lo.is_finite() && hi > 0.0) {
        lo = 1e-6;
        hi = 1.0;
    }
    let t0 = curve.first().map(|p| p.tau_s).unwrap_or(1e-3);
    let t1 = curve.last().map(|p| p.tau_s).unwrap_or(1.0).max(t0 * 2.0);
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!(
                "{} Allan deviation ({:.0} s at {:.0} Hz)",
                g.name, report.duration_s, report.rate_hz
            ),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(
            (t0 / 1.5..t1 * 1.5).log_scale(),
            (lo / 2.0..hi * 2.0).log_scale(),
        )?;
    chart
        .configure_mesh()
        .x_desc("τ (s)")
        .y_desc(format!("σ(τ) ({})", g.unit))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .x_label_formatter(&|v| format!("{v:.0e}"))
        .y_label_formatter(&|v| format!("{v:.0e}"))
        .draw()?;
    for (j, axis) in g.axes.iter().enumerate() {
        let c = ch0 + j;
        let color = COLORS[j % COLORS.len()];
        let pts: Vec<(f64, f64)> = curve
            .iter()
            .map(|p| (p.tau_s, p.adev[c]))
            .filter(|(_, v)| *v > 0.0)
            .collect();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))?
            .label(format!("{}.{axis}", g.name))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart.draw_series(
            pts.iter()
                .map(|&(x, y)| Circle::new((x, y), 3, color.filled())),
        )?;
        if let Some(Some(f)) = report.fits.get(c) {
            let n = f.white_noise.value;
            let b = f.bias_instability.value * FLICKER_FLOOR;
            let k = f.random_walk.value;
            let line = |mk: &dyn Fn(f64) -> f64| -> Vec<(f64, f64)> {
                (0..=40)
                    .map(|i| {
                        let t = t0 * (t1 / t0).powf(i as f64 / 40.0);
                        (t, mk(t))
                    })
                    .filter(|(_, v)| *v >= lo / 2.0 && *v <= hi * 2.0)
                    .collect()
            };
            let dashed = color.mix(0.6).stroke_width(1);
            let q = f.quantization.value;
            if q > 0.0 {
                let line_q = line(&|t| 3f64.sqrt() * q / t);
                chart.draw_series(DashedLineSeries::new(line_q, 6, 4, dashed))?;
            }
            if n > 0.0 {
                chart.draw_series(DashedLineSeries::new(line(&|t| n / t.sqrt()), 6, 4, dashed))?;
            }
            if b > 0.0 {
                chart.draw_series(DashedLineSeries::new(line(&|_| b), 6, 4, dashed))?;
            }
            if k > 0.0 {
                chart.draw_series(DashedLineSeries::new(
                    line(&|t| k * (t / 3.0).sqrt()),
                    6,
                    4,
                    dashed,
                ))?;
            }
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}
