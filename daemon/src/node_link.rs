//! [`NodeLink`]: what both CAN DAQ ports keep about the node at the other end of the bus -
//! [`crate::can_daq::CanDaq`] (the pneuma DAQ) and [`crate::cia401::Cia401Daq`] (a CiA 401
//! module) - so that the health rules are written once:
//! - frames sent and received, counted; a send refused as bus-off remembered for the snapshot;
//! - the SYNC: when it went out (the sample time of `bus.sample_time = "sync-sent"`) and how
//!   many went out (`"sync-stepped"`), and the SYNC -> command time;
//! - the node's heartbeat: its NMT state and age (`alive` = a heartbeat within the timeout
//!   saying operational);
//! - its EMCYs: a latching code sets the DAQ error until EMCY 0x0000 clears it;
//! - the transport's bus state, counted at each change, and bus-off (from the adapter or a
//!   refused send), counted per event;
//! - the NMT start's conditions (`bus.nmt_start`, allowed by the loop, the heartbeat fresh at
//!   the snapshot) and its throttle of one per 100 ms.
//!
//! Each port decodes its own frames and adds what only its profile has to the
//! [`DaqHealth`] that [`NodeLink::take_health_snapshot`] returns. Nothing here allocates,
//! logs or blocks beyond the bus's own send; it runs on the RT thread.

use std::time::{Duration, Instant};

use io_drivers::protocol::{Nmt, NmtCommand, NmtState, EMCY_NO_ERROR};
use io_drivers::{Bus, BusError, BusState, CanFrame, NodeId};
use pneuma_rt::monotonic_now_ns;

use crate::config::{DaemonConfig, SampleTime};
use crate::port::{DaqCounters, DaqHealth};

/// Shortest interval between two NMT start requests, ns.
const NMT_START_INTERVAL_NS: u64 = 100_000_000;

/// The bus and the node's state as seen from it. See the module docs.
pub struct NodeLink {
    bus: Box<dyn Bus>,
    node: NodeId,
    /// The port's counters; the port adds its own (TPDO timeouts, E2E errors, ...).
    pub counters: DaqCounters,
    heartbeat_timeout_ns: u64,
    nmt_start: bool,
    /// NMT start may go out this cycle (the loop allows it in Boot and PreOperational only).
    nmt_start_allowed: bool,
    last_nmt_start_ns: Option<u64>,
    /// `bus.sample_time`.
    sample_time: SampleTime,
    period_ns: u64,
    sync_sent_ns: u64,
    /// SYNCs sent successfully so far.
    syncs_sent: u64,
    last_heartbeat_ns: Option<u64>,
    nmt_state: Option<NmtState>,
    /// The node's heartbeat was fresh at the last snapshot.
    heartbeat_fresh: bool,
    /// A latching EMCY received since the last snapshot.
    pending_emergency: Option<u16>,
    /// A DAQ error reported by EMCY is active (latched in any state, cleared by 0x0000).
    emergency_active: bool,
    last_emergency_code: u16,
    /// The transport's bus state at the last snapshot (to count its changes).
    last_bus_state: BusState,
    /// Bus-off at the last snapshot (to count bus-off events).
    bus_off: bool,
    /// A send was refused as bus-off since the last snapshot.
    send_bus_off: bool,
}

impl NodeLink {
    /// The link to `node` on `bus`, with a heartbeat timeout of `heartbeat_timeout_ms` and
    /// `bus.nmt_start`, `bus.sample_time` and the period of `config`.
    pub fn new(
        bus: Box<dyn Bus>,
        node: NodeId,
        heartbeat_timeout_ms: u32,
        config: &DaemonConfig,
    ) -> Self {
        Self {
            bus,
            node,
            counters: DaqCounters::default(),
            heartbeat_timeout_ns: u64::from(heartbeat_timeout_ms) * 1_000_000,
            nmt_start: config.bus.nmt_start,
            nmt_start_allowed: true,
            last_nmt_start_ns: None,
            sample_time: config.bus.sample_time,
            period_ns: u64::from(config.loop_.period_us) * 1000,
            sync_sent_ns: 0,
            syncs_sent: 0,
            last_heartbeat_ns: None,
            nmt_state: None,
            heartbeat_fresh: false,
            pending_emergency: None,
            emergency_active: false,
            last_emergency_code: 0,
            last_bus_state: BusState::Active,
            bus_off: false,
            send_bus_off: false,
        }
    }

    /// The bus (e.g. for its transport counters).
    pub fn bus(&self) -> &dyn Bus {
        self.bus.as_ref()
    }

    /// Puts `bus` in place of the bus (tests: a bus that starts refusing sends).
    #[cfg(test)]
    pub(crate) fn set_bus(&mut self, bus: Box<dyn Bus>) {
        self.bus = bus;
    }

    /// The node's id.
    pub fn node(&self) -> NodeId {
        self.node
    }

    /// The next frame until `deadline` (one `Bus::recv_deadline`), counted.
    pub fn recv_deadline(&mut self, deadline: Instant) -> Result<Option<CanFrame>, BusError> {
        let received = self.bus.recv_deadline(deadline);
        if let Ok(Some(_)) = received {
            self.counters.rx_frames += 1;
        }
        received
    }

    /// Sends `frame`; false (counted, bus-off remembered) when the bus refused it.
    pub fn send(&mut self, frame: &CanFrame) -> bool {
        match self.bus.send(frame) {
            Ok(()) => {
                self.counters.tx_frames += 1;
                true
            }
            Err(error) => {
                self.counters.tx_errors += 1;
                if matches!(error, BusError::BusOff) {
                    self.send_bus_off = true;
                }
                false
            }
        }
    }

    /// Sends the SYNC `frame`, noting when (the sample time) and counting it if it went out;
    /// returns the in-cycle deadline, `wait` after the SYNC.
    pub fn send_sync(&mut self, frame: &CanFrame, wait: Duration) -> Instant {
        self.sync_sent_ns = monotonic_now_ns();
        let deadline = Instant::now() + wait;
        if self.send(frame) {
            // a SYNC that never left did not step a SYNC-stepped DAQ either
            self.syncs_sent += 1;
        }
        deadline
    }

    /// Sends the command `frame` (RPDO) and notes the time since the SYNC.
    pub fn send_command(&mut self, frame: &CanFrame) {
        if self.send(frame) {
            self.counters.sync_to_command_ns = monotonic_now_ns().saturating_sub(self.sync_sent_ns);
        }
    }

    /// The DAQ samples on receiving the SYNC: `bus.sample_time` says which clock tells when.
    pub fn sample_time_ns(&self) -> u64 {
        match self.sample_time {
            SampleTime::SyncSent => self.sync_sent_ns,
            SampleTime::SyncStepped => self.syncs_sent * self.period_ns,
        }
    }

    /// A heartbeat of the node saying `state`, received now.
    pub fn note_heartbeat(&mut self, state: NmtState) {
        self.counters.heartbeats += 1;
        self.last_heartbeat_ns = Some(monotonic_now_ns());
        self.nmt_state = Some(state);
    }

    /// An EMCY of the node with `code`: 0x0000 clears the DAQ error; another code sets it
    /// when it `latches` (else it is only counted, by the caller as it sees fit).
    pub fn note_emcy(&mut self, code: u16, latches: bool) {
        self.counters.emergencies += 1;
        self.counters.last_emergency_code = code;
        self.last_emergency_code = code;
        if code == EMCY_NO_ERROR {
            self.emergency_active = false;
        } else if latches {
            self.pending_emergency = Some(code);
            self.emergency_active = true;
        }
    }

    /// The error code of the last EMCY received (0: none).
    pub fn last_emergency_code(&self) -> u16 {
        self.last_emergency_code
    }

    /// The node's NMT state by its last heartbeat.
    pub fn nmt_state(&self) -> Option<NmtState> {
        self.nmt_state
    }

    /// The end of the read phase: this cycle's health (heartbeat age, bus-off, the EMCY of
    /// this read). `output_status` and `foreign_rpdo` are left to the port.
    pub fn take_health_snapshot(&mut self) -> DaqHealth {
        let now = monotonic_now_ns();
        self.heartbeat_fresh = self
            .last_heartbeat_ns
            .is_some_and(|t| now.saturating_sub(t) <= self.heartbeat_timeout_ns);
        let bus_state = self.bus.bus_state();
        if bus_state != self.last_bus_state {
            // counted here, logged by the service thread (no logging on the RT thread)
            self.counters.bus_state_changes += 1;
            self.last_bus_state = bus_state;
        }
        // Bus-off as the adapter reports it: set by its error frames (or a send refused as
        // bus-off), cleared once the controller is back on the bus after its restart. The
        // fault itself latches in the state machine until a reset.
        let bus_off = bus_state == BusState::BusOff || std::mem::take(&mut self.send_bus_off);
        if bus_off && !self.bus_off {
            self.counters.bus_off_events += 1;
        }
        self.bus_off = bus_off;
        DaqHealth {
            alive: self.heartbeat_fresh && self.nmt_state == Some(NmtState::Operational),
            heartbeat_lost: self.last_heartbeat_ns.is_some() && !self.heartbeat_fresh,
            bus_off,
            emergency_code: self.pending_emergency.take(),
            emergency_active: self.emergency_active,
            output_status: None,
            foreign_rpdo: false,
        }
    }

    /// The loop allows NMT start this cycle or not ([`crate::port::DaqPort::allow_nmt_start`]).
    pub fn allow_nmt_start(&mut self, allowed: bool) {
        self.nmt_start_allowed = allowed;
    }

    /// The write phase's management frame: NMT start when the port `wants` it (its rule
    /// over the node's NMT state), `bus.nmt_start` is on, the loop allows it, the node's
    /// heartbeat was fresh at the snapshot, and the last start went out 100 ms ago or more.
    pub fn send_due_nmt_start(&mut self, wants: bool) {
        if !(wants && self.nmt_start && self.nmt_start_allowed && self.heartbeat_fresh) {
            return;
        }
        let now = monotonic_now_ns();
        if self
            .last_nmt_start_ns
            .is_some_and(|t| now.saturating_sub(t) < NMT_START_INTERVAL_NS)
        {
            return;
        }
        self.last_nmt_start_ns = Some(now);
        let nmt = Nmt {
            command: NmtCommand::Start,
            target_node: self.node.get(),
        };
        self.send(&nmt.encode());
    }
}
