//! `pneuma-logger plot FILE.mcap --out PLOT.png`: the state channel as stacked time plots:
//! y and y_d, the tracking error, u, p1/p2 and Q_hat (the figures of `pneumad simulate` and of
//! the paper's Figures 3-8).

use std::path::{Path, PathBuf};

use anyhow::Context;
use plotters::prelude::*;
use plotters::style::FontStyle;
use shm_schema::StateSample;

use crate::export::read_state_samples;
use crate::mcap_sink::map_file;

/// Fonts tried when no `--font` is given (Debian's fonts-dejavu-core first).
pub const FONT_CANDIDATES: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Registers the TTF font at `font` (or the first of [`FONT_CANDIDATES`]) as "sans-serif".
pub fn register_font(font: Option<&Path>) -> anyhow::Result<PathBuf> {
    let path = match font {
        Some(path) => path.to_path_buf(),
        None => FONT_CANDIDATES
            .iter()
            .map(PathBuf::from)
            .find(|path| path.exists())
            .context("no TTF font found (install fonts-dejavu-core or pass --font FILE.ttf)")?,
    };
    let bytes = std::fs::read(&path).with_context(|| format!("reading font {}", path.display()))?;
    // plotters keeps fonts for the whole process: leak the bytes once.
    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
        .map_err(|_| anyhow::anyhow!("{} is not a usable TTF font", path.display()))?;
    Ok(path)
}

/// Settling time after the arm that the tracking figures leave out, s: the window of
/// `pneumad simulate`'s and `pneumad run --stats-json`'s `*_after_2s` figures.
pub use shm_schema::state::TRACKING_WINDOW_START_S as SETTLING_S;

/// When the settled part of the recording starts: [`SETTLING_S`] after the first Running
/// sample (the arm), `None` when the axis never ran.
pub fn settled_from_s(samples: &[StateSample]) -> Option<f64> {
    let running = shm_schema::MachineState::Running as u32;
    let armed = samples.iter().find(|s| s.machine_state == running)?.t_s;
    Some(armed + SETTLING_S)
}

/// The figures `pneumad simulate` and `pneumad run` report, from the recorded samples, with the
/// same definition as the daemon's `--stats-json`: over the Running samples from
/// [`SETTLING_S`] after the arm that had a good sample (a cycle whose `missed_samples` count
/// went up held the last reading while y_d moved on), the largest |y - y_d| [mm]; and the
/// total variation of u over them (sum of |u_k - u_k-1|, the chattering measure).
pub fn tracking_figures(samples: &[StateSample]) -> Option<(f64, f64)> {
    let start = settled_from_s(samples)?;
    let running = shm_schema::MachineState::Running as u32;
    let settled: Vec<&StateSample> = samples
        .windows(2)
        .filter(|pair| pair[1].missed_samples == pair[0].missed_samples)
        .map(|pair| &pair[1])
        .filter(|s| s.t_s >= start && s.machine_state == running)
        .collect();
    if settled.is_empty() {
        return None;
    }
    let max_error_mm = settled
        .iter()
        .map(|s| s.tracking_error.abs() * 1e3)
        .fold(0.0, f64::max);
    let total_variation = settled
        .windows(2)
        .map(|pair| (pair[1].u - pair[0].u).abs())
        .sum();
    Some((max_error_mm, total_variation))
}

/// One line of a panel: label, colour, (t, value) points.
struct Series {
    label: String,
    color: RGBColor,
    points: Vec<(f64, f64)>,
}

/// At most about `max_points` evenly spaced samples (plots of hours stay light).
fn decimate(samples: &[StateSample], max_points: usize) -> Vec<&StateSample> {
    let step = samples.len().div_ceil(max_points.max(1)).max(1);
    samples.iter().step_by(step).collect()
}

fn series(
    label: &str,
    color: RGBColor,
    samples: &[&StateSample],
    value: impl Fn(&StateSample) -> f64,
) -> Series {
    Series {
        label: label.to_owned(),
        color,
        points: samples.iter().map(|s| (s.t_s, value(s))).collect(),
    }
}

const Q_COLORS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
];

/// Draws the panels of `samples` into the PNG `out` (`width` x `height` pixels).
pub fn plot_samples(
    samples: &[StateSample],
    title: &str,
    out: &Path,
    width: u32,
    height: u32,
) -> anyhow::Result<()> {
    anyhow::ensure!(!samples.is_empty(), "no state samples to plot");
    let points = decimate(samples, 4000);
    let settled_from = settled_from_s(samples);
    // the error panel is scaled to the settled error (the start-up transient of up to the
    // stroke would flatten a millimetre-sized error), the transient marked by a line
    let settled_error_mm = settled_from.and_then(|from| {
        let (low, high) = samples
            .iter()
            .filter(|s| s.t_s >= from && s.tracking_error.is_finite())
            .map(|s| 1e3 * s.tracking_error)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
        low.is_finite().then_some((low, high))
    });
    let panels: Vec<(&str, Vec<Series>)> = vec![
        (
            "position [m]",
            vec![
                series("y_d", RGBColor(150, 150, 150), &points, |s| s.y_d),
                series("y", BLUE, &points, |s| s.y),
            ],
        ),
        (
            "tracking error y - y_d [mm]",
            vec![series("error", RED, &points, |s| 1e3 * s.tracking_error)],
        ),
        (
            "valve command u [-]",
            vec![series("u", RGBColor(0, 120, 0), &points, |s| s.u)],
        ),
        (
            "pressures [bar abs]",
            vec![
                series("p1", BLUE, &points, |s| s.p1 * 1e-5),
                series("p2", RED, &points, |s| s.p2 * 1e-5),
            ],
        ),
        (
            "Q_hat [g/s]",
            ["Q1 fill", "Q1 exh", "Q2 fill", "Q2 exh"]
                .iter()
                .enumerate()
                .map(|(index, label)| {
                    series(label, Q_COLORS[index], &points, move |s| {
                        1e3 * s.q_hat[index]
                    })
                })
                .collect(),
        ),
    ];
    let t_start = points.first().map_or(0.0, |s| s.t_s);
    let t_end = points.last().map_or(1.0, |s| s.t_s).max(t_start + 1e-3);

    let root = BitMapBackend::new(out, (width, height)).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 22))?;
    let areas = root.split_evenly((panels.len(), 1));
    for (index, (area, (y_label, lines))) in areas.iter().zip(&panels).enumerate() {
        let error_panel = index == 1;
        let (mut low, mut high) = match (error_panel, settled_error_mm) {
            (true, Some(range)) => range,
            _ => lines
                .iter()
                .flat_map(|line| line.points.iter().map(|(_, v)| *v))
                .filter(|v| v.is_finite())
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(v), hi.max(v))
                }),
        };
        if !low.is_finite() {
            (low, high) = (-1.0, 1.0);
        }
        let pad = ((high - low) * 0.08)
            .max(high.abs().max(low.abs()) * 0.02)
            .max(1e-3);
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(70)
            .build_cartesian_2d(t_start..t_end, (low - pad)..(high + pad))?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc(*y_label)
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .draw()?;
        let (y_low, y_high) = (low - pad, high + pad);
        if let (true, Some(from), Some(_)) = (error_panel, settled_from, settled_error_mm) {
            let grey = RGBColor(120, 120, 120);
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(from, y_low), (from, y_high)],
                    grey.stroke_width(1),
                )))?
                .label(format!("settled from here ({SETTLING_S} s after the arm; before: transient, off scale)"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], grey));
        }
        for line in lines {
            let color = line.color;
            // clipped to the panel (the transient of the error panel runs off its scale)
            let clipped = line
                .points
                .iter()
                .map(|&(t, v)| (t, v.clamp(y_low, y_high)));
            chart
                .draw_series(LineSeries::new(clipped, color.stroke_width(2)))?
                .label(line.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()?;
    }
    root.present()
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(())
}

/// Plots the state channel of `input` into `out`.
pub fn plot_file(
    input: &Path,
    out: &Path,
    font: Option<&Path>,
    width: u32,
    height: u32,
) -> anyhow::Result<usize> {
    register_font(font)?;
    let bytes = map_file(input).with_context(|| format!("opening {}", input.display()))?;
    let (topic, samples) =
        read_state_samples(&bytes).with_context(|| format!("reading {}", input.display()))?;
    let figures = tracking_figures(&samples).map_or(String::new(), |(error_mm, variation)| {
        format!("; {SETTLING_S} s after the arm: max |y - y_d| {error_mm:.2} mm, total variation of u {variation:.1}")
    });
    let title = format!("{topic}  ({} samples{figures})", samples.len());
    plot_samples(&samples, &title, out, width, height)?;
    Ok(samples.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracking_figures_count_from_two_seconds_after_the_arm() {
        // Ready for 0.5 s, then Running: the figures start at 2.5 s, not at 2 s
        let running = shm_schema::MachineState::Running as u32;
        let samples: Vec<StateSample> = (0..4500)
            .map(|cycle| StateSample {
                cycle,
                t_s: cycle as f64 * 1e-3,
                machine_state: if cycle < 500 { 2 } else { running },
                tracking_error: if cycle < 2500 { 0.1 } else { 0.004 },
                u: if cycle % 2 == 0 { 0.5 } else { -0.5 },
                ..Default::default()
            })
            .collect();
        assert_eq!(settled_from_s(&samples), Some(2.5));
        let (error_mm, variation) = tracking_figures(&samples).unwrap();
        assert!((error_mm - 4.0).abs() < 1e-9, "{error_mm}");
        assert!((variation - 1999.0).abs() < 1e-9, "{variation}");
        assert_eq!(tracking_figures(&samples[..100]), None, "never Running");
        assert_eq!(tracking_figures(&samples[..2000]), None, "not settled yet");
        // a held sample (missed_samples up by one) is left out, as the daemon leaves it out
        let mut held = samples.clone();
        held[3000].tracking_error = 0.05;
        for later in &mut held[3000..] {
            later.missed_samples = 1;
        }
        assert!((tracking_figures(&held).unwrap().0 - 4.0).abs() < 1e-9);
    }

    #[test]
    fn decimation_keeps_at_most_the_requested_points() {
        let samples: Vec<StateSample> = (0..10_001)
            .map(|cycle| StateSample {
                cycle,
                ..Default::default()
            })
            .collect();
        let kept = decimate(&samples, 4000);
        assert!(kept.len() <= 4000 && kept.len() >= 3000, "{}", kept.len());
        assert_eq!(kept[0].cycle, 0);
    }
}
