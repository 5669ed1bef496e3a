//! The sweep file parsed and checked into a [`Spec`]: the top level, the base, `[works]`, the
//! `[[variant]]`s and the `[grid]`s; each problem names its field
//! (`grid.friction_scale[2]: must be > 0, got -1`, `variant[1].set."a.b": unknown key`).
//! The heat maps are [`super::parse_maps`]'s.

use std::path::Path;

use super::axes::Axis;
use super::fields::{check_keys, name_list, name_ok, positive, table};
use super::outcome::Works;
use super::overrides;
use super::spec::{bad, Grid, Spec, SpecError, Variant};
use crate::config::{MeasurementMode, SimulationFile};

const TOP_KEYS: [&str; 10] = [
    "title",
    "base",
    "base_file",
    "duration_s",
    "seed",
    "set",
    "works",
    "variant",
    "grid",
    "heatmap",
];

/// Reads and resolves a sweep file; `duration_s` (the command line's) overrides its own.
pub fn load(path: &Path, duration_s: Option<f64>) -> Result<Spec, SpecError> {
    let text = std::fs::read_to_string(path).map_err(|source| SpecError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let dir = path.parent().unwrap_or(Path::new("."));
    parse(&text, dir, duration_s)
}

/// Resolves a sweep file's text; `dir` is where `base_file` is relative to.
pub fn parse(text: &str, dir: &Path, duration_s: Option<f64>) -> Result<Spec, SpecError> {
    let top: toml::Table = toml::from_str(text).map_err(|e| SpecError::Syntax(e.to_string()))?;
    check_keys("", &top, &TOP_KEYS)?;
    let title = match top.get("title") {
        None => None,
        Some(toml::Value::String(s)) => Some(s.clone()),
        Some(other) => return Err(bad("title", format!("must be a string, got {other}"))),
    };
    let (mut base, base_source) = base(&top, dir)?;
    let set = match top.get("set") {
        Some(v) => overrides::flatten(table("set", v)?),
        None => Vec::new(),
    };
    if !set.is_empty() {
        base = overrides::apply(&overrides::to_table(&base), &set)
            .map_err(|e| bad(format!("set.\"{}\"", e.key), e.reason))?;
    }
    let duration = match (duration_s, top.get("duration_s")) {
        (Some(d), _) => Some(("--duration", toml::Value::Float(d))),
        (None, Some(v)) => Some(("duration_s", v.clone())),
        (None, None) => None,
    };
    if let Some((field, value)) = duration {
        let d = positive(field, &value)?;
        if d > 3600.0 {
            return Err(bad(field, format!("must be at most 3600 s, got {d}")));
        }
        base.simulation.duration_s = d;
    }
    if let Some(v) = top.get("seed") {
        base.simulation.seed = v
            .as_integer()
            .and_then(|i| u64::try_from(i).ok())
            .ok_or_else(|| bad("seed", format!("must be an integer >= 0, got {v}")))?;
    }
    let works = works(top.get("works"))?;
    let base_table = overrides::to_table(&base);
    let declared_variants = top.contains_key("variant");
    let (mut variants, variant_grids) = if declared_variants {
        variants(&top["variant"], &base_table)?
    } else {
        let only = Variant {
            name: "base".into(),
            set: Vec::new(),
            file: base.clone(),
            grids: Vec::new(),
        };
        (vec![only], vec![None])
    };
    let grids = grids(top.get("grid"))?;
    let grid_names: Vec<&str> = grids.iter().map(|g| g.name.as_str()).collect();
    for (i, (variant, listed)) in variants.iter_mut().zip(&variant_grids).enumerate() {
        variant.grids = name_list(
            &format!("variant[{i}].grids"),
            listed.as_ref(),
            &grid_names,
            "grid",
        )?;
    }
    let single = matches!(top.get("grid"), Some(toml::Value::Table(_)));
    check_grids(&grids, &variants, single)?;
    let heatmaps = match top.get("heatmap") {
        None => Vec::new(),
        Some(v) => super::parse_maps::heatmaps(v, &grids, &variants)?,
    };
    Ok(Spec {
        title,
        base_source,
        base,
        works,
        variants,
        declared_variants,
        grids,
        heatmaps,
    })
}

fn base(top: &toml::Table, dir: &Path) -> Result<(SimulationFile, String), SpecError> {
    match (top.get("base"), top.get("base_file")) {
        (Some(_), Some(_)) => Err(bad("base_file", "give base or base_file, not both")),
        (Some(toml::Value::String(name)), None) => {
            let file = crate::sim::scenario(name).ok_or_else(|| {
                bad(
                    "base",
                    format!(
                        "unknown scenario `{name}` (known: {})",
                        crate::sim::SCENARIOS.join(", ")
                    ),
                )
            })?;
            Ok((file, name.clone()))
        }
        (Some(toml::Value::Table(t)), None) => {
            let text = toml::to_string(t).map_err(|e| bad("base", e.to_string()))?;
            let file =
                SimulationFile::from_toml_str(&text).map_err(|e| bad("base", e.to_string()))?;
            Ok((file, "inline".into()))
        }
        (Some(other), None) => Err(bad(
            "base",
            format!("must be a scenario name or a table, got {other}"),
        )),
        (None, Some(toml::Value::String(path))) => {
            let full = dir.join(path);
            let text = std::fs::read_to_string(&full)
                .map_err(|e| bad("base_file", format!("reading {}: {e}", full.display())))?;
            let file = SimulationFile::from_toml_str(&text)
                .map_err(|e| bad("base_file", format!("{}: {e}", full.display())))?;
            Ok((file, path.clone()))
        }
        (None, Some(other)) => Err(bad("base_file", format!("must be a path, got {other}"))),
        (None, None) => Err(bad(
            "base",
            "missing: a built-in scenario name (pneumad simulate --list), an inline [base] \
             table, or base_file = \"PATH\"",
        )),
    }
}

fn works(value: Option<&toml::Value>) -> Result<Works, SpecError> {
    let mut works = Works::default();
    let Some(value) = value else {
        return Ok(works);
    };
    let t = table("works", value)?;
    check_keys(
        "works",
        t,
        &["max_error_mm", "max_u_total_variation", "max_q_hat_rel_err"],
    )?;
    if let Some(v) = t.get("max_error_mm") {
        works.max_error_mm = positive("works.max_error_mm", v)?;
    }
    if let Some(v) = t.get("max_u_total_variation") {
        works.max_u_total_variation = Some(positive("works.max_u_total_variation", v)?);
    }
    if let Some(v) = t.get("max_q_hat_rel_err") {
        works.max_q_hat_rel_err = Some(positive("works.max_q_hat_rel_err", v)?);
    }
    Ok(works)
}

/// The variants (their `grids` left empty) and each one's `grids` list as written.
fn variants(
    value: &toml::Value,
    base: &toml::Table,
) -> Result<(Vec<Variant>, Vec<Option<toml::Value>>), SpecError> {
    let list = value
        .as_array()
        .ok_or_else(|| bad("variant", "must be a list of tables ([[variant]])"))?;
    if list.is_empty() {
        return Err(bad("variant", "must not be empty"));
    }
    let mut out: Vec<Variant> = Vec::new();
    let mut grids = Vec::new();
    for (i, v) in list.iter().enumerate() {
        let at = format!("variant[{i}]");
        let t = table(&at, v)?;
        check_keys(&at, t, &["name", "set", "grids"])?;
        let name = match t.get("name") {
            Some(toml::Value::String(s)) if name_ok(s) => s.clone(),
            Some(other) => {
                return Err(bad(
                    format!("{at}.name"),
                    format!("must be 1-64 of [A-Za-z0-9_-], got {other}"),
                ))
            }
            None => return Err(bad(format!("{at}.name"), "missing")),
        };
        if out.iter().any(|o| o.name == name) {
            return Err(bad(format!("{at}.name"), format!("repeats \"{name}\"")));
        }
        let set = match t.get("set") {
            Some(s) => overrides::flatten(table(&format!("{at}.set"), s)?),
            None => Vec::new(),
        };
        let file = overrides::apply(base, &set)
            .map_err(|e| bad(format!("{at}.set.\"{}\"", e.key), e.reason))?;
        out.push(Variant {
            name,
            set,
            file,
            grids: Vec::new(),
        });
        grids.push(t.get("grids").cloned());
    }
    Ok((out, grids))
}

fn axis_values(at: &str, axis: Axis, value: &toml::Value) -> Result<Vec<f64>, SpecError> {
    let list = value.as_array().ok_or_else(|| {
        bad(
            at,
            format!("must be a list of numbers, e.g. [1.0, 2.0], got {value}"),
        )
    })?;
    if list.is_empty() {
        return Err(bad(at, "must not be empty"));
    }
    let mut out: Vec<f64> = Vec::with_capacity(list.len());
    for (i, item) in list.iter().enumerate() {
        let field = format!("{at}[{i}]");
        let v = positive(&field, item)?;
        if axis.is_integer() && (v.fract() != 0.0 || v > f64::from(u32::MAX)) {
            return Err(bad(field, format!("must be a whole number, got {v}")));
        }
        if out.contains(&v) {
            return Err(bad(field, format!("repeats {v}")));
        }
        out.push(v);
    }
    Ok(out)
}

fn grids(value: Option<&toml::Value>) -> Result<Vec<Grid>, SpecError> {
    let (tables, single): (Vec<&toml::Value>, bool) = match value {
        None => {
            return Err(bad(
                "grid",
                format!(
                    "missing: a [grid] (or [[grid]]s) of axes ({})",
                    Axis::names()
                ),
            ))
        }
        Some(v @ toml::Value::Table(_)) => (vec![v], true),
        Some(toml::Value::Array(list)) if !list.is_empty() => (list.iter().collect(), false),
        Some(_) => return Err(bad("grid", "must be a table or a non-empty list of tables")),
    };
    let mut out: Vec<Grid> = Vec::new();
    for (i, v) in tables.into_iter().enumerate() {
        let at = if single {
            "grid".to_string()
        } else {
            format!("grid[{i}]")
        };
        let t = table(&at, v)?;
        let mut axes = Vec::new();
        for key in t.keys().filter(|k| *k != "name") {
            if Axis::from_name(key).is_none() {
                return Err(bad(
                    format!("{at}.{key}"),
                    format!("unknown axis (known: {})", Axis::names()),
                ));
            }
        }
        for axis in Axis::ALL {
            if let Some(value) = t.get(axis.name()) {
                let field = format!("{at}.{}", axis.name());
                let values = axis_values(&field, axis, value)?;
                axes.push((axis, values));
            }
        }
        if axes.is_empty() {
            return Err(bad(at, format!("no axis given (known: {})", Axis::names())));
        }
        let name = match t.get("name") {
            None => axes
                .iter()
                .map(|(a, _)| a.name())
                .collect::<Vec<_>>()
                .join("-"),
            Some(toml::Value::String(s)) if name_ok(s) => s.clone(),
            Some(other) => {
                return Err(bad(
                    format!("{at}.name"),
                    format!("must be 1-64 of [A-Za-z0-9_-], got {other}"),
                ))
            }
        };
        if out.iter().any(|g| g.name == name) {
            return Err(bad(format!("{at}.name"), format!("repeats \"{name}\"")));
        }
        out.push(Grid { name, axes });
    }
    Ok(out)
}

/// Every grid has a variant that runs on it, and sensor noise is scaled only where every
/// variant on the grid measures with noise ("estimated").
fn check_grids(grids: &[Grid], variants: &[Variant], single: bool) -> Result<(), SpecError> {
    for (g, grid) in grids.iter().enumerate() {
        let at = if single {
            "grid".to_string()
        } else {
            format!("grid[{g}]")
        };
        let on: Vec<&Variant> = variants.iter().filter(|v| v.grids.contains(&g)).collect();
        if on.is_empty() {
            return Err(bad(at, "no variant runs on it (see the variants' grids)"));
        }
        let Some(values) = grid.values(Axis::SensorNoiseScale) else {
            continue;
        };
        if values.iter().all(|v| *v == 1.0) {
            continue;
        }
        if let Some(exact) = on
            .iter()
            .find(|v| v.file.simulation.measurement == MeasurementMode::Exact)
        {
            return Err(bad(
                format!("{at}.sensor_noise_scale"),
                format!(
                    "variant \"{}\" measures exactly (simulation.measurement = \"exact\"): \
                     sensor noise acts only in \"estimated\"",
                    exact.name
                ),
            ));
        }
    }
    Ok(())
}
