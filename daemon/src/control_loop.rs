//! The control loop as a library, generic over its I/O ([`DaqPort`]) and its clock
//! ([`CycleClock`]), in the ros2_control spirit: every cycle is read -> update -> write.
//!
//! [`ControlLoop::run_cycle`] is the whole cycle body, one function the real-time thread calls
//! once per period; it allocates nothing and returns a [`CycleSample`] (plain `Copy` data) for
//! the shm/log side. The same loop runs in simulated time against the plant library
//! ([`crate::sim`]) and in real time over CAN ([`crate::can_daq::CanDaq`] and
//! [`crate::can_daq::RtClock`]).
//!
//! One cycle k (deadline t_k = k T from the loop's start):
//! 1. wait for the absolute deadline t_k, record the wake-up latency (now - t_k);
//! 2. `read(k)`: the DAQ's sample for this cycle (over CAN: SYNC, then the TPDOs until the
//!    in-cycle deadline, E2E-checked); a missing or invalid sample is counted and the last
//!    command held;
//! 3. fault checks ([`ControlLoop`] docs) and the safety state machine
//!    ([`crate::state_machine::SafetyMachine`]);
//! 4. in Running: the controller step (pure, [`pneumatics::Controller::step`]) and
//!    `write(k, command)`; in every other state the valve gets `safe()` (u = 0, enable off),
//!    every cycle;
//! 5. the execution time (now - wake-up) goes into the sample.
//!
//! Overrun policy (`loop.overrun_policy`): "skip-missed" skips the deadlines already past
//! (counted in `overruns`) and waits for the first one still ahead; "catch-up" runs every
//! deadline, late (each late cycle counted). More than `loop.max_consecutive_overruns`
//! consecutive late cycles latch the `overruns` fault.
//!
//! The trajectory's time starts at the arm: y_d(t) is sampled at t = (k - k_arm) T while
//! Running (and at t = 0 before), so a run armed at any cycle starts on its trajectory's
//! beginning, exactly like `pneumad simulate`, which starts armed at cycle 0.

use pneuma_rt::OverrunPolicy;
use pneumatics::{ControlOutput, Controller, LawKind, Measurement, Reference, Trajectory};
use serde::{Deserialize, Serialize};
use shm_schema::{
    AdaptationMode, Command, ControlLaw, FaultFlags, GainKey, MachineState, RejectReason,
};

use crate::config::{ConfigError, DaemonConfig, LimitsConfig};
use crate::state_machine::{RequestRefused, SafetyInputs, SafetyMachine, StateRequest};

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

/// What the DAQ side knows beyond the sample: liveness, bus state, emergencies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DaqHealth {
    /// The DAQ is there and operational (over CAN: a heartbeat within the timeout saying
    /// operational).
    pub alive: bool,
    /// The DAQ was alive and its heartbeat has not been seen within the timeout since.
    pub heartbeat_lost: bool,
    /// The CAN controller is bus-off.
    pub bus_off: bool,
    /// Error code of an EMCY (non-zero) received since the previous cycle.
    pub emergency_code: Option<u16>,
}

impl DaqHealth {
    /// A DAQ that is always there (the simulated one).
    pub const ALWAYS_ALIVE: Self = Self {
        alive: true,
        heartbeat_lost: false,
        bus_off: false,
        emergency_code: None,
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
    /// Time from sending SYNC to sending the valve command in the last cycle, ns (0: none).
    pub sync_to_command_ns: u64,
}

/// The loop's I/O: one DAQ with sensors and the valve.
pub trait DaqPort {
    /// The sample of cycle `cycle` (triggered and awaited within the cycle).
    fn read(&mut self, cycle: u64) -> Result<Measurement, SampleFault>;
    /// When the sample of the last `read` was taken, ns, on any monotonic time base of the
    /// DAQ's own (only differences count): the controller integrates over the interval between
    /// two good samples. `None` (the default): at its cycle's nominal time k T.
    fn sample_time_ns(&self) -> Option<u64> {
        None
    }
    /// Sends the valve command of cycle `cycle`.
    fn write(&mut self, cycle: u64, command: ValveCommand);
    /// Puts the valve to its safe state (closed centre, output disabled).
    fn safe(&mut self);
    /// Liveness, bus state and emergencies as of this cycle's read. Default: always alive.
    fn health(&mut self) -> DaqHealth {
        DaqHealth::ALWAYS_ALIVE
    }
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

/// The fault flag of a sample-loss fault: E2E errors when the last failed sample was corrupt,
/// else a sensor timeout.
fn sample_loss_flag(last: SampleFault) -> FaultFlags {
    match last {
        SampleFault::Corrupt => FaultFlags::E2E_ERROR,
        SampleFault::Timeout | SampleFault::OutOfRange => FaultFlags::SENSOR_TIMEOUT,
    }
}

/// The first fault name of a flag set (for traces and summaries), `"none"` when empty.
pub fn first_fault_name(faults: FaultFlags) -> &'static str {
    FaultFlags::NAMED
        .iter()
        .find(|(flag, _)| faults.contains(*flag))
        .map_or("none", |(_, name)| name)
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
    /// The DAQ port's counters after this cycle.
    pub daq: DaqCounters,
}

/// The outcome of a command applied by the loop (plain data, so the RT thread can report it
/// without allocating).
pub type CommandOutcome = Result<(), RejectReason>;

/// The control loop: controller + trajectory + state machine + I/O + clock.
///
/// Fault checks per cycle (each latches a fault flag, see [`shm_schema::FaultFlags`]):
/// - more than `loop.max_missed_samples` consecutive failed samples, in Ready and Running:
///   `sensor_timeout`, or `e2e_error` when the last one was corrupt;
/// - position outside [`limits.position_min_m`, `limits.position_max_m`] or a chamber pressure
///   outside [`limits.min_pressure_pa`, `limits.max_pressure_pa`], in Ready and Running;
/// - |y - y_d| above `limits.max_following_error_m`, in Running after
///   `limits.following_error_grace_s` since the arm;
/// - the DAQ's heartbeat lost (PreOperational, Ready, Running), bus-off (any state but
///   Boot), an EMCY from the DAQ (Ready, Running);
/// - more than `loop.max_consecutive_overruns` consecutive late cycles (any state but Boot).
pub struct ControlLoop<D: DaqPort, C: CycleClock> {
    controller: Controller,
    trajectory: Trajectory,
    limits: LimitsConfig,
    max_missed_samples: u32,
    max_consecutive_overruns: u32,
    overrun_policy: OverrunPolicy,
    period_ns: u64,
    period_s: f64,
    daq: D,
    clock: C,
    machine: SafetyMachine,
    /// Arm as soon as Ready is first reached (`pneumad run --arm`).
    arm_when_ready: bool,
    next_cycle: u64,
    /// Cycle at which the trajectory's time is 0.
    trajectory_origin_cycle: u64,
    overruns: u64,
    consecutive_overruns: u32,
    consecutive_faults: u32,
    missed_samples: u64,
    last_sample_fault: SampleFault,
    /// Conditions of the last cycle (for requests applied between cycles).
    last_inputs: SafetyInputs,
    last_measurement: Measurement,
    last_output: ControlOutput,
    /// Sample time of the last good sample the controller stepped on, ns (the DAQ's base).
    last_good_sample_ns: Option<u64>,
}

impl<D: DaqPort, C: CycleClock> ControlLoop<D, C> {
    /// A loop from a validated config, starting in Boot (as `pneumad run`); errors name the
    /// dotted key.
    pub fn new(config: &DaemonConfig, daq: D, clock: C) -> Result<Self, ConfigError> {
        Self::with_machine(config, daq, clock, SafetyMachine::new())
    }

    /// A loop that starts in Running, armed at cycle 0 (as `pneumad simulate`).
    pub fn new_running(config: &DaemonConfig, daq: D, clock: C) -> Result<Self, ConfigError> {
        Self::with_machine(config, daq, clock, SafetyMachine::running())
    }

    fn with_machine(
        config: &DaemonConfig,
        daq: D,
        clock: C,
        machine: SafetyMachine,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        let period_s = config.loop_.period_s();
        let controller = Controller::new(config.controller_settings(), period_s)
            .map_err(ConfigError::Invalid)?;
        let trajectory = Trajectory::from_config(&config.trajectory).map_err(|e| {
            ConfigError::Invalid(pneumatics::model::InvalidParam::new(
                format!("trajectory.{}", e.field),
                e.reason,
            ))
        })?;
        Ok(Self {
            controller,
            trajectory,
            limits: config.limits,
            max_missed_samples: config.loop_.max_missed_samples,
            max_consecutive_overruns: config.loop_.max_consecutive_overruns,
            overrun_policy: config.loop_.overrun_policy,
            period_ns: u64::from(config.loop_.period_us) * 1000,
            period_s,
            daq,
            clock,
            machine,
            arm_when_ready: false,
            next_cycle: 0,
            trajectory_origin_cycle: 0,
            overruns: 0,
            consecutive_overruns: 0,
            consecutive_faults: 0,
            missed_samples: 0,
            last_sample_fault: SampleFault::Timeout,
            last_inputs: SafetyInputs::default(),
            last_measurement: Measurement::default(),
            last_output: ControlOutput::default(),
            last_good_sample_ns: None,
        })
    }

    /// Arm once, as soon as the state machine first reaches Ready (`pneumad run --arm`).
    pub fn arm_when_ready(&mut self, arm: bool) {
        self.arm_when_ready = arm;
    }

    /// The I/O port.
    pub fn daq(&self) -> &D {
        &self.daq
    }

    /// The I/O port, mutable (e.g. to inject faults in a simulation).
    pub fn daq_mut(&mut self) -> &mut D {
        &mut self.daq
    }

    /// The controller (law, Q_hat, ...).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// The controller, mutable (validated commands: law switch, adaptation on/off/reset).
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }

    /// The state machine's state.
    pub fn state(&self) -> MachineState {
        self.machine.state()
    }

    /// The latched faults.
    pub fn faults(&self) -> FaultFlags {
        self.machine.faults()
    }

    /// The number of the next cycle.
    pub fn next_cycle(&self) -> u64 {
        self.next_cycle
    }

    /// Period T, s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The trajectory being followed.
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// Clears latched faults (Fault -> Ready or PreOperational); `false` if not faulted.
    pub fn reset_fault(&mut self) -> bool {
        self.request(StateRequest::Reset).is_ok()
    }

    /// Applies a state request between cycles, with the conditions of the last cycle.
    pub fn request(&mut self, request: StateRequest) -> Result<(), RequestRefused> {
        let inputs = SafetyInputs {
            faults: FaultFlags::NONE,
            request: Some(request),
            ..self.last_inputs
        };
        let previous = self.machine.state();
        let step = self.machine.step(&inputs);
        self.on_transition(previous, step.state, self.next_cycle);
        step.request.unwrap_or(Ok(()))
    }

    /// Applies an operator command (already validated by the service thread with shm-schema's
    /// rules; the state rules are checked again here, since the state may have changed since).
    /// Allocation-free.
    pub fn apply_command(&mut self, command: Command) -> CommandOutcome {
        let state_refusal = |refused: RequestRefused| match refused {
            RequestRefused::CannotArm(MachineState::Fault) => RejectReason::ArmWhileFaulted,
            RequestRefused::CannotArm(MachineState::Running) => RejectReason::AlreadyRunning,
            RequestRefused::CannotArm(_) => RejectReason::NotReady,
            RequestRefused::NotFaulted(_) => RejectReason::NotFaulted,
        };
        match command {
            Command::Arm => self.request(StateRequest::Arm).map_err(state_refusal),
            Command::Disarm => self.request(StateRequest::Disarm).map_err(state_refusal),
            Command::Reset => self.request(StateRequest::Reset).map_err(state_refusal),
            Command::SetLaw(law) => {
                self.controller.set_law(match law {
                    ControlLaw::Proportional => LawKind::Proportional,
                    ControlLaw::VariableStructure => LawKind::VariableStructure,
                });
                Ok(())
            }
            Command::TrajectorySine {
                amplitude_m,
                omega_rad_s,
                offset_m,
            } => {
                self.trajectory = Trajectory::Sine {
                    offset_m,
                    amplitude_m,
                    omega_rad_s,
                    phase_rad: 0.0,
                };
                self.trajectory_origin_cycle = self.next_cycle;
                Ok(())
            }
            Command::TrajectoryMove { to_m, time_s } => {
                let from_m = if self.machine.control_active() {
                    self.trajectory
                        .sample(self.run_time_s(self.next_cycle))
                        .position_m
                } else {
                    self.last_measurement.position_m
                };
                self.trajectory = Trajectory::PointToPoint {
                    from_m,
                    to_m,
                    start_s: 0.0,
                    move_duration_s: time_s,
                    dwell_s: 0.0,
                    repeat: false,
                };
                self.trajectory_origin_cycle = self.next_cycle;
                Ok(())
            }
            Command::SetGain { key, value } => {
                let mut gains = self.controller.settings().controller;
                match key {
                    GainKey::Kp => gains.k_p_per_s = value,
                    GainKey::Kd => gains.k_d_n_s_per_m = value,
                    GainKey::Lambda => gains.lambda_per_s = value,
                    GainKey::K => gains.vs_gain_pa_per_s = value,
                    GainKey::Phi => gains.vs_boundary_layer_pa = value,
                }
                self.controller
                    .set_gains(gains)
                    .map_err(|_| RejectReason::NonPositiveGain)
            }
            Command::Adaptation(mode) => {
                match mode {
                    AdaptationMode::On => self.controller.set_adaptation_enabled(true),
                    AdaptationMode::Off => self.controller.set_adaptation_enabled(false),
                    AdaptationMode::Reset => self.controller.reset_adaptation(),
                }
                Ok(())
            }
        }
    }

    /// Puts the valve to its safe command now, outside a cycle (shutdown, panic paths).
    pub fn make_safe(&mut self) {
        self.daq.shutdown();
    }

    fn run_time_s(&self, cycle: u64) -> f64 {
        if self.machine.control_active() {
            cycle.saturating_sub(self.trajectory_origin_cycle) as f64 * self.period_s
        } else {
            0.0
        }
    }

    fn on_transition(&mut self, previous: MachineState, state: MachineState, cycle: u64) {
        if state == MachineState::Running && previous != MachineState::Running {
            // armed: the trajectory starts now, estimators from the next sample
            self.trajectory_origin_cycle = cycle;
            self.controller.reset_estimators();
            self.last_good_sample_ns = None;
            self.last_output = ControlOutput::default();
        }
    }

    fn limit_faults(&self, m: &Measurement, reference: &Reference, run_time_s: f64) -> FaultFlags {
        let l = &self.limits;
        let mut faults = FaultFlags::NONE;
        if !(l.position_min_m..=l.position_max_m).contains(&m.position_m) {
            faults = faults.union(FaultFlags::POSITION_LIMIT);
        }
        let pressure_ok = |p: f64| (l.min_pressure_pa..=l.max_pressure_pa).contains(&p);
        if !(pressure_ok(m.pressure_1_pa) && pressure_ok(m.pressure_2_pa)) {
            faults = faults.union(FaultFlags::PRESSURE_LIMIT);
        }
        if self.machine.control_active()
            && run_time_s >= l.following_error_grace_s
            && (m.position_m - reference.position_m).abs() > l.max_following_error_m
        {
            faults = faults.union(FaultFlags::FOLLOWING_ERROR);
        }
        faults
    }

    /// One cycle: wait, read, check, update, write. Allocation-free.
    pub fn run_cycle(&mut self) -> CycleSample {
        let cycle = self.next_cycle;
        let deadline_ns = cycle * self.period_ns;
        let wake_latency_ns = self.clock.wait_until(deadline_ns);
        let woke_ns = deadline_ns + wake_latency_ns;
        let time_s = cycle as f64 * self.period_s;

        let read = self.daq.read(cycle);
        let health = self.daq.health();
        let state_before = self.machine.state();
        let checking_samples = matches!(state_before, MachineState::Ready | MachineState::Running);
        let sample_fault = read.err();
        match read {
            Ok(m) => {
                self.consecutive_faults = 0;
                self.last_measurement = m;
            }
            Err(fault) => {
                self.consecutive_faults = self.consecutive_faults.saturating_add(1);
                self.last_sample_fault = fault;
                if checking_samples {
                    self.missed_samples += 1;
                }
            }
        }

        // fault checks of this cycle
        let run_time_s = self.run_time_s(cycle);
        let reference = self.trajectory.sample(run_time_s);
        let mut faults = FaultFlags::NONE;
        if checking_samples && self.consecutive_faults > self.max_missed_samples {
            faults = faults.union(sample_loss_flag(self.last_sample_fault));
        }
        if let (Ok(m), true) = (read, checking_samples) {
            faults = faults.union(self.limit_faults(&m, &reference, run_time_s));
        }
        if state_before != MachineState::Boot {
            if health.heartbeat_lost {
                faults = faults.union(FaultFlags::HEARTBEAT_LOST);
            }
            if health.bus_off {
                faults = faults.union(FaultFlags::BUS_OFF);
            }
            if self.consecutive_overruns > self.max_consecutive_overruns {
                faults = faults.union(FaultFlags::OVERRUNS);
            }
        }
        if checking_samples && health.emergency_code.is_some() {
            faults = faults.union(FaultFlags::DAQ_EMERGENCY);
        }

        let inputs = SafetyInputs {
            daq_alive: health.alive,
            sample_valid: read.is_ok(),
            faults,
            request: None,
        };
        let step = self.machine.step(&inputs);
        self.last_inputs = inputs;
        self.on_transition(step.previous, step.state, cycle);
        if self.arm_when_ready && step.state == MachineState::Ready {
            self.arm_when_ready = false;
            let previous = self.machine.state();
            let armed = self.machine.step(&SafetyInputs {
                request: Some(StateRequest::Arm),
                faults: FaultFlags::NONE,
                ..inputs
            });
            self.on_transition(previous, armed.state, cycle);
        }

        let run_time_s = self.run_time_s(cycle);
        let reference = self.trajectory.sample(run_time_s);
        let mut sample_interval_s = 0.0;
        let command = if self.machine.control_active() {
            if let Ok(m) = read {
                // The interval since the previous good sample by the DAQ's own sample times
                // (eqs. 2-3 and 19-20 integrate over it): after a late wake-up or skipped
                // deadlines it is not the nominal cycle difference.
                let sample_ns = self.daq.sample_time_ns().unwrap_or(deadline_ns);
                let dt_s = match self.last_good_sample_ns {
                    Some(t) if sample_ns > t => (sample_ns - t) as f64 * 1e-9,
                    _ => self.period_s,
                };
                self.last_output = self.controller.step(&m, &reference, dt_s);
                self.last_good_sample_ns = Some(sample_ns);
                sample_interval_s = dt_s;
            }
            // on a sample fault the previous command is held
            let c = ValveCommand {
                command: self.last_output.command,
                enable: true,
            };
            self.daq.write(cycle, c);
            c
        } else {
            self.daq.safe();
            ValveCommand::default()
        };

        let end_ns = self.clock.now_ns();
        let execution_ns = end_ns.saturating_sub(woke_ns);
        let mut next = cycle + 1;
        if end_ns > next * self.period_ns {
            self.consecutive_overruns = self.consecutive_overruns.saturating_add(1);
            match self.overrun_policy {
                OverrunPolicy::SkipMissed => {
                    // skip the deadlines already missed
                    let skipped = (end_ns - next * self.period_ns) / self.period_ns + 1;
                    self.overruns += skipped;
                    next += skipped;
                }
                OverrunPolicy::CatchUp => self.overruns += 1,
            }
        } else {
            self.consecutive_overruns = 0;
        }
        self.next_cycle = next;

        CycleSample {
            cycle,
            time_s,
            run_time_s,
            sample_interval_s,
            wake_latency_ns,
            execution_ns,
            overruns: self.overruns,
            measurement: self.last_measurement,
            sample_fault,
            consecutive_sample_faults: self.consecutive_faults,
            missed_samples: self.missed_samples,
            reference,
            output: self.last_output,
            command,
            state: self.machine.state(),
            faults: self.machine.faults(),
            new_faults: step.new_faults,
            adaptation_on: self.controller.adaptation().config().enabled,
            law: self.controller.law(),
            q_hat_kgps: *self.controller.q_hat(),
            daq: self.daq.counters(),
        }
    }
}

/// A clock for simulated time: `wait_until` jumps to the deadline (latency 0), and time does
/// not move while a cycle computes.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimulatedClock {
    now_ns: u64,
}

impl CycleClock for SimulatedClock {
    fn wait_until(&mut self, deadline_ns: u64) -> u64 {
        self.now_ns = self.now_ns.max(deadline_ns);
        self.now_ns - deadline_ns
    }

    fn now_ns(&mut self) -> u64 {
        self.now_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A DAQ that reports a fixed plant at rest and can drop samples.
    struct FixedDaq {
        drop_from: u64,
        writes: u32,
        safes: u32,
    }

    impl DaqPort for FixedDaq {
        fn read(&mut self, cycle: u64) -> Result<Measurement, SampleFault> {
            if cycle >= self.drop_from {
                return Err(SampleFault::Timeout);
            }
            Ok(Measurement {
                position_m: 0.5,
                pressure_1_pa: 4e5,
                pressure_2_pa: 4e5,
                supply_pressure_pa: 7e5,
                truth: None,
            })
        }
        fn write(&mut self, _cycle: u64, _command: ValveCommand) {
            self.writes += 1;
        }
        fn safe(&mut self) {
            self.safes += 1;
        }
    }

    #[test]
    fn sample_loss_latches_a_fault_after_the_tolerance() {
        let mut cfg = DaemonConfig::default();
        cfg.trajectory.kind = pneumatics::TrajectoryKind::Hold;
        let daq = FixedDaq {
            drop_from: 5,
            writes: 0,
            safes: 0,
        };
        let mut lp = ControlLoop::new_running(&cfg, daq, SimulatedClock::default()).unwrap();
        let mut states = Vec::new();
        for _ in 0..12 {
            let s = lp.run_cycle();
            states.push((s.state, s.faults));
        }
        // cycles 5, 6, 7 missed (held), the 4th miss (cycle 8) faults
        assert_eq!(states[7].0, MachineState::Running);
        assert_eq!(states[8], (MachineState::Fault, FaultFlags::SENSOR_TIMEOUT));
        assert_eq!(lp.daq().writes, 8);
        assert_eq!(lp.daq().safes, 4);
        // reset while samples are still missing: PreOperational (waits for a valid sample)
        assert!(lp.reset_fault());
        assert_eq!(lp.state(), MachineState::PreOperational);
        assert_eq!(lp.apply_command(Command::Arm), Err(RejectReason::NotReady));
    }

    /// A DAQ whose heartbeat and EMCY are scripted per cycle.
    struct ScriptedDaq {
        cycle: u64,
        alive_from: u64,
        emergency_at: Option<u64>,
        commands: Vec<ValveCommand>,
    }

    impl DaqPort for ScriptedDaq {
        fn read(&mut self, cycle: u64) -> Result<Measurement, SampleFault> {
            self.cycle = cycle;
            Ok(Measurement {
                position_m: 0.5,
                pressure_1_pa: 4e5,
                pressure_2_pa: 4e5,
                supply_pressure_pa: 7e5,
                truth: None,
            })
        }
        fn write(&mut self, _cycle: u64, command: ValveCommand) {
            self.commands.push(command);
        }
        fn safe(&mut self) {
            self.commands.push(ValveCommand::default());
        }
        fn health(&mut self) -> DaqHealth {
            DaqHealth {
                alive: self.cycle >= self.alive_from,
                emergency_code: (self.emergency_at == Some(self.cycle)).then_some(0x7300),
                ..DaqHealth::default()
            }
        }
    }

    #[test]
    fn boot_waits_for_the_daq_arms_once_and_an_emcy_makes_the_valve_safe() {
        let mut cfg = DaemonConfig::default();
        cfg.trajectory.kind = pneumatics::TrajectoryKind::Hold;
        let daq = ScriptedDaq {
            cycle: 0,
            alive_from: 3,
            emergency_at: Some(10),
            commands: Vec::new(),
        };
        let mut lp = ControlLoop::new(&cfg, daq, SimulatedClock::default()).unwrap();
        lp.arm_when_ready(true);
        let states: Vec<MachineState> = (0..12).map(|_| lp.run_cycle().state).collect();
        // Boot until the DAQ is alive at cycle 3, then Ready and armed in the same cycle
        assert_eq!(&states[..3], &[MachineState::Boot; 3]);
        assert_eq!(states[3], MachineState::Running);
        assert_eq!(states[10], MachineState::Fault);
        let commands = &lp.daq().commands;
        assert!(
            commands[..3].iter().all(|c| !c.enable),
            "safe before the arm"
        );
        assert!(commands[3..10].iter().all(|c| c.enable));
        assert!(commands[10..].iter().all(|c| *c == ValveCommand::default()));
        assert_eq!(lp.faults(), FaultFlags::DAQ_EMERGENCY);
        // arm refused while faulted; reset -> Ready; arm -> Running; disarm -> Ready, safe
        assert_eq!(
            lp.apply_command(Command::Arm),
            Err(RejectReason::ArmWhileFaulted)
        );
        assert_eq!(lp.apply_command(Command::Reset), Ok(()));
        assert_eq!(lp.state(), MachineState::Ready);
        assert_eq!(lp.apply_command(Command::Arm), Ok(()));
        let s = lp.run_cycle();
        assert_eq!((s.state, s.run_time_s), (MachineState::Running, 0.0));
        assert!(s.command.enable);
        assert_eq!(lp.apply_command(Command::Disarm), Ok(()));
        let s = lp.run_cycle();
        assert_eq!(s.state, MachineState::Ready);
        assert_eq!(s.command, ValveCommand::default());
        assert_eq!(
            lp.apply_command(Command::Reset),
            Err(RejectReason::NotFaulted)
        );
    }

    /// A clock that advances 2.5 periods per cycle: overruns are skipped and counted.
    struct SlowClock {
        now: u64,
    }
    impl CycleClock for SlowClock {
        fn wait_until(&mut self, deadline_ns: u64) -> u64 {
            self.now = self.now.max(deadline_ns);
            self.now - deadline_ns
        }
        fn now_ns(&mut self) -> u64 {
            self.now += 2_500_000;
            self.now
        }
    }

    #[test]
    fn overruns_skip_missed_deadlines() {
        let cfg = DaemonConfig::default();
        let daq = FixedDaq {
            drop_from: u64::MAX,
            writes: 0,
            safes: 0,
        };
        let mut lp = ControlLoop::new_running(&cfg, daq, SlowClock { now: 0 }).unwrap();
        let s = lp.run_cycle();
        assert_eq!(s.execution_ns, 2_500_000);
        // ended at 2.5 ms: deadlines 1 and 2 missed, next is 3
        assert_eq!(lp.next_cycle(), 3);
        assert_eq!(s.overruns, 2);
    }
}
