//! `io-drivers`: the CAN side of pneuma.
//!
//! - [`frame`]: [`CanFrame`], a transport-independent CAN frame, and its can-utils text form.
//! - [`bus`]: the [`Bus`] trait (send, receive with a deadline, state and counters), the one bus
//!   address syntax [`BusAddress`] and [`open_bus`]; transports [`socketcan_bus`] (SocketCAN),
//!   [`cannelloni_udp`] and [`cannelloni_tcp`] over the [`cannelloni`] wire format.
//! - [`protocol`]: the DAQ protocol of `pneuma-daq.dbc` (typed messages, CRC-8, counters);
//!   [`e2e`]: the receiving side's check; [`signals`]: the DBC's signal table for tools;
//!   [`scaling`]: raw counts to SI from config.
//! - [`error_frame`]: Linux CAN error frames to bus states.
//!
//! The `pneuma-can` binary (dump, send, encode, decode) is built on this library.

pub mod bus;
pub mod cannelloni;
pub mod cannelloni_tcp;
pub mod cannelloni_udp;
pub mod e2e;
pub mod error_frame;
pub mod frame;
pub mod protocol;
pub mod scaling;
pub mod signals;
pub mod socketcan_bus;

pub use bus::{open_bus, Bus, BusAddress, BusCounters, BusError, BusState, CanFilter};
pub use e2e::E2eChecker;
pub use frame::CanFrame;
pub use protocol::{DaqMessage, NodeId};
pub use scaling::SensorScaling;

/// The DBC file of the DAQ protocol, the source of truth of [`protocol`] and [`signals`].
pub const DAQ_DBC: &str = include_str!("../pneuma-daq.dbc");
