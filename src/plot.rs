//! PNG plots of a run, after the paper's figures: figure 7 (edge, desired and actual x relative
//! to the reference against y, back and forth), figure 8 (distance of the desired and the actual
//! path to the edge over time) and, for `edge_servo sweep`, mean edge distance against peak
//! acceleration. Drawn with `plotters`; text needs a system font (fontconfig, e.g. DejaVu).

use std::ops::Range;
use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::metrics::{CycleSample, Metrics};

/// A plot could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("{file}: cannot draw the plot: {reason}")]
pub struct PlotError {
    /// The SVG file being drawn.
    pub file: String,
    /// What plotters or the file system said.
    pub reason: String,
}

fn err(file: &Path) -> impl Fn(String) -> PlotError + '_ {
    move |reason| PlotError {
        file: file.display().to_string(),
        reason,
    }
}

fn range(values: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = (hi - lo).max(1e-9);
    (lo - pad * span, hi + pad * span)
}

const GREEN: RGBColor = RGBColor(0, 150, 0);

/// The chart of every plot: `root` filled white, a caption, a labelled mesh over `x` and `y`.
fn chart<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    title: &str,
    (x, y): (Range<f64>, Range<f64>),
    (x_desc, y_desc): (&str, &str),
    e: &impl Fn(String) -> PlotError,
) -> Result<
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    PlotError,
> {
    root.fill(&WHITE).map_err(|x| e(x.to_string()))?;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)
        .map_err(|x| e(x.to_string()))?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .draw()
        .map_err(|x| e(x.to_string()))?;
    Ok(chart)
}

/// Figure 7: x of the edge (red), the desired (black) and the actual path (dashed green),
/// relative to the reference [mm], against y [m], every pass on top of each other.
pub fn figure7(file: &Path, trace: &[CycleSample], title: &str) -> Result<(), PlotError> {
    let e = err(file);
    let moving: Vec<&CycleSample> = trace.iter().filter(|s| s.moving).collect();
    let rel = |x: f64, s: &CycleSample| (x - s.reference[0]) * 1e3;
    let edge: Vec<(f64, f64)> = moving
        .iter()
        .filter_map(|s| s.edge_at_reference.map(|x| (s.reference[1], rel(x, s))))
        .collect();
    let desired: Vec<(f64, f64)> = moving
        .iter()
        .map(|s| (s.desired[1], rel(s.desired[0], s)))
        .collect();
    let actual: Vec<(f64, f64)> = moving
        .iter()
        .map(|s| (s.actual[1], rel(s.actual[0], s)))
        .collect();
    let (y0, y1) = range(desired.iter().chain(&edge).map(|p| p.0), 0.02);
    let (x0, x1) = range(
        desired.iter().chain(&edge).chain(&actual).map(|p| p.1),
        0.08,
    );

    let root = BitMapBackend::new(file, (1000, 600)).into_drawing_area();
    let mut chart = chart(
        &root,
        title,
        (y0..y1, x0..x1),
        ("y [m]", "x relative to the reference [mm]"),
        &e,
    )?;
    // Draw pass by pass so the back and forth lines do not join at the reversals.
    let passes = split_passes(&moving);
    for (i, pass) in passes.iter().enumerate() {
        let pts = |f: &dyn Fn(&CycleSample) -> Option<(f64, f64)>| -> Vec<(f64, f64)> {
            pass.iter().filter_map(|s| f(s)).collect()
        };
        let e_pts = pts(&|s| s.edge_at_reference.map(|x| (s.reference[1], rel(x, s))));
        let d_pts = pts(&|s| Some((s.desired[1], rel(s.desired[0], s))));
        let a_pts = pts(&|s| Some((s.actual[1], rel(s.actual[0], s))));
        let series = chart
            .draw_series(LineSeries::new(e_pts, RED.stroke_width(2)))
            .map_err(|x| e(x.to_string()))?;
        if i == 0 {
            series
                .label("edge")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(2)));
        }
        let series = chart
            .draw_series(LineSeries::new(d_pts, BLACK))
            .map_err(|x| e(x.to_string()))?;
        if i == 0 {
            series
                .label("desired")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        }
        let series = chart
            .draw_series(DashedLineSeries::new(a_pts, 6, 4, GREEN.into()))
            .map_err(|x| e(x.to_string()))?;
        if i == 0 {
            series
                .label("actual")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN));
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|x| e(x.to_string()))?;
    root.present().map_err(|x| e(x.to_string()))
}

/// Splits the moving samples into passes at the reversals of the reference's y direction.
fn split_passes<'a>(samples: &[&'a CycleSample]) -> Vec<Vec<&'a CycleSample>> {
    let mut passes: Vec<Vec<&CycleSample>> = vec![Vec::new()];
    let mut dir = 0.0_f64;
    for w in samples.windows(2) {
        let d = w[1].reference[1] - w[0].reference[1];
        if d.abs() > 1e-12 {
            if dir != 0.0 && d.signum() != dir {
                passes.push(Vec::new());
            }
            dir = d.signum();
        }
        passes.last_mut().expect("one pass").push(w[1]);
    }
    passes
}

/// Figure 8: distance of the desired (black) and the actual (dashed green) tool to the edge
/// along x [mm] over time [s].
pub fn figure8(file: &Path, trace: &[CycleSample], title: &str) -> Result<(), PlotError> {
    let e = err(file);
    let desired: Vec<(f64, f64)> = trace
        .iter()
        .filter(|s| s.moving)
        .filter_map(|s| s.edge_at_desired.map(|x| (s.t, (s.desired[0] - x) * 1e3)))
        .collect();
    let actual: Vec<(f64, f64)> = trace
        .iter()
        .filter(|s| s.moving)
        .filter_map(|s| s.edge_at_actual.map(|x| (s.t, (s.actual[0] - x) * 1e3)))
        .collect();
    let (t0, t1) = range(desired.iter().map(|p| p.0), 0.0);
    let (v0, v1) = range(desired.iter().chain(&actual).map(|p| p.1), 0.08);
    let root = BitMapBackend::new(file, (1000, 500)).into_drawing_area();
    let mut chart = chart(
        &root,
        title,
        (t0..t1, v0..v1),
        ("t [s]", "distance to the edge along x [mm]"),
        &e,
    )?;
    chart
        .draw_series(LineSeries::new(desired, BLACK))
        .map_err(|x| e(x.to_string()))?
        .label("desired")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    chart
        .draw_series(DashedLineSeries::new(actual, 6, 4, GREEN.into()))
        .map_err(|x| e(x.to_string()))?
        .label("actual")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|x| e(x.to_string()))?;
    root.present().map_err(|x| e(x.to_string()))
}

/// Mean distance of the actual path to the edge [mm] against the peak desired acceleration
/// [m/s^2], one labelled point per run, with a fixed acceleration limit as a vertical line if
/// there is one.
pub fn tradeoff(
    file: &Path,
    runs: &[Metrics],
    limit: Option<f64>,
    title: &str,
) -> Result<(), PlotError> {
    let e = err(file);
    let pts: Vec<(f64, f64, String)> = runs
        .iter()
        .map(|m| {
            (
                m.peak_cartesian_accel_desired_x_mps2,
                m.mean_edge_distance_actual_m * 1e3,
                match m.method.parse() {
                    Ok(method) => crate::sweep::label(method, m.d, m.m),
                    Err(_) => format!("{} D={} M={}", m.method, m.d, m.m),
                },
            )
        })
        .collect();
    let (a0, a1) = range(pts.iter().map(|p| p.0).chain([0.0]).chain(limit), 0.1);
    let (d0, d1) = range(pts.iter().map(|p| p.1).chain([0.0]), 0.1);
    let root = BitMapBackend::new(file, (1000, 650)).into_drawing_area();
    let mut chart = chart(
        &root,
        title,
        (a0.max(0.0)..a1, d0.max(0.0)..d1),
        (
            "peak desired acceleration along x [m/s^2]",
            "mean distance of the actual path to the edge [mm]",
        ),
        &e,
    )?;
    if let Some(limit) = limit {
        chart
            .draw_series(LineSeries::new(
                vec![(limit, d0.max(0.0)), (limit, d1)],
                RED,
            ))
            .map_err(|x| e(x.to_string()))?
            .label("acceleration limit")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    }
    chart
        .draw_series(pts.iter().map(|(a, d, label)| {
            EmptyElement::at((*a, *d))
                + Circle::new((0, 0), 4, BLACK.filled())
                + Text::new(label.clone(), (6, -12), ("sans-serif", 13))
        }))
        .map_err(|x| e(x.to_string()))?;
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|x| e(x.to_string()))?;
    root.present().map_err(|x| e(x.to_string()))
}
