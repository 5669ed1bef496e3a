//! The simulated plant of the pneumatic servo axis (MODEL.md): a double-acting cylinder driven
//! by a proportional 5/3 valve, with LuGre friction, inelastic end stops, optional spool
//! dynamics and the sensors as a CAN DAQ sees them. Pure and deterministic: `Plant::advance`
//! steps a plain `PlantState` with fixed-step RK4 and allocates nothing; threads, sockets and
//! clocks live in the `pneuma-plant` binary.
//!
//! - module [`config`]: [`PlantConfig`], every parameter (TOML, defaults = MODEL.md), validation;
//! - module [`plant`]: [`Plant`], [`PlantState`], [`PlantSignals`]: eqs. (1)-(3) in time;
//! - module [`valve`]: the reference polynomial valve (eq. 17) and the ISO 6358 valve, spool dynamics;
//! - module [`friction`]: LuGre friction;
//! - module [`sensors`]: 16-bit counts, noise, faults ([`SensorModel`]);
//! - module [`command`]: open-loop command profiles ([`CommandProfile`]);
//! - module [`offline`]: an open-loop run to a CSV trace (`pneuma-plant offline`);
//! - module [`rng`]: the seeded generator behind the noise;
//! - module [`daq_node`]: [`DaqNode`], the plant as a CANopen-style DAQ node on the bus (pure
//!   state machine behind `pneuma-plant serve`); [`daq_faults`]: its fault injection;
//!   [`serve_config`]: the serve config (`[daq]` + the plant).

pub mod command;
pub mod config;
pub mod daq_faults;
pub mod daq_node;
pub mod friction;
pub mod offline;
pub mod plant;
pub mod rng;
pub mod sensors;
pub mod serve_config;
pub mod valve;

pub use command::{CommandProfile, CommandSampler, CommandSpecError};
pub use config::{ConfigError, InitialConfig, IntegratorConfig, PlantConfig};
pub use daq_faults::{FaultControl, FaultKind, FaultSpec, FaultSpecError};
pub use daq_node::{Actions, ClockMode, DaqNode, NodeSettings, NodeSummary, TraceRow};
pub use friction::{FrictionConfig, LuGre};
pub use offline::{run_offline, OfflineSummary, CSV_HEADER};
pub use plant::{EndStop, Plant, PlantSignals, PlantState};
pub use sensors::{
    parse_fault_spec, SensorChannel, SensorConfig, SensorCounts, SensorFault, SensorModel,
    SensorReadings,
};
pub use serve_config::{DaqConfig, ServeConfig, ServeConfigError};
pub use valve::{IsoOpening, OpeningGains, SpoolConfig, Valve, ValveConfig, ValveKind};
