//! `pneuma-plant`: the plant emulator of pneuma (MODEL.md's pneumatic servo axis).
//!
//! Subcommands:
//! - `offline`: runs the plant open loop from a valve command profile and writes a CSV trace
//!   (see `offline.rs`);
//! - (issue 5) `serve`, the DAQ node on a CAN bus, goes next to it as its own module.
//!
//! Exit codes: 0 success, 2 bad arguments or config (the message names the problem),
//! 1 any other failure (I/O).

mod offline;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// The plant emulator: the pneumatic cylinder, valve, friction and sensors of pneuma.
#[derive(Debug, Parser)]
#[command(name = "pneuma-plant", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the plant open loop from a valve command profile and write a CSV trace.
    Offline(offline::OfflineArgs),
}

/// An error in what the user gave (arguments, config, command spec): exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Offline(args) => offline::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            if let Some(bad) = error.downcast_ref::<BadInput>() {
                eprintln!("pneuma-plant: {bad}");
                ExitCode::from(2)
            } else {
                eprintln!("pneuma-plant: {error:#}");
                ExitCode::from(1)
            }
        }
    }
}
