//! `pneuma-plant`: the plant emulator of pneuma (the pneumatic servo axis of
//! docs/model.md#plant), the command line around the `plant_emulator` library.
//!
//! Subcommands:
//! - `offline`: runs the plant open loop from a valve command profile and writes a CSV trace
//!   (see `offline.rs`);
//! - `serve`: the plant as a CANopen-style DAQ node on a CAN bus (see `serve.rs`);
//! - `fault-frame`: prints the fault control frame that switches a `serve` fault at run time.
//!
//! Exit codes: 0 success, 2 bad arguments or config (the message names the problem),
//! 1 any other failure (I/O).

mod offline;
mod serve;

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
    /// Serve the plant as the DAQ node on a CAN bus (vcan, can0 or cannelloni): heartbeat,
    /// NMT, SYNC -> TPDO1/TPDO2, RPDO1 -> valve, RPDO deadline -> safe state, fault injection.
    Serve(serve::ServeArgs),
    /// Print the fault control frame (ID#HEX, for `pneuma-can send`) that switches a fault of
    /// a running `pneuma-plant serve` on or off.
    FaultFrame(serve::FaultFrameArgs),
}

/// An error in what the user gave (arguments, config, command spec): exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

fn main() -> ExitCode {
    // before any thread: one malloc arena (VmLck without per-thread 64 MiB reserves)
    pneuma_rt::setup::limit_malloc_arenas();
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
        Command::Serve(args) => serve::run(&args),
        Command::FaultFrame(args) => serve::fault_frame(&args),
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
