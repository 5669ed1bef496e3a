//! Multi-process integration tests of pneuma (closed loop over UDP and vcan, fault injection),
//! and the helpers they share:
//!
//! - [`vcan`]: the vcan test convention. Tests that need a vcan interface are named `vcan_*`,
//!   take the interface from `PNEUMA_VCAN_IFACE` ([`vcan::iface_or_skip`]) and skip loudly with
//!   `SKIPPED (no vcan): NAME` when it is unset. `scripts/vcan-suite` sets it (natively, or in a
//!   PREEMPT_RT guest under QEMU) and runs every test binary with the filter `vcan_`.
//! - [`raw_can`]: a minimal SocketCAN raw socket on libc (classic frames, filters, receive with
//!   a deadline), independent of io-drivers, for the smoke tests and for checking others' frames.
//! - [`binaries`]: paths of the workspace's built binaries for multi-process tests.
//! - [`fault_matrix`]: the fault matrix suite's trace/MCAP measurements and its markdown table.

pub mod binaries;
pub mod fault_matrix;
pub mod raw_can;
pub mod vcan;
