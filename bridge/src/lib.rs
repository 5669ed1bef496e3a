//! pneuma-bridge: everything that leaves the machine's shared memory, in one process off the
//! RT path. It attaches to an axis's iceoryx2 services like the logger and the supervisor do
//! and serves them outward: Prometheus `GET /metrics`, the Foxglove live view and zenoh.
//!
//! - [`subscribe`]: the one shared-memory loop of the process (state and diagnostics,
//!   drained every tick, decimated to 200 Hz / 10 Hz by default) handing [`subscribe::Update`]s
//!   to its consumers.
//! - [`foxglove`]: the Foxglove WebSocket live view (state, diagnostics and events on the MCAP
//!   log's topics and schemas; gains, law and adaptation as parameters through the daemon's
//!   command path), on a thread of its own with its own subscriptions and a one-worker tokio
//!   runtime for the SDK's server (the only async part of the process).
//! - [`remote`]: the zenoh side (docs/remote.md): state (decimated), diagnostics and events
//!   under `pneuma/<site>/<axis>/...` in a versioned JSON layout, the queries `status`,
//!   `config` and `schema/<name>`, and remote commands through the daemon's command path (off
//!   unless `[zenoh.commands]` allows them, per user and kind), on a thread of its own with its
//!   own subscriptions; all off by default (`[zenoh] enabled`).
//! - [`metrics`]: the exposition text, pure ([`metrics::render`]); [`store`]: the latest
//!   snapshot shared with the server; [`http`]: the `/metrics` server.
//! - [`config`]: the TOML config (`pneuma-bridge.example.toml`, every default); [`error`].
//!
//! Why the text format is written by hand on a std `TcpListener` (no `prometheus` or
//! `metrics-exporter-prometheus` crate, no tokio): the families are fixed by the schema, so a
//! registry adds nothing but a second copy of every value; the whole exposition is one reused
//! `String` per scrape and one server thread beside the subscription loop (two threads in
//! all), with no async runtime, no per-metric allocation and no extra dependency. The one
//! histogram (wake-up latency) is built from the daemon's own 1 us buckets, not re-sampled.
//!
//! The bridge cannot slow the daemon: the daemon's publishers discard (and count) instead of
//! waiting for a full subscriber buffer, so a stalled bridge loses only its own samples
//! (`pneuma_bridge_state_samples_missed_total`).

pub mod config;
pub mod error;
pub mod foxglove;
pub mod http;
pub mod metrics;
pub mod remote;
pub mod store;
pub mod subscribe;

pub use error::BridgeError;
