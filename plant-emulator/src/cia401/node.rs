//! The CiA 401 node itself: [`Cia401Node`] (its state and the entry points the shell calls:
//! boot, frames, timed work, the wall clock, finish) and the dispatch of received frames by
//! COB-ID. What each service does is in the sibling modules `nmt` (NMT, heartbeat producer
//! and consumer, EMCY and the error register), `pdo_io` (SYNC, TPDOs, RPDOs, event timers)
//! and `fault_switch` (faults on and off); they add methods to `Cia401Node`.

use std::collections::VecDeque;

use io_drivers::canopen::SdoServer;
use io_drivers::protocol::NmtState;
use io_drivers::{CanFrame, NodeId};

use super::config::Cia401Config;
use super::faults::{Cia401FaultSpec, Cia401Faults, Cia401Schedule};
use super::od::{Cia401Od, RPDO_COUNT, TPDO_COUNT};
use super::summary::Cia401Summary;
use crate::daq::clock::ClockMode;
use crate::daq::fault_control::fault_control_cob_id;
use crate::daq::{nmt_name, Actions, NodeSettings, TraceRow, MAX_DELAYED_FRAMES};
use crate::plant::{Plant, PlantState};
use crate::rng::Xoshiro256pp;
use crate::sensors::SensorModel;

/// Nanoseconds per second.
pub(super) const NS_PER_S: f64 = 1e9;
/// Stream separation of the TPDO-drop generator from the sensor noise (any odd constant).
const DROP_STREAM: u64 = 0x9E37_79B9_7F4A_7C15;
/// COB-ID of NMT.
const COB_NMT: u32 = 0x000;
/// COB-ID of SYNC.
const COB_SYNC: u32 = 0x080;
/// COB-ID base of heartbeats.
pub(super) const COB_HEARTBEAT_BASE: u32 = 0x700;

/// The heartbeat consumer's state (0x1016:1).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(super) struct Consumer {
    /// The consumed node and its timeout, ns (None: monitoring off).
    pub(super) watched: Option<(u8, u64)>,
    /// Wall time of its last heartbeat since (re-)arming.
    pub(super) last_seen_ns: Option<u64>,
    /// The timeout fired; re-armed by NMT start, a reset or a write of 0x1016.
    pub(super) fired: bool,
}

impl Consumer {
    /// Wall time at which the consumer times out, if it is running.
    pub(super) fn deadline_ns(&self) -> Option<u64> {
        match (self.watched, self.last_seen_ns, self.fired) {
            (Some((_, timeout_ns)), Some(seen), false) => Some(seen + timeout_ns),
            _ => None,
        }
    }
}

/// A received RPDO waiting for the next SYNC (transmission type 0..=240): its bytes, length.
pub(super) type PendingRpdo = Option<([u8; 8], usize)>;

/// Error causes behind the error register (bit set = active).
pub(super) const ERROR_HEARTBEAT: u8 = 0x01;
/// An RPDO shorter than its mapping.
pub(super) const ERROR_PDO_LENGTH: u8 = 0x02;

/// The CiA 401 node. See the [module docs](super).
pub struct Cia401Node {
    pub(super) settings: NodeSettings,
    pub(super) scaling: Cia401Config,
    pub(super) plant: Plant,
    pub(super) state: PlantState,
    pub(super) sensors: SensorModel,
    pub(super) supply_pa: f64,
    pub(super) stroke_m: f64,
    pub(super) steps_per_period: Option<u64>,
    pub(super) period_ns: u64,
    pub(super) od: Cia401Od,
    pub(super) sdo: SdoServer,
    pub(super) nmt: NmtState,
    pub(super) booted: bool,
    pub(super) node_time_ns: u64,
    pub(super) sampled_once: bool,
    pub(super) pending_trace: Option<PlantState>,
    /// Wall time of the next heartbeat (None: 0x1017 = 0).
    pub(super) next_heartbeat_ns: Option<u64>,
    /// The 0x1017 value the schedule follows.
    pub(super) producer_ms: u16,
    /// The 0x1016:1 value the consumer follows.
    pub(super) consumer_value: u32,
    pub(super) consumer: Consumer,
    /// SYNCs counted per TPDO towards its transmission type.
    pub(super) tpdo_sync_count: [u8; TPDO_COUNT],
    /// Wall time of each TPDO's next event-timer transmission.
    pub(super) tpdo_next_event_ns: [Option<u64>; TPDO_COUNT],
    /// The last bytes sent per TPDO (transmission type 0 sends on change).
    pub(super) tpdo_last: [Option<([u8; 8], usize)>; TPDO_COUNT],
    pub(super) rpdo_pending: [PendingRpdo; RPDO_COUNT],
    /// A short RPDO of this PDO was reported (EMCY 0x8210 once per run).
    pub(super) rpdo_error_reported: [bool; RPDO_COUNT],
    /// Active error causes (`ERROR_*`).
    pub(super) errors: u8,
    /// An error EMCY went out and no EMCY 0x0000 since.
    pub(super) error_reported: bool,
    pub(super) faults: Cia401Faults,
    pub(super) schedule: Cia401Schedule,
    pub(super) drop_rng: Xoshiro256pp,
    pub(super) delayed: VecDeque<(u64, CanFrame)>,
    pub(super) summary: Cia401Summary,
}

impl Cia401Node {
    /// A node over `plant` (at its initial state) with `faults` scheduled by their start.
    /// Of `settings`, `rpdo_deadline_periods` and `heartbeat_interval_s` are not used (a
    /// standard module has no RPDO deadline; the heartbeat is 0x1017).
    pub fn new(
        plant: Plant,
        settings: NodeSettings,
        scaling: Cia401Config,
        faults: &[Cia401FaultSpec],
    ) -> Self {
        let state = plant.initial_state();
        let sensors = plant.sensor_model(settings.seed);
        let supply_pa = plant.config().cylinder.supply_pressure_pa;
        let stroke_m = plant.config().cylinder.stroke_m;
        let period_ns = ((settings.period_s * NS_PER_S).round() as u64).max(1);
        let steps_per_period =
            crate::daq::clock::whole_steps_per_period(settings.period_s, plant.step_s());
        let node = settings.node_id;
        let od = Cia401Od::new(node);
        Cia401Node {
            summary: Cia401Summary::new(node.get(), settings.clock, settings.period_s, state),
            settings,
            scaling,
            plant,
            state,
            sensors,
            supply_pa,
            stroke_m,
            steps_per_period,
            period_ns,
            producer_ms: od.producer_heartbeat_ms,
            consumer_value: od.consumer_heartbeat,
            od,
            sdo: SdoServer::new(node),
            nmt: NmtState::BootUp,
            booted: false,
            node_time_ns: 0,
            sampled_once: false,
            pending_trace: None,
            next_heartbeat_ns: None,
            consumer: Consumer::default(),
            tpdo_sync_count: [0; TPDO_COUNT],
            tpdo_next_event_ns: [None; TPDO_COUNT],
            tpdo_last: [None; TPDO_COUNT],
            rpdo_pending: [None; RPDO_COUNT],
            rpdo_error_reported: [false; RPDO_COUNT],
            errors: 0,
            error_reported: false,
            faults: Cia401Faults::default(),
            schedule: Cia401Schedule::new(faults),
            drop_rng: Xoshiro256pp::seed_from_u64(settings.seed ^ DROP_STREAM),
            delayed: VecDeque::with_capacity(MAX_DELAYED_FRAMES),
        }
    }

    /// The settings.
    pub fn settings(&self) -> &NodeSettings {
        &self.settings
    }

    /// The scalings.
    pub fn scaling(&self) -> &Cia401Config {
        &self.scaling
    }

    /// The object dictionary (read it through `ObjectDictionary` for SDO's view).
    pub fn od(&self) -> &Cia401Od {
        &self.od
    }

    /// The object dictionary, writable (as a local configuration tool would).
    pub fn od_mut(&mut self) -> &mut Cia401Od {
        &mut self.od
    }

    /// The plant state now.
    pub fn plant_state(&self) -> &PlantState {
        &self.state
    }

    /// The NMT state.
    pub fn nmt_state(&self) -> NmtState {
        self.nmt
    }

    /// The valve opening applied to the plant now: 0x6411:1 scaled (a stuck valve wins).
    pub fn valve_opening(&self) -> f64 {
        self.faults
            .stuck_valve
            .unwrap_or_else(|| self.scaling.valve_command(self.od.output))
    }

    /// Node (plant) time, ns.
    pub fn node_time_ns(&self) -> u64 {
        self.node_time_ns
    }

    /// The earliest wall time at which [`Self::on_tick`] has work: heartbeat, consumer
    /// timeout, event timers, delayed frames.
    pub fn next_wakeup_ns(&self) -> u64 {
        let delayed = self.delayed.front().map_or(u64::MAX, |(due, _)| *due);
        let heartbeat = self.next_heartbeat_ns.unwrap_or(u64::MAX);
        let consumer = self.consumer.deadline_ns().unwrap_or(u64::MAX);
        let events = if self.nmt == NmtState::Operational {
            self.tpdo_next_event_ns
                .iter()
                .flatten()
                .copied()
                .min()
                .unwrap_or(u64::MAX)
        } else {
            u64::MAX
        };
        delayed.min(heartbeat).min(consumer).min(events)
    }

    /// Starts the node at wall time `now_ns`: boot-up message, pre-operational (or
    /// operational with `start_operational`), faults due at node time 0.
    pub fn boot(&mut self, now_ns: u64) -> Actions {
        let mut out = Actions::default();
        self.booted = true;
        self.sample_inputs();
        self.restart(now_ns, &mut out);
        self.apply_schedule(&mut out);
        out
    }

    /// Timed work at wall time `now_ns`: heartbeat, consumer timeout, event-timer TPDOs and
    /// delayed frames that are due.
    pub fn on_tick(&mut self, now_ns: u64) -> Actions {
        let mut out = Actions::default();
        if !self.booted {
            return out;
        }
        self.produce_heartbeat(now_ns, &mut out);
        self.check_consumer(now_ns, &mut out);
        self.send_event_tpdos(now_ns, &mut out);
        while let Some(&(due, frame)) = self.delayed.front() {
            if due > now_ns || out.is_full() {
                break;
            }
            self.delayed.pop_front();
            if self.emit(&mut out, frame) {
                self.summary.tpdo_sent += 1;
            }
        }
        out
    }

    /// Handles one received frame at wall time `now_ns`.
    pub fn on_frame(&mut self, frame: &CanFrame, now_ns: u64) -> Actions {
        let mut out = Actions::default();
        self.summary.frames_in += 1;
        if !self.booted || frame.is_error() || frame.is_extended() || frame.is_remote() {
            self.summary.frames_ignored += 1;
            return out;
        }
        self.check_consumer(now_ns, &mut out);
        let node = self.settings.node_id;
        let id = frame.id();
        let data = frame.data();
        match id {
            COB_NMT => match data {
                [command, target, ..] if *target == 0 || *target == node.get() => {
                    let command = io_drivers::protocol::NmtCommand::from_byte(*command);
                    self.on_nmt(command, now_ns, &mut out);
                }
                _ => self.summary.frames_ignored += 1,
            },
            COB_SYNC => {
                if data.len() <= 1 {
                    self.on_sync(now_ns, &mut out);
                } else {
                    self.summary.syncs_invalid += 1;
                }
            }
            _ if id == self.sdo.request_cob_id() => self.on_sdo(frame, now_ns, &mut out),
            _ if id == fault_control_cob_id(node) => self.on_fault_control(data, &mut out),
            _ if Some(id) == self.consumed_heartbeat_cob_id() => self.on_consumed_heartbeat(now_ns),
            _ => match self.rpdo_of(id) {
                Some(n) => self.on_rpdo(n, data, &mut out),
                None => self.summary.frames_ignored += 1,
            },
        }
        out
    }

    /// The last trace row, if one is pending. Call once at the end.
    pub fn finish(&mut self) -> Option<TraceRow> {
        self.pending_trace.take().map(|state| self.trace_row(state))
    }

    /// The counters so far.
    pub fn summary(&self) -> Cia401Summary {
        let mut summary = self.summary.clone();
        summary.node_time_s = self.node_time_ns as f64 / NS_PER_S;
        summary.nmt_state = nmt_name(self.nmt);
        summary.valve_opening = self.valve_opening();
        summary.output_raw = self.od.output;
        summary.final_state = self.state;
        summary
    }

    /// Realtime mode: the plant follows the wall clock to node time `node_time_ns`; faults
    /// due switch on. Nothing in sync-stepped mode (there the SYNCs move time).
    pub fn advance_wall_clock(&mut self, node_time_ns: u64) -> Actions {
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

    // ---- helpers of the sibling modules ----------------------------------------------------

    /// An SDO request: answered in pre-operational and operational, not in stopped. A write
    /// of 0x1016 or 0x1017 takes effect at once.
    fn on_sdo(&mut self, frame: &CanFrame, now_ns: u64, out: &mut Actions) {
        if self.nmt == NmtState::Stopped {
            self.summary.sdo_ignored_stopped += 1;
            return;
        }
        self.summary.sdo_requests += 1;
        if let Some(response) = self.sdo.on_frame(frame, &mut self.od) {
            self.emit(out, response);
        }
        self.follow_heartbeat_objects(now_ns);
    }

    /// The RPDO (0-based) whose enabled COB-ID is `id`.
    fn rpdo_of(&self, id: u32) -> Option<usize> {
        self.od
            .rpdo
            .iter()
            .position(|p| p.enabled() && p.can_id() == id)
    }

    fn consumed_heartbeat_cob_id(&self) -> Option<u32> {
        self.consumer
            .watched
            .map(|(node, _)| COB_HEARTBEAT_BASE + u32::from(node))
    }

    pub(super) fn node(&self) -> NodeId {
        self.settings.node_id
    }

    /// Queues a frame unless the node is silent; false when not sent.
    pub(super) fn emit(&mut self, out: &mut Actions, frame: CanFrame) -> bool {
        if self.faults.silent {
            self.summary.fault_effects.frames_suppressed_silent += 1;
            return false;
        }
        if out.push(frame) {
            self.summary.frames_emitted += 1;
            true
        } else {
            tracing::warn!("more frames than one call can return; one dropped");
            false
        }
    }

    /// Samples the sensors into 0x6401:1..=4 (sensor faults act inside the sensor model).
    pub(super) fn sample_inputs(&mut self) {
        let counts = self.sensors.sample(&self.state, self.supply_pa);
        if crate::sensors::SensorChannel::ALL
            .iter()
            .any(|c| self.sensors.fault(*c) != crate::sensors::SensorFault::Healthy)
        {
            self.summary.fault_effects.faulty_sensor_samples += 1;
        }
        let si = self.sensors.config().counts_to_si(&counts);
        let s = &self.scaling;
        self.od.inputs = [
            s.position_raw(si.position_m, self.stroke_m),
            s.pressure_raw(si.p1_pa),
            s.pressure_raw(si.p2_pa),
            s.pressure_raw(si.supply_pa),
        ];
    }

    /// The trace row of a sampled `state` under the valve opening in force now.
    pub(super) fn trace_row(&self, state: PlantState) -> TraceRow {
        let command = self.valve_opening();
        let signals = self.plant.signals(&state, command);
        TraceRow {
            state,
            command,
            friction_n: signals.friction_n,
            q1_kgps: signals.q1_kgps,
            q2_kgps: signals.q2_kgps,
        }
    }
}
