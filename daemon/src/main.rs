//! `pneumad`: the pneumatic servo controller daemon. Subcommands: `simulate` (the control loop
//! in simulated time against the plant library; issue 3). `run` and `check-config` (the
//! real-time loop over CAN) come with issue 6.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand};
use pneuma_daemon::sim;
use pneuma_daemon::SimulationFile;

/// The pneumatic servo controller daemon (cascade nonlinear control with flow adaptation).
#[derive(Debug, Parser)]
#[command(name = "pneumad", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the control loop in simulated time against the plant library, writing
    /// trace.csv, summary.json, config.toml and PNG plots into --out.
    Simulate(SimulateArgs),
}

#[derive(Debug, Args)]
struct SimulateArgs {
    /// Print the built-in scenario names, one a line, and exit.
    #[arg(long)]
    list: bool,
    /// A built-in scenario (see --list).
    #[arg(long, conflicts_with_all = ["config", "list"])]
    scenario: Option<String>,
    /// A TOML file: the daemon's config schema plus [plant] and [simulation]
    /// (see daemon/pneumad.example.toml).
    #[arg(long, conflicts_with = "list")]
    config: Option<PathBuf>,
    /// Output directory (created if missing).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Simulated duration, s (overrides [simulation] duration_s).
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
}

/// A failure with its exit code: 2 for bad arguments or config, 1 otherwise.
struct Failure {
    code: u8,
    error: anyhow::Error,
}

fn usage(error: anyhow::Error) -> Failure {
    Failure { code: 2, error }
}

fn simulate(args: SimulateArgs) -> Result<(), Failure> {
    if args.list {
        for name in sim::SCENARIOS {
            println!("{name}");
        }
        return Ok(());
    }
    let (mut file, name) = match (&args.scenario, &args.config) {
        (Some(name), None) => {
            let file = sim::scenario(name).ok_or_else(|| {
                usage(anyhow::anyhow!(
                    "--scenario: unknown scenario `{name}` (known: {})",
                    sim::SCENARIOS.join(", ")
                ))
            })?;
            (file, name.clone())
        }
        (None, Some(path)) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("--config: reading {}", path.display()))
                .map_err(usage)?;
            let file = SimulationFile::from_toml_str(&text)
                .with_context(|| format!("--config: {}", path.display()))
                .map_err(usage)?;
            let name = path.file_stem().map_or_else(
                || "config".to_string(),
                |s| s.to_string_lossy().into_owned(),
            );
            (file, name)
        }
        _ => {
            return Err(usage(anyhow::anyhow!(
                "give exactly one of --scenario NAME or --config FILE (or --list)"
            )))
        }
    };
    let out = args
        .out
        .ok_or_else(|| usage(anyhow::anyhow!("--out DIR is required to run a simulation")))?;
    if let Some(d) = args.duration {
        file.simulation.duration_s = d;
    }
    file.validate().map_err(|e| {
        usage(anyhow::anyhow!(if args.duration.is_some()
            && e.field() == Some("simulation.duration_s")
        {
            format!("--duration: {e}")
        } else {
            e.to_string()
        }))
    })?;
    tracing::info!(scenario = %name, duration_s = file.simulation.duration_s, measurement = file.simulation.measurement.name(), "simulating");
    let started = std::time::Instant::now();
    let result = sim::run(&file, &name).map_err(|e| usage(e.into()))?;
    let wall_s = started.elapsed().as_secs_f64();
    let written = sim::write_outputs(&result, &file, &out).map_err(|e| Failure {
        code: 1,
        error: e.into(),
    })?;
    let s = &result.summary;
    tracing::info!(
        wall_s,
        max_abs_err_mm_after_2s = s.max_abs_err_mm_after_2s,
        rms_err_mm_after_2s = s.rms_err_mm_after_2s,
        u_total_variation = s.u_total_variation,
        q_converge_ms = ?s.q_converge_ms,
        "done"
    );
    for path in written {
        println!("{}", path.display());
    }
    Ok(())
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(args) => simulate(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("pneumad: {:#}", f.error);
            ExitCode::from(f.code)
        }
    }
}
