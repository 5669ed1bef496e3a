//! The sweep's tables: `sweep.csv` (one row per run, grid order, every axis and figure and the
//! status) and the body of `sweep.md` (what was swept, then per grid tables with the variants
//! side by side and its heat maps), plus the short number format both use.

use std::fmt::Write as _;

use super::axes::Axis;
use super::outcome::{Metric, Outcome};
use super::spec::{Point, Spec};

/// `v` with about 3 significant digits ("7.06", "18.5", "1.23e-4"); "-" for NaN.
pub fn short(v: f64) -> String {
    if v.is_nan() {
        return "-".into();
    }
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let magnitude = v.abs().log10().floor();
    if !(-2.0..4.0).contains(&magnitude) {
        return format!("{v:.2e}");
    }
    let decimals = (2.0 - magnitude).max(0.0) as usize;
    format!("{v:.decimals$}")
}

/// The header of `sweep.csv`.
pub fn csv_header() -> String {
    let axes = Axis::ALL.map(Axis::name).join(",");
    format!(
        "grid,point,variant,{axes},max_abs_err_mm_after_2s,rms_err_mm_after_2s,\
         u_total_variation,q_hat_rel_err_max,q_all_within_5pct_ms,saturated_fraction,sample_faults,final_state,\
         status,over_threshold"
    )
}

/// `sweep.csv`: one row per run in the points' order (floats in shortest round-trip form; the
/// figures empty for a run that did not run, `q_all_within_5pct_ms` also when an estimate
/// never settles within 5 %).
pub fn csv(spec: &Spec, points: &[Point], outcomes: &[Outcome]) -> String {
    let mut out = csv_header();
    out.push('\n');
    for (p, o) in points.iter().zip(outcomes) {
        let _ = write!(
            out,
            "{},{},{}",
            spec.grids[p.grid].name, p.index_in_grid, spec.variants[p.variant].name
        );
        for v in p.values {
            let _ = write!(out, ",{v}");
        }
        match &o.metrics {
            Some(m) => {
                let _ = write!(
                    out,
                    ",{},{},{},{},{},{},{},{}",
                    m.max_error_mm,
                    m.rms_error_mm,
                    m.u_total_variation,
                    m.q_hat_rel_err,
                    m.q_within_5pct_ms.map_or(String::new(), |t| t.to_string()),
                    m.saturated_fraction,
                    m.sample_faults,
                    m.final_state
                );
            }
            None => out.push_str(",,,,,,,,"),
        }
        let _ = writeln!(out, ",{},{}", o.status.name(), o.status.over());
    }
    out
}

/// The heat map file name of a metric, a heat map's axes and a variant (`None`: the file
/// declares no variants).
pub fn heatmap_file(metric: Metric, x: Axis, y: Axis, variant: Option<&str>) -> String {
    match variant {
        Some(v) => format!(
            "heatmap-{}-{}-{}-{v}.png",
            metric.name(),
            x.name(),
            y.name()
        ),
        None => format!("heatmap-{}-{}-{}.png", metric.name(), x.name(), y.name()),
    }
}

fn describe_base(spec: &Spec) -> String {
    let b = &spec.base;
    let works = &spec.works;
    let mut thresholds = format!("max error after 2 s <= {} mm", works.max_error_mm);
    if let Some(v) = works.max_u_total_variation {
        let _ = write!(thresholds, ", u total variation after 2 s <= {v}");
    }
    if let Some(v) = works.max_q_hat_rel_err {
        let _ = write!(thresholds, ", final Q_hat error <= {v}");
    }
    format!(
        "Base: `{}` ({} s simulated, {} measurement, seed {}, {} law, adaptation {}). A run \
         works (`ok`) when it ends running (no fault), its figures are finite and {thresholds}.",
        spec.base_source,
        b.simulation.duration_s,
        b.simulation.measurement.name(),
        b.simulation.seed,
        b.daemon.controller.law.short_name(),
        if b.daemon.adaptation.enabled {
            "on"
        } else {
            "off"
        },
    )
}

fn describe_variants(spec: &Spec) -> String {
    let mut out = String::from("Variants (dotted-key overrides of the base):\n\n");
    for v in &spec.variants {
        let set = if v.set.is_empty() {
            "no overrides".to_string()
        } else {
            v.set
                .iter()
                .map(|(k, val)| format!("`{k} = {val}`"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let _ = writeln!(out, "- `{}`: {set}", v.name);
    }
    out
}

/// Where the grid's other parameters are: the base values of the axes it does not sweep.
pub fn others_at_base(spec: &Spec, grid: usize) -> String {
    let g = &spec.grids[grid];
    Axis::ALL
        .iter()
        .filter(|a| g.values(**a).is_none())
        .map(|a| {
            format!(
                "{} {}",
                a.label(),
                a.display_value(a.base_value(&spec.base))
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Variants side by side in one table of `sweep.md` (more make more tables).
pub const VARIANTS_PER_TABLE: usize = 2;

/// The markdown of one grid: its tables (axes, then per variant max error, u total variation,
/// Q_hat error, status; [`VARIANTS_PER_TABLE`] variants to a table, in file order) and its
/// heat maps.
fn grid_markdown(spec: &Spec, grid: usize, points: &[Point], outcomes: &[Outcome]) -> String {
    let g = &spec.grids[grid];
    let mut out = String::new();
    let axes: Vec<String> = g.axes.iter().map(|(a, _)| a.name().to_string()).collect();
    let _ = writeln!(out, "### Grid `{}`: {}\n", g.name, axes.join(" x "));
    let _ = writeln!(
        out,
        "{} runs; the other parameters at the base: {}.\n",
        g.len() * spec.variants_on(grid).len(),
        others_at_base(spec, grid)
    );
    // the variants side by side, at most VARIANTS_PER_TABLE to a table (the axes repeated)
    let variants = spec.variants_on(grid);
    for chunk in variants.chunks(VARIANTS_PER_TABLE) {
        let mut header: Vec<String> = g.axes.iter().map(|(a, _)| a.label().to_string()).collect();
        for v in chunk.iter().map(|&v| &spec.variants[v]) {
            for col in ["max err [mm]", "u TV", "Q_hat err", "status"] {
                header.push(format!("{}: {col}", v.name));
            }
        }
        let _ = writeln!(out, "| {} |", header.join(" | "));
        let _ = writeln!(out, "|{}", "---|".repeat(header.len()));
        let mut rows: Vec<Vec<String>> = vec![Vec::new(); g.len()];
        for (p, o) in points
            .iter()
            .zip(outcomes)
            .filter(|(p, _)| p.grid == grid && chunk.contains(&p.variant))
        {
            let row = &mut rows[p.index_in_grid];
            if row.is_empty() {
                for (a, _) in &g.axes {
                    row.push(a.display_value(p.value(*a)));
                }
            }
            row.push(short(o.value(Metric::MaxError)));
            row.push(short(o.value(Metric::UTotalVariation)));
            row.push(short(o.value(Metric::QHatRelErr)));
            row.push(if o.status.is_ok() {
                o.status.describe()
            } else {
                format!("**{}**", o.status.describe())
            });
        }
        for row in rows {
            let _ = writeln!(out, "| {} |", row.join(" | "));
        }
        out.push('\n');
    }
    for h in spec.heatmaps.iter().filter(|h| h.grid == grid) {
        for v in h.variants.iter().map(|&v| &spec.variants[v]) {
            let variant = spec.declared_variants.then_some(v.name.as_str());
            for &metric in &h.metrics {
                let file = heatmap_file(metric, h.x, h.y, variant);
                let _ = writeln!(
                    out,
                    "![{} over {} x {}{}]({file})",
                    metric.name(),
                    h.x.name(),
                    h.y.name(),
                    variant.map_or(String::new(), |v| format!(", {v}"))
                );
            }
            out.push('\n');
        }
    }
    out
}

/// The body of `sweep.md`: what was swept, the status counts, each grid's table and heat
/// maps (images linked relative to the output directory), then `limits` (the derived
/// "where it stops working" section).
pub fn markdown(spec: &Spec, points: &[Point], outcomes: &[Outcome], limits: &str) -> String {
    let mut out = String::new();
    let title = spec
        .title
        .clone()
        .unwrap_or_else(|| format!("Sweep of `{}`", spec.base_source));
    let _ = writeln!(out, "## {title}\n");
    let _ = writeln!(out, "{}\n", describe_base(spec));
    if spec.declared_variants {
        let _ = writeln!(out, "{}", describe_variants(spec));
    }
    let mut counts: Vec<(String, usize)> = Vec::new();
    for o in outcomes {
        let name = o.status.name();
        match counts.iter_mut().find(|(n, _)| *n == name) {
            Some(entry) => entry.1 += 1,
            None => counts.push((name, 1)),
        }
    }
    counts.sort();
    let counts: Vec<String> = counts.iter().map(|(n, c)| format!("{c} {n}")).collect();
    let _ = writeln!(
        out,
        "{} runs: {}. Heat maps show, per cell, the worst case over the grid's other axes; a \
         hatched cell marked X is not ok there.\n",
        outcomes.len(),
        counts.join(", ")
    );
    for grid in 0..spec.grids.len() {
        out.push_str(&grid_markdown(spec, grid, points, outcomes));
    }
    out.push_str(limits);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_numbers() {
        assert_eq!(short(7.0628), "7.06");
        assert_eq!(short(18.47), "18.5");
        assert_eq!(short(123.4), "123");
        assert_eq!(short(0.000158), "1.58e-4");
        assert_eq!(short(0.0), "0");
        assert_eq!(short(f64::NAN), "-");
    }
}
