//! pneuma-bridge: serves an axis's shared-memory streams outward (Prometheus `/metrics`).
//! See the library docs; exit codes as every pneuma binary (pneuma_cli).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::Context;
use clap::Parser;
use pneuma_bridge::config::BridgeConfig;
use pneuma_bridge::http::MetricsServer;
use pneuma_bridge::store::MetricsStore;
use pneuma_bridge::{subscribe, BridgeError};
use pneuma_cli::{ExitKind, Failure};

#[derive(Debug, Parser)]
#[command(
    name = "pneuma-bridge",
    version,
    about = "Serves an axis's shared-memory streams outward: Prometheus /metrics",
    after_help = "Exit codes: 0 stopped by SIGINT/SIGTERM, 1 runtime failure, 2 bad arguments or config, 3 no daemon within --wait."
)]
struct Cli {
    /// TOML config (every key optional; defaults in bridge/pneuma-bridge.example.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Axis name (as in the daemon's config); overrides the config's `axis`.
    #[arg(long)]
    axis: Option<String>,
    /// Address of the /metrics listener; overrides `metrics.listen` (default 127.0.0.1:9464).
    #[arg(long)]
    listen: Option<SocketAddr>,
    /// State samples handed on per second; overrides `rates.state_hz` (default 200).
    #[arg(long)]
    state_hz: Option<f64>,
    /// Give up when no daemon appears within this many seconds at start-up; overrides `wait_s`.
    #[arg(long)]
    wait: Option<f64>,
}

/// The failure of `error` with `context`: bad input (2), unavailable (3) or runtime (1), as
/// the logger does.
fn failure(context: &'static str) -> impl Fn(BridgeError) -> Failure {
    move |error| {
        let kind = if error.is_bad_input() {
            ExitKind::BadInput
        } else if error.is_unavailable() {
            ExitKind::Unavailable
        } else {
            ExitKind::Failure
        };
        Failure::new(kind, anyhow::Error::from(error).context(context))
    }
}

fn run(cli: Cli) -> Result<(), Failure> {
    let mut config = match &cli.config {
        Some(path) => BridgeConfig::from_file(path).map_err(failure("the config"))?,
        None => BridgeConfig::default(),
    };
    if let Some(axis) = cli.axis {
        config.axis = axis;
    }
    if let Some(listen) = cli.listen {
        config.metrics.listen = listen;
    }
    if let Some(hz) = cli.state_hz {
        config.rates.state_hz = hz;
    }
    if let Some(wait) = cli.wait {
        config.wait_s = wait;
    }
    let settings = config.validate().map_err(failure("the config"))?;
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone())
            .context("installing the signal handlers")?;
    }
    let store = Arc::new(MetricsStore::new(
        settings.axis.as_str(),
        settings.latency_bounds.clone(),
    ));
    let server = MetricsServer::bind(settings.listen).map_err(failure("the metrics endpoint"))?;
    let addr = server
        .local_addr()
        .map_err(failure("the metrics endpoint"))?;
    server
        .spawn(Arc::clone(&store))
        .map_err(failure("the metrics endpoint"))?;
    tracing::info!(axis = %settings.axis, "metrics at http://{addr}/metrics");
    subscribe::run(&settings, &stop, |update| store.apply(&update))
        .map_err(failure("following the daemon"))?;
    tracing::info!("stopped");
    Ok(())
}

fn main() -> ExitCode {
    pneuma_cli::init_logging("info");
    let cli = Cli::parse();
    pneuma_cli::exit("pneuma-bridge", run(cli))
}
