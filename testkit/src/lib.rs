//! The workspace's test kit (dev-only, `publish = false`): the helpers every crate's tests
//! share, so none is copied between test files.
//!
//! - [`alloc`]: a counting global allocator (per thread) for the zero-allocation proofs.
//! - [`ports`]: free loopback ports and cannelloni UDP address pairs.
//! - [`vcan`]: the vcan test convention (`vcan_*` names, `PNEUMA_VCAN_IFACE`, the loud skip) and
//!   whether wall-clock timing is real where the suite runs.
//! - [`binaries`]: paths of the workspace's built binaries.
//! - [`process`]: starting, signalling and stopping the binaries of a multi-process test.
//! - [`stall`]: a host-stall watcher, so a wall-clock test tells a host stall from a fault.
//! - [`stack`]: the one launcher of an axis's processes (emulator, daemon, logger) on one bus.
//! - [`report`]: every rerun and skip of a test, printed and appended to the run's report,
//!   which `scripts/test` prints at its end.
//!
//! It depends on no crate of the workspace, so any crate may dev-depend on it.

pub mod alloc;
pub mod binaries;
pub mod ports;
pub mod process;
pub mod report;
pub mod stack;
pub mod stall;
pub mod vcan;
