//! NMT, heartbeats and errors of the CiA 401 node (CiA 301):
//! - boot-up message (heartbeat 0x00) then PRE-OPERATIONAL (OPERATIONAL at once with
//!   `start_operational`); start, stop, enter pre-operational; reset node (every object back
//!   to its default) and reset communication (0x1000..=0x1FFF back to their defaults) boot
//!   again. Leaving OPERATIONAL applies the output error mode (0x6443:1 = 1: 0x6411:1 =
//!   0x6444:1). The plant (the physics) is never reset.
//! - heartbeat producer: the NMT state every 0x1017 ms of wall time (0 = off);
//! - heartbeat consumer (0x1016:1 = node << 16 | ms): once the consumed node's heartbeat
//!   (0x700 + node) was seen, silence for longer than the time fires once: EMCY 0x8130
//!   (error register 0x11, detail = the node), the output error mode, and 0x1029:1 in
//!   OPERATIONAL (0 to PRE-OPERATIONAL, 1 no change, 2 STOPPED). It is re-armed (waiting for
//!   a first heartbeat again) by NMT start, a reset or a write of 0x1016;
//! - EMCY (pre-operational and operational only): 0x8130, 0x8210 (an RPDO shorter than its
//!   mapping), and 0x0000 with error register 0 when the last error clears (NMT start clears
//!   the heartbeat error; a valid RPDO the length error).

use io_drivers::canopen::objects::EMCY_HEARTBEAT;
use io_drivers::protocol::{Emcy, Heartbeat, NmtCommand, NmtState, EMCY_NO_ERROR};

use super::node::{Cia401Node, Consumer, ERROR_HEARTBEAT};
use super::od::{RPDO_COUNT, TPDO_COUNT};
use crate::daq::Actions;

/// Error register with an active error: generic (bit 0) + communication (bit 4).
pub(super) const ERROR_REGISTER_COMMUNICATION: u8 = 0x11;

impl Cia401Node {
    /// Boot-up (power-on or NMT reset): boot-up message, then pre-operational.
    pub(super) fn restart(&mut self, now_ns: u64, out: &mut Actions) {
        self.nmt = NmtState::BootUp;
        self.sdo = io_drivers::canopen::SdoServer::new(self.node());
        self.errors = 0;
        self.od.error_register = 0;
        self.rpdo_pending = [None; RPDO_COUNT];
        self.rpdo_error_reported = [false; RPDO_COUNT];
        if self.emit(
            out,
            Heartbeat {
                state: NmtState::BootUp,
            }
            .encode(self.node()),
        ) {
            self.summary.heartbeats_sent += 1;
        }
        self.set_nmt(NmtState::PreOperational);
        self.schedule_producer(now_ns);
        self.arm_consumer();
        if self.settings.start_operational {
            self.start(now_ns, out);
        }
    }

    /// The NMT state, and whether PDO parameters may be written (pre-operational only).
    pub(super) fn set_nmt(&mut self, state: NmtState) {
        self.nmt = state;
        self.od.pdo_config_allowed = state == NmtState::PreOperational;
    }

    /// An NMT command for this node (or for all).
    pub(super) fn on_nmt(&mut self, command: NmtCommand, now_ns: u64, out: &mut Actions) {
        self.summary.nmt_commands += 1;
        match command {
            NmtCommand::Start => self.start(now_ns, out),
            NmtCommand::Stop => {
                self.leave_operational();
                self.set_nmt(NmtState::Stopped);
            }
            NmtCommand::EnterPreOperational => {
                self.leave_operational();
                self.set_nmt(NmtState::PreOperational);
            }
            NmtCommand::ResetNode => {
                self.od.reset_node();
                self.restart(now_ns, out);
            }
            NmtCommand::ResetCommunication => {
                self.od.reset_communication();
                self.restart(now_ns, out);
            }
            NmtCommand::Other(byte) => {
                tracing::debug!(command = byte, "ignored an unknown NMT command");
            }
        }
    }

    /// NMT start: operational; the SYNC counts and event timers start over, the consumer is
    /// re-armed and a heartbeat error clears.
    fn start(&mut self, now_ns: u64, out: &mut Actions) {
        if self.nmt != NmtState::Operational {
            self.set_nmt(NmtState::Operational);
            self.tpdo_sync_count = [0; TPDO_COUNT];
            self.tpdo_last = [None; TPDO_COUNT];
            self.rpdo_pending = [None; RPDO_COUNT];
            for n in 0..TPDO_COUNT {
                let p = &self.od.tpdo[n];
                self.tpdo_next_event_ns[n] =
                    (p.enabled() && p.transmission_type >= 254 && p.event_timer_ms > 0)
                        .then(|| now_ns + u64::from(p.event_timer_ms) * 1_000_000);
            }
        }
        self.consumer.last_seen_ns = None;
        self.consumer.fired = false;
        self.clear_error(ERROR_HEARTBEAT, out);
    }

    /// Leaving operational (NMT stop or pre-operational, the error behaviour): the output
    /// error mode applies.
    fn leave_operational(&mut self) {
        if self.nmt == NmtState::Operational {
            self.apply_error_mode();
        }
        self.tpdo_next_event_ns = [None; TPDO_COUNT];
    }

    /// 0x6443:1 = 1: the output takes 0x6444:1 (clamped to i16).
    pub(super) fn apply_error_mode(&mut self) {
        if self.od.error_mode == 1 {
            self.od.output = self.od.error_value_raw();
            self.summary.error_value_applied += 1;
        }
    }

    /// The heartbeat schedule and the consumer follow 0x1017 and 0x1016 (after boot and after
    /// each SDO request, which may have written them).
    pub(super) fn follow_heartbeat_objects(&mut self, now_ns: u64) {
        if self.od.producer_heartbeat_ms != self.producer_ms {
            self.schedule_producer(now_ns);
        }
        if self.od.consumer_heartbeat != self.consumer_value {
            self.arm_consumer();
        }
    }

    /// The heartbeat schedule of 0x1017 from `now_ns` (first heartbeat one interval later).
    fn schedule_producer(&mut self, now_ns: u64) {
        self.producer_ms = self.od.producer_heartbeat_ms;
        self.next_heartbeat_ns =
            (self.producer_ms > 0).then(|| now_ns + u64::from(self.producer_ms) * 1_000_000);
    }

    /// The consumer of 0x1016:1, waiting for a first heartbeat.
    fn arm_consumer(&mut self) {
        self.consumer_value = self.od.consumer_heartbeat;
        self.consumer = Consumer {
            watched: self
                .od
                .consumer()
                .map(|(node, ms)| (node, u64::from(ms) * 1_000_000)),
            last_seen_ns: None,
            fired: false,
        };
    }

    /// The heartbeat, when due (the grid of 0x1017 intervals, skipping missed ones).
    pub(super) fn produce_heartbeat(&mut self, now_ns: u64, out: &mut Actions) {
        let Some(next) = self.next_heartbeat_ns else {
            return;
        };
        if now_ns < next {
            return;
        }
        let interval = u64::from(self.producer_ms.max(1)) * 1_000_000;
        let behind = (now_ns - next) / interval + 1;
        self.next_heartbeat_ns = Some(next + behind * interval);
        if self.faults.no_heartbeat {
            self.summary.fault_effects.heartbeats_suppressed += 1;
        } else if self.emit(out, Heartbeat { state: self.nmt }.encode(self.node())) {
            self.summary.heartbeats_sent += 1;
        }
    }

    /// A heartbeat of the consumed node.
    pub(super) fn on_consumed_heartbeat(&mut self, now_ns: u64) {
        if !self.consumer.fired {
            self.consumer.last_seen_ns = Some(now_ns);
        }
    }

    /// The consumer timeout, when it has come (see the module docs).
    pub(super) fn check_consumer(&mut self, now_ns: u64, out: &mut Actions) {
        let Some(deadline) = self.consumer.deadline_ns() else {
            return;
        };
        if now_ns < deadline {
            return;
        }
        self.consumer.fired = true;
        if self.faults.ignore_consumer {
            self.summary.fault_effects.consumer_timeouts_ignored += 1;
            return;
        }
        let consumed = self.consumer.watched.map_or(0, |(node, _)| node);
        self.summary.heartbeat_consumer_timeouts += 1;
        tracing::warn!(
            consumed_node = consumed,
            "heartbeat consumer timeout: EMCY 0x8130, output error mode, error behaviour"
        );
        self.errors |= ERROR_HEARTBEAT;
        self.od.error_register = ERROR_REGISTER_COMMUNICATION;
        self.emit_emcy(out, EMCY_HEARTBEAT, consumed);
        self.apply_error_mode();
        if self.nmt == NmtState::Operational {
            match self.od.error_behaviour {
                0 => {
                    self.leave_operational();
                    self.set_nmt(NmtState::PreOperational);
                }
                2 => {
                    self.leave_operational();
                    self.set_nmt(NmtState::Stopped);
                }
                _ => {}
            }
        }
    }

    /// An EMCY with the current error register (not in stopped, not under `no-emcy`).
    pub(super) fn emit_emcy(&mut self, out: &mut Actions, error_code: u16, detail: u8) {
        if self.nmt == NmtState::Stopped {
            return;
        }
        if self.faults.no_emcy {
            self.summary.fault_effects.emcy_suppressed += 1;
            return;
        }
        if error_code != EMCY_NO_ERROR {
            self.error_reported = true;
        }
        let emcy = Emcy {
            error_code,
            error_register: self.od.error_register,
            detail: [detail, 0, 0, 0, 0],
        };
        if self.emit(out, emcy.encode(self.node())) {
            self.summary.emcy_sent += 1;
        }
    }

    /// Clears error cause `cause`; EMCY 0x0000 when no error is left and one was reported.
    pub(super) fn clear_error(&mut self, cause: u8, out: &mut Actions) {
        self.errors &= !cause;
        if self.errors == 0 {
            self.od.error_register = 0;
            if self.error_reported {
                self.error_reported = false;
                self.emit_emcy(out, EMCY_NO_ERROR, 0);
            }
        }
    }
}
