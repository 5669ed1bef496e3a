//! PNG plots of a simulation in the style of the paper's figures 3-8: tracking error, the
//! normalized valve signal, and Q_hat/Q of the four flow maxima (the first 50 ms and the whole
//! run), and for a point-to-point run `positioning.png` (position against the ±1 mm bands,
//! the zoomed error, velocity and friction near standstill: module `positioning`). Drawn with
//! `plotters` into bitmaps; text uses a TTF font loaded at run time ([`FONT_PATHS`],
//! fonts-dejavu-core) through plotters' `ab_glyph` feature, so no system font library is
//! needed; without a font the plots are drawn without text.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::prelude::*;

use crate::sim_trace::{OutputError, Summary, TraceRow};

mod positioning;

/// Where the font is looked for, in order.
pub const FONT_PATHS: [&str; 2] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Loads and registers the font once; whether text can be drawn.
fn font_available() -> bool {
    static AVAILABLE: OnceLock<bool> = OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        for path in FONT_PATHS {
            if let Ok(bytes) = std::fs::read(path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        tracing::warn!("no TTF font found in {FONT_PATHS:?}: plots are drawn without text");
        false
    })
}

/// One line of a chart.
pub(crate) struct Series<'a> {
    pub label: &'a str,
    pub color: RGBColor,
    pub points: Vec<(f64, f64)>,
}

/// Writes one chart of `series` as a `width` x `height` PNG at `path`.
pub(crate) fn write_chart(
    path: &Path,
    (width, height): (u32, u32),
    title: &str,
    (x_label, y_label): (&str, &str),
    series: &[Series<'_>],
) -> Result<PathBuf, OutputError> {
    let text = font_available();
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE)
        .map_err(|e| plot_err(path)(e.to_string()))?;
    draw_chart(&root, title, x_label, y_label, series, text).map_err(plot_err(path))?;
    root.present().map_err(|e| plot_err(path)(e.to_string()))?;
    Ok(path.to_path_buf())
}

fn plot_err(path: &Path) -> impl Fn(String) -> OutputError + '_ {
    move |message| OutputError::Plot {
        path: path.to_path_buf(),
        message,
    }
}

/// Draws one chart into `area`.
fn draw_chart<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series<'_>],
    text: bool,
) -> Result<(), String> {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for s in series {
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, -1.0, 1.0);
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let mut builder = ChartBuilder::on(area);
    builder.margin(12);
    if text {
        builder
            .caption(title, ("sans-serif", 20))
            .x_label_area_size(40)
            .y_label_area_size(70);
    } else {
        builder.x_label_area_size(10).y_label_area_size(10);
    }
    let mut chart = builder
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    let mut mesh = chart.configure_mesh();
    if text {
        mesh.x_desc(x_label)
            .y_desc(y_label)
            .label_style(("sans-serif", 14));
    } else {
        mesh.disable_x_axis().disable_y_axis();
    }
    mesh.draw().map_err(|e| e.to_string())?;
    for s in series {
        let drawn = chart
            .draw_series(LineSeries::new(
                s.points.iter().copied(),
                s.color.stroke_width(1),
            ))
            .map_err(|e| e.to_string())?;
        if text {
            let color = s.color;
            drawn
                .label(s.label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
    }
    if text && series.len() > 1 {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}

const Q_COLORS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
];
const Q_LABELS: [&str; 4] = [
    "Q1^1 (fill 1)",
    "Q1^2 (exhaust 1)",
    "Q2^1 (fill 2)",
    "Q2^2 (exhaust 2)",
];

/// Writes `tracking_error.png`, `valve_command.png` and `q_hat.png` into `dir`, and
/// `positioning.png` when the summary has positioning figures (a point-to-point run).
pub fn write_plots(
    dir: &Path,
    rows: &[TraceRow],
    summary: &Summary,
) -> Result<Vec<PathBuf>, OutputError> {
    let text = font_available();
    let name = &summary.scenario;
    let mut written = Vec::new();

    let path = dir.join("tracking_error.png");
    {
        let root = BitMapBackend::new(&path, (1000, 500)).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| plot_err(&path)(e.to_string()))?;
        let series = [Series {
            label: "y - y_d",
            color: BLUE,
            points: rows
                .iter()
                .map(|r| {
                    (
                        r.sample.time_s,
                        (r.true_position_m - r.sample.reference.position_m) * 1e3,
                    )
                })
                .collect(),
        }];
        let title = format!(
            "{name}: tracking error (max after 2 s {:.2} mm)",
            summary.max_abs_err_mm_after_2s
        );
        draw_chart(&root, &title, "t [s]", "y - y_d [mm]", &series, text)
            .map_err(plot_err(&path))?;
        root.present().map_err(|e| plot_err(&path)(e.to_string()))?;
    }
    written.push(path);

    let path = dir.join("valve_command.png");
    {
        let root = BitMapBackend::new(&path, (1000, 500)).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| plot_err(&path)(e.to_string()))?;
        let series = [Series {
            label: "u",
            color: RED,
            points: rows
                .iter()
                .map(|r| (r.sample.time_s, r.sample.command.command))
                .collect(),
        }];
        let title = format!(
            "{name}: normalized valve signal (total variation after 2 s {:.1})",
            summary.u_total_variation
        );
        draw_chart(&root, &title, "t [s]", "u [-]", &series, text).map_err(plot_err(&path))?;
        root.present().map_err(|e| plot_err(&path)(e.to_string()))?;
    }
    written.push(path);

    let path = dir.join("q_hat.png");
    {
        let root = BitMapBackend::new(&path, (1200, 500)).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| plot_err(&path)(e.to_string()))?;
        let (left, right) = root.split_horizontally(500);
        let ratio = |r: &TraceRow, i: usize| r.sample.output.q_hat_kgps[i] / r.true_q_kgps[i];
        let make = |limit_s: f64, ms: bool| -> Vec<Series<'static>> {
            (0..4)
                .map(|i| Series {
                    label: Q_LABELS[i],
                    color: Q_COLORS[i],
                    points: rows
                        .iter()
                        .filter(|r| r.sample.time_s <= limit_s)
                        .map(|r| {
                            (
                                if ms {
                                    r.sample.time_s * 1e3
                                } else {
                                    r.sample.time_s
                                },
                                ratio(r, i),
                            )
                        })
                        .collect(),
                })
                .collect()
        };
        draw_chart(
            &left,
            &format!("{name}: Q_hat/Q, first 50 ms"),
            "t [ms]",
            "Q_hat / Q [-]",
            &make(0.05, true),
            text,
        )
        .map_err(plot_err(&path))?;
        draw_chart(
            &right,
            "Q_hat/Q, whole run",
            "t [s]",
            "Q_hat / Q [-]",
            &make(f64::MAX, false),
            text,
        )
        .map_err(plot_err(&path))?;
        root.present().map_err(|e| plot_err(&path)(e.to_string()))?;
    }
    written.push(path);
    if let Some(figures) = &summary.positioning {
        written.push(positioning::write(dir, rows, name, figures)?);
    }
    Ok(written)
}
