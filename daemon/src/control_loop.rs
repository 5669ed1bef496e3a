//! The control loop itself: [`ControlLoop::run_cycle`], one allocation-free cycle of
//! read -> update -> write over a [`DaqPort`] and a [`CycleClock`] (the ros2_control cycle;
//! docs/design.md#the-control-cycle). The ports and the plain data are in [`crate::port`], the
//! clocks in [`crate::clock`]; the same loop runs in simulated time against the plant library
//! ([`crate::sim`]) and in real time over CAN ([`crate::can_daq::CanDaq`],
//! [`crate::clock::RtClock`]).
//!
//! [`ControlLoop::run_cycle`] is the whole cycle body, one function the real-time thread calls
//! once per period; it returns a [`CycleSample`] (plain `Copy` data) for the shm/log side.
//!
//! One cycle k (deadline t_k = k T from the loop's start):
//! 1. wait for the absolute deadline t_k, record the wake-up latency (now - t_k);
//! 2. read: `read(k)`, the DAQ's sample for this cycle (over CAN: SYNC, then the TPDOs until
//!    the in-cycle deadline, E2E-checked); a missing or invalid sample is counted and the last
//!    command held;
//! 3. update: fault checks ([`ControlLoop`] docs, with the port's [`DaqPort::health`], a pure
//!    read of what the read phase saw), the safety state machine
//!    ([`crate::state_machine::SafetyMachine`]) and, in Running, the controller step (pure,
//!    [`pneumatics::Controller::step`]);
//! 4. write: in Running `write(k, command)`, in every other state `safe()` (u = 0, enable
//!    off), exactly one of them every cycle; whatever else the port has to send in the cycle
//!    (over CAN: a due NMT start) goes out there too;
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
use pneumatics::{ControlOutput, Controller, Measurement, Reference, Trajectory};
use shm_schema::{CommandLimits, FaultFlags, MachineState, RejectReason};

use crate::config::{ConfigError, DaemonConfig, LimitsConfig, Protection};
use crate::reference::ReferencePlan;
use crate::state_machine::{RequestRefused, SafetyInputs, SafetyMachine, StateRequest};
use supervision::{CycleView, Supervision};

// The old paths (`control_loop::DaqPort`, `control_loop::SimulatedClock`, ...) stay valid.
pub use crate::clock::SimulatedClock;
pub use crate::port::{
    CommandOutcome, CycleClock, CycleInputs, CycleSample, DaqCounters, DaqHealth, DaqPort,
    SampleFault, ValveCommand,
};

mod commands;
pub use commands::gain_values;

/// The reject reason of a state request the machine refused.
fn state_refusal(refused: RequestRefused) -> RejectReason {
    match refused {
        RequestRefused::CannotArm(MachineState::Fault) => RejectReason::ArmWhileFaulted,
        RequestRefused::CannotArm(MachineState::Running) => RejectReason::AlreadyRunning,
        RequestRefused::CannotArm(_) => RejectReason::NotReady,
        RequestRefused::NotFaulted(_) => RejectReason::NotFaulted,
    }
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
///   Boot), an EMCY from the DAQ or a DAQ error still active (Ready, Running; an active one
///   also keeps the machine out of Ready);
/// - more than `loop.max_consecutive_overruns` consecutive late cycles (any state but Boot);
/// - the DAQ not following, another master, a stall and the supply window
///   (`control_loop/supervision.rs`).
///
/// The controller integrates over at most `loop.max_dt_periods` periods per step.
pub struct ControlLoop<D: DaqPort, C: CycleClock> {
    /// Everything that changes from cycle to cycle (the keyframe of a replay log).
    state: LoopState,
    limits: LimitsConfig,
    /// What trajectory and gain commands are checked against.
    command_limits: CommandLimits,
    gain_ramp_s: f64,
    max_missed_samples: u32,
    max_consecutive_overruns: u32,
    overrun_policy: OverrunPolicy,
    period_ns: u64,
    period_s: f64,
    /// Largest interval of one controller step, s (`loop.max_dt_periods`).
    max_dt_s: f64,
    daq: D,
    clock: C,
}

/// The loop's state between two cycles: everything [`ControlLoop::run_cycle`] and
/// [`ControlLoop::apply_command`] change, nothing the config fixes. Plain data: the RT thread
/// copies it out as a keyframe ([`ControlLoop::keyframe`]) without allocating, and a replay
/// resumes from it ([`ControlLoop::resume_from`]) bit for bit (docs/replay.md).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LoopState {
    controller: Controller,
    /// The reference: a transition from the last trajectory command, then a trajectory.
    plan: ReferencePlan,
    gain_ramp: Option<commands::GainRamp>,
    machine: SafetyMachine,
    /// Arm as soon as Ready is first reached (`pneumad run --arm`).
    arm_when_ready: bool,
    next_cycle: u64,
    /// Cycle of the arm: following-error supervision's origin (its grace runs from here; no
    /// command moves it).
    supervision_origin_cycle: u64,
    /// Cycle at which the reference plan's time is 0 (the arm, or the last trajectory command
    /// while Running).
    reference_origin_cycle: u64,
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
    supervision: Supervision,
}

impl LoopState {
    /// The next cycle the loop runs.
    pub fn next_cycle(&self) -> u64 {
        self.next_cycle
    }

    /// The state machine's state.
    pub fn machine_state(&self) -> MachineState {
        self.machine.state()
    }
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
        let mut limits = config.limits;
        if limits.allow_disabled.disabled(Protection::MinPressure) {
            limits.min_pressure_pa = f64::NEG_INFINITY;
        }
        let max_consecutive_overruns = if limits.allow_disabled.disabled(Protection::Overruns) {
            u32::MAX
        } else {
            config.loop_.max_consecutive_overruns
        };
        Ok(Self {
            state: LoopState {
                controller,
                plan: ReferencePlan::of(trajectory),
                gain_ramp: None,
                machine,
                arm_when_ready: false,
                next_cycle: 0,
                supervision_origin_cycle: 0,
                reference_origin_cycle: 0,
                overruns: 0,
                consecutive_overruns: 0,
                consecutive_faults: 0,
                missed_samples: 0,
                last_sample_fault: SampleFault::Timeout,
                last_inputs: SafetyInputs::default(),
                last_measurement: Measurement::default(),
                last_output: ControlOutput::default(),
                last_good_sample_ns: None,
                supervision: Supervision::new(config),
            },
            limits,
            command_limits: config.command_limits(),
            gain_ramp_s: config.limits.gain_ramp_s,
            max_missed_samples: config.loop_.max_missed_samples,
            max_consecutive_overruns,
            overrun_policy: config.loop_.overrun_policy,
            period_ns: u64::from(config.loop_.period_us) * 1000,
            period_s,
            max_dt_s: f64::from(config.loop_.max_dt_periods) * period_s,
            daq,
            clock,
        })
    }

    /// The loop's state between cycles: a keyframe of a replay log (a copy, no allocation).
    pub fn keyframe(&self) -> LoopState {
        self.state
    }

    /// Continues from a keyframe taken by a loop of the same config ([`Self::keyframe`]): the
    /// next [`Self::run_cycle`] runs the keyframe's next cycle.
    pub fn resume_from(&mut self, keyframe: LoopState) {
        self.state = keyframe;
    }

    /// Arm once, as soon as the state machine first reaches Ready (`pneumad run --arm`).
    pub fn arm_when_ready(&mut self, arm: bool) {
        self.state.arm_when_ready = arm;
    }

    /// The I/O port.
    pub fn daq(&self) -> &D {
        &self.daq
    }

    /// The I/O port, mutable (e.g. to inject faults in a simulation).
    pub fn daq_mut(&mut self) -> &mut D {
        &mut self.daq
    }

    /// The clock, mutable (a replay sets each cycle's recorded timing).
    pub fn clock_mut(&mut self) -> &mut C {
        &mut self.clock
    }

    /// The controller (law, Q_hat, ...).
    pub fn controller(&self) -> &Controller {
        &self.state.controller
    }

    /// The controller, mutable (validated commands: law switch, adaptation on/off/reset).
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.state.controller
    }

    /// The state machine's state.
    pub fn state(&self) -> MachineState {
        self.state.machine.state()
    }

    /// The latched faults.
    pub fn faults(&self) -> FaultFlags {
        self.state.machine.faults()
    }

    /// The number of the next cycle.
    pub fn next_cycle(&self) -> u64 {
        self.state.next_cycle
    }

    /// Period T, s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// The trajectory being followed (after the transition of the last trajectory command).
    pub fn trajectory(&self) -> &Trajectory {
        &self.state.plan.trajectory
    }

    /// The limits commands are checked against.
    pub fn command_limits(&self) -> &CommandLimits {
        &self.command_limits
    }

    /// The cycle of the arm, from which following-error supervision's grace runs.
    pub fn supervision_origin_cycle(&self) -> u64 {
        self.state.supervision_origin_cycle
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
            ..self.state.last_inputs
        };
        let previous = self.state.machine.state();
        let step = self.state.machine.step(&inputs);
        self.on_transition(previous, step.state, self.state.next_cycle);
        step.request.unwrap_or(Ok(()))
    }

    /// Puts the valve to its safe command now, outside a cycle (shutdown, panic paths).
    pub fn make_safe(&mut self) {
        self.daq.shutdown();
    }

    /// Time since the arm at `cycle` (0 when not Running).
    fn run_time_s(&self, cycle: u64) -> f64 {
        if self.state.machine.control_active() {
            cycle.saturating_sub(self.state.supervision_origin_cycle) as f64 * self.period_s
        } else {
            0.0
        }
    }

    /// Time of the reference plan at `cycle` (0 when not Running).
    fn reference_time_s(&self, cycle: u64) -> f64 {
        if self.state.machine.control_active() {
            cycle.saturating_sub(self.state.reference_origin_cycle) as f64 * self.period_s
        } else {
            0.0
        }
    }

    fn on_transition(&mut self, previous: MachineState, state: MachineState, cycle: u64) {
        if state == MachineState::Running && previous != MachineState::Running {
            // armed: the trajectory and supervision start now, estimators from the next sample
            self.state.supervision_origin_cycle = cycle;
            self.state.reference_origin_cycle = cycle;
            self.state.controller.reset_estimators();
            self.state.last_good_sample_ns = None;
            self.state.last_output = ControlOutput::default();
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
        if self.state.machine.control_active()
            && !l.allow_disabled.disabled(Protection::FollowingError)
            && run_time_s >= l.following_error_grace_s
            && (m.position_m - reference.position_m).abs() > l.max_following_error_m
        {
            faults = faults.union(FaultFlags::FOLLOWING_ERROR);
        }
        faults
    }

    /// One cycle: wait, read, check, update, write. Allocation-free.
    pub fn run_cycle(&mut self) -> CycleSample {
        let cycle = self.state.next_cycle;
        let deadline_ns = cycle * self.period_ns;
        let wake_latency_ns = self.clock.wait_until(deadline_ns);
        let woke_ns = deadline_ns + wake_latency_ns;
        let time_s = cycle as f64 * self.period_s;

        let read = self.daq.read(cycle);
        let health = self.daq.health();
        let sample_time_ns = self.daq.sample_time_ns();
        let state_before = self.state.machine.state();
        let checking_samples = matches!(state_before, MachineState::Ready | MachineState::Running);
        let sample_fault = read.err();
        match read {
            Ok(m) => {
                self.state.consecutive_faults = 0;
                self.state.last_measurement = m;
            }
            Err(fault) => {
                self.state.consecutive_faults = self.state.consecutive_faults.saturating_add(1);
                self.state.last_sample_fault = fault;
                if checking_samples {
                    self.state.missed_samples += 1;
                }
            }
        }

        // fault checks of this cycle
        let run_time_s = self.run_time_s(cycle);
        let reference = self.state.plan.sample(self.reference_time_s(cycle));
        let mut faults = FaultFlags::NONE;
        if checking_samples && self.state.consecutive_faults > self.max_missed_samples {
            faults = faults.union(sample_loss_flag(self.state.last_sample_fault));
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
            if self.state.consecutive_overruns > self.max_consecutive_overruns {
                faults = faults.union(FaultFlags::OVERRUNS);
            }
        }
        if checking_samples && (health.emergency_code.is_some() || health.emergency_active) {
            faults = faults.union(FaultFlags::DAQ_EMERGENCY);
        }
        faults = faults.union(self.state.supervision.check(&CycleView {
            state: state_before,
            health: &health,
            woke_ns,
            measurement: read.as_ref().ok(),
        }));

        let inputs = SafetyInputs {
            daq_alive: health.alive,
            daq_error_active: health.emergency_active,
            sample_valid: read.is_ok(),
            faults,
            request: None,
        };
        let step = self.state.machine.step(&inputs);
        self.state.last_inputs = inputs;
        self.on_transition(step.previous, step.state, cycle);
        if self.state.arm_when_ready && step.state == MachineState::Ready {
            self.state.arm_when_ready = false;
            let previous = self.state.machine.state();
            // Ready was reached in this step, so this cycle's faults are empty: the arm step
            // sees the same inputs with the request added.
            let armed = self.state.machine.step(&SafetyInputs {
                request: Some(StateRequest::Arm),
                ..inputs
            });
            self.on_transition(previous, armed.state, cycle);
        }

        let run_time_s = self.run_time_s(cycle);
        let reference = self.state.plan.sample(self.reference_time_s(cycle));
        self.step_gain_ramp(cycle);
        let mut sample_interval_s = 0.0;
        let command = if self.state.machine.control_active() {
            if let Ok(m) = read {
                // The interval since the previous good sample by the DAQ's own sample times
                // (eqs. 2-3 and 19-20 integrate over it): after a late wake-up or skipped
                // deadlines it is not the nominal cycle difference.
                let sample_ns = sample_time_ns.unwrap_or(deadline_ns);
                let dt_s = match self.state.last_good_sample_ns {
                    Some(t) if sample_ns > t => (sample_ns - t) as f64 * 1e-9,
                    _ => self.period_s,
                }
                .min(self.max_dt_s);
                self.state.last_output = self.state.controller.step(&m, &reference, dt_s);
                self.state.last_good_sample_ns = Some(sample_ns);
                sample_interval_s = dt_s;
            }
            // on a sample fault the previous command is held
            let c = ValveCommand {
                command: self.state.last_output.command,
                enable: true,
            };
            self.daq.allow_nmt_start(false);
            self.daq.write(cycle, c);
            c
        } else {
            self.daq.allow_nmt_start(matches!(
                self.state.machine.state(),
                MachineState::Boot | MachineState::PreOperational
            ));
            self.daq.safe();
            ValveCommand::default()
        };
        self.state.supervision.note_write(command.enable);

        let end_ns = self.clock.now_ns();
        let execution_ns = end_ns.saturating_sub(woke_ns);
        let mut next = cycle + 1;
        if end_ns > next * self.period_ns {
            self.state.consecutive_overruns = self.state.consecutive_overruns.saturating_add(1);
            match self.overrun_policy {
                OverrunPolicy::SkipMissed => {
                    // skip the deadlines already missed
                    let skipped = (end_ns - next * self.period_ns) / self.period_ns + 1;
                    self.state.overruns += skipped;
                    next += skipped;
                }
                OverrunPolicy::CatchUp => self.state.overruns += 1,
            }
        } else {
            self.state.consecutive_overruns = 0;
        }
        self.state.next_cycle = next;

        CycleSample {
            cycle,
            time_s,
            run_time_s,
            sample_interval_s,
            wake_latency_ns,
            execution_ns,
            overruns: self.state.overruns,
            measurement: self.state.last_measurement,
            sample_fault,
            consecutive_sample_faults: self.state.consecutive_faults,
            missed_samples: self.state.missed_samples,
            reference,
            output: self.state.last_output,
            command,
            state: self.state.machine.state(),
            faults: self.state.machine.faults(),
            new_faults: step.new_faults,
            adaptation_on: self.state.controller.adaptation().config().enabled,
            law: self.state.controller.law(),
            q_hat_kgps: *self.state.controller.q_hat(),
            gains: self.gain_setting(),
            daq: self.daq.counters(),
            inputs: CycleInputs {
                read,
                sample_time_ns,
                health,
            },
        }
    }
}

#[cfg(test)]
mod command_tests;
mod supervision;
#[cfg(test)]
mod tests;
