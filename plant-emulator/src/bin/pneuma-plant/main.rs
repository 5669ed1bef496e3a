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
    pneuma_cli::init_logging("info");
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Offline(args) => offline::run(&args),
        Command::Serve(args) => serve::run(&args),
        Command::FaultFrame(args) => serve::fault_frame(&args),
    };
    let result = result.map_err(|error| {
        if error.downcast_ref::<BadInput>().is_some() {
            pneuma_cli::Failure::bad_input(error)
        } else {
            pneuma_cli::Failure::runtime(error)
        }
    });
    pneuma_cli::exit("pneuma-plant", result)
}
