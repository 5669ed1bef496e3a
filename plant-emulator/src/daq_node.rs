//! The plant as a CANopen-style DAQ node (`pneuma-plant serve`): a pure state machine over the
//! plant, its sensors and the DAQ protocol of `io-drivers/pneuma-daq.dbc`. No sockets, no
//! clock: the caller passes each received frame and the wall time to [`DaqNode::on_frame`],
//! calls [`DaqNode::on_tick`] for timed work (heartbeat, delayed frames) and, in realtime mode,
//! [`DaqNode::advance_wall_clock`]; each returns the [`Actions`] to carry out (frames to send,
//! a finished trace row). The binary's `serve` module is the imperative shell around it.
//!
//! # Node behaviour (CiA 301 style)
//! - Boot ([`DaqNode::boot`]): boot-up message (heartbeat with state 0x00), then
//!   pre-operational (or operational at once with `start_operational`); a heartbeat with the
//!   NMT state every `heartbeat_interval_s` of wall time (default 100 ms).
//! - NMT (node id or 0 = all): start -> operational; stop -> stopped; enter pre-operational;
//!   reset node / reset communication -> boot-up message, pre-operational, E2E state cleared.
//!   Leaving operational disables the valve (u = 0). The plant (the physics) is not reset.
//! - SYNC (E2E-checked: length, counter 1..=240): the sample instant. In operational the node
//!   answers TPDO1 (position, p1, p2) and TPDO2 (supply, temperature, status) with counter =
//!   the SYNC's counter and the CRC-8 of the DBC. TPDO2 status: bit 0 enabled, bit 1 safe
//!   state (RPDO timeout latched), bit 2 sensor fault (a pressure channel at 0 or full scale).
//! - RPDO1 (E2E-checked: length, CRC, counter = the latest SYNC's, not repeated): only a valid
//!   RPDO in operational reaches the valve. Enable bit set: enabled (unless the safe state is
//!   latched), the valve follows the command; enable bit clear: disabled (u = 0) and the latch
//!   released. Invalid RPDOs are counted by reason and never applied; a wrong length also
//!   sends EMCY 0x8210 once per run of bad frames.
//! - DAQ safety: while enabled, when `rpdo_deadline_periods + 1` periods have passed since the
//!   SYNC that the last valid RPDO answered (i.e. the RPDOs of `rpdo_deadline_periods`
//!   consecutive cycles are missing; default 3), the valve goes to the safe command (u = 0),
//!   EMCY 0x8250 goes out and the state latches: only a new enable edge (an RPDO with enable
//!   clear, then one with enable set) opens the valve again. When the last error clears the
//!   node sends EMCY 0x0000 (CiA 301 "error reset").
//!
//! # Clocks and the order of operations
//! Node time is plant time, integer nanoseconds.
//! - [`ClockMode::SyncStepped`]: the first valid SYNC samples the initial state (t = 0); every
//!   later valid SYNC first advances the plant by exactly one nominal period `period_s` under
//!   the valve opening in force (zero-order hold of the last valid RPDO's command), then
//!   samples. So the j-th SYNC (j = 0, 1, ...) samples t_j = j T, and the RPDO answering it
//!   holds over [t_j, t_(j+1)). This is the order of `pneumad simulate`'s `SimulatedDaq`
//!   (read(k): advance to k T under the held command, then sample; write(k): the command
//!   for the next period) and of `pneuma-plant offline` (row at t, command at t held over the
//!   next steps). When `period_s` is a whole number of integrator steps the period is
//!   integrated as that many `Plant::step_by(h)` calls, bit-identical to `run_offline`'s
//!   steps; otherwise by `Plant::advance`. SYNCs advance the plant in every NMT state (it is
//!   the physics), but PDOs are only exchanged in operational.
//! - [`ClockMode::Realtime`]: the caller advances the plant with the wall clock
//!   ([`DaqNode::advance_wall_clock`], in fixed ticks from an RT thread); a SYNC samples the
//!   state as it is at that moment.
//!
//! Faults ([`crate::daq_faults`]) switch on at their start in node time, or at run time by the
//! fault control frame.
//!
//! # Trace
//! Each valid SYNC's sampled state becomes a [`TraceRow`] (the columns of
//! [`crate::offline::CSV_HEADER`]) once the command applied after it is known: at the next
//! SYNC, or at [`DaqNode::finish`]. In sync-stepped mode the trace equals `pneuma-plant
//! offline`'s rows for the same command sequence.

use std::collections::VecDeque;

use io_drivers::protocol::{
    CheckError, DaqMessage, Emcy, Heartbeat, MessageKind, NmtCommand, NmtState, Tpdo1, Tpdo2,
    EMCY_NO_ERROR, EMCY_PDO_LENGTH, EMCY_RPDO_TIMEOUT, EMCY_SENSOR, STATUS_ENABLED,
    STATUS_SAFE_STATE, STATUS_SENSOR_FAULT,
};
use io_drivers::{CanFrame, E2eChecker, NodeId};
use serde::{Deserialize, Serialize};

use crate::daq_faults::{fault_control_cob_id, FaultControl, FaultKind, FaultSpec};
use crate::plant::{Plant, PlantState};
use crate::rng::Xoshiro256pp;
use crate::sensors::{SensorChannel, SensorFault, SensorModel, FULL_SCALE_COUNTS};

/// Nanoseconds per second.
const NS_PER_S: f64 = 1e9;
/// Frames one call can return.
pub const MAX_ACTION_FRAMES: usize = 16;
/// Delayed frames held at most (more are dropped and counted).
pub const MAX_DELAYED_FRAMES: usize = 1024;
/// Stream separation of the TPDO-drop generator from the sensor noise (any odd constant).
const DROP_STREAM: u64 = 0x9E37_79B9_7F4A_7C15;

/// How the node's plant time moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClockMode {
    /// Each valid SYNC advances the plant by one nominal period (deterministic co-simulation).
    SyncStepped,
    /// The plant follows the wall clock; a SYNC samples it as it is.
    Realtime,
}

impl ClockMode {
    /// The name used on the command line and in config (`sync-stepped`, `realtime`).
    pub fn name(self) -> &'static str {
        match self {
            ClockMode::SyncStepped => "sync-stepped",
            ClockMode::Realtime => "realtime",
        }
    }
}

/// The node's settings (the `[daq]` table of the serve config; see `serve.example.toml`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeSettings {
    /// CANopen node id, 1..=127 (default 0x10).
    pub node_id: NodeId,
    /// Clock mode.
    pub clock: ClockMode,
    /// Nominal SYNC period T, s (default 1 ms): the plant step per SYNC in sync-stepped mode,
    /// and the unit of the RPDO deadline.
    pub period_s: f64,
    /// Missing RPDO cycles tolerated before the safe state (default 3).
    pub rpdo_deadline_periods: u32,
    /// Heartbeat interval, s of wall time (default 0.1).
    pub heartbeat_interval_s: f64,
    /// Go operational after boot without waiting for NMT start.
    pub start_operational: bool,
    /// Seed of the sensor noise and of the TPDO-drop fault.
    pub seed: u64,
}

impl Default for NodeSettings {
    fn default() -> Self {
        NodeSettings {
            node_id: NodeId::default(),
            clock: ClockMode::SyncStepped,
            period_s: 1e-3,
            rpdo_deadline_periods: 3,
            heartbeat_interval_s: 0.1,
            start_operational: false,
            seed: 0,
        }
    }
}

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

    fn is_full(&self) -> bool {
        self.len == MAX_ACTION_FRAMES
    }

    fn push(&mut self, frame: CanFrame) -> bool {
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

/// RPDOs rejected, by reason (the codes of `io_drivers::protocol::CheckError`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RejectCounts {
    pub wrong_crc: u64,
    pub wrong_length: u64,
    pub wrong_frame_type: u64,
    pub counter_out_of_range: u64,
    pub repeated_counter: u64,
    pub stale_counter: u64,
}

impl RejectCounts {
    /// All rejections.
    pub fn total(&self) -> u64 {
        self.wrong_crc
            + self.wrong_length
            + self.wrong_frame_type
            + self.counter_out_of_range
            + self.repeated_counter
            + self.stale_counter
    }

    fn record(&mut self, error: &CheckError) {
        match error {
            CheckError::WrongCrc { .. } => self.wrong_crc += 1,
            CheckError::WrongLength { .. } => self.wrong_length += 1,
            CheckError::WrongFrameType { .. } | CheckError::UnknownId { .. } => {
                self.wrong_frame_type += 1
            }
            CheckError::CounterOutOfRange { .. } => self.counter_out_of_range += 1,
            CheckError::RepeatedCounter { .. } => self.repeated_counter += 1,
            CheckError::StaleCounter { .. } => self.stale_counter += 1,
        }
    }
}

/// What the injected faults did, frame by frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct FaultEffects {
    /// TPDO frames dropped (`drop-tpdo`).
    pub tpdo_dropped: u64,
    /// Extra TPDO copies sent (`duplicate-tpdo`).
    pub tpdo_duplicated: u64,
    /// TPDO frames sent late (`delay-tpdo`).
    pub tpdo_delayed: u64,
    /// TPDO frames with an inverted CRC (`corrupt-crc`).
    pub tpdo_crc_corrupted: u64,
    /// TPDO frames with a frozen counter (`freeze-counter`).
    pub tpdo_counter_frozen: u64,
    /// Frames not sent because the node was silent (`silent`).
    pub frames_suppressed_silent: u64,
    /// Heartbeats not sent (`no-heartbeat`).
    pub heartbeats_suppressed: u64,
    /// Periods (sync-stepped) or ticks (realtime) integrated with a stuck valve.
    pub stuck_valve_steps: u64,
    /// SYNC answers whose sensor channels carried a stuck/offset/dropout fault.
    pub faulty_sensor_samples: u64,
    /// Delayed frames lost because the delay queue was full.
    pub delayed_queue_overflow: u64,
}

/// One switching-on of a fault.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultActivation {
    /// The SPEC of the fault.
    pub spec: String,
    /// Node time when it switched on, s.
    pub node_time_s: f64,
    /// "schedule" (`--fault`) or "control-frame".
    pub source: &'static str,
}

/// The node's counters (the exit summary; the shell adds transport figures).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NodeSummary {
    pub node_id: u8,
    pub clock: ClockMode,
    /// Nominal period, s.
    pub period_s: f64,
    /// Node (plant) time at the end, s.
    pub node_time_s: f64,
    /// NMT state at the end (`operational`, ...).
    pub nmt_state: &'static str,
    /// Frames handed to the node.
    pub frames_in: u64,
    /// Frames the node asked to send.
    pub frames_emitted: u64,
    /// Valid SYNCs.
    pub syncs: u64,
    /// SYNC frames that failed their check (length, counter range).
    pub syncs_invalid: u64,
    /// TPDO frames emitted (after the fault effects; duplicates count twice).
    pub tpdo_sent: u64,
    /// Valid RPDOs in operational.
    pub rpdo_valid: u64,
    /// Valid RPDOs whose command reached the valve (enabled).
    pub rpdo_applied: u64,
    /// Valid RPDOs outside operational (ignored, as CiA 301 ignores PDOs there).
    pub rpdo_ignored_not_operational: u64,
    /// RPDO frames that failed the E2E check (never applied).
    pub rpdo_rejected: RejectCounts,
    /// NMT commands for this node.
    pub nmt_commands: u64,
    pub heartbeats_sent: u64,
    pub emcy_sent: u64,
    /// Disabled -> enabled transitions.
    pub enable_edges: u64,
    /// RPDO deadline expiries: the valve went to the safe command (EMCY 0x8250).
    pub safe_state_events: u64,
    /// Enabled valve disabled by an NMT state change.
    pub nmt_disables: u64,
    /// Faults switched on (scheduled and by control frame).
    pub faults_injected: u64,
    pub fault_activations: Vec<FaultActivation>,
    /// Fault control frames that could not be read.
    pub fault_controls_invalid: u64,
    pub fault_effects: FaultEffects,
    /// Frames not for this node (other ids).
    pub frames_ignored: u64,
    /// Valve opening applied at the end.
    pub valve_opening: f64,
    /// Plant state at the end.
    pub final_state: PlantState,
}

/// Faults in force that act on frames or the valve (sensor faults live in the SensorModel).
#[derive(Debug, Clone, Copy, Default)]
struct ActiveFaults {
    drop_tpdo: Option<f64>,
    duplicate_tpdo: bool,
    delay_tpdo_ns: Option<u64>,
    corrupt_crc: bool,
    /// Some(counter captured at the first TPDO after switching on, or None before it).
    freeze_counter: Option<Option<u8>>,
    silent: bool,
    no_heartbeat: bool,
    stuck_valve: Option<f64>,
}

/// The DAQ node. See the module docs.
pub struct DaqNode {
    settings: NodeSettings,
    plant: Plant,
    state: PlantState,
    sensors: SensorModel,
    supply_pa: f64,
    /// Integrator steps per period when the period is a whole number of steps.
    steps_per_period: Option<u64>,
    period_ns: u64,
    heartbeat_interval_ns: u64,
    checker: E2eChecker,
    nmt: NmtState,
    enabled: bool,
    safe_latched: bool,
    /// Command of the last valid enabled RPDO (0 when disabled), normalized.
    command: f64,
    node_time_ns: u64,
    /// Node time of the latest valid SYNC.
    last_sync_node_ns: u64,
    /// Node time of the SYNC answered by the last valid RPDO.
    last_valid_rpdo_sync_ns: u64,
    sampled_once: bool,
    pending_trace: Option<PlantState>,
    next_heartbeat_ns: u64,
    booted: bool,
    sensor_fault_reported: bool,
    length_error_reported: bool,
    faults: ActiveFaults,
    schedule: Vec<(u64, FaultSpec)>,
    next_scheduled: usize,
    drop_rng: Xoshiro256pp,
    delayed: VecDeque<(u64, CanFrame)>,
    summary: NodeSummary,
}

impl DaqNode {
    /// A node over `plant` (at its initial state) with `faults` scheduled by their start.
    pub fn new(plant: Plant, settings: NodeSettings, faults: &[FaultSpec]) -> Self {
        let state = plant.initial_state();
        let sensors = plant.sensor_model(settings.seed);
        let supply_pa = plant.config().cylinder.supply_pressure_pa;
        let period_ns = (settings.period_s * NS_PER_S).round() as u64;
        let steps = settings.period_s / plant.step_s();
        let steps_per_period = if (steps - steps.round()).abs() < 1e-9 * steps && steps >= 1.0 {
            Some(steps.round() as u64)
        } else {
            None
        };
        let mut schedule: Vec<(u64, FaultSpec)> = faults
            .iter()
            .map(|f| ((f.start_s * NS_PER_S).round() as u64, *f))
            .collect();
        schedule.sort_by_key(|(start, _)| *start);
        let summary = NodeSummary {
            node_id: settings.node_id.get(),
            clock: settings.clock,
            period_s: settings.period_s,
            node_time_s: 0.0,
            nmt_state: nmt_name(NmtState::BootUp),
            frames_in: 0,
            frames_emitted: 0,
            syncs: 0,
            syncs_invalid: 0,
            tpdo_sent: 0,
            rpdo_valid: 0,
            rpdo_applied: 0,
            rpdo_ignored_not_operational: 0,
            rpdo_rejected: RejectCounts::default(),
            nmt_commands: 0,
            heartbeats_sent: 0,
            emcy_sent: 0,
            enable_edges: 0,
            safe_state_events: 0,
            nmt_disables: 0,
            faults_injected: 0,
            fault_activations: Vec::new(),
            fault_controls_invalid: 0,
            fault_effects: FaultEffects::default(),
            frames_ignored: 0,
            valve_opening: 0.0,
            final_state: state,
        };
        DaqNode {
            settings,
            plant,
            state,
            sensors,
            supply_pa,
            steps_per_period,
            period_ns: period_ns.max(1),
            heartbeat_interval_ns: ((settings.heartbeat_interval_s * NS_PER_S).round() as u64)
                .max(1),
            checker: E2eChecker::new(settings.node_id),
            nmt: NmtState::BootUp,
            enabled: false,
            safe_latched: false,
            command: 0.0,
            node_time_ns: 0,
            last_sync_node_ns: 0,
            last_valid_rpdo_sync_ns: 0,
            sampled_once: false,
            pending_trace: None,
            next_heartbeat_ns: 0,
            booted: false,
            sensor_fault_reported: false,
            length_error_reported: false,
            faults: ActiveFaults::default(),
            schedule,
            next_scheduled: 0,
            drop_rng: Xoshiro256pp::seed_from_u64(settings.seed ^ DROP_STREAM),
            delayed: VecDeque::with_capacity(MAX_DELAYED_FRAMES),
            summary,
        }
    }

    /// The settings.
    pub fn settings(&self) -> &NodeSettings {
        &self.settings
    }

    /// The plant state now.
    pub fn plant_state(&self) -> &PlantState {
        &self.state
    }

    /// The NMT state.
    pub fn nmt_state(&self) -> NmtState {
        self.nmt
    }

    /// The valve follows RPDO commands.
    pub fn enabled(&self) -> bool {
        self.enabled
    }

    /// The RPDO-timeout safe state is latched.
    pub fn safe_latched(&self) -> bool {
        self.safe_latched
    }

    /// The valve opening applied to the plant now (a stuck valve wins over the command).
    pub fn valve_opening(&self) -> f64 {
        self.faults.stuck_valve.unwrap_or(self.command)
    }

    /// Node (plant) time, ns.
    pub fn node_time_ns(&self) -> u64 {
        self.node_time_ns
    }

    /// The earliest wall time (ns, the caller's clock) at which [`Self::on_tick`] has work.
    pub fn next_wakeup_ns(&self) -> u64 {
        let delayed = self.delayed.front().map_or(u64::MAX, |(due, _)| *due);
        delayed.min(self.next_heartbeat_ns)
    }

    /// Node time (ns) at which the RPDO deadline expires if no valid RPDO comes, while enabled.
    pub fn rpdo_deadline_node_ns(&self) -> Option<u64> {
        self.enabled.then(|| {
            self.last_valid_rpdo_sync_ns
                + u64::from(self.settings.rpdo_deadline_periods + 1) * self.period_ns
        })
    }

    /// Starts the node at wall time `now_ns`: boot-up message, pre-operational (or operational
    /// with `start_operational`), faults due at node time 0.
    pub fn boot(&mut self, now_ns: u64) -> Actions {
        let mut out = Actions::default();
        self.booted = true;
        self.restart(now_ns, &mut out);
        self.apply_schedule(&mut out);
        out
    }

    /// Timed work at wall time `now_ns`: the heartbeat and delayed frames that are due.
    pub fn on_tick(&mut self, now_ns: u64) -> Actions {
        let mut out = Actions::default();
        if !self.booted {
            return out;
        }
        if now_ns >= self.next_heartbeat_ns {
            // the grid of intervals, skipping missed ones (no bursts after a stall)
            let behind = (now_ns - self.next_heartbeat_ns) / self.heartbeat_interval_ns + 1;
            self.next_heartbeat_ns += behind * self.heartbeat_interval_ns;
            if self.faults.no_heartbeat {
                self.summary.fault_effects.heartbeats_suppressed += 1;
            } else if self.emit(&mut out, Heartbeat { state: self.nmt }.encode(self.node())) {
                self.summary.heartbeats_sent += 1;
            }
        }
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

    /// Handles one received frame at wall time `now_ns`.
    pub fn on_frame(&mut self, frame: &CanFrame, now_ns: u64) -> Actions {
        let mut out = Actions::default();
        self.summary.frames_in += 1;
        if !self.booted || frame.is_error() {
            return out;
        }
        let node = self.node();
        if !frame.is_extended() && frame.id() == fault_control_cob_id(node) {
            match FaultControl::decode(frame.data()) {
                Ok(control) => self.apply_control(control, &mut out),
                Err(error) => {
                    self.summary.fault_controls_invalid += 1;
                    tracing::warn!(%error, "ignored a fault control frame");
                }
            }
            return out;
        }
        let kind = if frame.is_extended() {
            None
        } else {
            MessageKind::of_cob_id(frame.id(), node)
        };
        match kind {
            Some(MessageKind::Sync | MessageKind::Rpdo1 | MessageKind::Nmt) => {}
            _ => {
                // our own kinds sent by someone else, or other nodes' frames
                self.summary.frames_ignored += 1;
                return out;
            }
        }
        match self.checker.check(frame) {
            Ok(DaqMessage::Sync(sync)) => self.on_sync(sync.counter, now_ns, &mut out),
            Ok(DaqMessage::Rpdo1(rpdo)) => self.on_rpdo(rpdo, &mut out),
            Ok(DaqMessage::Nmt(nmt)) => {
                if nmt.target_node == 0 || nmt.target_node == node.get() {
                    self.on_nmt(nmt.command, now_ns, &mut out);
                } else {
                    self.summary.frames_ignored += 1;
                }
            }
            Ok(_) => self.summary.frames_ignored += 1,
            Err(error) => match kind {
                Some(MessageKind::Rpdo1) => self.on_bad_rpdo(&error, &mut out),
                Some(MessageKind::Sync) => self.summary.syncs_invalid += 1,
                _ => self.summary.frames_ignored += 1,
            },
        }
        out
    }

    /// The last trace row (the state sampled at the last SYNC under the command in force now),
    /// if one is pending. Call once at the end.
    pub fn finish(&mut self) -> Option<TraceRow> {
        self.pending_trace.take().map(|state| self.trace_row(state))
    }

    /// The counters so far.
    pub fn summary(&self) -> NodeSummary {
        let mut summary = self.summary.clone();
        summary.node_time_s = self.node_time_ns as f64 / NS_PER_S;
        summary.nmt_state = nmt_name(self.nmt);
        summary.valve_opening = self.valve_opening();
        summary.final_state = self.state;
        summary
    }

    // ---- internals --------------------------------------------------------------------------

    fn node(&self) -> NodeId {
        self.settings.node_id
    }

    /// Queues a frame unless the node is silent; false when not sent.
    fn emit(&mut self, out: &mut Actions, frame: CanFrame) -> bool {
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

    fn emit_emcy(&mut self, out: &mut Actions, error_code: u16, error_register: u8, detail: u8) {
        let emcy = Emcy {
            error_code,
            error_register,
            detail: [detail, 0, 0, 0, 0],
        };
        if self.emit(out, emcy.encode(self.node())) {
            self.summary.emcy_sent += 1;
        }
    }

    fn trace_row(&self, state: PlantState) -> TraceRow {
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

    /// Boot-up (after power-on or an NMT reset): boot-up message, then pre-operational.
    fn restart(&mut self, now_ns: u64, out: &mut Actions) {
        self.disable();
        self.safe_latched = false;
        self.checker = E2eChecker::new(self.node());
        self.nmt = NmtState::BootUp;
        if self.emit(
            out,
            Heartbeat {
                state: NmtState::BootUp,
            }
            .encode(self.node()),
        ) {
            self.summary.heartbeats_sent += 1;
        }
        self.nmt = if self.settings.start_operational {
            NmtState::Operational
        } else {
            NmtState::PreOperational
        };
        self.next_heartbeat_ns = now_ns + self.heartbeat_interval_ns;
    }

    fn disable(&mut self) {
        if self.enabled {
            self.summary.nmt_disables += 1;
        }
        self.enabled = false;
        self.command = 0.0;
    }

    fn on_nmt(&mut self, command: NmtCommand, now_ns: u64, out: &mut Actions) {
        self.summary.nmt_commands += 1;
        match command {
            NmtCommand::Start => self.nmt = NmtState::Operational,
            NmtCommand::Stop => {
                self.disable();
                self.nmt = NmtState::Stopped;
            }
            NmtCommand::EnterPreOperational => {
                self.disable();
                self.nmt = NmtState::PreOperational;
            }
            NmtCommand::ResetNode | NmtCommand::ResetCommunication => self.restart(now_ns, out),
            NmtCommand::Other(byte) => {
                tracing::debug!(command = byte, "ignored an unknown NMT command");
            }
        }
    }

    fn on_sync(&mut self, counter: u8, now_ns: u64, out: &mut Actions) {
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
        match self.steps_per_period {
            Some(steps) => {
                let h = self.plant.step_s();
                for _ in 0..steps {
                    self.plant.step_by(&mut self.state, opening, h);
                }
            }
            None => self
                .plant
                .advance(&mut self.state, opening, self.settings.period_s),
        }
        self.node_time_ns += self.period_ns;
        // time from the period count, not from summing steps (no drift)
        self.state.time_s = self.node_time_ns as f64 / NS_PER_S;
    }

    fn check_rpdo_deadline(&mut self, out: &mut Actions) {
        let limit_ns = u64::from(self.settings.rpdo_deadline_periods + 1) * self.period_ns;
        if self.enabled
            && self
                .node_time_ns
                .saturating_sub(self.last_valid_rpdo_sync_ns)
                >= limit_ns
        {
            self.enabled = false;
            self.command = 0.0;
            self.safe_latched = true;
            self.summary.safe_state_events += 1;
            tracing::warn!(
                node_time_s = self.node_time_ns as f64 / NS_PER_S,
                "no valid RPDO within the deadline: valve to the safe command, EMCY 0x8250"
            );
            // error register: generic (bit 0) + communication (bit 4)
            self.emit_emcy(
                out,
                EMCY_RPDO_TIMEOUT,
                0x11,
                self.settings.rpdo_deadline_periods.min(255) as u8,
            );
        }
    }

    fn send_tpdos(&mut self, sync_counter: u8, now_ns: u64, out: &mut Actions) {
        let counts = self.sensors.sample(&self.state, self.supply_pa);
        if SensorChannel::ALL
            .iter()
            .any(|c| self.sensors.fault(*c) != SensorFault::Healthy)
        {
            self.summary.fault_effects.faulty_sensor_samples += 1;
        }
        // a DAQ can tell an open wire or an over-range input on a pressure channel (0 Pa
        // absolute is not physics); a position of 0 counts is the cap end and legal
        let bad = |c: u16| c == 0 || c == FULL_SCALE_COUNTS;
        let sensor_mask = u8::from(bad(counts.p1)) << 1
            | u8::from(bad(counts.p2)) << 2
            | u8::from(bad(counts.supply)) << 3;
        let sensor_fault = sensor_mask != 0;
        if sensor_fault && !self.sensor_fault_reported {
            self.sensor_fault_reported = true;
            self.emit_emcy(out, EMCY_SENSOR, 0x01, sensor_mask);
        } else if !sensor_fault && self.sensor_fault_reported {
            self.sensor_fault_reported = false;
            self.emit_error_reset_if_clear(out);
        }
        let status = if self.enabled { STATUS_ENABLED } else { 0 }
            | if self.safe_latched {
                STATUS_SAFE_STATE
            } else {
                0
            }
            | if sensor_fault { STATUS_SENSOR_FAULT } else { 0 };
        let counter = match &mut self.faults.freeze_counter {
            Some(frozen) => {
                self.summary.fault_effects.tpdo_counter_frozen += 2;
                *frozen.get_or_insert(sync_counter)
            }
            None => sync_counter,
        };
        let node = self.node();
        let tpdo1 = Tpdo1 {
            position_raw: counts.position,
            p1_raw: counts.p1,
            p2_raw: counts.p2,
            counter,
        }
        .encode(node);
        let tpdo2 = Tpdo2 {
            supply_raw: counts.supply,
            temperature_raw: counts.temperature_raw,
            status,
            counter,
        }
        .encode(node);
        for frame in [tpdo1, tpdo2] {
            let frame = if self.faults.corrupt_crc {
                self.summary.fault_effects.tpdo_crc_corrupted += 1;
                invert_last_byte(&frame)
            } else {
                frame
            };
            if let Some(fraction) = self.faults.drop_tpdo {
                if self.drop_rng.uniform() < fraction {
                    self.summary.fault_effects.tpdo_dropped += 1;
                    continue;
                }
            }
            let copies = if self.faults.duplicate_tpdo { 2 } else { 1 };
            for copy in 0..copies {
                if copy > 0 {
                    self.summary.fault_effects.tpdo_duplicated += 1;
                }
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
        }
    }

    fn emit_error_reset_if_clear(&mut self, out: &mut Actions) {
        if !self.safe_latched && !self.sensor_fault_reported {
            self.emit_emcy(out, EMCY_NO_ERROR, 0x00, 0);
        }
    }

    fn on_rpdo(&mut self, rpdo: io_drivers::protocol::Rpdo1, out: &mut Actions) {
        if self.nmt != NmtState::Operational {
            self.summary.rpdo_ignored_not_operational += 1;
            return;
        }
        self.summary.rpdo_valid += 1;
        self.length_error_reported = false;
        self.last_valid_rpdo_sync_ns = self.last_sync_node_ns;
        if rpdo.enable {
            if !self.enabled && !self.safe_latched {
                self.enabled = true;
                self.summary.enable_edges += 1;
            }
        } else {
            self.enabled = false;
            if self.safe_latched {
                self.safe_latched = false;
                tracing::info!("safe state released by an RPDO with enable clear");
                self.emit_error_reset_if_clear(out);
            }
        }
        self.command = if self.enabled {
            self.summary.rpdo_applied += 1;
            rpdo.valve_command()
        } else {
            0.0
        };
    }

    fn on_bad_rpdo(&mut self, error: &CheckError, out: &mut Actions) {
        self.summary.rpdo_rejected.record(error);
        tracing::debug!(%error, "rejected an RPDO");
        if matches!(error, CheckError::WrongLength { .. }) && !self.length_error_reported {
            self.length_error_reported = true;
            self.emit_emcy(out, EMCY_PDO_LENGTH, 0x11, 0);
        }
    }

    /// Switches on the scheduled faults whose start has come.
    fn apply_schedule(&mut self, out: &mut Actions) {
        while let Some(&(start_ns, spec)) = self.schedule.get(self.next_scheduled) {
            if start_ns > self.node_time_ns {
                break;
            }
            self.next_scheduled += 1;
            self.switch_on(spec.kind, "schedule", out);
        }
    }

    fn apply_control(&mut self, control: FaultControl, out: &mut Actions) {
        match control {
            FaultControl::On(kind) => self.switch_on(kind, "control-frame", out),
            FaultControl::Off { code, channel } => {
                tracing::info!(code, "fault switched off by a control frame");
                self.switch_off(code, channel);
            }
            FaultControl::ClearAll => {
                tracing::info!("every fault switched off by a control frame");
                self.faults = ActiveFaults::default();
                self.sensors.clear_faults();
            }
        }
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
        }
    }

    fn switch_off(&mut self, code: u8, channel: Option<SensorChannel>) {
        let f = &mut self.faults;
        match code {
            1 => f.drop_tpdo = None,
            2 => f.duplicate_tpdo = false,
            3 => f.delay_tpdo_ns = None,
            4 => f.corrupt_crc = false,
            5 => f.freeze_counter = None,
            6..=8 => {
                if let Some(channel) = channel {
                    self.sensors.set_fault(channel, SensorFault::Healthy);
                }
            }
            9 => f.silent = false,
            10 => f.no_heartbeat = false,
            11 => f.stuck_valve = None,
            _ => {} // emcy is one-shot; unknown codes are rejected by the decoder
        }
    }
}

/// The frame with its last byte (the CRC of a PDO) inverted.
fn invert_last_byte(frame: &CanFrame) -> CanFrame {
    let mut data = [0u8; 8];
    let len = frame.len().min(8);
    data[..len].copy_from_slice(&frame.data()[..len]);
    if len > 0 {
        data[len - 1] ^= 0xFF;
    }
    CanFrame::new_standard(frame.id(), &data[..len]).unwrap_or(*frame)
}

/// The NMT state's name in summaries.
pub fn nmt_name(state: NmtState) -> &'static str {
    match state {
        NmtState::BootUp => "boot-up",
        NmtState::Stopped => "stopped",
        NmtState::Operational => "operational",
        NmtState::PreOperational => "pre-operational",
        NmtState::Other(_) => "other",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PlantConfig;
    use io_drivers::protocol::{Nmt, Rpdo1, Sync};

    const MS: u64 = 1_000_000;

    fn node_with(settings: NodeSettings, faults: &[&str]) -> DaqNode {
        let faults: Vec<FaultSpec> = faults
            .iter()
            .map(|f| FaultSpec::parse(f).unwrap())
            .collect();
        let plant = Plant::new(PlantConfig::default()).unwrap();
        DaqNode::new(plant, settings, &faults)
    }

    fn operational(settings: NodeSettings, faults: &[&str]) -> DaqNode {
        let mut node = node_with(settings, faults);
        node.boot(0);
        let start = Nmt {
            command: NmtCommand::Start,
            target_node: 0x10,
        };
        node.on_frame(&start.encode(), 0);
        assert_eq!(node.nmt_state(), NmtState::Operational);
        node
    }

    fn ids(actions: &Actions) -> Vec<u32> {
        actions.frames().map(|f| f.id()).collect()
    }

    fn sync(node: &mut DaqNode, counter: u8) -> Actions {
        node.on_frame(&Sync { counter }.encode(), 0)
    }

    fn rpdo(node: &mut DaqNode, counter: u8, u: f64, enable: bool) -> Actions {
        let frame = Rpdo1 {
            valve_raw: Rpdo1::valve_raw_from_command(u),
            enable,
            counter,
        }
        .encode(NodeId::default());
        node.on_frame(&frame, 0)
    }

    #[test]
    fn boot_up_then_heartbeats_on_a_grid_without_bursts() {
        let mut node = node_with(NodeSettings::default(), &[]);
        let boot = node.boot(5 * MS);
        let frames: Vec<&CanFrame> = boot.frames().collect();
        assert_eq!(frames.len(), 1);
        assert_eq!((frames[0].id(), frames[0].data()), (0x710, &[0x00][..]));
        assert_eq!(node.nmt_state(), NmtState::PreOperational);
        assert_eq!(node.on_tick(104 * MS).frame_count(), 0);
        let beat = node.on_tick(105 * MS);
        assert_eq!(beat.frames().next().unwrap().data(), [0x7F]);
        // a stall of 350 ms gives one heartbeat, not four
        assert_eq!(node.on_tick(455 * MS).frame_count(), 1);
        assert_eq!(node.on_tick(456 * MS).frame_count(), 0);
        assert_eq!(node.next_wakeup_ns(), 505 * MS);
    }

    #[test]
    fn sync_steps_exactly_one_period_and_samples_after_it() {
        let mut node = operational(NodeSettings::default(), &[]);
        let plant = Plant::new(PlantConfig::default()).unwrap();
        let mut expected = plant.initial_state();
        let first = sync(&mut node, 1);
        assert_eq!(ids(&first), [0x190, 0x290]);
        assert_eq!(
            node.plant_state(),
            &expected,
            "the first SYNC samples t = 0"
        );
        rpdo(&mut node, 1, 0.5, true);
        let second = sync(&mut node, 2);
        for _ in 0..100 {
            plant.step_by(&mut expected, node.valve_opening(), 1e-5);
        }
        expected.time_s = 1e-3;
        assert_eq!(
            node.plant_state(),
            &expected,
            "100 steps of 10 us, bit-identical"
        );
        let row = second.trace_row.expect("the first period's row");
        assert_eq!(
            row.command,
            Rpdo1 {
                valve_raw: 16384,
                enable: true,
                counter: 1
            }
            .valve_command()
        );
        assert_eq!(row.state, plant.initial_state());
        // pre-operational: SYNCs still move the plant, but no PDOs
        node.on_frame(
            &Nmt {
                command: NmtCommand::EnterPreOperational,
                target_node: 0,
            }
            .encode(),
            0,
        );
        assert_eq!(sync(&mut node, 3).frame_count(), 0);
        assert_eq!(node.node_time_ns(), 2 * MS);
        assert_eq!(
            node.valve_opening(),
            0.0,
            "leaving operational closes the valve"
        );
    }

    #[test]
    fn deadline_latches_the_safe_state_until_a_new_enable_edge() {
        let mut node = operational(NodeSettings::default(), &[]);
        sync(&mut node, 1);
        rpdo(&mut node, 1, 0.3, true);
        let emcy_id = 0x090;
        for counter in 2..=4 {
            let actions = sync(&mut node, counter);
            assert!(!ids(&actions).contains(&emcy_id), "SYNC {counter}");
            assert!(node.enabled());
        }
        let actions = sync(&mut node, 5);
        let emcy = actions.frames().find(|f| f.id() == emcy_id).expect("EMCY");
        assert_eq!(emcy.data()[..2], EMCY_RPDO_TIMEOUT.to_le_bytes());
        assert!(node.safe_latched() && node.valve_opening() == 0.0);
        rpdo(&mut node, 5, 0.3, true);
        assert_eq!(
            node.valve_opening(),
            0.0,
            "enable held high does not re-open"
        );
        sync(&mut node, 6);
        let release = rpdo(&mut node, 6, 0.0, false);
        assert_eq!(
            release.frames().next().unwrap().data()[..2],
            [0, 0],
            "error reset"
        );
        sync(&mut node, 7);
        rpdo(&mut node, 7, 0.3, true);
        assert!(node.enabled() && node.valve_opening() > 0.29);
        assert_eq!(node.summary().safe_state_events, 1);
    }

    #[test]
    fn realtime_deadline_runs_on_the_wall_clock_alone() {
        let settings = NodeSettings {
            clock: ClockMode::Realtime,
            ..NodeSettings::default()
        };
        let mut node = operational(settings, &[]);
        node.advance_wall_clock(MS / 2);
        sync(&mut node, 1);
        rpdo(&mut node, 1, 0.2, true);
        // no more SYNCs: 4 periods after the SYNC the valve closes
        assert_eq!(node.advance_wall_clock(4 * MS).frame_count(), 0);
        let actions = node.advance_wall_clock(4 * MS + MS / 2);
        assert_eq!(ids(&actions), [0x090]);
        assert!(node.safe_latched());
        assert!((node.plant_state().time_s - 4.5e-3).abs() < 1e-15);
    }

    #[test]
    fn bad_rpdos_are_counted_and_never_applied() {
        let mut node = operational(NodeSettings::default(), &[]);
        sync(&mut node, 1);
        let good = Rpdo1 {
            valve_raw: 32767,
            enable: true,
            counter: 1,
        }
        .encode(NodeId::default());
        let mut data = [0u8; 6];
        data.copy_from_slice(good.data());
        data[5] ^= 1;
        node.on_frame(&CanFrame::new_standard(0x210, &data).unwrap(), 0);
        let short = node.on_frame(&CanFrame::new_standard(0x210, &data[..4]).unwrap(), 0);
        assert_eq!(
            short.frames().next().unwrap().data()[..2],
            EMCY_PDO_LENGTH.to_le_bytes()
        );
        rpdo(&mut node, 9, 1.0, true); // stale
        assert_eq!(node.valve_opening(), 0.0);
        let rejected = node.summary().rpdo_rejected;
        assert_eq!(
            (
                rejected.wrong_crc,
                rejected.wrong_length,
                rejected.stale_counter
            ),
            (1, 1, 1)
        );
    }

    #[test]
    fn faults_act_on_frames_and_switch_by_control_frame() {
        let mut node = operational(
            NodeSettings::default(),
            &["duplicate-tpdo", "corrupt-crc@1ms", "delay-tpdo:2ms@2ms"],
        );
        assert_eq!(ids(&sync(&mut node, 1)), [0x190, 0x190, 0x290, 0x290]);
        let corrupted = sync(&mut node, 2);
        let frame = corrupted.frames().next().unwrap();
        assert!(
            DaqMessage::decode(frame, NodeId::default()).is_err(),
            "CRC inverted"
        );
        // delayed: nothing now, all four at +2 ms of wall time
        assert_eq!(
            node.on_frame(&Sync { counter: 3 }.encode(), 10 * MS)
                .frame_count(),
            0
        );
        assert_eq!(node.next_wakeup_ns(), 12 * MS);
        assert_eq!(node.on_tick(12 * MS - 1).frame_count(), 0);
        assert_eq!(ids(&node.on_tick(12 * MS)), [0x190, 0x190, 0x290, 0x290]);
        // silent by control frame: nothing goes out, the node still listens
        let silent = FaultControl::On(FaultKind::Silent).encode(NodeId::default());
        node.on_frame(&silent, 0);
        assert_eq!(sync(&mut node, 4).frame_count(), 0);
        // the delayed TPDOs of SYNC 4 and the heartbeat fall silent when due
        assert_eq!(node.on_tick(100 * MS).frame_count(), 0);
        node.on_frame(&FaultControl::ClearAll.encode(NodeId::default()), 0);
        assert_eq!(ids(&sync(&mut node, 5)), [0x190, 0x290]);
        let summary = node.summary();
        assert_eq!(summary.faults_injected, 4);
        assert_eq!(summary.fault_effects.frames_suppressed_silent, 4 + 1);
    }
}
