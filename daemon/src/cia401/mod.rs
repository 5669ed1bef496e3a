//! A standard CANopen CiA 301 / CiA 401 I/O module as the loop's DAQ (`bus.profile =
//! "cia401"`, docs/cia401.md):
//! - [`startup`]: [`start_module`], the SDO set-up before the loop (NMT reset, device type
//!   and identity checks, PDO mappings, heartbeats, error behaviour, the output's error
//!   value, each written value read back, NMT start), giving the [`Cia401Layout`];
//! - [`port`]: [`Cia401Daq`], the [`crate::port::DaqPort`] of the cyclic exchange (SYNC,
//!   TPDO in the SYNC window, RPDO, the daemon's heartbeat, the module's heartbeat and EMCY).

pub mod port;
pub mod startup;

pub use port::Cia401Daq;
pub use startup::{check_device_type, start_module, Cia401Layout, StartupError};
