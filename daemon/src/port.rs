//! The control loop's ports and plain data: what the loop reads from and writes to
//! ([`DaqPort`]), the clock it waits on ([`CycleClock`]), and the `Copy` data that crosses
//! them: the sample's fault ([`SampleFault`]), the valve command ([`ValveCommand`]), the DAQ's
//! health and counters ([`DaqHealth`], [`DaqCounters`]) and the per-cycle record
//! ([`CycleSample`]). Nothing here does I/O; the implementations are [`crate::can_daq::CanDaq`]
//! and [`crate::sim::SimulatedDaq`], the clocks are in [`crate::clock`].
//!
//! A cycle uses a port in three phases (docs/design.md#the-control-cycle): **read**
//! ([`DaqPort::read`]: trigger and await the sample; the port also takes in whatever else the
//! bus brought, heartbeats and emergencies), **update** (the loop's checks and controller step,
//! which may look at [`DaqPort::health`], a pure read of what the read phase saw) and **write**
//! ([`DaqPort::write`] or [`DaqPort::safe`], called exactly once per cycle: every frame the
//! port has to send in the cycle goes out there).

use pneumatics::{ControlOutput, LawKind, Measurement, Reference};
use serde::{Deserialize, Serialize};
use shm_schema::{FaultFlags, MachineState, RejectReason};

/// Why a sample could not be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SampleFault {
    /// No sample arrived before the in-cycle deadline.
    Timeout,
    /// A sample arrived but failed its checks (CRC, counter, length, COB-ID).
    Corrupt,
    /// A sensor reading is outside its physical range (e.g. a broken wire reads 0), or the DAQ
    /// flags a sensor fault.
    OutOfRange,
}

/// The command written to the valve.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ValveCommand {
    /// Normalized valve command u in [-1, 1] (0 = closed centre).
    pub command: f64,
    /// Output stage enabled.
    pub enable: bool,
}

/// The DAQ's output stage as its TPDO2 status bits report it (docs/design.md#the-can-protocol).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct OutputStatus {
    /// `status_enabled`: the DAQ applies the enabled RPDOs.
    pub enabled: bool,
    /// `status_safe_state`: the DAQ holds the safe command after an RPDO timeout.
    pub safe_state: bool,
}

impl OutputStatus {
    /// Whether the output follows an enabled RPDO stream (enabled and not in the safe state).
    pub fn following(self) -> bool {
        self.enabled && !self.safe_state
    }
}

/// What the DAQ side knows beyond the sample: liveness, bus state, emergencies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DaqHealth {
    /// The DAQ is there and operational (over CAN: a heartbeat within the timeout saying
    /// operational).
    pub alive: bool,
    /// The DAQ was alive and its heartbeat has not been seen within the timeout since.
    pub heartbeat_lost: bool,
    /// The CAN controller is bus-off.
    pub bus_off: bool,
    /// Error code of an EMCY (non-zero) received in this cycle's read.
    pub emergency_code: Option<u16>,
    /// A DAQ error reported by EMCY is active: latched at a non-zero EMCY (in any state),
    /// cleared only by the DAQ's EMCY 0x0000 ("error reset"). Blocks Ready.
    pub emergency_active: bool,
    /// The output status of this cycle's TPDO2 (`None`: no valid TPDO2 this cycle, or a DAQ
    /// without one).
    pub output_status: Option<OutputStatus>,
    /// An RPDO1 was received in this read: this daemon's own frames are never delivered back
    /// to it, so another master is on the bus.
    pub foreign_rpdo: bool,
}

impl DaqHealth {
    /// A DAQ that is always there (the simulated one).
    pub const ALWAYS_ALIVE: Self = Self {
        alive: true,
        heartbeat_lost: false,
        bus_off: false,
        emergency_code: None,
        emergency_active: false,
        output_status: None,
        foreign_rpdo: false,
    };
}

/// Counters of the DAQ port since it was opened (zeros for the simulated DAQ). Plain data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct DaqCounters {
    /// Frames sent.
    pub tx_frames: u64,
    /// Frames received.
    pub rx_frames: u64,
    /// Sends that failed.
    pub tx_errors: u64,
    /// Received frames that failed the E2E check (all kinds).
    pub e2e_errors: u64,
    /// ... of which: wrong CRC-8.
    pub e2e_crc_errors: u64,
    /// ... of which: counter not echoing the SYNC (stale, repeated, out of range).
    pub e2e_counter_errors: u64,
    /// ... of which: wrong length or frame type.
    pub e2e_length_errors: u64,
    /// Cycles whose TPDOs did not all arrive before the in-cycle deadline.
    pub tpdo_timeouts: u64,
    /// Bus-off events.
    pub bus_off_events: u64,
    /// EMCY frames received.
    pub emergencies: u64,
    /// Error code of the last EMCY received (0: none or "no error").
    pub last_emergency_code: u16,
    /// Heartbeats received.
    pub heartbeats: u64,
    /// EMCY 0x8210 received: the DAQ rejected RPDOs (E2E failure, wrong length); counted, not
    /// a fault (the DAQ's RPDO deadline covers a stream of them).
    pub rpdo_rejected_reports: u64,
    /// RPDO1 frames received that this daemon did not send (another master).
    pub foreign_rpdos: u64,
    /// Changes of the transport's bus state seen (logged by the service thread, not the RT one).
    pub bus_state_changes: u64,
    /// Time from sending SYNC to sending the valve command in the last cycle, ns (0: none).
    pub sync_to_command_ns: u64,
    /// CiA 401 profile: TPDOs received outside their SYNC window (before this cycle's SYNC
    /// or after its in-cycle deadline), not used as a sample.
    pub stale_tpdos: u64,
}

/// The loop's I/O: one DAQ with sensors and the valve. Per cycle the loop calls `read` once,
/// then may call `health`, `sample_time_ns` and `counters` (pure reads), then exactly one of
/// `write` and `safe`: the write phase, where every frame the port has to send in the cycle
/// goes out.
pub trait DaqPort {
    /// Read phase: the sample of cycle `cycle` (triggered and awaited within the cycle). The
    /// port also takes in its health here (heartbeats, emergencies, bus state).
    fn read(&mut self, cycle: u64) -> Result<Measurement, SampleFault>;
    /// When the sample of the last `read` was taken, ns, on any monotonic time base of the
    /// DAQ's own (only differences count): the controller integrates over the interval between
    /// two good samples. `None` (the default): at its cycle's nominal time k T.
    fn sample_time_ns(&self) -> Option<u64> {
        None
    }
    /// Write phase: sends the valve command of cycle `cycle` (and whatever else is due).
    fn write(&mut self, cycle: u64, command: ValveCommand);
    /// Write phase: puts the valve to its safe state (closed centre, output disabled), and
    /// sends whatever else is due.
    fn safe(&mut self);
    /// Liveness, bus state and emergencies as of this cycle's read: a pure read of the state
    /// the read phase left, which sends nothing. Default: always alive.
    fn health(&self) -> DaqHealth {
        DaqHealth::ALWAYS_ALIVE
    }
    /// Whether the write phase may send NMT start to a pre-operational DAQ: the loop allows
    /// it in Boot and PreOperational only, never over the DAQ's own error reaction in Ready,
    /// Running or Fault. Called every cycle before the write phase. Default: ignored.
    fn allow_nmt_start(&mut self, _allowed: bool) {}
    /// Counters since open. Default: zeros.
    fn counters(&self) -> DaqCounters {
        DaqCounters::default()
    }
    /// The last word before the loop lets go of the DAQ (shutdown, panic): the safe command,
    /// made valid outside a cycle (over CAN: a fresh SYNC first). Default: `safe()`.
    fn shutdown(&mut self) {
        self.safe();
    }
}

/// The loop's clock, in nanoseconds since the loop started.
pub trait CycleClock {
    /// Sleeps until the absolute time `deadline_ns`; returns the wake-up latency, ns
    /// (now - deadline, as cyclictest measures it; 0 if the deadline had already passed and
    /// the clock does not report lateness).
    fn wait_until(&mut self, deadline_ns: u64) -> u64;
    /// Now, ns.
    fn now_ns(&mut self) -> u64;
}

/// Everything about one cycle, for the shm `state` stream, logs and traces. Plain data.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CycleSample {
    /// Cycle number k.
    pub cycle: u64,
    /// Loop time of the cycle's deadline, t_k = k T, s.
    pub time_s: f64,
    /// Trajectory time, s: t_k - t_arm while Running, else 0.
    pub run_time_s: f64,
    /// Wake-up latency, ns.
    pub wake_latency_ns: u64,
    /// The interval the controller integrated over this cycle, s: from the previous good
    /// sample to this one, by the DAQ's sample times ([`DaqPort::sample_time_ns`]); 0 when
    /// the controller did not step.
    pub sample_interval_s: f64,
    /// Execution time of the cycle body, ns.
    pub execution_ns: u64,
    /// Deadlines skipped (skip-missed) or cycles run late (catch-up) so far.
    pub overruns: u64,
    /// The sample used (the last good one when this cycle's failed).
    pub measurement: Measurement,
    /// This cycle's sample fault, if any.
    pub sample_fault: Option<SampleFault>,
    /// Consecutive sample faults so far.
    pub consecutive_sample_faults: u32,
    /// Cycles without a valid sample while Ready or Running, so far.
    pub missed_samples: u64,
    /// The reference at `run_time_s`.
    pub reference: Reference,
    /// The controller's output (the held one when the sample failed).
    pub output: ControlOutput,
    /// The command written (0, disabled, outside Running).
    pub command: ValveCommand,
    /// The state machine's state after this cycle.
    pub state: MachineState,
    /// The latched faults after this cycle.
    pub faults: FaultFlags,
    /// Fault bits newly latched in this cycle.
    pub new_faults: FaultFlags,
    /// Adaptation on.
    pub adaptation_on: bool,
    /// The law running or being blended to.
    pub law: LawKind,
    /// Q_hat after this cycle [Q1_fill, Q1_exh, Q2_fill, Q2_exh], kg/s (eq. 18).
    pub q_hat_kgps: [f64; 4],
    /// The controller gains [kp, kd, lambda, k, phi] (GainKey order) the loop runs at, or a gain
    /// ramp's end.
    pub gains: [f64; 5],
    /// The DAQ port's counters after this cycle.
    pub daq: DaqCounters,
    /// The loop's inputs of this cycle beyond the clock's (`wake_latency_ns`,
    /// `execution_ns`): what a replay feeds back (docs/replay.md).
    pub inputs: CycleInputs,
}

/// What a cycle took in from its DAQ port: the read's result, the sample time and the health
/// (a replay port returns exactly these; [`crate::replay`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CycleInputs {
    /// The read's result.
    pub read: Result<Measurement, SampleFault>,
    /// [`DaqPort::sample_time_ns`] after the read.
    pub sample_time_ns: Option<u64>,
    /// [`DaqPort::health`] after the read.
    pub health: DaqHealth,
}

/// The outcome of a command applied by the loop (plain data, so the RT thread can report it
/// without allocating).
pub type CommandOutcome = Result<(), RejectReason>;
