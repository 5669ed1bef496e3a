//! The simulated plant of the pneumatic servo axis (docs/model.md#plant): a double-acting
//! cylinder driven by a proportional 5/3 valve, with LuGre friction, inelastic end stops,
//! optional spool dynamics and the sensors as a CAN DAQ sees them. Pure and deterministic:
//! `Plant::advance` steps a plain `PlantState` with fixed-step RK4 and allocates nothing;
//! threads, sockets and clocks live in the `pneuma-plant` binary.
//!
//! The plant (what the daemon and the tests build on):
//! - module [`config`]: [`PlantConfig`], every parameter (TOML, defaults =
//!   docs/model.md#reference-plant), the checks of the config alone;
//! - module [`plant`]: [`Plant`], [`PlantState`], [`PlantSignals`]: eqs. (1)-(3) in time, the
//!   stiffness guard, what a valid config is;
//! - module [`valve`]: the reference polynomial valve (eq. 17) and the ISO 6358 valve, spool dynamics;
//! - module [`friction`]: LuGre friction;
//! - module [`sensors`]: 16-bit counts, noise, faults ([`SensorModel`]);
//! - module [`command`]: open-loop command profiles ([`CommandProfile`]);
//! - module [`offline`]: an open-loop run to a CSV trace (`pneuma-plant offline`);
//! - module [`rng`]: the seeded generator behind the noise.
//!
//! Above it, the reference DAQ firmware (module [`daq`]): [`DaqNode`], the plant as a
//! CANopen-style DAQ node on the bus (pure state machine behind `pneuma-plant serve`), its
//! fault injection and the serve config. `daq_node`, `daq_faults` and `serve_config` are its
//! old paths, kept as re-exports.
//!
//! Beside it, the plant as a standard CANopen CiA 301 / CiA 401 I/O module (module
//! [`cia401`]): [`cia401::Cia401Node`] behind `pneuma-plant serve --profile cia401`, with an
//! object dictionary served by SDO, configurable PDOs (CiA 401 predefined connection set:
//! TPDO2 = 0x6401:1..4 analog inputs position, p1, p2, supply; RPDO2 = 0x6411:1 the valve),
//! NMT, heartbeat producer and consumer (the consumer timeout drives the output to
//! 0x6444:1, the closed centre by default) and EMCY; its EDS is
//! `plant-emulator/pneuma-plant-cia401.eds`. The shell drives either node through
//! [`serve_node::ServeNode`].

pub mod cia401;
pub mod command;
pub mod config;
pub mod daq;
pub mod friction;
pub mod offline;
pub mod plant;
pub mod rng;
pub mod sensors;
pub mod serve_node;
pub mod valve;

pub use daq::serve_config;

/// The old path of the DAQ node's items (now [`daq`]).
pub mod daq_node {
    pub use crate::daq::{
        nmt_name, Actions, ClockMode, DaqNode, FaultActivation, FaultEffects, NodeSettings,
        NodeSummary, RejectCounts, TraceRow, MAX_ACTION_FRAMES, MAX_DELAYED_FRAMES,
    };
}

/// The old path of the DAQ node's fault injection (now [`daq::fault_spec`] and
/// [`daq::fault_control`]).
pub mod daq_faults {
    pub use crate::daq::fault_control::*;
    pub use crate::daq::fault_spec::*;
}

pub use command::{CommandProfile, CommandSampler, CommandSpecError};
pub use config::{ConfigError, InitialConfig, IntegratorConfig, IntegratorMethod, PlantConfig};
pub use daq::{
    Actions, ClockMode, DaqConfig, DaqNode, FaultCode, FaultControl, FaultKind, FaultSpec,
    FaultSpecError, NodeSettings, NodeSummary, ServeConfig, ServeConfigError, TraceRow,
};
pub use friction::{FrictionConfig, LuGre};
pub use offline::{run_offline, OfflineSummary, CSV_HEADER};
pub use plant::{EndStop, Plant, PlantSignals, PlantState, StepCounts};
pub use sensors::{
    parse_fault_spec, SensorChannel, SensorConfig, SensorCounts, SensorFault, SensorModel,
    SensorReadings,
};
pub use valve::{IsoOpening, OpeningGains, SpoolConfig, Valve, ValveConfig, ValveKind};
