//! Faults of the node switched on and off: by the schedule of `--fault` specs
//! ([`super::super::schedule`]) and by fault control frames at run time.

use super::super::actions::Actions;
use super::super::fault_control::{FaultCode, FaultControl};
use super::super::fault_spec::FaultKind;
use super::super::schedule::ActiveFaults;
use super::super::summary::FaultActivation;
use super::super::NS_PER_S;
use super::DaqNode;
use crate::sensors::{SensorChannel, SensorFault};

impl DaqNode {
    /// Switches on the scheduled faults whose start has come.
    pub(in crate::daq) fn apply_schedule(&mut self, out: &mut Actions) {
        while let Some(kind) = self.schedule.next_due(self.node_time_ns) {
            self.switch_on(kind, "schedule", out);
        }
    }

    /// A fault control frame's request.
    pub(in crate::daq) fn apply_control(&mut self, control: FaultControl, out: &mut Actions) {
        match control {
            FaultControl::On(kind) => self.switch_on(kind, "control-frame", out),
            FaultControl::Off { code, channel } => {
                tracing::info!(code = code.byte(), "fault switched off by a control frame");
                self.switch_off(code, channel);
            }
            FaultControl::ClearAll => {
                tracing::info!("every fault switched off by a control frame");
                self.faults = ActiveFaults::default();
                self.sensors.clear_faults();
            }
        }
    }

    /// Switches `kind` on now, as the fault control frame does, for a caller that drives the
    /// node directly (a test's DAQ switching faults at its own trigger). Returns the frames
    /// it causes (the EMCY of `emcy:CODE`). Recorded with source "api".
    pub fn switch_fault_on(&mut self, kind: FaultKind) -> Actions {
        let mut out = Actions::default();
        self.switch_on(kind, "api", &mut out);
        out
    }

    fn switch_on(&mut self, kind: FaultKind, source: &'static str, out: &mut Actions) {
        let node_time_s = self.node_time_ns as f64 / NS_PER_S;
        tracing::info!(fault = %kind.spec(), node_time_s, source, "fault switched on");
        self.summary.faults_injected += 1;
        self.summary.fault_activations.push(FaultActivation {
            spec: kind.spec(),
            node_time_s,
            source,
        });
        let f = &mut self.faults;
        match kind {
            FaultKind::DropTpdo { fraction } => f.drop_tpdo = Some(fraction),
            FaultKind::DuplicateTpdo => f.duplicate_tpdo = true,
            FaultKind::DelayTpdo { delay_s } => {
                f.delay_tpdo_ns = Some((delay_s * NS_PER_S).round() as u64)
            }
            FaultKind::CorruptCrc => f.corrupt_crc = true,
            FaultKind::FreezeCounter => f.freeze_counter = Some(None),
            FaultKind::StuckSensor { channel } => {
                self.sensors.set_fault(channel, SensorFault::Stuck)
            }
            FaultKind::OffsetSensor { channel, offset } => {
                self.sensors.set_fault(channel, SensorFault::Offset(offset))
            }
            FaultKind::DropoutSensor {
                channel,
                probability,
            } => self
                .sensors
                .set_fault(channel, SensorFault::Dropout(probability)),
            FaultKind::Silent => f.silent = true,
            FaultKind::NoHeartbeat => f.no_heartbeat = true,
            FaultKind::StuckValve { opening } => f.stuck_valve = Some(opening),
            FaultKind::Emcy { code } => self.emit_emcy(out, code, 0x01, 0),
            FaultKind::IgnoreEnable => f.ignore_enable = true,
            FaultKind::NoEmcy => f.no_emcy = true,
            FaultKind::SafeState => self.enter_safe_state(out),
            FaultKind::SecondMaster => self.send_as_second_master(out),
        }
    }

    fn switch_off(&mut self, code: FaultCode, channel: Option<SensorChannel>) {
        let f = &mut self.faults;
        match code {
            FaultCode::DropTpdo => f.drop_tpdo = None,
            FaultCode::DuplicateTpdo => f.duplicate_tpdo = false,
            FaultCode::DelayTpdo => f.delay_tpdo_ns = None,
            FaultCode::CorruptCrc => f.corrupt_crc = false,
            FaultCode::FreezeCounter => f.freeze_counter = None,
            FaultCode::StuckSensor | FaultCode::OffsetSensor | FaultCode::DropoutSensor => {
                if let Some(channel) = channel {
                    self.sensors.set_fault(channel, SensorFault::Healthy);
                }
            }
            FaultCode::Silent => f.silent = false,
            FaultCode::NoHeartbeat => f.no_heartbeat = false,
            FaultCode::StuckValve => f.stuck_valve = None,
            FaultCode::IgnoreEnable => f.ignore_enable = false,
            FaultCode::NoEmcy => f.no_emcy = false,
            // one-shot: nothing stays on
            FaultCode::Emcy | FaultCode::SafeState | FaultCode::SecondMaster => {}
        }
    }
}
