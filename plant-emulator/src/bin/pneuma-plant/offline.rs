//! `pneuma-plant offline`: open-loop run to a CSV trace, then a one-line JSON summary on
//! stdout (with `realtime_factor` = simulated seconds per wall-clock second).

use crate::BadInput;
use anyhow::Context;
use plant_emulator::{run_offline, CommandProfile, OfflineSummary, Plant, PlantConfig};
use serde::Serialize;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `pneuma-plant offline`.
#[derive(Debug, clap::Args)]
pub struct OfflineArgs {
    /// Valve command profile: const:U | step:U@T (0 before T s) | sine:AMPLITUDE,FREQ_HZ |
    /// file:PATH (CSV t,u, linear interpolation). U in [-1, 1].
    #[arg(long, value_name = "SPEC")]
    command: String,
    /// Simulated duration, s.
    #[arg(long, value_name = "SECONDS")]
    duration: f64,
    /// Plant config (TOML; see plant-emulator/plant.example.toml). Default: the reference plant (docs/model.md#reference-plant).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Integrator step, us (overrides integrator.step_s).
    #[arg(long, value_name = "N")]
    step_us: Option<f64>,
    /// Interval between CSV rows, us (rounded to a whole number of steps, >= one step).
    #[arg(long, value_name = "N", default_value_t = 1000.0)]
    sample_us: f64,
    /// Output CSV (columns t,u,y,v,p1,p2,z,friction,q1,q2; SI, pressures absolute).
    #[arg(long, value_name = "OUT.csv")]
    csv: PathBuf,
}

/// The JSON summary line.
#[derive(Debug, Serialize)]
struct Summary<'a> {
    command: &'a str,
    csv: String,
    #[serde(flatten)]
    run: OfflineSummary,
    wall_s: f64,
    realtime_factor: f64,
}

fn load_config(path: Option<&PathBuf>) -> anyhow::Result<PlantConfig> {
    let Some(path) = path else {
        return Ok(PlantConfig::default());
    };
    let text = std::fs::read_to_string(path)
        .map_err(|e| BadInput(format!("--config {}: cannot read: {e}", path.display())))?;
    PlantConfig::from_toml_str(&text)
        .map_err(|e| BadInput(format!("--config {}: {e}", path.display())).into())
}

/// Runs the subcommand.
pub fn run(args: &OfflineArgs) -> anyhow::Result<()> {
    if !(args.duration.is_finite() && args.duration > 0.0) {
        return Err(BadInput(format!(
            "--duration must be a finite number > 0, got {}",
            args.duration
        ))
        .into());
    }
    let mut config = load_config(args.config.as_ref())?;
    if let Some(step_us) = args.step_us {
        config.integrator.step_s = step_us * 1e-6;
        if let Err(e) = config.validate() {
            return Err(BadInput(format!("--step-us {step_us}: {e}")).into());
        }
    }
    let profile =
        CommandProfile::parse(&args.command).map_err(|e| BadInput(format!("--command: {e}")))?;
    let step_s = config.integrator.step_s;
    let sample_s = args.sample_us * 1e-6;
    if !(sample_s.is_finite() && sample_s >= step_s * (1.0 - 1e-9)) {
        return Err(BadInput(format!(
            "--sample-us must be >= the integrator step ({} us), got {}",
            step_s * 1e6,
            args.sample_us
        ))
        .into());
    }
    let sample_every_steps = (sample_s / step_s).round().max(1.0) as u64;
    let plant = Plant::new(config).map_err(|e| BadInput(e.to_string()))?;

    let file = std::fs::File::create(&args.csv)
        .with_context(|| format!("creating {}", args.csv.display()))?;
    let mut csv = BufWriter::with_capacity(1 << 16, file);
    tracing::info!(
        command = %args.command,
        duration_s = args.duration,
        step_us = step_s * 1e6,
        sample_us = sample_every_steps as f64 * step_s * 1e6,
        csv = %args.csv.display(),
        "offline run"
    );
    let started = Instant::now();
    let run = run_offline(
        &plant,
        &profile,
        args.duration,
        sample_every_steps,
        &mut csv,
    )
    .and_then(|summary| csv.flush().map(|()| summary))
    .with_context(|| format!("writing {}", args.csv.display()))?;
    let wall_s = started.elapsed().as_secs_f64();
    let summary = Summary {
        command: &args.command,
        csv: args.csv.display().to_string(),
        run,
        wall_s,
        realtime_factor: if wall_s > 0.0 {
            args.duration / wall_s
        } else {
            f64::INFINITY
        },
    };
    tracing::info!(wall_s, realtime_factor = summary.realtime_factor, "done");
    let line = serde_json::to_string(&summary).context("encoding the summary")?;
    let mut stdout = std::io::stdout().lock();
    writeln!(stdout, "{line}").context("writing the summary")?;
    Ok(())
}
