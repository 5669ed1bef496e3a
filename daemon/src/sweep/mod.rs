//! `pneumad simulate --sweep FILE --out DIR [--jobs N]`: the operating envelope. A grid over
//! the simulated plant's parameters (and the loop period), times a list of controller
//! variants, each point one `pneumad simulate` run ([`crate::sim::run`]), run in parallel,
//! written as a table and heat maps. docs/envelope.md is the envelope of the default config
//! (`scripts/envelope`).
//!
//! The sweep file (TOML; an example: docs/envelope/default.toml):
//!
//! ```toml
//! title = "..."                          # optional, the heading of sweep.md
//! base = "paper-vsc-under50-estimated"   # a built-in scenario (pneumad simulate --list), or
//! # base_file = "sim.toml"               # a simulation file, relative to the sweep file, or
//! # [base] ...                           # one inline: [base.controller], [base.plant.cylinder], ...
//! duration_s = 10.0                      # optional: simulation.duration_s (--duration wins)
//! seed = 1                               # optional: simulation.seed (the sensor noise's)
//! set = { "estimator.observer_bandwidth_rad_s" = 80.0 }   # optional overrides of the base
//!
//! [works]                  # a run is ok when it ends running (no fault), finite, and within:
//! max_error_mm = 10.0      # max |y - y_d| after 2 s (default 10 mm)
//! # max_u_total_variation = 200.0     # optional
//! # max_q_hat_rel_err = 0.05          # optional
//!
//! [[variant]]              # optional, any number: configs compared side by side
//! name = "vsc"             # [A-Za-z0-9_-]; without set: the base itself
//! [[variant]]
//! name = "prop"
//! set = { "controller.law" = "proportional" }   # dotted keys of the simulation file
//! # (or, after the variant's other keys, a [variant.set] table: controller.law = "...")
//! # grids = ["mass-friction"]   # optional: only on these grids (default all)
//!
//! [[grid]]                 # one [grid], or several [[grid]]s (planes), each its own product
//! name = "mass-friction"   # optional (default: the axes' names joined by -)
//! mass_kg = [0.75, 1.5, 3.0, 6.0]
//! friction_scale = [0.5, 1.0, 2.0, 4.0]
//!
//! [[heatmap]]              # a pair of axes of one grid (grid = "NAME" when several have it)
//! x = "friction_scale"
//! y = "mass_kg"
//! # metrics = ["max_error_mm", "u_total_variation", "q_hat_rel_err"]   # the default: all
//! # variants = ["vsc"]     # the default: all
//! # (the same pair again for other variants or metrics is fine; one file twice is not)
//! ```
//!
//! The axes ([`axes::Axis`]; an axis a grid does not give keeps the base's value):
//! `mass_kg` (the plant's moving mass; the controller keeps its own `[cylinder] mass_kg`),
//! `friction_scale` (multiplies the plant's LuGre Coulomb, static and viscous sigma2 levels),
//! `supply_pressure_pa` (the plant's supply, absolute; the controller reads it from the
//! supply sensor), `valve_flow_scale` (multiplies the plant valve's maximum flows; the
//! controller's Q_hat(0) stays, so adaptation has to find them, and the Q_hat error is relative
//! to the scaled true Q), `sensor_noise_scale` (multiplies the position and pressure noise;
//! only with `simulation.measurement = "estimated"`), `period_us` (the loop period). Every value
//! must be > 0, and lists must be non-empty without repeats. A point whose config the daemon
//! refuses (e.g. an estimator bandwidth above pi/T at a long period) is not run: its status is
//! `invalid:<key>`.
//!
//! Variants are dotted-key overrides merged into the TOML of the whole base before it is parsed
//! again, so any key of the simulation file works and an unknown one is an error naming it
//! ([`overrides`]). The order: the base, its `set`, `duration_s` and `seed`, the variant's
//! `set`, the grid's axes.
//!
//! Outputs in `--out`: `sweep.csv` (one row per grid point per variant, grid by grid in grid
//! order: the axes in the order above, the first slowest; the variants in file order at each
//! point; the figures, among them `q_all_within_5pct_ms`; status `ok`, `over-threshold`,
//! `fault:<name>`, `non-finite`, `invalid:<key>`), `sweep.md` (tables, two variants side by
//! side in each, heat maps and the derived "where it stops working"), one
//! `heatmap-<metric>-<x>-<y>[-<variant>].png` per heat map, metric and variant (the variant's
//! name when the file declares variants; each cell the worst case over the grid's other axes),
//! and `sweep.toml` (the resolved file, base written out). The runs are spread over `--jobs`
//! threads ([`exec`]); the outputs are the same for any number of jobs.
//!
//! Files: [`parse`] and [`parse_maps`] (the file checked, [`fields`] its values), [`spec`]
//! (the resolved sweep, its runs and `sweep.toml`), [`axes`], [`overrides`], [`outcome`]
//! (metrics and status), [`exec`] (the parallel runs), [`table`] (CSV and markdown),
//! [`limits`] (where it stops working), [`heatmap`] (PNGs).

pub mod axes;
pub mod exec;
pub mod fields;
pub mod heatmap;
pub mod limits;
pub mod outcome;
pub mod overrides;
pub mod parse;
pub mod parse_maps;
pub mod spec;
pub mod table;

use std::path::{Path, PathBuf};
use std::time::Instant;

pub use axes::Axis;
pub use outcome::{Metric, Outcome, Status, Works};
pub use parse::{load, parse};
pub use spec::{Point, Spec, SpecError};

use crate::sim_trace::OutputError;

/// A finished sweep: every run and its outcome, in the same order.
#[derive(Debug, Clone)]
pub struct SweepResult {
    /// The runs ([`Spec::points`]).
    pub points: Vec<Point>,
    /// Their outcomes.
    pub outcomes: Vec<Outcome>,
    /// Wall-clock time of the runs, s.
    pub wall_s: f64,
}

impl SweepResult {
    /// How many runs are ok.
    pub fn ok_count(&self) -> usize {
        self.outcomes.iter().filter(|o| o.status.is_ok()).count()
    }
}

/// Runs every point of `spec` on `jobs` threads.
pub fn run(spec: &Spec, jobs: usize) -> SweepResult {
    let points = spec.points();
    tracing::info!(
        runs = points.len(),
        jobs,
        grids = spec.grids.len(),
        variants = spec.variants.len(),
        duration_s = spec.base.simulation.duration_s,
        "sweep: starting"
    );
    let started = Instant::now();
    let outcomes = exec::execute(&points, &spec.works, jobs);
    let result = SweepResult {
        points,
        outcomes,
        wall_s: started.elapsed().as_secs_f64(),
    };
    let failed: Vec<String> = result
        .outcomes
        .iter()
        .filter(|o| !o.status.is_ok())
        .map(|o| o.status.name())
        .collect();
    tracing::info!(
        runs = result.outcomes.len(),
        ok = result.ok_count(),
        not_ok = failed.len(),
        over_threshold = failed.iter().filter(|s| *s == "over-threshold").count(),
        faulted = failed.iter().filter(|s| s.starts_with("fault:")).count(),
        wall_s = result.wall_s,
        "sweep: done"
    );
    result
}

fn write(path: &Path, text: &str) -> Result<PathBuf, OutputError> {
    crate::sim_trace::write_file(path, text.as_bytes())?;
    Ok(path.to_path_buf())
}

/// Writes `sweep.csv`, `sweep.md`, the heat maps and `sweep.toml` into `dir` (created if
/// missing); returns the files written.
pub fn write_outputs(
    spec: &Spec,
    result: &SweepResult,
    dir: &Path,
) -> Result<Vec<PathBuf>, OutputError> {
    crate::sim_trace::create_dir(dir)?;
    let (points, outcomes) = (&result.points, &result.outcomes);
    let mut written = vec![write(
        &dir.join("sweep.csv"),
        &table::csv(spec, points, outcomes),
    )?];
    let limits = limits::markdown(spec, points, outcomes);
    written.push(write(
        &dir.join("sweep.md"),
        &table::markdown(spec, points, outcomes, &limits),
    )?);
    written.extend(heatmap::write_heatmaps(dir, spec, points, outcomes)?);
    written.push(write(&dir.join("sweep.toml"), &spec.to_toml_string())?);
    Ok(written)
}
