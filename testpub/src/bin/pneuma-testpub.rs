//! pneuma-testpub: a synthetic daemon (the pneuma-testpub library) for the logger's and the
//! supervisor's multi-process tests, checks and benchmarks: state at --rate-hz, diagnostics at
//! 1 Hz, events, command server.
//! Prints its run summary as JSON on stdout when it stops (duration over, SIGINT or SIGTERM).

use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

use clap::Parser;
use pneuma_testpub::{run, RunOptions};
use shm_schema::AxisName;

#[derive(Debug, Parser)]
#[command(
    name = env!("CARGO_BIN_NAME"),
    version,
    about = "Synthetic pneuma daemon publishing on shared memory (for tests)"
)]
struct Args {
    /// Axis to serve.
    #[arg(long, default_value = "axis0")]
    axis: AxisName,
    /// State publishing rate [Hz].
    #[arg(long, default_value_t = 1000.0)]
    rate_hz: f64,
    /// Stop after this many seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// Latch a following-error fault at this cycle.
    #[arg(long)]
    fault_at_cycle: Option<u64>,
    /// Start in Running instead of Ready.
    #[arg(long)]
    armed: bool,
    /// Wait for this many state subscribers before the first cycle.
    #[arg(long, default_value_t = 0)]
    wait_for_subscribers: usize,
}

fn main() -> ExitCode {
    pneuma_cli::init_logging("warn");
    let args = Args::parse();
    if !(args.rate_hz.is_finite() && args.rate_hz > 0.0 && args.rate_hz <= 100_000.0) {
        eprintln!(
            "invalid --rate-hz {}: expected 0 < rate <= 100000",
            args.rate_hz
        );
        return ExitCode::from(2);
    }
    if args.duration.is_some_and(|d| !(d.is_finite() && d > 0.0)) {
        eprintln!("invalid --duration: expected a positive number of seconds");
        return ExitCode::from(2);
    }
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        if let Err(error) = signal_hook::flag::register(signal, stop.clone()) {
            eprintln!("cannot install signal handler: {error}");
            return ExitCode::FAILURE;
        }
    }
    let options = RunOptions {
        axis: args.axis,
        rate_hz: args.rate_hz,
        duration: args.duration.map(Duration::from_secs_f64),
        fault_at_cycle: args.fault_at_cycle,
        start_armed: args.armed,
        wait_for_subscribers: args.wait_for_subscribers,
        diagnostics_every: (args.rate_hz.round() as u64).max(1),
    };
    match run(&options, &stop) {
        Ok(summary) => {
            println!("{}", serde_json::to_string(&summary).unwrap_or_default());
            ExitCode::SUCCESS
        }
        Err(error) => {
            eprintln!("{}: {error}", env!("CARGO_BIN_NAME"));
            ExitCode::FAILURE
        }
    }
}
