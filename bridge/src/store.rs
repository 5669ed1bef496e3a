//! [`MetricsStore`]: the latest [`Snapshot`] of the axis, written by the subscription loop
//! (through [`MetricsStore::apply`]) and read by the metrics server for each scrape. The lock
//! is held only to copy the snapshot in or out (plain data, no heap), never while rendering.

use std::sync::Mutex;

use crate::metrics::{render, LatencyBounds, Snapshot};
use crate::subscribe::Update;

/// The shared latest snapshot and how to render it.
#[derive(Debug)]
pub struct MetricsStore {
    axis: String,
    bounds: LatencyBounds,
    snapshot: Mutex<Snapshot>,
}

impl MetricsStore {
    /// An empty store for `axis`.
    pub fn new(axis: &str, bounds: LatencyBounds) -> Self {
        Self {
            axis: axis.to_owned(),
            bounds,
            snapshot: Mutex::new(Snapshot::default()),
        }
    }

    /// Takes one update of the subscription loop.
    pub fn apply(&self, update: &Update<'_>) {
        let mut snapshot = self.snapshot.lock().unwrap_or_else(|p| p.into_inner());
        match update {
            Update::State { sample, counters } => {
                snapshot.state = Some(**sample);
                snapshot.bridge = **counters;
            }
            Update::Diagnostics(diagnostics) => snapshot.diagnostics = Some(**diagnostics),
            Update::Connection(counters) => snapshot.bridge = **counters,
        }
    }

    /// A copy of the latest snapshot.
    pub fn snapshot(&self) -> Snapshot {
        *self.snapshot.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Appends the `/metrics` body to `out`.
    pub fn render_into(&self, out: &mut String) {
        let snapshot = self.snapshot();
        render(out, &self.axis, &snapshot, &self.bounds);
    }
}
