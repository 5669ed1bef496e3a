//! The node's SYNC and wall-clock handling (the time base is [`super::super::clock`]): a valid
//! SYNC is the sample instant; in realtime mode the shell moves the plant with the wall clock.

use super::super::actions::Actions;
use super::super::clock::{advance_one_period, ClockMode};
use super::super::NS_PER_S;
use super::DaqNode;
use io_drivers::protocol::NmtState;

impl DaqNode {
    /// Realtime mode: the plant follows the wall clock to node time `node_time_ns` (the
    /// caller's fixed ticks); faults due switch on and the RPDO deadline is checked. Does
    /// nothing in sync-stepped mode (there the SYNCs move time).
    pub fn advance_wall_clock(&mut self, node_time_ns: u64) -> Actions {
        let mut out = self.advance_wall_clock_deferring_deadline(node_time_ns);
        if self.settings.clock == ClockMode::Realtime {
            self.check_rpdo_deadline(&mut out);
        }
        out
    }

    /// [`advance_wall_clock`](Self::advance_wall_clock) without the RPDO deadline check: for
    /// a node whose own process stalled past the deadline, which first handles the frames
    /// that queued meanwhile and then calls [`check_rpdo_deadline_now`](Self::check_rpdo_deadline_now).
    pub fn advance_wall_clock_deferring_deadline(&mut self, node_time_ns: u64) -> Actions {
        let mut out = Actions::default();
        if self.settings.clock != ClockMode::Realtime || node_time_ns <= self.node_time_ns {
            return out;
        }
        let duration_s = (node_time_ns - self.node_time_ns) as f64 / NS_PER_S;
        if self.faults.stuck_valve.is_some() {
            self.summary.fault_effects.stuck_valve_steps += 1;
        }
        let opening = self.valve_opening();
        self.plant.advance(&mut self.state, opening, duration_s);
        self.node_time_ns = node_time_ns;
        self.state.time_s = node_time_ns as f64 / NS_PER_S;
        self.apply_schedule(&mut out);
        out
    }

    /// The RPDO deadline check at the current node time (realtime mode; see
    /// [`advance_wall_clock_deferring_deadline`](Self::advance_wall_clock_deferring_deadline)).
    pub fn check_rpdo_deadline_now(&mut self) -> Actions {
        let mut out = Actions::default();
        if self.settings.clock == ClockMode::Realtime {
            self.check_rpdo_deadline(&mut out);
        }
        out
    }

    /// A valid SYNC: the previous sample's trace row is complete; in sync-stepped mode the
    /// plant first advances one period (faults due switch on, the RPDO deadline is checked);
    /// then the state is sampled and, in operational, answered by the TPDOs.
    pub(in crate::daq) fn on_sync(&mut self, counter: u8, now_ns: u64, out: &mut Actions) {
        self.summary.syncs += 1;
        if let Some(state) = self.pending_trace.take() {
            out.trace_row = Some(self.trace_row(state));
        }
        if self.settings.clock == ClockMode::SyncStepped {
            if self.sampled_once {
                self.advance_one_period();
            }
            self.apply_schedule(out);
            self.check_rpdo_deadline(out);
        }
        self.sampled_once = true;
        self.last_sync_node_ns = self.node_time_ns;
        self.pending_trace = Some(self.state);
        if self.nmt == NmtState::Operational {
            self.send_tpdos(counter, now_ns, out);
        }
    }

    /// Sync-stepped: one nominal period under the valve opening in force.
    fn advance_one_period(&mut self) {
        let opening = self.valve_opening();
        if self.faults.stuck_valve.is_some() {
            self.summary.fault_effects.stuck_valve_steps += 1;
        }
        advance_one_period(
            &self.plant,
            &mut self.state,
            opening,
            self.settings.period_s,
            self.steps_per_period,
        );
        self.node_time_ns += self.period_ns;
        // time from the period count, not from summing steps (no drift)
        self.state.time_s = self.node_time_ns as f64 / NS_PER_S;
    }
}
