//! pneumad's library: the control loop of the pneumatic servo axis, generic over its I/O and
//! clock, its configuration, and `pneumad simulate` (the same loop in simulated time against
//! the plant library).
//!
//! - [`config`]: the TOML schema (`[loop]`, `[cylinder]`, `[controller]`, `[adaptation]`,
//!   `[estimator]`, `[trajectory]`, `[limits]`; plus `[plant]`, `[simulation]` for simulate);
//! - [`control_loop`]: [`control_loop::DaqPort`], [`control_loop::CycleClock`],
//!   [`control_loop::ControlLoop::run_cycle`] (one allocation-free cycle: read -> update ->
//!   write) and the per-cycle [`control_loop::CycleSample`];
//! - [`sim`]: the simulated DAQ over `plant_emulator`, the built-in scenarios, trace and summary;
//! - [`plots`]: PNG figures in the style of the paper's figures 3-8.
//!
//! The controller itself is pure math in the `pneumatics` crate.

pub mod config;
pub mod control_loop;
pub mod plots;
pub mod sim;

pub use config::{ConfigError, DaemonConfig, MeasurementMode, SimulationFile};
pub use control_loop::{
    ControlLoop, CycleClock, CycleSample, DaqPort, LoopState, SampleFault, SimulatedClock,
    ValveCommand,
};
