//! pneuma-bridge: the axis's shared memory to the outside (Foxglove live view). See the library
//! docs.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use pneuma_bridge::foxglove::{LiveError, LiveOptions, LiveView};
use shm_schema::{AxisName, ClientNode, ShmError};

#[derive(Debug, Parser)]
#[command(
    name = "pneuma-bridge",
    version,
    about = "Serves an axis's shared-memory streams outside the machine: a Foxglove WebSocket live view with the gains, law and adaptation as parameters"
)]
struct Cli {
    /// Axis name (as in the daemon's config).
    #[arg(long, default_value = "axis0")]
    axis: AxisName,
    /// Address the Foxglove WebSocket server binds (it takes parameter writes: keep it local
    /// unless the network is trusted).
    #[arg(long, default_value = "127.0.0.1")]
    foxglove_host: String,
    /// Port of the Foxglove WebSocket server (0: a free one).
    #[arg(long, default_value_t = 8765)]
    foxglove_port: u16,
    /// State messages per second to Foxglove at most (the daemon publishes every cycle).
    #[arg(long, default_value_t = 200.0)]
    foxglove_state_hz: f64,
    /// Diagnostics messages per second to Foxglove at most.
    #[arg(long, default_value_t = 10.0)]
    foxglove_diagnostics_hz: f64,
    /// Messages queued per Foxglove client; a slower client loses its oldest.
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u64).range(1..))]
    foxglove_backlog: u64,
    /// Offer arm, disarm and reset as the `machine` parameter. Off by default: a browser tab
    /// is not an operator station with an emergency stop in reach.
    #[arg(long)]
    allow_operator_commands: bool,
    /// How long a parameter write waits for the daemon's answer [ms].
    #[arg(long, default_value_t = 500)]
    command_timeout_ms: u64,
    /// Give up when no daemon appears within this many seconds (default: wait until stopped).
    #[arg(long)]
    wait: Option<f64>,
}

fn start(
    cli: &Cli,
    options: &LiveOptions,
    stop: &AtomicBool,
) -> Result<Option<LiveView>, anyhow::Error> {
    let began = Instant::now();
    let mut said = false;
    while !stop.load(Ordering::Relaxed) {
        let node = ClientNode::new(&cli.axis, "bridge")?;
        match LiveView::start(node, options.clone()) {
            Ok(view) => return Ok(Some(view)),
            Err(LiveError::Shm(error @ ShmError::DaemonNotRunning { .. })) => {
                if cli
                    .wait
                    .is_some_and(|wait| began.elapsed().as_secs_f64() >= wait)
                {
                    return Err(error.into());
                }
                if !said {
                    tracing::info!("{error}; waiting for it");
                    said = true;
                }
                std::thread::sleep(Duration::from_millis(200));
            }
            Err(error) => return Err(error.into()),
        }
    }
    Ok(None)
}

fn run(cli: Cli) -> Result<(), anyhow::Error> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone()).context("installing signal handlers")?;
    }
    let options = LiveOptions {
        host: cli.foxglove_host.clone(),
        port: cli.foxglove_port,
        state_rate_hz: cli.foxglove_state_hz,
        diagnostics_rate_hz: cli.foxglove_diagnostics_hz,
        backlog: usize::try_from(cli.foxglove_backlog).unwrap_or(usize::MAX),
        operator_commands: cli.allow_operator_commands,
        command_timeout: Duration::from_millis(cli.command_timeout_ms),
    };
    let Some(view) = start(&cli, &options, &stop)? else {
        return Ok(());
    };
    println!(
        "Foxglove: ws://{}:{} (axis {})",
        options.host,
        view.port(),
        cli.axis
    );
    let counts = view.run(&stop, Duration::from_millis(1))?;
    println!(
        "state received {} sent {}, diagnostics sent {}, events sent {}, parameter writes {}",
        counts.state_received,
        counts.state_sent,
        counts.diagnostics_sent,
        counts.events_sent,
        counts.parameter_writes
    );
    Ok(())
}

fn main() -> ExitCode {
    pneuma_cli::init_logging("info");
    let cli = Cli::parse();
    let result = run(cli).map_err(pneuma_logger::shm_failure);
    pneuma_cli::exit("pneuma-bridge", result)
}
