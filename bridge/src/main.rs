//! pneuma-bridge: serves an axis's shared-memory streams outward (Prometheus `/metrics`, the
//! Foxglove live view).
//! See the library docs; exit codes as every pneuma binary (pneuma_cli).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context;
use clap::Parser;
use pneuma_bridge::config::{BridgeConfig, Settings};
use pneuma_bridge::foxglove::{self, LiveCounts, LiveError, LiveOptions};
use pneuma_bridge::http::MetricsServer;
use pneuma_bridge::remote::{self, RemoteCounts, RemoteError, RemoteOptions};
use pneuma_bridge::store::MetricsStore;
use pneuma_bridge::{subscribe, BridgeError};
use pneuma_cli::{ExitKind, Failure};
use shm_schema::ShmError;

#[derive(Debug, Parser)]
#[command(
    name = "pneuma-bridge",
    version,
    about = "Serves an axis's shared-memory streams outward: Prometheus /metrics, a Foxglove WebSocket live view with the gains, law and adaptation as parameters, and zenoh (docs/remote.md)",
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
    /// Address of the Foxglove WebSocket server; overrides `foxglove.listen` (default
    /// 127.0.0.1:8765; port 0: a free one, printed).
    #[arg(long)]
    foxglove_listen: Option<SocketAddr>,
    /// No Foxglove live view; overrides `foxglove.enabled`.
    #[arg(long)]
    no_foxglove: bool,
    /// Publish the axis on zenoh, listening on this endpoint (e.g. tcp/0.0.0.0:7447); sets
    /// `zenoh.enabled` and replaces `zenoh.listen` (docs/remote.md).
    #[arg(long, value_name = "ENDPOINT")]
    zenoh_listen: Option<String>,
    /// The site of the zenoh keys pneuma/<site>/<axis>/...; overrides `zenoh.site`.
    #[arg(long)]
    site: Option<String>,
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

type LiveThread = std::thread::JoinHandle<Result<Option<LiveCounts>, LiveError>>;
type RemoteThread = std::thread::JoinHandle<Result<Option<RemoteCounts>, RemoteError>>;

/// Runs one side of the bridge (the live view, the zenoh side) on a thread `name` of its own;
/// when it fails, the whole process stops (exit code from its error).
fn spawn_side<T: Send + 'static, E: Send + 'static>(
    name: &str,
    what: &'static str,
    stop: &Arc<AtomicBool>,
    run: impl FnOnce(&AtomicBool) -> Result<T, E> + Send + 'static,
) -> Result<std::thread::JoinHandle<Result<T, E>>, Failure> {
    let stop = Arc::clone(stop);
    std::thread::Builder::new()
        .name(name.to_owned())
        .spawn(move || {
            let result = run(&stop);
            if result.is_err() {
                stop.store(true, Ordering::Relaxed);
            }
            result
        })
        .map_err(|error| Failure::runtime(anyhow::Error::from(error).context(what)))
}

/// The zenoh side on its own thread.
fn spawn_remote(
    settings: &Settings,
    options: RemoteOptions,
    stop: &Arc<AtomicBool>,
) -> Result<RemoteThread, Failure> {
    let (axis, wait) = (settings.axis.clone(), settings.wait_for_daemon);
    spawn_side("bridge-zenoh", "the zenoh side", stop, move |stop| {
        remote::serve(&axis, &options, wait, stop)
    })
}

/// The failure of the zenoh side: no daemon within the wait is unavailable (3), a session that
/// cannot open (an endpoint that cannot be bound) a runtime failure.
fn remote_failure(error: RemoteError) -> Failure {
    let kind = match &error {
        RemoteError::GaveUp { .. }
        | RemoteError::Shm(ShmError::DaemonNotRunning { .. } | ShmError::Timeout { .. }) => {
            ExitKind::Unavailable
        }
        _ => ExitKind::Failure,
    };
    Failure::new(kind, anyhow::Error::from(error).context("the zenoh side"))
}

/// The Foxglove live view on its own thread (it prints its URL once listening).
fn spawn_live_view(
    settings: &Settings,
    options: LiveOptions,
    stop: &Arc<AtomicBool>,
) -> Result<LiveThread, Failure> {
    let (axis, wait) = (settings.axis.clone(), settings.wait_for_daemon);
    spawn_side("bridge-foxglove", "the live view", stop, move |stop| {
        foxglove::serve(&axis, &options, wait, stop, |port| {
            println!("Foxglove: ws://{}:{port} (axis {axis})", options.host);
        })
    })
}

/// The failure of the live view: no daemon within the wait is unavailable (3).
fn live_failure(error: LiveError) -> Failure {
    let kind = match &error {
        LiveError::GaveUp { .. }
        | LiveError::Shm(ShmError::DaemonNotRunning { .. } | ShmError::Timeout { .. }) => {
            ExitKind::Unavailable
        }
        LiveError::Rate { .. } => ExitKind::BadInput,
        _ => ExitKind::Failure,
    };
    Failure::new(
        kind,
        anyhow::Error::from(error).context("the Foxglove live view"),
    )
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
    if let Some(listen) = cli.foxglove_listen {
        config.foxglove.listen = listen;
    }
    if cli.no_foxglove {
        config.foxglove.enabled = false;
    }
    if let Some(endpoint) = cli.zenoh_listen {
        config.zenoh.enabled = true;
        config.zenoh.listen = vec![endpoint];
    }
    if let Some(site) = cli.site {
        config.zenoh.site = site;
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
    let live = settings
        .foxglove
        .clone()
        .map(|options| spawn_live_view(&settings, options, &stop))
        .transpose()?;
    let zenoh = settings
        .remote
        .clone()
        .map(|options| spawn_remote(&settings, options, &stop))
        .transpose()?;
    let followed = subscribe::run(&settings, &stop, |update| store.apply(&update));
    // the live view and the zenoh side stop with the loop, whatever ended it
    stop.store(true, Ordering::Relaxed);
    let live = live.map(|thread| thread.join());
    let zenoh = zenoh.map(|thread| thread.join());
    followed.map_err(failure("following the daemon"))?;
    match zenoh {
        Some(Ok(Ok(Some(counts)))) => println!(
            "zenoh: state received {} published {}, diagnostics published {}, events published {}, publish errors {}, queries answered {}",
            counts.state_received,
            counts.published.state,
            counts.published.diagnostics,
            counts.published.events,
            counts.publish_errors,
            counts.queries
        ),
        Some(Ok(Err(error))) => return Err(remote_failure(error)),
        Some(Err(_)) => return Err(Failure::runtime(anyhow::anyhow!("the zenoh side panicked"))),
        Some(Ok(Ok(None))) | None => {}
    }
    match live {
        Some(Ok(Ok(Some(counts)))) => println!(
            "foxglove: state received {} sent {}, diagnostics sent {}, events sent {}, parameter writes {}",
            counts.state_received,
            counts.state_sent,
            counts.diagnostics_sent,
            counts.events_sent,
            counts.parameter_writes
        ),
        Some(Ok(Err(error))) => return Err(live_failure(error)),
        Some(Err(_)) => return Err(Failure::runtime(anyhow::anyhow!("the live view panicked"))),
        Some(Ok(Ok(None))) | None => {}
    }
    tracing::info!("stopped");
    Ok(())
}

fn main() -> ExitCode {
    pneuma_cli::init_logging("info");
    let cli = Cli::parse();
    pneuma_cli::exit("pneuma-bridge", run(cli))
}
