//! pneumad's library: the control loop of the pneumatic servo axis, generic over its I/O and
//! clock, its configuration and safety state machine, `pneumad run` (the loop in real time on
//! the CAN bus, with shm publishing, commands and systemd notify) and `pneumad simulate` (the
//! same loop in simulated time against the plant library).
//!
//! - [`config`]: the TOML schema (`[loop]`, `[cylinder]`, `[controller]`, `[adaptation]`,
//!   `[estimator]`, `[trajectory]`, `[limits]`; plus `[plant]`, `[simulation]` for simulate);
//! - [`control_loop`]: [`control_loop::DaqPort`], [`control_loop::CycleClock`],
//!   [`control_loop::ControlLoop::run_cycle`] (one allocation-free cycle: read -> update ->
//!   write) and the per-cycle [`control_loop::CycleSample`];
//! - [`state_machine`]: the safety state machine (Boot, PreOperational, Ready, Running,
//!   Fault), pure;
//! - [`can_daq`]: the DAQ over a CAN bus ([`can_daq::CanDaq`]: SYNC, TPDO wait with E2E
//!   checks, RPDO, heartbeat, EMCY, NMT) and the real-time clock ([`can_daq::RtClock`]);
//! - [`run`]: `pneumad run`: the RT thread, the service thread, signals, shutdown;
//! - [`service`]: the non-RT service thread (shm publishing, commands, diagnostics, notify);
//! - [`notify`]: the systemd notify protocol (sd_notify over `$NOTIFY_SOCKET`);
//! - [`stats`]: the run statistics (`--stats-json`, the exit summary);
//! - [`sim`]: the simulated DAQ over `plant_emulator`, the built-in scenarios, trace and summary;
//! - [`plots`]: PNG figures in the style of the paper's figures 3-8.
//!
//! The controller itself is pure math in the `pneumatics` crate.

pub mod can_daq;
pub mod config;
pub mod control_loop;
pub mod notify;
pub mod plots;
pub mod run;
pub mod service;
pub mod sim;
pub mod state_machine;
pub mod stats;

pub use config::{ConfigError, DaemonConfig, MeasurementMode, SimulationFile};
pub use control_loop::{
    ControlLoop, CycleClock, CycleSample, DaqCounters, DaqHealth, DaqPort, SampleFault,
    SimulatedClock, ValveCommand,
};
pub use state_machine::{SafetyMachine, StateRequest};
