//! Faults of the CiA 401 node switched on and off: by the `--fault` schedule (node time),
//! by the fault control frame (0x680 + node id, the pneuma profile's layout plus kind code
//! 17 `ignore-consumer`) and by [`Cia401Node::switch_fault_on`].

use super::faults::{Cia401Fault, Cia401Faults, IGNORE_CONSUMER_CODE};
use super::node::{Cia401Node, NS_PER_S};
use crate::daq::fault_control::{FaultCode, FaultControl, FAULT_OP_OFF, FAULT_OP_ON};
use crate::daq::fault_spec::FaultKind;
use crate::daq::{Actions, FaultActivation};
use crate::sensors::{SensorChannel, SensorFault};

impl Cia401Node {
    /// Switches on the scheduled faults whose start has come.
    pub(super) fn apply_schedule(&mut self, out: &mut Actions) {
        while let Some(fault) = self.schedule.next_due(self.node_time_ns) {
            self.switch_on(fault, "schedule", out);
        }
    }

    /// Switches `fault` on now (a test driving the node directly). Recorded with source "api".
    pub fn switch_fault_on(&mut self, fault: Cia401Fault) -> Actions {
        let mut out = Actions::default();
        self.switch_on(fault, "api", &mut out);
        out
    }

    /// A fault control frame's payload.
    pub(super) fn on_fault_control(&mut self, data: &[u8], out: &mut Actions) {
        if let [op, IGNORE_CONSUMER_CODE, ..] = data {
            match *op {
                FAULT_OP_ON => self.switch_on(Cia401Fault::IgnoreConsumer, "control-frame", out),
                FAULT_OP_OFF => self.faults.ignore_consumer = false,
                _ => self.summary.fault_controls_invalid += 1,
            }
            return;
        }
        match FaultControl::decode(data) {
            Ok(FaultControl::On(kind)) => match Cia401Fault::from_kind(kind) {
                Ok(fault) => self.switch_on(fault, "control-frame", out),
                Err(reason) => {
                    self.summary.fault_controls_invalid += 1;
                    tracing::warn!(%reason, "ignored a fault control frame");
                }
            },
            Ok(FaultControl::Off { code, channel }) => self.switch_off(code, channel),
            Ok(FaultControl::ClearAll) => {
                self.faults = Cia401Faults::default();
                self.sensors.clear_faults();
            }
            Err(error) => {
                self.summary.fault_controls_invalid += 1;
                tracing::warn!(%error, "ignored a fault control frame");
            }
        }
    }

    fn switch_on(&mut self, fault: Cia401Fault, source: &'static str, out: &mut Actions) {
        let node_time_s = self.node_time_ns as f64 / NS_PER_S;
        tracing::info!(fault = %fault.spec(), node_time_s, source, "fault switched on");
        self.summary.faults_injected += 1;
        self.summary.fault_activations.push(FaultActivation {
            spec: fault.spec(),
            node_time_s,
            source,
        });
        let kind = match fault {
            Cia401Fault::IgnoreConsumer => {
                self.faults.ignore_consumer = true;
                return;
            }
            Cia401Fault::Common(kind) => kind,
        };
        let f = &mut self.faults;
        match kind {
            FaultKind::DropTpdo { fraction } => f.drop_tpdo = Some(fraction),
            FaultKind::DuplicateTpdo => f.duplicate_tpdo = true,
            FaultKind::DelayTpdo { delay_s } => {
                f.delay_tpdo_ns = Some((delay_s * NS_PER_S).round() as u64)
            }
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
            FaultKind::Emcy { code } => self.emit_emcy(out, code, 0),
            FaultKind::NoEmcy => f.no_emcy = true,
            // refused by Cia401Fault::from_kind
            FaultKind::CorruptCrc
            | FaultKind::FreezeCounter
            | FaultKind::IgnoreEnable
            | FaultKind::SafeState
            | FaultKind::SecondMaster => {}
        }
    }

    fn switch_off(&mut self, code: FaultCode, channel: Option<SensorChannel>) {
        let f = &mut self.faults;
        match code {
            FaultCode::DropTpdo => f.drop_tpdo = None,
            FaultCode::DuplicateTpdo => f.duplicate_tpdo = false,
            FaultCode::DelayTpdo => f.delay_tpdo_ns = None,
            FaultCode::StuckSensor | FaultCode::OffsetSensor | FaultCode::DropoutSensor => {
                if let Some(channel) = channel {
                    self.sensors.set_fault(channel, SensorFault::Healthy);
                }
            }
            FaultCode::Silent => f.silent = false,
            FaultCode::NoHeartbeat => f.no_heartbeat = false,
            FaultCode::StuckValve => f.stuck_valve = None,
            FaultCode::NoEmcy => f.no_emcy = false,
            FaultCode::CorruptCrc
            | FaultCode::FreezeCounter
            | FaultCode::IgnoreEnable
            | FaultCode::Emcy
            | FaultCode::SafeState
            | FaultCode::SecondMaster => {}
        }
    }
}
