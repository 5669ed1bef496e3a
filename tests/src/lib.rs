//! Multi-process integration tests of pneuma (closed loop over UDP and vcan, fault injection),
//! and the helpers only they use:
//!
//! - [`raw_can`]: a minimal SocketCAN raw socket on libc (classic frames, filters, receive with
//!   a deadline), independent of io-drivers, for the smoke tests and for checking others' frames.
//! - [`fault_matrix`]: the fault matrix suite's trace/MCAP measurements and its markdown table.
//!
//! The helpers every crate's tests share (vcan convention, ports, binary paths, processes, the
//! counting allocator, the rerun report) are in the `testkit` crate; [`vcan`] and [`binaries`]
//! are re-exported from it for these tests.

pub mod fault_matrix;
pub mod raw_can;

pub use testkit::{binaries, vcan};
