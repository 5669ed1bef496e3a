//! The process data of the CiA 401 node: SYNC, TPDOs and RPDOs (CiA 301 7.4), all in
//! OPERATIONAL only.
//!
//! - SYNC (COB 0x080, DLC 0, or DLC 1 with a counter, which is accepted and not used; the
//!   SYNC start value is not emulated): the sample instant. The previous sample's trace row
//!   is complete; in sync-stepped mode the plant first advances one period (in every NMT
//!   state: it is the physics); then 0x6401 is sampled; then, in operational, the RPDOs
//!   waiting for this SYNC apply and the synchronous TPDOs go out: type 1..=240 every n-th
//!   SYNC (counted from NMT start), type 0 at a SYNC when its bytes changed since it was last
//!   sent.
//! - TPDO type 254/255: by the event timer (sub 5, ms of wall time) with a fresh sample; an
//!   event timer of 0 sends nothing (change-of-state transmission is not emulated, nor the
//!   inhibit time).
//! - RPDO type 254/255: the mapped values apply on reception; 0..=240: at the next SYNC (the
//!   last one received before it wins). An RPDO shorter than its mapping is not applied and
//!   reported once per run with EMCY 0x8210 (a longer one is applied, the excess ignored).
//!   There is no RPDO deadline (a standard module has none): a master that goes quiet is
//!   caught by the heartbeat consumer (0x1016).
//! - Frame faults on every TPDO: `drop-tpdo`, `duplicate-tpdo`, `delay-tpdo`.

use io_drivers::canopen::objects::ANALOG_OUTPUT_16;
use io_drivers::protocol::{NmtState, EMCY_PDO_LENGTH};
use io_drivers::CanFrame;

use super::nmt::ERROR_REGISTER_COMMUNICATION;
use super::node::{Cia401Node, ERROR_PDO_LENGTH};
use super::od::TPDO_COUNT;
use crate::daq::clock::ClockMode;
use crate::daq::{Actions, MAX_DELAYED_FRAMES};

impl Cia401Node {
    /// A SYNC (see the module docs).
    pub(super) fn on_sync(&mut self, now_ns: u64, out: &mut Actions) {
        self.summary.syncs += 1;
        let overdue = self
            .delayed
            .iter()
            .filter(|(due, _)| *due <= now_ns)
            .count();
        self.summary.fault_effects.tpdo_delayed_overdue_at_sync += overdue as u64;
        if let Some(state) = self.pending_trace.take() {
            out.trace_row = Some(self.trace_row(state));
        }
        if self.settings.clock == ClockMode::SyncStepped {
            if self.sampled_once {
                self.advance_one_period();
            }
            self.apply_schedule(out);
        }
        self.sampled_once = true;
        self.pending_trace = Some(self.state);
        self.sample_inputs();
        if self.nmt != NmtState::Operational {
            return;
        }
        for n in 0..self.rpdo_pending.len() {
            if let Some((data, len)) = self.rpdo_pending[n].take() {
                self.apply_rpdo(n, &data[..len], out);
            }
        }
        for n in 0..TPDO_COUNT {
            let p = self.od.tpdo[n];
            if !p.enabled() {
                continue;
            }
            match p.transmission_type {
                0 => self.send_tpdo(n, true, now_ns, out),
                every @ 1..=240 => {
                    self.tpdo_sync_count[n] = self.tpdo_sync_count[n].saturating_add(1);
                    if self.tpdo_sync_count[n] >= every {
                        self.tpdo_sync_count[n] = 0;
                        self.send_tpdo(n, false, now_ns, out);
                    }
                }
                _ => {}
            }
        }
    }

    /// Sync-stepped: one nominal period under the valve opening in force.
    fn advance_one_period(&mut self) {
        let opening = self.valve_opening();
        if self.faults.stuck_valve.is_some() {
            self.summary.fault_effects.stuck_valve_steps += 1;
        }
        crate::daq::clock::advance_one_period(
            &self.plant,
            &mut self.state,
            opening,
            self.settings.period_s,
            self.steps_per_period,
        );
        self.node_time_ns += self.period_ns;
        self.state.time_s = self.node_time_ns as f64 / super::node::NS_PER_S;
    }

    /// The event-timer TPDOs that are due at wall time `now_ns` (one fresh sample for all).
    pub(super) fn send_event_tpdos(&mut self, now_ns: u64, out: &mut Actions) {
        if self.nmt != NmtState::Operational {
            return;
        }
        let mut sampled = false;
        for n in 0..TPDO_COUNT {
            let Some(due) = self.tpdo_next_event_ns[n] else {
                continue;
            };
            if now_ns < due {
                continue;
            }
            let interval = u64::from(self.od.tpdo[n].event_timer_ms.max(1)) * 1_000_000;
            let behind = (now_ns - due) / interval + 1;
            self.tpdo_next_event_ns[n] = Some(due + behind * interval);
            if !sampled {
                self.sample_inputs();
                sampled = true;
            }
            self.send_tpdo(n, false, now_ns, out);
        }
    }

    /// TPDO `n` with the values now, through the frame faults; with `on_change` only when its
    /// bytes differ from the last sent.
    fn send_tpdo(&mut self, n: usize, on_change: bool, now_ns: u64, out: &mut Actions) {
        let p = self.od.tpdo[n];
        let mut bytes = [0u8; 8];
        let od = &self.od;
        let len = p.pack(|o| od.pdo_value(o.index, o.sub), &mut bytes);
        if on_change && self.tpdo_last[n] == Some((bytes, len)) {
            return;
        }
        self.tpdo_last[n] = Some((bytes, len));
        let Ok(frame) = CanFrame::new_standard(p.can_id(), &bytes[..len]) else {
            return;
        };
        if self.drop_tpdo() {
            return;
        }
        self.delay_tpdo(frame, now_ns, out);
        if self.faults.duplicate_tpdo {
            self.summary.fault_effects.tpdo_duplicated += 1;
            self.delay_tpdo(frame, now_ns, out);
        }
    }

    /// `drop-tpdo`: whether this frame is dropped (one draw of the seeded generator per frame).
    fn drop_tpdo(&mut self) -> bool {
        let Some(fraction) = self.faults.drop_tpdo else {
            return false;
        };
        let dropped = self.drop_rng.uniform() < fraction;
        if dropped {
            self.summary.fault_effects.tpdo_dropped += 1;
        }
        dropped
    }

    /// `delay-tpdo`: the frame queued for later (wall time), or sent now.
    fn delay_tpdo(&mut self, frame: CanFrame, now_ns: u64, out: &mut Actions) {
        match self.faults.delay_tpdo_ns {
            Some(delay_ns) => {
                if self.delayed.len() >= MAX_DELAYED_FRAMES {
                    self.summary.fault_effects.delayed_queue_overflow += 1;
                } else {
                    self.summary.fault_effects.tpdo_delayed += 1;
                    self.delayed.push_back((now_ns + delay_ns, frame));
                }
            }
            None => {
                if self.emit(out, frame) {
                    self.summary.tpdo_sent += 1;
                }
            }
        }
    }

    /// A frame on RPDO `n`'s COB-ID (see the module docs).
    pub(super) fn on_rpdo(&mut self, n: usize, data: &[u8], out: &mut Actions) {
        if self.nmt != NmtState::Operational {
            self.summary.rpdo_ignored_not_operational += 1;
            return;
        }
        self.summary.rpdo_received += 1;
        let p = self.od.rpdo[n];
        if data.len() < p.byte_len() {
            self.report_short_rpdo(n, out);
            return;
        }
        if p.transmission_type >= 254 {
            self.apply_rpdo(n, data, out);
        } else {
            let mut bytes = [0u8; 8];
            let len = data.len().min(8);
            bytes[..len].copy_from_slice(&data[..len]);
            self.rpdo_pending[n] = Some((bytes, len));
        }
    }

    /// RPDO `n`'s values into the dictionary.
    fn apply_rpdo(&mut self, n: usize, data: &[u8], out: &mut Actions) {
        let p = self.od.rpdo[n];
        let od = &mut self.od;
        let stored = p.unpack(data, |object, value| {
            if object.index == ANALOG_OUTPUT_16 && object.sub == 1 {
                od.output = value as u16 as i16;
            }
        });
        match stored {
            Ok(()) => {
                self.summary.rpdo_applied += 1;
                if self.rpdo_error_reported[n] {
                    self.rpdo_error_reported[n] = false;
                    if !self.rpdo_error_reported.iter().any(|r| *r) {
                        self.clear_error(ERROR_PDO_LENGTH, out);
                    }
                }
            }
            Err(_) => self.report_short_rpdo(n, out),
        }
    }

    /// EMCY 0x8210 for the first of a run of short RPDOs of PDO `n`.
    fn report_short_rpdo(&mut self, n: usize, out: &mut Actions) {
        self.summary.rpdo_too_short += 1;
        if !self.rpdo_error_reported[n] {
            self.rpdo_error_reported[n] = true;
            self.errors |= ERROR_PDO_LENGTH;
            self.od.error_register = ERROR_REGISTER_COMMUNICATION;
            self.emit_emcy(out, EMCY_PDO_LENGTH, (n + 1) as u8);
        }
    }
}
