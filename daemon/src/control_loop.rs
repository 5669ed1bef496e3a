//! The control loop as a library, generic over its I/O ([`DaqPort`]) and its clock
//! ([`CycleClock`]), in the ros2_control spirit: every cycle is read -> update -> write.
//!
//! [`ControlLoop::run_cycle`] is the whole cycle body, one function the real-time thread calls
//! once per period; it allocates nothing and returns a [`CycleSample`] (plain `Copy` data) for
//! the shm/log side. The same loop runs in simulated time against the plant library
//! ([`crate::sim`]) and, later, in real time over CAN (another `DaqPort`, an RT clock).
//!
//! One cycle k (deadline t_k = k T from the loop's start):
//! 1. wait for the absolute deadline t_k, record the wake-up latency (now - t_k);
//! 2. `read(k)`: the DAQ's sample for this cycle (a fault is counted; the last command is held;
//!    after `max_missed_samples` consecutive faults the loop latches [`FaultReason::SampleLoss`]);
//! 3. limits (position, pressure, following error): a violation latches a fault;
//! 4. the controller step (pure, [`pneumatics::Controller::step`]);
//! 5. `write(k, command)`; in Fault the valve gets `safe()` instead, every cycle;
//! 6. the execution time (now - wake-up) goes into the sample.
//!
//! Overrun policy: if a cycle ends after the next deadline, the missed deadlines are skipped
//! (counted in `overruns`), and the next cycle waits for the first deadline still ahead.

use pneumatics::{ControlOutput, Controller, Measurement, Reference, Trajectory};
use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, DaemonConfig, LimitsConfig};

/// Why a sample could not be used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SampleFault {
    /// No sample arrived before the in-cycle deadline.
    Timeout,
    /// A sample arrived but failed its checks (CRC, counter, length, COB-ID).
    Corrupt,
    /// A sensor reading is outside its physical range (e.g. a broken wire reads 0).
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

/// The loop's I/O: one DAQ with sensors and the valve.
pub trait DaqPort {
    /// The sample of cycle `cycle` (triggered and awaited within the cycle).
    fn read(&mut self, cycle: u64) -> Result<Measurement, SampleFault>;
    /// Sends the valve command of cycle `cycle`.
    fn write(&mut self, cycle: u64, command: ValveCommand);
    /// Puts the valve to its safe state (closed centre, output disabled).
    fn safe(&mut self);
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

/// The loop's state (the full state machine of issue 6 extends this).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LoopState {
    /// Control active.
    Running,
    /// Latched fault: the valve is kept safe until [`ControlLoop::reset_fault`].
    Fault(FaultReason),
}

/// Why the loop faulted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FaultReason {
    /// Too many consecutive missing or invalid samples.
    SampleLoss,
    /// Position outside [limits.position_min_m, limits.position_max_m].
    PositionLimit,
    /// A chamber pressure above limits.max_pressure_pa.
    PressureLimit,
    /// |y - y_d| above limits.max_following_error_m.
    FollowingError,
}

impl LoopState {
    /// Numeric code for traces: 0 running, 1.. fault reasons.
    pub fn code(self) -> u8 {
        match self {
            Self::Running => 0,
            Self::Fault(FaultReason::SampleLoss) => 1,
            Self::Fault(FaultReason::PositionLimit) => 2,
            Self::Fault(FaultReason::PressureLimit) => 3,
            Self::Fault(FaultReason::FollowingError) => 4,
        }
    }
}

/// Everything about one cycle, for the shm `state` stream, logs and traces. Plain data.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CycleSample {
    /// Cycle number k.
    pub cycle: u64,
    /// Loop time of the cycle's deadline, t_k = k T, s.
    pub time_s: f64,
    /// Wake-up latency, ns.
    pub wake_latency_ns: u64,
    /// Execution time of the cycle body, ns.
    pub execution_ns: u64,
    /// Deadlines skipped so far because a cycle overran.
    pub overruns: u64,
    /// The sample used (the last good one when this cycle's failed).
    pub measurement: Measurement,
    /// This cycle's sample fault, if any.
    pub sample_fault: Option<SampleFault>,
    /// Consecutive sample faults so far.
    pub consecutive_sample_faults: u32,
    /// The reference at t_k.
    pub reference: Reference,
    /// The controller's output (the held one when the sample failed).
    pub output: ControlOutput,
    /// The command written (0 in Fault).
    pub command: ValveCommand,
    /// The loop state after this cycle.
    pub state: LoopState,
}

/// The control loop: controller + trajectory + I/O + clock.
pub struct ControlLoop<D: DaqPort, C: CycleClock> {
    controller: Controller,
    trajectory: Trajectory,
    limits: LimitsConfig,
    max_missed_samples: u32,
    period_ns: u64,
    period_s: f64,
    daq: D,
    clock: C,
    next_cycle: u64,
    overruns: u64,
    state: LoopState,
    consecutive_faults: u32,
    last_measurement: Measurement,
    last_output: ControlOutput,
    last_good_time_s: Option<f64>,
}

impl<D: DaqPort, C: CycleClock> ControlLoop<D, C> {
    /// A loop from a validated config; errors name the dotted key.
    pub fn new(config: &DaemonConfig, daq: D, clock: C) -> Result<Self, ConfigError> {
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
            period_ns: u64::from(config.loop_.period_us) * 1000,
            period_s,
            daq,
            clock,
            next_cycle: 0,
            overruns: 0,
            state: LoopState::Running,
            consecutive_faults: 0,
            last_measurement: Measurement::default(),
            last_output: ControlOutput::default(),
            last_good_time_s: None,
        })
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

    /// The loop state.
    pub fn state(&self) -> LoopState {
        self.state
    }

    /// The number of the next cycle.
    pub fn next_cycle(&self) -> u64 {
        self.next_cycle
    }

    /// Period T, s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Clears a latched fault (estimators restart from the next sample).
    pub fn reset_fault(&mut self) {
        if let LoopState::Fault(_) = self.state {
            self.state = LoopState::Running;
            self.consecutive_faults = 0;
            self.controller.reset_estimators();
            self.last_good_time_s = None;
        }
    }

    fn check_limits(
        &self,
        m: &Measurement,
        reference: &Reference,
        time_s: f64,
    ) -> Option<FaultReason> {
        let l = &self.limits;
        if !(l.position_min_m..=l.position_max_m).contains(&m.position_m) {
            return Some(FaultReason::PositionLimit);
        }
        if m.pressure_1_pa > l.max_pressure_pa || m.pressure_2_pa > l.max_pressure_pa {
            return Some(FaultReason::PressureLimit);
        }
        if time_s >= l.following_error_grace_s
            && (m.position_m - reference.position_m).abs() > l.max_following_error_m
        {
            return Some(FaultReason::FollowingError);
        }
        None
    }

    /// One cycle: wait, read, check, update, write. Allocation-free.
    pub fn run_cycle(&mut self) -> CycleSample {
        let cycle = self.next_cycle;
        let deadline_ns = cycle * self.period_ns;
        let wake_latency_ns = self.clock.wait_until(deadline_ns);
        let woke_ns = deadline_ns + wake_latency_ns;
        let time_s = cycle as f64 * self.period_s;
        let reference = self.trajectory.sample(time_s);

        let read = self.daq.read(cycle);
        let sample_fault = read.err();
        match read {
            Ok(m) => {
                self.consecutive_faults = 0;
                self.last_measurement = m;
            }
            Err(_) => {
                self.consecutive_faults = self.consecutive_faults.saturating_add(1);
                if self.consecutive_faults > self.max_missed_samples
                    && self.state == LoopState::Running
                {
                    self.state = LoopState::Fault(FaultReason::SampleLoss);
                }
            }
        }

        if let (Ok(m), LoopState::Running) = (read, self.state) {
            if let Some(reason) = self.check_limits(&m, &reference, time_s) {
                self.state = LoopState::Fault(reason);
            } else {
                let dt_s = match self.last_good_time_s {
                    Some(t) => time_s - t,
                    None => self.period_s,
                };
                self.last_output = self.controller.step(&m, &reference, dt_s);
                self.last_good_time_s = Some(time_s);
            }
        }

        let command = match self.state {
            LoopState::Running => {
                // on a sample fault the previous command is held
                let c = ValveCommand {
                    command: self.last_output.command,
                    enable: true,
                };
                self.daq.write(cycle, c);
                c
            }
            LoopState::Fault(_) => {
                self.daq.safe();
                ValveCommand::default()
            }
        };

        let end_ns = self.clock.now_ns();
        let execution_ns = end_ns.saturating_sub(woke_ns);
        // overrun policy: skip the deadlines already missed
        let mut next = cycle + 1;
        if end_ns > next * self.period_ns {
            let skipped = (end_ns - next * self.period_ns) / self.period_ns + 1;
            self.overruns += skipped;
            next += skipped;
        }
        self.next_cycle = next;

        CycleSample {
            cycle,
            time_s,
            wake_latency_ns,
            execution_ns,
            overruns: self.overruns,
            measurement: self.last_measurement,
            sample_fault,
            consecutive_sample_faults: self.consecutive_faults,
            reference,
            output: self.last_output,
            command,
            state: self.state,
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
        let mut lp = ControlLoop::new(&cfg, daq, SimulatedClock::default()).unwrap();
        let mut states = Vec::new();
        for _ in 0..12 {
            states.push(lp.run_cycle().state);
        }
        // cycles 5, 6, 7 missed (held), the 4th miss (cycle 8) faults
        assert_eq!(states[7], LoopState::Running);
        assert_eq!(states[8], LoopState::Fault(FaultReason::SampleLoss));
        assert_eq!(lp.daq().writes, 8);
        assert_eq!(lp.daq().safes, 4);
        lp.reset_fault();
        assert_eq!(lp.state(), LoopState::Running);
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
        let mut lp = ControlLoop::new(&cfg, daq, SlowClock { now: 0 }).unwrap();
        let s = lp.run_cycle();
        assert_eq!(s.execution_ns, 2_500_000);
        // ended at 2.5 ms: deadlines 1 and 2 missed, next is 3
        assert_eq!(lp.next_cycle(), 3);
        assert_eq!(s.overruns, 2);
    }
}
