//! pneuma-logger: records pneuma's shm streams to MCAP, exports CSV, plots. See the library docs.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, Subcommand};
use pneuma_logger::export::export_csv;
use pneuma_logger::mcap_sink::{ChunkCompression, SinkOptions};
use pneuma_logger::plot::plot_file;
use pneuma_logger::record::{record, RecordOptions};
use pneuma_logger::remote::record::{record_remote, RemoteRecordOptions};
use pneuma_logger::remote::session::{read_password, Auth, Mode, SessionOptions};
use pneuma_logger::remote::wire::Keys;
use shm_schema::AxisName;

#[derive(Debug, Parser)]
#[command(
    name = "pneuma-logger",
    version,
    about = "Records pneuma's shared-memory streams to MCAP, exports CSV, plots"
)]
struct Cli {
    #[command(subcommand)]
    command: Action,
}

#[derive(Debug, Subcommand)]
enum Action {
    /// Record state (every sample), diagnostics and events of an axis into MCAP.
    Record {
        /// Axis name (as in the daemon's config).
        #[arg(long, default_value = "axis0")]
        axis: AxisName,
        /// Output file; rotated files get .1, .2, ... before the extension.
        #[arg(long)]
        out: PathBuf,
        /// Stop after this many seconds of recording, counted from attaching (default: until
        /// SIGINT/SIGTERM).
        #[arg(long, value_parser = positive_seconds)]
        duration: Option<f64>,
        /// Start a new file when the current one reaches this many MiB.
        #[arg(long, value_parser = positive_number)]
        rotate_size_mb: Option<f64>,
        /// Start a new file after this many seconds.
        #[arg(long, value_parser = positive_seconds)]
        rotate_time: Option<f64>,
        /// Chunk compression.
        #[arg(long, value_enum, default_value = "zstd")]
        compression: ChunkCompression,
        /// Give up when no daemon appears within this many seconds (default: wait until stopped).
        #[arg(long, value_parser = positive_seconds)]
        wait: Option<f64>,
        /// Also write the summary as JSON to this file.
        #[arg(long)]
        summary_json: Option<PathBuf>,
        /// Record from a bridge's zenoh keys instead of shared memory: connect (client mode)
        /// to this zenoh endpoint, e.g. tcp/192.0.2.10:7447 (docs/remote.md). Without --wait,
        /// waits for the first state message until stopped.
        #[arg(long, value_name = "ENDPOINT")]
        remote: Option<String>,
        /// The axis's site in the zenoh keys pneuma/<site>/<axis>/... (with --remote).
        #[arg(long, default_value = pneuma_logger::remote::wire::DEFAULT_SITE, requires = "remote", value_parser = site_name)]
        site: String,
        /// zenoh user to authenticate as (with --remote; needs --password-file).
        #[arg(long, requires_all = ["remote", "password_file"])]
        user: Option<String>,
        /// File whose first line is the password of --user.
        #[arg(long, requires = "user")]
        password_file: Option<PathBuf>,
    },
    /// Export the state channel of a recording to CSV.
    Export {
        /// The MCAP file.
        input: PathBuf,
        /// Output CSV file.
        #[arg(long)]
        csv: PathBuf,
    },
    /// Plot y/y_d, the error, u, p1/p2 and Q_hat of a recording into a PNG.
    Plot {
        /// The MCAP file.
        input: PathBuf,
        /// Output PNG file.
        #[arg(long)]
        out: PathBuf,
        /// TTF font for the labels (default: DejaVuSans from fonts-dejavu-core).
        #[arg(long)]
        font: Option<PathBuf>,
        /// Image width [px].
        #[arg(long, default_value_t = 1200)]
        width: u32,
        /// Image height [px].
        #[arg(long, default_value_t = 1500)]
        height: u32,
    },
}

fn positive_number(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(value) if value.is_finite() && value > 0.0 => Ok(value),
        _ => Err(format!("expected a positive number, got {text:?}")),
    }
}

fn site_name(text: &str) -> Result<String, String> {
    Keys::new(text, "axis0")
        .map(|_| text.to_owned())
        .map_err(|error| error.to_string())
}

fn positive_seconds(text: &str) -> Result<f64, String> {
    positive_number(text).map_err(|error| format!("{error} (seconds)"))
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Action::Record {
            axis,
            out,
            duration,
            rotate_size_mb,
            rotate_time,
            compression,
            wait,
            summary_json,
            remote,
            site,
            user,
            password_file,
        } => {
            let stop = Arc::new(AtomicBool::new(false));
            for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
                signal_hook::flag::register(signal, stop.clone())
                    .context("installing the signal handlers")?;
            }
            let sink = SinkOptions {
                compression,
                rotate_bytes: rotate_size_mb.map(|mb| (mb * 1024.0 * 1024.0) as u64),
                rotate_after: rotate_time.map(Duration::from_secs_f64),
                ..SinkOptions::default()
            };
            if let Some(endpoint) = remote {
                let password = match &password_file {
                    Some(path) => Some(
                        read_password(path)
                            .with_context(|| format!("reading {}", path.display()))?,
                    ),
                    None => None,
                };
                let options = RemoteRecordOptions {
                    session: SessionOptions {
                        mode: Mode::Client,
                        listen: vec![],
                        connect: vec![endpoint],
                        auth: Auth {
                            user,
                            password,
                            dictionary_file: None,
                        },
                        access_control: None,
                    },
                    keys: Keys::new(&site, axis.as_str())?,
                    axis: axis.to_string(),
                    out,
                    duration: duration.map(Duration::from_secs_f64),
                    sink,
                    wait: wait.map(Duration::from_secs_f64),
                };
                let summary = record_remote(&options, &stop)?;
                println!("{}", summary.to_text());
                if let Some(path) = summary_json {
                    std::fs::write(&path, serde_json::to_string_pretty(&summary)?)
                        .with_context(|| format!("writing {}", path.display()))?;
                }
                return Ok(());
            }
            let options = RecordOptions {
                axis,
                out,
                duration: duration.map(Duration::from_secs_f64),
                sink,
                state_buffer: 4096,
                poll_interval: Duration::from_millis(1),
                wait_for_daemon: wait.map(Duration::from_secs_f64),
            };
            let summary = record(&options, &stop)?;
            println!("{}", summary.to_text());
            if let Some(path) = summary_json {
                std::fs::write(&path, serde_json::to_string_pretty(&summary)?)
                    .with_context(|| format!("writing {}", path.display()))?;
            }
        }
        Action::Export { input, csv } => {
            let rows = export_csv(&input, &csv)?;
            println!("exported {rows} state samples to {}", csv.display());
        }
        Action::Plot {
            input,
            out,
            font,
            width,
            height,
        } => {
            let samples = plot_file(&input, &out, font.as_deref(), width, height)?;
            println!("plotted {samples} state samples to {}", out.display());
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    pneuma_cli::init_logging("info");
    let cli = Cli::parse();
    let result = run(cli).map_err(pneuma_logger::shm_failure);
    pneuma_cli::exit("pneuma-logger", result)
}
