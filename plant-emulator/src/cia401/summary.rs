//! The CiA 401 node's counters ([`Cia401Summary`], the exit summary of `pneuma-plant serve
//! --profile cia401`, to which the shell adds the transport's figures).

use serde::Serialize;

use crate::daq::{ClockMode, FaultActivation};
use crate::plant::PlantState;

/// What the injected faults did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Cia401FaultEffects {
    /// TPDO frames dropped (`drop-tpdo`).
    pub tpdo_dropped: u64,
    /// Extra TPDO copies sent (`duplicate-tpdo`).
    pub tpdo_duplicated: u64,
    /// TPDO frames sent late (`delay-tpdo`).
    pub tpdo_delayed: u64,
    /// Delayed TPDOs still unsent, though due, when the next SYNC came: this process was late
    /// (a host stall), so they arrive in the next SYNC window, where no master can tell them
    /// from fresh ones (a CiA 401 TPDO has no counter).
    pub tpdo_delayed_overdue_at_sync: u64,
    /// Delayed frames lost because the delay queue was full.
    pub delayed_queue_overflow: u64,
    /// Frames not sent because the module was silent.
    pub frames_suppressed_silent: u64,
    /// Heartbeats not sent (`no-heartbeat`).
    pub heartbeats_suppressed: u64,
    /// EMCY frames not sent (`no-emcy`).
    pub emcy_suppressed: u64,
    /// Consumer heartbeat timeouts that did not fire (`ignore-consumer`).
    pub consumer_timeouts_ignored: u64,
    /// Periods or ticks integrated with a stuck valve.
    pub stuck_valve_steps: u64,
    /// Samples whose channels carried a sensor fault.
    pub faulty_sensor_samples: u64,
}

/// The node's counters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cia401Summary {
    /// Always "cia401".
    pub profile: &'static str,
    pub node_id: u8,
    pub clock: ClockMode,
    /// Nominal period, s.
    pub period_s: f64,
    /// Node (plant) time at the end, s.
    pub node_time_s: f64,
    /// NMT state at the end.
    pub nmt_state: &'static str,
    /// Frames handed to the node.
    pub frames_in: u64,
    /// Frames the node asked to send.
    pub frames_emitted: u64,
    /// Frames not for this node, or of a service it does not serve.
    pub frames_ignored: u64,
    /// SYNCs (DLC 0 or 1).
    pub syncs: u64,
    /// Frames on 0x080 of another length.
    pub syncs_invalid: u64,
    /// TPDO frames emitted (after the fault effects).
    pub tpdo_sent: u64,
    /// RPDO frames received in operational.
    pub rpdo_received: u64,
    /// RPDOs whose values reached 0x6411 (on reception or at the next SYNC).
    pub rpdo_applied: u64,
    /// RPDOs shorter than their mapping (EMCY 0x8210, not applied).
    pub rpdo_too_short: u64,
    /// RPDOs outside operational (ignored).
    pub rpdo_ignored_not_operational: u64,
    /// SDO requests answered.
    pub sdo_requests: u64,
    /// SDO requests in STOPPED (not answered).
    pub sdo_ignored_stopped: u64,
    /// NMT commands for this node.
    pub nmt_commands: u64,
    pub heartbeats_sent: u64,
    /// Heartbeat consumer timeouts (EMCY 0x8130).
    pub heartbeat_consumer_timeouts: u64,
    /// Times the output went to the error value (0x6444).
    pub error_value_applied: u64,
    pub emcy_sent: u64,
    /// Faults switched on.
    pub faults_injected: u64,
    pub fault_activations: Vec<FaultActivation>,
    /// Fault control frames that could not be read.
    pub fault_controls_invalid: u64,
    pub fault_effects: Cia401FaultEffects,
    /// 0x6411:1 at the end.
    pub output_raw: i16,
    /// Valve opening applied at the end.
    pub valve_opening: f64,
    /// Plant state at the end.
    pub final_state: PlantState,
}

impl Cia401Summary {
    /// The counters of a node not booted yet.
    pub(super) fn new(node_id: u8, clock: ClockMode, period_s: f64, state: PlantState) -> Self {
        Cia401Summary {
            profile: "cia401",
            node_id,
            clock,
            period_s,
            node_time_s: 0.0,
            nmt_state: "boot-up",
            frames_in: 0,
            frames_emitted: 0,
            frames_ignored: 0,
            syncs: 0,
            syncs_invalid: 0,
            tpdo_sent: 0,
            rpdo_received: 0,
            rpdo_applied: 0,
            rpdo_too_short: 0,
            rpdo_ignored_not_operational: 0,
            sdo_requests: 0,
            sdo_ignored_stopped: 0,
            nmt_commands: 0,
            heartbeats_sent: 0,
            heartbeat_consumer_timeouts: 0,
            error_value_applied: 0,
            emcy_sent: 0,
            faults_injected: 0,
            fault_activations: Vec::new(),
            fault_controls_invalid: 0,
            fault_effects: Cia401FaultEffects::default(),
            output_raw: 0,
            valve_opening: 0.0,
            final_state: state,
        }
    }
}
