//! pneuma-bridge: one process for everything that leaves the axis's shared memory, never on
//! the RT path. [`foxglove`]: the Foxglove WebSocket live view (state, diagnostics and events
//! on the MCAP log's topics and schemas; the gains, law and adaptation as parameters).

pub mod foxglove;
