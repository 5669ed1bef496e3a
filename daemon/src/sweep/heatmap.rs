//! The sweep's heat maps: for a pair of axes of one grid, a metric and a variant, one PNG
//! (`heatmap-<metric>-<x>-<y>[-<variant>].png`, 800 x 600) of cells coloured on a viridis
//! scale (logarithmic when the values span more than 30x) with a labelled colour bar and the
//! value printed in each cell. Each cell is the worst case over the grid's other axes (the
//! largest value, the worst status); a cell where one of those runs is not ok is hatched and
//! marked X. Text uses the TTF font of [`crate::plots::FONT_PATHS`]; without one, no text.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::axes::Axis;
use super::outcome::{Metric, Outcome, Status};
use super::spec::{Heatmap, Point, Spec};
use super::table::{heatmap_file, short};
use crate::sim_trace::OutputError;

const SIZE: (u32, u32) = (800, 600);
/// The cells' area: left, top, right, bottom, px.
const PLOT: (i32, i32, i32, i32) = (100, 78, 640, 520);
/// The colour bar: left, right, px (top and bottom as the cells').
const BAR: (i32, i32) = (675, 700);
const NO_VALUE: RGBColor = RGBColor(200, 200, 200);
const VIRIDIS: [(f64, f64, f64); 5] = [
    (68.0, 1.0, 84.0),
    (59.0, 82.0, 139.0),
    (33.0, 145.0, 140.0),
    (94.0, 201.0, 98.0),
    (253.0, 231.0, 37.0),
];

/// Registers the font once (family "sans-serif"); whether text can be drawn.
fn font_available() -> bool {
    static AVAILABLE: OnceLock<bool> = OnceLock::new();
    *AVAILABLE.get_or_init(|| {
        for path in crate::plots::FONT_PATHS {
            if let Ok(bytes) = std::fs::read(path) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        tracing::warn!("no TTF font found: heat maps are drawn without text");
        false
    })
}

/// One cell: the worst value (NaN: no run gave one) and the worst status over the runs in it.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// The largest finite value of the metric, or NaN.
    pub value: f64,
    /// The worst status.
    pub status: Status,
}

/// The cells of a heat map for `metric` and variant `variant`, `[y][x]`, each the worst case
/// over the grid's other axes.
pub fn cells(
    heatmap: &Heatmap,
    metric: Metric,
    variant: usize,
    spec: &Spec,
    points: &[Point],
    outcomes: &[Outcome],
) -> Vec<Vec<Cell>> {
    let grid = &spec.grids[heatmap.grid];
    let xs = grid.values(heatmap.x).unwrap_or_default();
    let ys = grid.values(heatmap.y).unwrap_or_default();
    let mut out = vec![
        vec![
            Cell {
                value: f64::NAN,
                status: Status::Ok,
            };
            xs.len()
        ];
        ys.len()
    ];
    for (p, o) in points.iter().zip(outcomes) {
        if p.grid != heatmap.grid || p.variant != variant {
            continue;
        }
        let ix = xs.iter().position(|x| *x == p.value(heatmap.x));
        let iy = ys.iter().position(|y| *y == p.value(heatmap.y));
        let (Some(ix), Some(iy)) = (ix, iy) else {
            continue;
        };
        let cell = &mut out[iy][ix];
        let v = o.value(metric);
        if v.is_finite() && (cell.value.is_nan() || v > cell.value) {
            cell.value = v;
        }
        if o.status.severity() > cell.status.severity() {
            cell.status = o.status.clone();
        }
    }
    out
}

/// The colour scale of a set of values: (low, high, logarithmic).
fn scale(values: impl Iterator<Item = f64>) -> (f64, f64, bool) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        return (0.0, 1.0, false);
    }
    let log = lo > 0.0 && hi / lo > 30.0;
    if hi - lo <= 1e-12 * hi.abs().max(1e-300) {
        return (lo, lo + lo.abs().max(1.0) * 1e-6, false);
    }
    (lo, hi, log)
}

/// Where `v` is on the scale, 0..=1.
fn position((lo, hi, log): (f64, f64, bool), v: f64) -> f64 {
    let t = if log {
        (v.ln() - lo.ln()) / (hi.ln() - lo.ln())
    } else {
        (v - lo) / (hi - lo)
    };
    t.clamp(0.0, 1.0)
}

/// The value at `t` (0..=1) of the scale.
fn value_at((lo, hi, log): (f64, f64, bool), t: f64) -> f64 {
    if log {
        (lo.ln() + t * (hi.ln() - lo.ln())).exp()
    } else {
        lo + t * (hi - lo)
    }
}

fn viridis(t: f64) -> RGBColor {
    let x = t.clamp(0.0, 1.0) * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |p: f64, q: f64| (p + f * (q - p)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

fn ink(fill: RGBColor) -> RGBColor {
    let luminance =
        0.299 * f64::from(fill.0) + 0.587 * f64::from(fill.1) + 0.114 * f64::from(fill.2);
    if luminance > 140.0 {
        BLACK
    } else {
        WHITE
    }
}

fn style(size: f64, color: RGBColor, h: HPos, v: VPos) -> TextStyle<'static> {
    ("sans-serif", size)
        .into_font()
        .color(&color)
        .pos(Pos::new(h, v))
}

/// What the title says about the axes not on the map.
fn reduced_over(spec: &Spec, heatmap: &Heatmap) -> String {
    let others: Vec<&str> = spec.grids[heatmap.grid]
        .axes
        .iter()
        .filter(|(a, values)| *a != heatmap.x && *a != heatmap.y && values.len() > 1)
        .map(|(a, _)| a.name())
        .collect();
    if others.is_empty() {
        "no other axis swept".into()
    } else {
        format!("worst case over {}", others.join(", "))
    }
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

struct Map<'a> {
    title: String,
    subtitle: String,
    note: String,
    x: Axis,
    y: Axis,
    xs: &'a [f64],
    ys: &'a [f64],
    cells: Vec<Vec<Cell>>,
    metric: Metric,
}

fn draw(root: &Area<'_>, map: &Map<'_>, text: bool) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (left, top, right, bottom) = PLOT;
    let (nx, ny) = (map.xs.len() as i32, map.ys.len() as i32);
    let (w, h) = ((right - left) / nx.max(1), (bottom - top) / ny.max(1));
    let range = scale(map.cells.iter().flatten().map(|c| c.value));
    let font = f64::from(h.min(w / 4).clamp(9, 16));
    for (iy, row) in map.cells.iter().enumerate() {
        for (ix, cell) in row.iter().enumerate() {
            let x0 = left + ix as i32 * w;
            let y0 = bottom - (iy as i32 + 1) * h;
            let fill = if cell.value.is_finite() {
                viridis(position(range, cell.value))
            } else {
                NO_VALUE
            };
            root.draw(&Rectangle::new([(x0, y0), (x0 + w, y0 + h)], fill.filled()))
                .map_err(e)?;
            root.draw(&Rectangle::new(
                [(x0, y0), (x0 + w, y0 + h)],
                WHITE.stroke_width(1),
            ))
            .map_err(e)?;
            if !cell.status.is_ok() {
                // hatch: lines of slope -1 every 10 px, clipped to the cell
                let hatch = ink(fill).mix(0.45).stroke_width(1);
                for d in (10..w + h).step_by(10) {
                    let (t0, t1) = ((d - w).max(0), d.min(h));
                    if t0 < t1 {
                        root.draw(&PathElement::new(
                            vec![(x0 + d - t0, y0 + t0), (x0 + d - t1, y0 + t1)],
                            hatch,
                        ))
                        .map_err(e)?;
                    }
                }
            }
            if text {
                let (cx, cy) = (x0 + w / 2, y0 + h / 2);
                let color = ink(fill);
                let mark = cell.status.mark();
                let value_y = if mark.is_empty() {
                    cy
                } else {
                    cy - (font as i32) / 2 - 1
                };
                root.draw(&Text::new(
                    short(cell.value),
                    (cx, value_y),
                    style(font, color, HPos::Center, VPos::Center),
                ))
                .map_err(e)?;
                if !mark.is_empty() {
                    root.draw(&Text::new(
                        mark,
                        (cx, cy + (font as i32) / 2 + 1),
                        style(font * 0.85, color, HPos::Center, VPos::Center),
                    ))
                    .map_err(e)?;
                }
            }
        }
    }
    let (bar_left, bar_right) = BAR;
    let slices = 92;
    let slice_h = f64::from(bottom - top) / f64::from(slices);
    for k in 0..slices {
        let y1 = bottom - (f64::from(k) * slice_h).round() as i32;
        let y0 = bottom - (f64::from(k + 1) * slice_h).round() as i32;
        let t = (f64::from(k) + 0.5) / f64::from(slices);
        root.draw(&Rectangle::new(
            [(bar_left, y0), (bar_right, y1)],
            viridis(t).filled(),
        ))
        .map_err(e)?;
    }
    root.draw(&Rectangle::new(
        [(bar_left, top), (bar_right, bottom)],
        BLACK.stroke_width(1),
    ))
    .map_err(e)?;
    if !text {
        return Ok(());
    }
    let black = |size: f64, h: HPos, v: VPos| style(size, BLACK, h, v);
    root.draw(&Text::new(
        map.title.clone(),
        (400, 10),
        black(19.0, HPos::Center, VPos::Top),
    ))
    .map_err(e)?;
    root.draw(&Text::new(
        map.subtitle.clone(),
        (400, 38),
        black(13.0, HPos::Center, VPos::Top),
    ))
    .map_err(e)?;
    for (ix, x) in map.xs.iter().enumerate() {
        let cx = left + ix as i32 * w + w / 2;
        root.draw(&Text::new(
            map.x.display_value(*x),
            (cx, bottom + 8),
            black(13.0, HPos::Center, VPos::Top),
        ))
        .map_err(e)?;
    }
    for (iy, y) in map.ys.iter().enumerate() {
        let cy = bottom - iy as i32 * h - h / 2;
        root.draw(&Text::new(
            map.y.display_value(*y),
            (left - 8, cy),
            black(13.0, HPos::Right, VPos::Center),
        ))
        .map_err(e)?;
    }
    root.draw(&Text::new(
        map.x.label(),
        ((left + right) / 2, bottom + 32),
        black(15.0, HPos::Center, VPos::Top),
    ))
    .map_err(e)?;
    root.draw(&Text::new(
        map.y.label(),
        (22, (top + bottom) / 2),
        black(15.0, HPos::Center, VPos::Center).transform(FontTransform::Rotate270),
    ))
    .map_err(e)?;
    for k in 0..=4 {
        let t = f64::from(k) / 4.0;
        let y = bottom - (t * f64::from(bottom - top)).round() as i32;
        root.draw(&PathElement::new(
            vec![(bar_right, y), (bar_right + 5, y)],
            BLACK.stroke_width(1),
        ))
        .map_err(e)?;
        root.draw(&Text::new(
            short(value_at(range, t)),
            (bar_right + 8, y),
            black(12.0, HPos::Left, VPos::Center),
        ))
        .map_err(e)?;
    }
    let scale_name = if range.2 { "log scale" } else { "linear scale" };
    root.draw(&Text::new(
        format!("{} ({scale_name})", map.metric.name()),
        (785, (top + bottom) / 2),
        black(13.0, HPos::Center, VPos::Center).transform(FontTransform::Rotate270),
    ))
    .map_err(e)?;
    root.draw(&Text::new(
        map.note.clone(),
        ((left + right) / 2, bottom + 56),
        black(12.0, HPos::Center, VPos::Top),
    ))
    .map_err(e)?;
    Ok(())
}

/// Writes RGB `pixels` of [`SIZE`] as a PNG at its best compression (about a quarter of
/// the size plotters' own encoder gives).
fn encode(path: &Path, pixels: &[u8]) -> Result<(), String> {
    let file = std::fs::File::create(path).map_err(|e| e.to_string())?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), SIZE.0, SIZE.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(png::Compression::Best);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::Adaptive);
    let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
    writer.write_image_data(pixels).map_err(|e| e.to_string())?;
    writer.finish().map_err(|e| e.to_string())
}

/// Writes every heat map of `spec` into `dir`; returns the files written.
pub fn write_heatmaps(
    dir: &Path,
    spec: &Spec,
    points: &[Point],
    outcomes: &[Outcome],
) -> Result<Vec<PathBuf>, OutputError> {
    let text = font_available();
    let mut written = Vec::new();
    for heatmap in &spec.heatmaps {
        let grid = &spec.grids[heatmap.grid];
        let (Some(xs), Some(ys)) = (grid.values(heatmap.x), grid.values(heatmap.y)) else {
            continue;
        };
        for &v in &heatmap.variants {
            let variant = &spec.variants[v];
            let name = spec.declared_variants.then_some(variant.name.as_str());
            for &metric in &heatmap.metrics {
                let path = dir.join(heatmap_file(metric, heatmap.x, heatmap.y, name));
                let map = Map {
                    title: match name {
                        Some(n) => format!("{}, variant {n}", metric.title()),
                        None => metric.title().to_string(),
                    },
                    subtitle: format!(
                        "grid {}: {}; base {}",
                        grid.name,
                        reduced_over(spec, heatmap),
                        spec.base_source,
                    ),
                    note: format!(
                        "grey: no figures; hatched X: not ok ({})",
                        spec.works.describe_not_ok()
                    ),
                    x: heatmap.x,
                    y: heatmap.y,
                    xs,
                    ys,
                    cells: cells(heatmap, metric, v, spec, points, outcomes),
                    metric,
                };
                let plot_err = |message: String| OutputError::Plot {
                    path: path.clone(),
                    message,
                };
                let mut pixels = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
                {
                    let root = BitMapBackend::with_buffer(&mut pixels, SIZE).into_drawing_area();
                    draw(&root, &map, text).map_err(plot_err)?;
                    root.present().map_err(|e| plot_err(e.to_string()))?;
                }
                encode(&path, &pixels).map_err(plot_err)?;
                written.push(path);
            }
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scales_and_colours() {
        assert!(!scale([1.0, 2.0].into_iter()).2);
        assert!(scale([1e-5, 1.0].into_iter()).2);
        let s = scale([2.0, 4.0].into_iter());
        assert_eq!(position(s, 3.0), 0.5);
        assert_eq!(value_at(s, 0.5), 3.0);
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
    }
}
