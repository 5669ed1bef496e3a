//! A resolved sweep ([`Spec`], made by [`super::parse`] from the sweep file, whose format the
//! module docs of [`crate::sweep`] describe): its base, variants, grids and heat maps; its
//! runs ([`Spec::points`], in grid order) and `sweep.toml` ([`Spec::to_toml_string`]).

use std::path::PathBuf;

use super::axes::Axis;
use super::outcome::{Metric, Works};
use super::overrides::{self, Override};
use crate::config::SimulationFile;

/// A sweep file that cannot be run.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// The file cannot be read.
    #[error("reading {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The text is not TOML.
    #[error("not valid TOML: {0}")]
    Syntax(String),
    /// A field is missing, unknown or out of range.
    #[error("{field}: {reason}")]
    Field {
        /// The field, e.g. `grid.friction_scale[2]` or `variant[1].set."a.b"`.
        field: String,
        /// What is wrong.
        reason: String,
    },
}

impl SpecError {
    /// The field at fault, when there is one.
    pub fn field(&self) -> Option<&str> {
        match self {
            Self::Field { field, .. } => Some(field),
            _ => None,
        }
    }
}

/// A [`SpecError::Field`].
pub fn bad(field: impl Into<String>, reason: impl Into<String>) -> SpecError {
    SpecError::Field {
        field: field.into(),
        reason: reason.into(),
    }
}

/// A controller (or any config) variant: overrides of the base.
#[derive(Debug, Clone, PartialEq)]
pub struct Variant {
    /// Its name (`[A-Za-z0-9_-]`, used in file names).
    pub name: String,
    /// Its dotted-key overrides, applied to the base.
    pub set: Vec<Override>,
    /// The base with them applied.
    pub file: SimulationFile,
    /// Indices of the grids it runs on (`grids = [...]`; default all).
    pub grids: Vec<usize>,
}

/// One grid: axes (in [`Axis::ALL`] order) and their values (in the file's order).
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Its name (`[A-Za-z0-9_-]`).
    pub name: String,
    /// The axes given and their values.
    pub axes: Vec<(Axis, Vec<f64>)>,
}

impl Grid {
    /// Runs of this grid per variant (the product of the axes' lengths).
    pub fn len(&self) -> usize {
        self.axes.iter().map(|(_, v)| v.len()).product()
    }

    /// Always false: a grid has at least one axis of at least one value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The values of `axis`, if this grid has it.
    pub fn values(&self, axis: Axis) -> Option<&[f64]> {
        self.axes
            .iter()
            .find(|(a, _)| *a == axis)
            .map(|(_, v)| v.as_slice())
    }
}

/// A heat map to draw: a pair of axes of one grid, for some metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct Heatmap {
    /// Index of the grid in [`Spec::grids`].
    pub grid: usize,
    /// Horizontal axis.
    pub x: Axis,
    /// Vertical axis.
    pub y: Axis,
    /// The metrics, one PNG each (per variant).
    pub metrics: Vec<Metric>,
    /// Indices of the variants drawn (`variants = [...]`; default all).
    pub variants: Vec<usize>,
}

/// A resolved sweep file.
#[derive(Debug, Clone, PartialEq)]
pub struct Spec {
    /// Optional title (`title`).
    pub title: Option<String>,
    /// Where the base came from: the scenario name, `inline` or the file.
    pub base_source: String,
    /// The base: the scenario/inline/file config with the top-level `set`, `duration_s` and
    /// `seed` applied.
    pub base: SimulationFile,
    /// The "works" thresholds.
    pub works: Works,
    /// The variants (one named "base" without overrides when the file declares none).
    pub variants: Vec<Variant>,
    /// Whether the file declared `[[variant]]`s (then file names carry the variant's name).
    pub declared_variants: bool,
    /// The grids.
    pub grids: Vec<Grid>,
    /// The heat maps.
    pub heatmaps: Vec<Heatmap>,
}

/// One run: a point of a grid under a variant.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// Index of the grid.
    pub grid: usize,
    /// Index of the point in its grid (grid order).
    pub index_in_grid: usize,
    /// Index of the variant.
    pub variant: usize,
    /// The value of every axis, in [`Axis::ALL`] order (the base's where the grid has none).
    pub values: [f64; 6],
    /// The file to run, or the dotted key and reason the daemon refuses it for.
    pub file: Result<SimulationFile, (String, String)>,
}

impl Point {
    /// The value of `axis` at this point.
    pub fn value(&self, axis: Axis) -> f64 {
        self.values[Axis::ALL.iter().position(|a| *a == axis).unwrap_or(0)]
    }
}

impl Spec {
    /// Every run, in order: grid by grid, each grid's points in grid order (the axes in
    /// [`Axis::ALL`] order, the first slowest), and at each point the variants in file order.
    pub fn points(&self) -> Vec<Point> {
        let mut out = Vec::new();
        for (g, grid) in self.grids.iter().enumerate() {
            for index_in_grid in 0..grid.len() {
                // the point's index per axis, last axis fastest
                let mut rest = index_in_grid;
                let mut picked = vec![0.0; grid.axes.len()];
                for (k, (_, values)) in grid.axes.iter().enumerate().rev() {
                    picked[k] = values[rest % values.len()];
                    rest /= values.len();
                }
                for (v, variant) in self.variants.iter().enumerate() {
                    if !variant.grids.contains(&g) {
                        continue;
                    }
                    let mut file = variant.file.clone();
                    let values = Axis::ALL.map(|axis| {
                        match grid.axes.iter().position(|(a, _)| *a == axis) {
                            Some(k) => picked[k],
                            None => axis.base_value(&variant.file),
                        }
                    });
                    for (k, (axis, _)) in grid.axes.iter().enumerate() {
                        axis.apply(&mut file, picked[k]);
                    }
                    let file = match file.validate() {
                        Ok(()) => Ok(file),
                        Err(e) => Err((e.field().unwrap_or("config").to_string(), e.to_string())),
                    };
                    out.push(Point {
                        grid: g,
                        index_in_grid,
                        variant: v,
                        values,
                        file,
                    });
                }
            }
        }
        out
    }

    /// The number of runs.
    pub fn run_count(&self) -> usize {
        (0..self.grids.len())
            .map(|g| self.grids[g].len() * self.variants_on(g).len())
            .sum()
    }

    /// Indices of the variants that run on grid `g`.
    pub fn variants_on(&self, g: usize) -> Vec<usize> {
        (0..self.variants.len())
            .filter(|&v| self.variants[v].grids.contains(&g))
            .collect()
    }

    /// `sweep.toml`: this spec as a sweep file, the base resolved to every key (running it
    /// again gives the same sweep).
    pub fn to_toml_string(&self) -> String {
        let mut top = toml::Table::new();
        if let Some(title) = &self.title {
            top.insert("title".into(), title.clone().into());
        }
        let mut works = toml::Table::new();
        works.insert("max_error_mm".into(), self.works.max_error_mm.into());
        if let Some(v) = self.works.max_u_total_variation {
            works.insert("max_u_total_variation".into(), v.into());
        }
        if let Some(v) = self.works.max_q_hat_rel_err {
            works.insert("max_q_hat_rel_err".into(), v.into());
        }
        top.insert("works".into(), works.into());
        if self.declared_variants {
            let list: Vec<toml::Value> = self
                .variants
                .iter()
                .map(|v| {
                    let mut t = toml::Table::new();
                    t.insert("name".into(), v.name.clone().into());
                    let set: toml::Table = v.set.iter().cloned().collect();
                    if !set.is_empty() {
                        t.insert("set".into(), set.into());
                    }
                    if v.grids.len() < self.grids.len() {
                        let names: Vec<toml::Value> = v
                            .grids
                            .iter()
                            .map(|&g| self.grids[g].name.clone().into())
                            .collect();
                        t.insert("grids".into(), names.into());
                    }
                    t.into()
                })
                .collect();
            top.insert("variant".into(), list.into());
        }
        let grids: Vec<toml::Value> = self
            .grids
            .iter()
            .map(|g| {
                let mut t = toml::Table::new();
                t.insert("name".into(), g.name.clone().into());
                for (axis, values) in &g.axes {
                    let list: Vec<toml::Value> = values
                        .iter()
                        .map(|&v| {
                            if axis.is_integer() {
                                toml::Value::Integer(v as i64)
                            } else {
                                toml::Value::Float(v)
                            }
                        })
                        .collect();
                    t.insert(axis.name().into(), list.into());
                }
                t.into()
            })
            .collect();
        top.insert("grid".into(), grids.into());
        if !self.heatmaps.is_empty() {
            let list: Vec<toml::Value> = self
                .heatmaps
                .iter()
                .map(|h| {
                    let mut t = toml::Table::new();
                    t.insert("grid".into(), self.grids[h.grid].name.clone().into());
                    t.insert("x".into(), h.x.name().into());
                    t.insert("y".into(), h.y.name().into());
                    let metrics: Vec<toml::Value> =
                        h.metrics.iter().map(|m| m.name().into()).collect();
                    t.insert("metrics".into(), metrics.into());
                    if self.declared_variants {
                        let names: Vec<toml::Value> = h
                            .variants
                            .iter()
                            .map(|&v| self.variants[v].name.clone().into())
                            .collect();
                        t.insert("variants".into(), names.into());
                    }
                    t.into()
                })
                .collect();
            top.insert("heatmap".into(), list.into());
        }
        let mut base = toml::Table::new();
        base.insert("base".into(), overrides::to_table(&self.base).into());
        let text = |t: &toml::Table| {
            toml::to_string(t).unwrap_or_else(|e| format!("# not serializable: {e}\n"))
        };
        // the sweep first, then the base's [base.*] tables (valid TOML: no plain keys follow)
        format!(
            "# pneumad simulate --sweep: the resolved sweep (base `{}` written out with every \
             key, duration\n# and seed applied). Run it again with pneumad simulate --sweep \
             THIS_FILE --out DIR.\n{}\n{}",
            self.base_source,
            text(&top),
            text(&base)
        )
    }
}
