//! pneumad's library: the control loop of the pneumatic servo axis, generic over its I/O and
//! its clock, with its configuration and safety state machine, and the two ways to run it:
//! `pneumad run` (in real time on the CAN bus, with shm publishing, commands and systemd
//! notify) and `pneumad simulate` (in simulated time against the plant library). The design is
//! in docs/design.md, the controller's model in docs/model.md; the controller itself is pure
//! math in the `pneumatics` crate.
//!
//! - [`config`]: the TOML schema (`[loop]`, `[cylinder]`, `[controller]`, `[adaptation]`,
//!   `[estimator]`, `[trajectory]`, `[limits]`, `[bus]`, ...; plus `[plant]`, `[simulation]`
//!   for simulate);
//! - [`port`]: the loop's ports and plain data: [`DaqPort`], [`CycleClock`], [`CycleSample`],
//!   [`DaqHealth`], [`DaqCounters`], [`ValveCommand`], [`SampleFault`];
//! - [`clock`]: the clocks: [`clock::RtClock`] (real time) and [`SimulatedClock`];
//! - [`control_loop`]: [`ControlLoop::run_cycle`], one allocation-free cycle: read -> update
//!   -> write;
//! - [`command_harness`]: the invariants of command application over any command sequence
//!   (the fuzz target's and the property test's);
//! - [`reference`]: the reference a trajectory command starts bumplessly (transition, plan);
//! - [`state_machine`]: the safety state machine (Boot, PreOperational, Ready, Running,
//!   Fault), pure;
//! - [`can_daq`]: the DAQ over a CAN bus ([`can_daq::CanDaq`]: SYNC, TPDO wait with E2E
//!   checks, RPDO, heartbeat, EMCY, NMT);
//! - [`node_link`]: what both CAN ports keep about the node (frames counted, SYNC time,
//!   heartbeat, EMCY latch, bus-off, the NMT start's throttle);
//! - [`cia401`]: a standard CiA 401 I/O module as the DAQ (`bus.profile = "cia401"`: SDO
//!   start-up, [`cia401::Cia401Daq`]); [`bus_daq`]: the port `run` builds by profile;
//! - [`run`]: `pneumad run`: the RT thread, the service thread, signals, shutdown;
//! - [`service`]: the non-RT service thread (shm publishing, commands, diagnostics, notify);
//! - [`notify`]: the systemd notify protocol (sd_notify over `$NOTIFY_SOCKET`);
//! - [`stats`]: the run statistics (`--stats-json`, the exit summary);
//! - [`positioning`]: overshoot, settling time and steady-state error of point-to-point moves
//!   (`summary.json` of simulate);
//! - [`sim`]: `pneumad simulate`: the simulated DAQ over `plant_emulator`, the built-in
//!   scenarios, running and writing the outputs;
//! - [`sim_trace`]: simulate's trace rows, summary and CSV, plain data;
//! - [`plots`]: PNG figures in the style of the paper's figures 3-8.

pub mod bus_daq;
pub mod can_daq;
pub mod cia401;
pub mod clock;
pub mod command_harness;
pub mod config;
pub mod control_loop;
pub mod node_link;
pub mod notify;
pub mod plots;
pub mod port;
pub mod positioning;
pub mod reference;
pub mod replay;
pub mod rings;
pub mod run;
pub mod service;
pub mod sim;
pub mod sim_trace;
pub mod state_machine;
pub mod stats;
pub mod stop;
pub mod sweep;

pub use clock::SimulatedClock;
pub use config::{ConfigError, DaemonConfig, MeasurementMode, SimulationFile};
pub use control_loop::ControlLoop;
pub use port::{
    CycleClock, CycleSample, DaqCounters, DaqHealth, DaqPort, SampleFault, ValveCommand,
};
pub use state_machine::{SafetyMachine, StateRequest};
