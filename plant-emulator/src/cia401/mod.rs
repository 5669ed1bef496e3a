//! The plant as a standard CANopen CiA 301 / CiA 401 I/O module (`pneuma-plant serve
//! --profile cia401`, issue 15, docs/cia401.md): analog inputs (position, p1, p2, supply) and
//! one analog output (the valve), configured by SDO, exchanged by PDOs, watched by
//! heartbeats. The same shell contract as the pneuma profile's [`crate::daq::DaqNode`]: a
//! pure state machine [`Cia401Node`], no sockets, no clock; the caller passes each frame and
//! the wall time to [`Cia401Node::on_frame`], calls [`Cia401Node::on_tick`] for timed work
//! and, in realtime mode, [`Cia401Node::advance_wall_clock`]; each returns the
//! [`crate::daq::Actions`] to carry out. Clock modes, trace rows, the sensor model and the
//! fault grammar are the pneuma profile's. Its EDS is `plant-emulator/pneuma-plant-cia401.eds`
//! (a test keeps it equal to [`od`]).
//!
//! # The module
//! - Object dictionary ([`od`]): 0x1000 = 0x000C0191, 0x1001, 0x1005, 0x1008 "pneuma-plant
//!   CiA 401 emulator", 0x1009, 0x100A, 0x1014, 0x1016, 0x1017 (100 ms), 0x1018, 0x1029,
//!   RPDO1..2 and TPDO1..4 ([`pdo`]), 0x6401:1..4, 0x6411:1, 0x6443:1, 0x6444:1. SDO
//!   (expedited and segmented, through `io_drivers::canopen::SdoServer`) in pre-operational
//!   and operational, not in stopped.
//! - Predefined connection set: TPDO2 (0x280 + id) = 0x6401:1..4, type 255, event timer
//!   10 ms; RPDO2 (0x300 + id) = 0x6411:1, type 255; TPDO1, TPDO3, TPDO4 and RPDO1 disabled
//!   and empty (no digital I/O here). A master remaps in pre-operational, e.g. TPDO1 =
//!   0x6401:1..4 with type 1.
//! - Scalings ([`config`], the `[cia401]` serve config table): position raw 0..=32767 =
//!   0..=stroke, pressures raw 0..=32767 = 0..=1e6 Pa absolute, valve u = (raw - 16384) /
//!   16383 clamped to [-1, 1].
//! - NMT, heartbeat producer/consumer, EMCY ([`nmt`]); SYNC and PDOs (`pdo_io`): see their
//!   docs. No RPDO deadline (a standard module has none; the heartbeat consumer is the
//!   watchdog); change-of-state TPDOs, inhibit times, RTR, the SYNC start value, block SDO
//!   and storing parameters (0x1010/0x1011) are not emulated.
//! - Faults ([`faults`]): the shared SPEC grammar minus the pneuma-only kinds, plus
//!   `ignore-consumer`.
//!
//! # Modules
//! - [`node`]: [`Cia401Node`] (state, entry points, frame dispatch); its siblings `nmt`,
//!   `pdo_io` and `fault_switch` add what each service does;
//! - [`od`]: [`Cia401Od`], the values and SDO access; [`pdo`]: one PDO's parameters, the
//!   mapping rules, packing;
//! - [`config`]: [`Cia401Config`]; [`faults`]: which faults apply; [`summary`]: the counters.

pub mod config;
mod fault_switch;
pub mod faults;
mod nmt;
pub mod node;
pub mod od;
pub mod pdo;
mod pdo_io;
pub mod summary;

#[cfg(test)]
mod sdo_tests;
#[cfg(test)]
mod tests;

pub use config::{Cia401Config, Cia401ConfigProblem};
pub use faults::{Cia401Fault, Cia401FaultSpec, IGNORE_CONSUMER_CODE};
pub use node::Cia401Node;
pub use od::{Cia401Od, DEVICE_NAME_VALUE, DEVICE_TYPE_VALUE};
pub use pdo::PdoParams;
pub use summary::{Cia401FaultEffects, Cia401Summary};
