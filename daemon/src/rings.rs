//! What crosses between `pneumad run`'s RT thread and its service thread: the elements of the
//! lock-free SPSC rings (a cycle's sample with the commands applied after it, a queued
//! command, its acknowledgement, a keyframe of the loop's state), the rings of one run,
//! allocated before the RT thread starts, and the shm `state` sample a cycle becomes.

use pneumatics::LawKind;
use shm_schema::replay::{AppliedCommand, COMMANDS_PER_CYCLE};
use shm_schema::{Command, ControlLaw, MachineState, StateSample, SCHEMA_VERSION};

use crate::control_loop::LoopState;
use crate::port::{CommandOutcome, CycleSample};

/// Capacity of the RT -> service sample ring (4 s at 1 kHz).
pub const SAMPLE_RING_CAPACITY: usize = 4096;
/// Capacity of the command and acknowledgement rings.
pub const COMMAND_RING_CAPACITY: usize = 16;
/// One cycle as handed from the RT thread: its sample and its executed-cycle sequence number
/// (consecutive, unlike the loop's cycle number, which skips missed deadlines).
#[derive(Debug, Clone, Copy)]
pub struct RingSample {
    /// Executed cycles before this one.
    pub sequence: u64,
    /// The cycle.
    pub sample: CycleSample,
    /// The commands the loop took after the cycle, with their outcomes (the first
    /// `applied_count`; the `inputs` record carries them, docs/replay.md).
    pub applied: [AppliedCommand; COMMANDS_PER_CYCLE],
    /// How many of `applied` are used.
    pub applied_count: u32,
}

impl RingSample {
    /// A cycle with no command after it.
    pub fn of(sequence: u64, sample: CycleSample) -> Self {
        Self {
            sequence,
            sample,
            applied: [AppliedCommand::EMPTY; COMMANDS_PER_CYCLE],
            applied_count: 0,
        }
    }
}

/// A validated command on its way to the RT thread.
#[derive(Debug, Clone, Copy)]
pub struct QueuedCommand {
    /// Id to match the acknowledgement.
    pub id: u64,
    /// The command (validated with shm-schema's rules).
    pub command: Command,
    /// CLOCK_MONOTONIC after which the loop must drop it, ns.
    pub expires_ns: u64,
}

/// The RT thread's answer to a [`QueuedCommand`].
#[derive(Debug, Clone, Copy)]
pub struct CommandAck {
    /// The command's id.
    pub id: u64,
    /// Applied, or why not (`Busy` when it expired before the loop took it).
    pub outcome: CommandOutcome,
    /// The state after applying it.
    pub state: MachineState,
}

/// The loop's state between two cycles as the RT thread hands it over.
#[derive(Debug, Clone, Copy)]
pub struct KeyframeSlot {
    /// Executed cycles before the state.
    pub sequence: u64,
    /// The state.
    pub state: LoopState,
}

/// Capacity of the RT -> service keyframe ring.
pub const KEYFRAME_RING_CAPACITY: usize = 4;

/// The RT thread's ends of the rings to the service thread.
pub struct RtRings {
    /// Cycle samples out (never blocking: a full ring drops and counts).
    pub samples: rtrb::Producer<RingSample>,
    /// Validated commands in.
    pub commands: rtrb::Consumer<QueuedCommand>,
    /// Their acknowledgements out.
    pub acks: rtrb::Producer<CommandAck>,
    /// Keyframes out (docs/replay.md): before the first cycle and every
    /// `keyframe_interval_cycles` executed cycles.
    pub keyframes: rtrb::Producer<KeyframeSlot>,
    /// Executed cycles between two keyframes.
    pub keyframe_interval_cycles: u64,
}

/// The service thread's ends of the same rings.
pub struct ServiceRings {
    /// Cycle samples in.
    pub samples: rtrb::Consumer<RingSample>,
    /// Validated commands out.
    pub commands: rtrb::Producer<QueuedCommand>,
    /// Acknowledgements in.
    pub acks: rtrb::Consumer<CommandAck>,
    /// Keyframes in.
    pub keyframes: rtrb::Consumer<KeyframeSlot>,
}

/// The rings of one run, allocated before the RT thread starts.
pub fn rings(keyframe_interval_cycles: u64) -> (RtRings, ServiceRings) {
    let (sample_tx, sample_rx) = rtrb::RingBuffer::<RingSample>::new(SAMPLE_RING_CAPACITY);
    let (command_tx, command_rx) = rtrb::RingBuffer::<QueuedCommand>::new(COMMAND_RING_CAPACITY);
    let (ack_tx, ack_rx) = rtrb::RingBuffer::<CommandAck>::new(COMMAND_RING_CAPACITY);
    let (keyframe_tx, keyframe_rx) = rtrb::RingBuffer::<KeyframeSlot>::new(KEYFRAME_RING_CAPACITY);
    (
        RtRings {
            samples: sample_tx,
            commands: command_rx,
            acks: ack_tx,
            keyframes: keyframe_tx,
            keyframe_interval_cycles: keyframe_interval_cycles.max(1),
        },
        ServiceRings {
            samples: sample_rx,
            commands: command_tx,
            acks: ack_rx,
            keyframes: keyframe_rx,
        },
    )
}

/// The shm `state` sample of a cycle.
pub fn state_sample(ring: &RingSample, origin_ns: u64, period_ns: u64) -> StateSample {
    let s = &ring.sample;
    let o = &s.output;
    let m = &s.measurement;
    StateSample {
        schema_version: SCHEMA_VERSION,
        machine_state: s.state as u32,
        cycle: ring.sequence,
        monotonic_ns: origin_ns + s.cycle * period_ns,
        t_s: s.time_s,
        fault_flags: s.faults.0,
        law: match s.law {
            LawKind::Proportional => ControlLaw::Proportional as u32,
            LawKind::VariableStructure => ControlLaw::VariableStructure as u32,
        },
        y_d: s.reference.position_m,
        y_d_dot: s.reference.velocity_mps,
        y: m.position_m,
        y_dot: o.velocity_mps,
        y_ddot: o.acceleration_mps2,
        p1: m.pressure_1_pa,
        p2: m.pressure_2_pa,
        p_supply: m.supply_pressure_pa,
        p_delta: m.pressure_1_pa - m.pressure_2_pa,
        p_delta_d: o.mechanical.p_delta_desired_pa,
        tracking_error: m.position_m - s.reference.position_m,
        s: o.mechanical.sliding_mps,
        u_hat: o.u_hat_desired_pa_per_s,
        u: s.command.command,
        q_hat: s.q_hat_kgps,
        wake_latency_ns: s.wake_latency_ns,
        exec_time_ns: s.execution_ns,
        missed_samples: s.missed_samples,
        overruns: s.overruns,
        saturated: u8::from(o.saturated && s.state == MachineState::Running),
        adaptation_on: u8::from(s.adaptation_on),
        reserved: [0; 6],
    }
}
