//! `positioning.png`: the figure of a point-to-point run ([`crate::positioning`]), three panels
//! over time:
//! - position: the true y and the reference y_d, m, with the ±1 mm band around each target over
//!   its dwell and the instant each move settled into it (a dot; a cross at the arrival for a
//!   move that never settles);
//! - the error y - y_d, mm, zoomed to ±5 mm (wider if a move's overshoot or steady-state error
//!   needs it; the curve is clipped to the panel), with the ±1 mm band: overshoot and
//!   steady-state error;
//! - the true velocity, mm/s (zoomed to ±[`VELOCITY_ZOOM_MPS`] at most, clipped), with the
//!   stuck threshold ±v_stick and the stick-slip events (triangles), and the LuGre friction
//!   force, N, on the right axis: stick-slip near standstill.

use std::path::{Path, PathBuf};

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{font_available, plot_err};
use crate::positioning::stick_slip::{slip_instants, V_STICK_MPS};
use crate::positioning::{MotionSample, PositioningSummary, SETTLING_BAND_M};
use crate::sim_trace::{OutputError, TraceRow};

/// The velocity panel shows at most ±this, m/s (the stick-slip range; a fast move's peak is
/// clipped).
pub const VELOCITY_ZOOM_MPS: f64 = 0.05;

/// The error panel's half-height at least, mm.
const ERROR_ZOOM_MM: f64 = 5.0;

const POSITION: RGBColor = RGBColor(31, 119, 180);
const REFERENCE: RGBColor = RGBColor(90, 90, 90);
const BAND: RGBColor = RGBColor(44, 160, 44);
const FRICTION: RGBColor = RGBColor(255, 127, 14);
const EVENT: RGBColor = RGBColor(214, 39, 40);

/// Writes `positioning.png` into `dir`.
pub(super) fn write(
    dir: &Path,
    rows: &[TraceRow],
    name: &str,
    figures: &PositioningSummary,
) -> Result<PathBuf, OutputError> {
    let path = dir.join("positioning.png");
    let text = font_available();
    let samples: Vec<MotionSample> = rows
        .iter()
        .map(|r| MotionSample {
            time_s: r.sample.time_s,
            position_m: r.true_position_m,
            velocity_mps: r.true_velocity_mps,
        })
        .collect();
    {
        let root = BitMapBackend::new(&path, (1200, 1100)).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| plot_err(&path)(e.to_string()))?;
        let panels = root.split_evenly((3, 1));
        position_panel(&panels[0], rows, name, figures, text).map_err(plot_err(&path))?;
        error_panel(&panels[1], rows, figures, text).map_err(plot_err(&path))?;
        velocity_panel(&panels[2], rows, &samples, figures, text).map_err(plot_err(&path))?;
        root.present().map_err(|e| plot_err(&path)(e.to_string()))?;
    }
    Ok(path)
}

/// The time axis of the rows, s.
fn time_range(rows: &[TraceRow]) -> (f64, f64) {
    let t0 = rows.first().map_or(0.0, |r| r.sample.time_s);
    let t1 = rows.last().map_or(1.0, |r| r.sample.time_s);
    (t0, if t1 > t0 { t1 } else { t0 + 1.0 })
}

/// `lo..hi` widened by 5 % (and to a finite, non-empty span).
fn padded(lo: f64, hi: f64) -> std::ops::Range<f64> {
    let (lo, hi) = if lo.is_finite() && hi.is_finite() && lo <= hi {
        (lo, hi)
    } else {
        (-1.0, 1.0)
    };
    let pad = ((hi - lo) * 0.05).max(1e-6);
    (lo - pad)..(hi + pad)
}

/// A chart builder on `area` with the house margins, a caption and label areas when `text`.
fn builder<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    caption: &str,
    text: bool,
    right_axis: bool,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    b.margin(12);
    if text {
        b.caption(caption, ("sans-serif", 18))
            .x_label_area_size(40)
            .y_label_area_size(70);
        if right_axis {
            b.right_y_label_area_size(60);
        }
    } else {
        b.x_label_area_size(10).y_label_area_size(10);
    }
    b
}

/// The mesh (and its axis labels when `text`) of a chart.
fn draw_mesh<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    y_label: &str,
    text: bool,
) -> Result<(), String> {
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc("t [s]")
            .y_desc(y_label)
            .label_style(("sans-serif", 14));
    } else {
        mesh.disable_x_axis().disable_y_axis();
    }
    mesh.draw().map_err(|e| e.to_string())
}

/// A legend entry's sample line.
fn legend_line(color: RGBColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
}

/// A legend entry's sample patch.
fn legend_patch(color: RGBAColor) -> impl Fn((i32, i32)) -> Rectangle<(i32, i32)> {
    move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], color.filled())
}

/// Draws the legend of the series drawn so far, when `text`.
macro_rules! legend {
    ($chart:expr, $text:expr) => {
        if $text {
            $chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| e.to_string())?;
        }
    };
}

fn position_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    rows: &[TraceRow],
    name: &str,
    figures: &PositioningSummary,
    text: bool,
) -> Result<(), String> {
    let (t0, t1) = time_range(rows);
    let (lo, hi) = rows
        .iter()
        .flat_map(|r| [r.true_position_m, r.sample.reference.position_m])
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
            (lo.min(y), hi.max(y))
        });
    let caption = format!(
        "{name}: position, {} moves, ±1 mm band, settled (dot) or not (cross)",
        figures.moves
    );
    let mut chart = builder(area, &caption, text, false)
        .build_cartesian_2d(t0..t1, padded(lo, hi))
        .map_err(|e| e.to_string())?;
    draw_mesh(&mut chart, "position [m]", text)?;
    let band = BAND.mix(0.35);
    chart
        .draw_series(figures.each.iter().map(|m| {
            Rectangle::new(
                [
                    (m.arrival_s, m.target_m - SETTLING_BAND_M),
                    (m.dwell_end_s, m.target_m + SETTLING_BAND_M),
                ],
                band.filled(),
            )
        }))
        .map_err(|e| e.to_string())?
        .label("target ±1 mm")
        .legend(legend_patch(band));
    chart
        .draw_series(LineSeries::new(
            rows.iter()
                .map(|r| (r.sample.time_s, r.sample.reference.position_m)),
            REFERENCE.stroke_width(1),
        ))
        .map_err(|e| e.to_string())?
        .label("y_d (reference)")
        .legend(legend_line(REFERENCE));
    chart
        .draw_series(LineSeries::new(
            rows.iter().map(|r| (r.sample.time_s, r.true_position_m)),
            POSITION.stroke_width(1),
        ))
        .map_err(|e| e.to_string())?
        .label("y (true)")
        .legend(legend_line(POSITION));
    let position_at = |t: f64| {
        let k = rows.partition_point(|r| r.sample.time_s < t - 1e-9);
        rows.get(k.min(rows.len().saturating_sub(1)))
            .map_or(0.0, |r| r.true_position_m)
    };
    chart
        .draw_series(figures.each.iter().filter_map(|m| {
            let t = m.arrival_s + m.settling_ms? * 1e-3;
            Some(Circle::new((t, position_at(t)), 5, BAND.filled()))
        }))
        .map_err(|e| e.to_string())?
        .label("settled into ±1 mm")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BAND.filled()));
    chart
        .draw_series(
            figures
                .each
                .iter()
                .filter(|m| m.settling_ms.is_none())
                .map(|m| {
                    let at = (m.arrival_s, position_at(m.arrival_s));
                    Cross::new(at, 6, EVENT.stroke_width(2))
                }),
        )
        .map_err(|e| e.to_string())?
        .label("never settled (at the arrival)")
        .legend(|(x, y)| Cross::new((x + 10, y), 6, EVENT.stroke_width(2)));
    legend!(chart, text);
    Ok(())
}

fn error_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    rows: &[TraceRow],
    figures: &PositioningSummary,
    text: bool,
) -> Result<(), String> {
    let (t0, t1) = time_range(rows);
    let zoom = ERROR_ZOOM_MM.max(
        1.25 * figures
            .max_overshoot_mm
            .max(figures.max_steady_state_error_mm),
    );
    let settling = figures
        .max_settling_ms
        .map_or("never (a move)".to_string(), |ms| format!("{ms:.0} ms"));
    let caption = format!(
        "error (±{zoom:.0} mm shown): max overshoot {:.2} mm, \
         max steady-state error {:.2} mm, max settling {settling}",
        figures.max_overshoot_mm, figures.max_steady_state_error_mm
    );
    let mut chart = builder(area, &caption, text, false)
        .build_cartesian_2d(t0..t1, -zoom..zoom)
        .map_err(|e| e.to_string())?;
    draw_mesh(&mut chart, "y - y_d [mm]", text)?;
    let band_mm = SETTLING_BAND_M * 1e3;
    let band = BAND.mix(0.2);
    chart
        .draw_series([Rectangle::new(
            [(t0, -band_mm), (t1, band_mm)],
            band.filled(),
        )])
        .map_err(|e| e.to_string())?
        .label("±1 mm")
        .legend(legend_patch(band));
    chart
        .draw_series(LineSeries::new(
            rows.iter().map(|r| {
                let e = (r.true_position_m - r.sample.reference.position_m) * 1e3;
                (r.sample.time_s, e.clamp(-zoom, zoom))
            }),
            POSITION.stroke_width(1),
        ))
        .map_err(|e| e.to_string())?
        .label("y - y_d (true)")
        .legend(legend_line(POSITION));
    legend!(chart, text);
    Ok(())
}

fn velocity_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    rows: &[TraceRow],
    samples: &[MotionSample],
    figures: &PositioningSummary,
    text: bool,
) -> Result<(), String> {
    let (t0, t1) = time_range(rows);
    // the scales from the first move's start: the approach to `from_m` before it (the axis
    // starts wherever the plant does) would dwarf the friction near standstill; it is clipped
    let first = figures.each.first().map_or(t0, |m| m.start_s);
    let moving = rows.iter().filter(|r| r.sample.time_s >= first - 1e-9);
    let peak = moving
        .clone()
        .map(|r| r.true_velocity_mps.abs())
        .fold(0.0, f64::max);
    let zoom_mm = 1e3 * peak.clamp(2.0 * V_STICK_MPS, VELOCITY_ZOOM_MPS) * 1.05;
    // symmetric, so that zero velocity and zero friction are one line
    let f_zoom = 1.05 * moving.map(|r| r.friction_n.abs()).fold(1.0, f64::max);
    let stick = &figures.stick_slip;
    let caption = format!(
        "velocity (±{zoom_mm:.0} mm/s shown), friction: {} stick-slip events \
         (max {} a move), stuck off target {:.0} % of the dwells",
        stick.events,
        stick.max_events_per_move,
        stick.mean_stuck_short_fraction * 100.0
    );
    let mut chart = builder(area, &caption, text, true)
        .build_cartesian_2d(t0..t1, -zoom_mm..zoom_mm)
        .map_err(|e| e.to_string())?
        .set_secondary_coord(t0..t1, -f_zoom..f_zoom);
    {
        let mut mesh = chart.configure_mesh();
        if text {
            mesh.x_desc("t [s]")
                .y_desc("velocity [mm/s]")
                .label_style(("sans-serif", 14));
        } else {
            mesh.disable_x_axis().disable_y_axis();
        }
        mesh.draw().map_err(|e| e.to_string())?;
    }
    if text {
        chart
            .configure_secondary_axes()
            .y_desc("friction [N]")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| e.to_string())?;
    }
    let v_stick_mm = V_STICK_MPS * 1e3;
    let band = BAND.mix(0.2);
    chart
        .draw_series([Rectangle::new(
            [(t0, -v_stick_mm), (t1, v_stick_mm)],
            band.filled(),
        )])
        .map_err(|e| e.to_string())?
        .label("stuck: |v| < v_stick")
        .legend(legend_patch(band));
    chart
        .draw_secondary_series(LineSeries::new(
            rows.iter()
                .map(|r| (r.sample.time_s, r.friction_n.clamp(-f_zoom, f_zoom))),
            FRICTION.stroke_width(1),
        ))
        .map_err(|e| e.to_string())?
        .label("friction (right axis) [N]")
        .legend(legend_line(FRICTION));
    chart
        .draw_series(LineSeries::new(
            rows.iter().map(|r| {
                let v = r.true_velocity_mps * 1e3;
                (r.sample.time_s, v.clamp(-zoom_mm, zoom_mm))
            }),
            POSITION.stroke_width(1),
        ))
        .map_err(|e| e.to_string())?
        .label("velocity (true) [mm/s]")
        .legend(legend_line(POSITION));
    let events: Vec<(f64, f64)> = figures
        .each
        .iter()
        .flat_map(|m| slip_instants(m.window().of(samples)))
        .map(|t| {
            let k = samples.partition_point(|s| s.time_s < t - 1e-9);
            let v = samples.get(k).map_or(0.0, |s| s.velocity_mps * 1e3);
            (t, v.clamp(-zoom_mm, zoom_mm))
        })
        .collect();
    chart
        .draw_series(
            events
                .iter()
                .map(|&p| TriangleMarker::new(p, 5, EVENT.filled())),
        )
        .map_err(|e| e.to_string())?
        .label("stick-slip event (the slip)")
        .legend(|(x, y)| TriangleMarker::new((x + 10, y), 5, EVENT.filled()));
    legend!(chart, text);
    Ok(())
}
