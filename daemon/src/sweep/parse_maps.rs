//! The `[[heatmap]]` declarations of a sweep file, checked against its grids and variants:
//! a pair of axes of one grid, the metrics and the variants to draw.

use super::axes::Axis;
use super::fields::{check_keys, name_list, table};
use super::outcome::Metric;
use super::spec::{bad, Grid, Heatmap, SpecError, Variant};

fn axis_field(at: &str, t: &toml::Table, key: &str) -> Result<Axis, SpecError> {
    let field = format!("{at}.{key}");
    match t.get(key) {
        None => Err(bad(field, "missing")),
        Some(toml::Value::String(s)) => Axis::from_name(s).ok_or_else(|| {
            bad(
                field,
                format!("unknown axis `{s}` (known: {})", Axis::names()),
            )
        }),
        Some(other) => Err(bad(field, format!("must be an axis name, got {other}"))),
    }
}

/// The variants a heat map draws: those listed (each must run on the grid), else every one
/// that runs on it.
fn heatmap_variants(
    at: &str,
    value: Option<&toml::Value>,
    grid: usize,
    grids: &[Grid],
    variants: &[Variant],
) -> Result<Vec<usize>, SpecError> {
    let field = format!("{at}.variants");
    let names: Vec<&str> = variants.iter().map(|v| v.name.as_str()).collect();
    let listed = name_list(&field, value, &names, "variant")?;
    if value.is_none() {
        return Ok(listed
            .into_iter()
            .filter(|&v| variants[v].grids.contains(&grid))
            .collect());
    }
    match listed.iter().find(|&&v| !variants[v].grids.contains(&grid)) {
        Some(&v) => Err(bad(
            field,
            format!(
                "variant \"{}\" does not run on grid \"{}\" (its grids)",
                variants[v].name, grids[grid].name
            ),
        )),
        None => Ok(listed),
    }
}

/// The heat maps of a `heatmap` value (a list of tables).
pub fn heatmaps(
    value: &toml::Value,
    grids: &[Grid],
    variants: &[Variant],
) -> Result<Vec<Heatmap>, SpecError> {
    let list = value
        .as_array()
        .ok_or_else(|| bad("heatmap", "must be a list of tables ([[heatmap]])"))?;
    let mut out: Vec<Heatmap> = Vec::new();
    for (i, v) in list.iter().enumerate() {
        let at = format!("heatmap[{i}]");
        let t = table(&at, v)?;
        check_keys(&at, t, &["x", "y", "grid", "metrics", "variants"])?;
        let x = axis_field(&at, t, "x")?;
        let y = axis_field(&at, t, "y")?;
        if x == y {
            return Err(bad(format!("{at}.y"), "must differ from x"));
        }
        let with_both: Vec<usize> = (0..grids.len())
            .filter(|&g| grids[g].values(x).is_some() && grids[g].values(y).is_some())
            .collect();
        let grid = match t.get("grid") {
            Some(toml::Value::String(name)) => {
                let g = grids.iter().position(|g| g.name == *name).ok_or_else(|| {
                    bad(format!("{at}.grid"), format!("no grid named \"{name}\""))
                })?;
                if !with_both.contains(&g) {
                    return Err(bad(
                        format!("{at}.grid"),
                        format!("grid \"{name}\" lacks {} or {}", x.name(), y.name()),
                    ));
                }
                g
            }
            Some(other) => {
                return Err(bad(
                    format!("{at}.grid"),
                    format!("must be a grid name, got {other}"),
                ))
            }
            None => match with_both.as_slice() {
                [g] => *g,
                [] => {
                    return Err(bad(
                        at,
                        format!("no grid has both {} and {}", x.name(), y.name()),
                    ))
                }
                _ => {
                    return Err(bad(
                        at,
                        format!(
                            "several grids have {} and {}: name one with grid = \"NAME\"",
                            x.name(),
                            y.name()
                        ),
                    ))
                }
            },
        };
        let metrics = match t.get("metrics") {
            None => Metric::ALL.to_vec(),
            Some(toml::Value::Array(names)) if !names.is_empty() => {
                let mut metrics = Vec::new();
                for (j, name) in names.iter().enumerate() {
                    let metric = name.as_str().and_then(Metric::from_name).ok_or_else(|| {
                        bad(
                            format!("{at}.metrics[{j}]"),
                            format!(
                                "unknown metric {name} (known: {})",
                                Metric::ALL.map(Metric::name).join(", ")
                            ),
                        )
                    })?;
                    if !metrics.contains(&metric) {
                        metrics.push(metric);
                    }
                }
                metrics
            }
            Some(other) => {
                return Err(bad(
                    format!("{at}.metrics"),
                    format!("must be a non-empty list of metric names, got {other}"),
                ))
            }
        };
        let drawn = heatmap_variants(&at, t.get("variants"), grid, grids, variants)?;
        // the same axes again are fine for other variants or metrics (e.g. all three metrics
        // for some variants, two for others), not for a file drawn twice
        if let Some(j) = out.iter().position(|h| {
            h.x == x
                && h.y == y
                && h.metrics.iter().any(|m| metrics.contains(m))
                && h.variants.iter().any(|v| drawn.contains(v))
        }) {
            return Err(bad(
                at,
                format!(
                    "repeats heatmap[{j}]'s axes for one of its variants and metrics (their \
                     files would have the same names)"
                ),
            ));
        }
        out.push(Heatmap {
            grid,
            x,
            y,
            metrics,
            variants: drawn,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    const TWO_VARIANTS: &str = r#"
base = "paper-vsc-under50"
[[variant]]
name = "a"
[[variant]]
name = "b"
set = { "controller.law" = "proportional" }
[grid]
mass_kg = [1.5, 3.0]
friction_scale = [1.0, 2.0]
"#;

    fn heatmaps(maps: &str) -> Result<usize, String> {
        super::super::parse(&format!("{TWO_VARIANTS}{maps}"), Path::new("."), None)
            .map(|spec| spec.heatmaps.len())
            .map_err(|e| e.to_string())
    }

    #[test]
    fn a_pair_of_axes_repeats_only_for_other_files() {
        let map =
            |extra: &str| format!("[[heatmap]]\nx = \"friction_scale\"\ny = \"mass_kg\"\n{extra}");
        // all metrics for a, two for b: different files
        let split = map("variants = [\"a\"]\n")
            + &map("variants = [\"b\"]\nmetrics = [\"max_error_mm\", \"u_total_variation\"]\n");
        assert_eq!(heatmaps(&split), Ok(2));
        // one variant, the metrics split: different files
        let by_metric = map("variants = [\"a\"]\nmetrics = [\"max_error_mm\"]\n")
            + &map("variants = [\"a\"]\nmetrics = [\"q_hat_rel_err\"]\n");
        assert_eq!(heatmaps(&by_metric), Ok(2));
        // a's max_error_mm drawn twice: refused, naming the second
        let twice = map("") + &map("variants = [\"a\"]\nmetrics = [\"max_error_mm\"]\n");
        let err = heatmaps(&twice).unwrap_err();
        assert!(
            err.starts_with("heatmap[1]") && err.contains("heatmap[0]"),
            "{err}"
        );
    }
}
