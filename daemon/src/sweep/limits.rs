//! "Where it stops working", derived from a sweep's outcomes: per grid, variant and axis, the
//! line through the grid's nominal point (each other axis of the grid at its value nearest the
//! base's) walked outward from the base's value of the axis in both directions, up to the
//! first value whose status leaves `ok`.

use std::fmt::Write as _;

use super::axes::Axis;
use super::outcome::{Metric, Outcome};
use super::spec::{Point, Spec};
use super::table::short;

/// One axis's limits in one grid under one variant.
#[derive(Debug, Clone, PartialEq)]
pub struct Limit {
    /// Grid index.
    pub grid: usize,
    /// Variant index.
    pub variant: usize,
    /// The axis walked.
    pub axis: Axis,
    /// The other axes of the grid and the value each is held at.
    pub held: Vec<(Axis, f64)>,
    /// The value nearest the base's, where the walk starts.
    pub nominal: f64,
    /// The lowest and highest value of the ok stretch around the nominal (`None`: the
    /// nominal itself is not ok).
    pub works: Option<(f64, f64)>,
    /// The first value below the ok stretch and its point's index (`None`: ok down to the
    /// lowest value swept).
    pub below: Option<(f64, usize)>,
    /// The first value above it, likewise.
    pub above: Option<(f64, usize)>,
}

/// The value of `values` nearest `target` (on a log scale: all values are positive).
fn nearest(values: &[f64], target: f64) -> f64 {
    let distance = |v: f64| (v.ln() - target.ln()).abs();
    values.iter().copied().fold(values[0], |best, v| {
        if distance(v) < distance(best) {
            v
        } else {
            best
        }
    })
}

/// Every axis's limits (grids with one axis of one value have none).
pub fn limits(spec: &Spec, points: &[Point], outcomes: &[Outcome]) -> Vec<Limit> {
    let mut out = Vec::new();
    for (g, grid) in spec.grids.iter().enumerate() {
        let nominal: Vec<(Axis, f64)> = grid
            .axes
            .iter()
            .map(|(a, values)| (*a, nearest(values, a.base_value(&spec.base))))
            .collect();
        for v in spec.variants_on(g) {
            for (axis, values) in grid.axes.iter().filter(|(_, values)| values.len() > 1) {
                let held: Vec<(Axis, f64)> =
                    nominal.iter().copied().filter(|(a, _)| a != axis).collect();
                // the line: (value, point index), ascending
                let mut line: Vec<(f64, usize)> = points
                    .iter()
                    .enumerate()
                    .filter(|(_, p)| p.grid == g && p.variant == v)
                    .filter(|(_, p)| held.iter().all(|(a, x)| p.value(*a) == *x))
                    .map(|(i, p)| (p.value(*axis), i))
                    .collect();
                line.sort_by(|a, b| a.0.total_cmp(&b.0));
                let start_value = nearest(values, axis.base_value(&spec.base));
                let Some(start) = line.iter().position(|(x, _)| *x == start_value) else {
                    continue;
                };
                let ok = |k: usize| outcomes[line[k].1].status.is_ok();
                let (works, below, above) = if ok(start) {
                    let mut lo = start;
                    while lo > 0 && ok(lo - 1) {
                        lo -= 1;
                    }
                    let mut hi = start;
                    while hi + 1 < line.len() && ok(hi + 1) {
                        hi += 1;
                    }
                    (
                        Some((line[lo].0, line[hi].0)),
                        lo.checked_sub(1).map(|k| line[k]),
                        line.get(hi + 1).copied(),
                    )
                } else {
                    (None, None, None)
                };
                out.push(Limit {
                    grid: g,
                    variant: v,
                    axis: *axis,
                    held,
                    nominal: start_value,
                    works,
                    below,
                    above,
                });
            }
        }
    }
    out
}

fn leaves(axis: Axis, at: Option<(f64, usize)>, outcomes: &[Outcome]) -> String {
    match at {
        None => "stays ok".into(),
        Some((value, i)) => {
            let o = &outcomes[i];
            let error = o.value(Metric::MaxError);
            let figures = if error.is_nan() {
                String::new()
            } else {
                format!(
                    ", {} mm, u TV {}",
                    short(error),
                    short(o.value(Metric::UTotalVariation))
                )
            };
            format!(
                "**{}** ({}{figures})",
                axis.display_value(value),
                o.status.describe(),
            )
        }
    }
}

/// The "where it stops working" section of `sweep.md`.
pub fn markdown(spec: &Spec, points: &[Point], outcomes: &[Outcome]) -> String {
    let found = limits(spec, points, outcomes);
    let mut out = String::from("### Where it stops working\n\n");
    out.push_str(
        "Derived from the table: per grid, variant and axis, the line through the grid's \
         nominal point (the other axes of the grid at their values nearest the base's), walked \
         from the base's value outward to the first value whose status leaves ok (the status, \
         max error and u total variation there in brackets).\n\n",
    );
    out.push_str("| grid | variant | axis | others held at | ok over | leaves ok below at | leaves ok above at |\n");
    out.push_str("|---|---|---|---|---|---|---|\n");
    for l in &found {
        let held = l
            .held
            .iter()
            .map(|(a, v)| format!("{} {}", a.label(), a.display_value(*v)))
            .collect::<Vec<_>>()
            .join(", ");
        let works = match l.works {
            Some((lo, hi)) if lo == hi => l.axis.display_value(lo),
            Some((lo, hi)) => format!(
                "{} .. {}",
                l.axis.display_value(lo),
                l.axis.display_value(hi)
            ),
            None => {
                let i = points
                    .iter()
                    .position(|p| {
                        p.grid == l.grid
                            && p.variant == l.variant
                            && p.value(l.axis) == l.nominal
                            && l.held.iter().all(|(a, x)| p.value(*a) == *x)
                    })
                    .unwrap_or(0);
                format!(
                    "not ok at the nominal {} ({})",
                    l.axis.display_value(l.nominal),
                    outcomes[i].status.describe()
                )
            }
        };
        let (below, above) = if l.works.is_some() {
            (
                leaves(l.axis, l.below, outcomes),
                leaves(l.axis, l.above, outcomes),
            )
        } else {
            ("-".into(), "-".into())
        };
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {works} | {below} | {above} |",
            spec.grids[l.grid].name,
            spec.variants[l.variant].name,
            l.axis.label(),
            if held.is_empty() { "-".into() } else { held },
        );
    }
    out.push('\n');
    out
}
