//! The bus state a SocketCAN transport keeps from the error frames it receives: one pure
//! tracker ([`BusStateTracker`]) over [`crate::error_frame::decode_error_frame`], so the
//! adapter's behaviour (bus-off, then error-active again after its restart) is testable
//! without a CAN controller (vcan has none). No logging here: a change is counted
//! ([`BusCounters::bus_state_changes`]) and whoever reads the counters off the real-time
//! thread reports it.

use crate::bus::{BusCounters, BusState};
use crate::error_frame::decode_error_frame;
use crate::frame::CanFrame;

/// The controller's fault-confinement state as its error frames report it. Plain data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BusStateTracker {
    state: BusState,
}

impl Default for BusStateTracker {
    fn default() -> Self {
        Self {
            state: BusState::Active,
        }
    }
}

impl BusStateTracker {
    /// The state now (error-active until an error frame says otherwise).
    pub fn state(&self) -> BusState {
        self.state
    }

    /// Takes in one received frame (non-error frames change nothing) and counts it in
    /// `counters`: error frames, bus-off and error-passive events, state changes. Returns the
    /// new state when it changed.
    pub fn note(&mut self, frame: &CanFrame, counters: &mut BusCounters) -> Option<BusState> {
        let report = decode_error_frame(frame)?;
        counters.rx_error_frames += 1;
        if report.is_bus_off() {
            counters.bus_off_events += 1;
        }
        if report.is_error_passive() {
            counters.error_passive_events += 1;
        }
        let state = report.new_state?;
        if state == self.state {
            return None;
        }
        self.state = state;
        counters.bus_state_changes += 1;
        Some(state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error_frame::{controller, CAN_ERR_BUSOFF, CAN_ERR_CRTL, CAN_ERR_RESTARTED};

    fn error(classes: u32, problems: u8) -> CanFrame {
        CanFrame::new_error(classes, [0, problems, 0, 0, 0, 0, 0, 0]).unwrap()
    }

    #[test]
    fn bus_off_then_restarted_then_active_as_an_adapter_reports_it() {
        let mut tracker = BusStateTracker::default();
        let mut counters = BusCounters::default();
        assert_eq!(tracker.state(), BusState::Active);
        let data = CanFrame::new_standard(0x190, &[0; 8]).unwrap();
        assert_eq!(tracker.note(&data, &mut counters), None);
        assert_eq!(counters.rx_error_frames, 0);

        let passive = error(CAN_ERR_CRTL, controller::TX_PASSIVE);
        assert_eq!(
            tracker.note(&passive, &mut counters),
            Some(BusState::Passive)
        );
        assert_eq!(
            tracker.note(&error(CAN_ERR_BUSOFF, 0), &mut counters),
            Some(BusState::BusOff)
        );
        // a second bus-off report is an event, not a change
        assert_eq!(tracker.note(&error(CAN_ERR_BUSOFF, 0), &mut counters), None);
        assert_eq!(tracker.state(), BusState::BusOff);
        // the adapter's automatic restart (restart-ms), then the controller error-active
        assert_eq!(
            tracker.note(&error(CAN_ERR_RESTARTED, 0), &mut counters),
            Some(BusState::Active)
        );
        assert_eq!(
            tracker.note(&error(CAN_ERR_CRTL, controller::ACTIVE), &mut counters),
            None
        );
        assert_eq!(tracker.state(), BusState::Active);
        assert_eq!(counters.rx_error_frames, 5);
        assert_eq!(counters.bus_off_events, 2);
        assert_eq!(counters.error_passive_events, 1);
        assert_eq!(counters.bus_state_changes, 3);
    }
}
