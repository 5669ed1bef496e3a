//! What one call of the DAQ node returns ([`Actions`]: frames to send in order, a finished
//! trace row) and the trace row itself ([`TraceRow`], the columns of `pneuma-plant offline`).

use io_drivers::CanFrame;
use serde::Serialize;

use crate::plant::PlantState;

/// Frames one call can return.
pub const MAX_ACTION_FRAMES: usize = 16;
/// Delayed frames held at most (more are dropped and counted).
pub const MAX_DELAYED_FRAMES: usize = 1024;

/// What the caller must do after a call: send `frames()` in order, write `trace_row`.
#[derive(Debug, Clone)]
pub struct Actions {
    frames: [Option<CanFrame>; MAX_ACTION_FRAMES],
    len: usize,
    /// A finished trace row (sampled state and the command applied after it).
    pub trace_row: Option<TraceRow>,
}

impl Default for Actions {
    fn default() -> Self {
        Actions {
            frames: [None; MAX_ACTION_FRAMES],
            len: 0,
            trace_row: None,
        }
    }
}

impl Actions {
    /// The frames to send, in order.
    pub fn frames(&self) -> impl Iterator<Item = &CanFrame> {
        self.frames[..self.len].iter().flatten()
    }

    /// How many frames there are.
    pub fn frame_count(&self) -> usize {
        self.len
    }

    pub(crate) fn is_full(&self) -> bool {
        self.len == MAX_ACTION_FRAMES
    }

    pub(crate) fn push(&mut self, frame: CanFrame) -> bool {
        if self.is_full() {
            return false;
        }
        self.frames[self.len] = Some(frame);
        self.len += 1;
        true
    }
}

/// One row of the node's trace: the state sampled at a SYNC and the valve opening applied
/// after it, with the signals `pneuma-plant offline` writes (columns of `CSV_HEADER`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TraceRow {
    /// The sampled state (its `time_s` is node time, s).
    pub state: PlantState,
    /// Valve opening applied from this sample on, normalized.
    pub command: f64,
    /// LuGre friction at the sample under `command`, N.
    pub friction_n: f64,
    /// Mass flow into chamber 1, kg/s.
    pub q1_kgps: f64,
    /// Mass flow into chamber 2, kg/s.
    pub q2_kgps: f64,
}

impl TraceRow {
    /// The CSV line (no newline) in `pneuma-plant offline`'s number format.
    pub fn csv_line(&self) -> String {
        let s = &self.state;
        format!(
            "{:.9},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
            s.time_s,
            self.command,
            s.position_m,
            s.velocity_mps,
            s.p1_pa,
            s.p2_pa,
            s.bristle_z_m,
            self.friction_n,
            self.q1_kgps,
            self.q2_kgps
        )
    }
}
