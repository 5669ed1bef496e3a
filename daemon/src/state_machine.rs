//! The safety state machine (docs/design.md#safety-state-machine), as a pure struct:
//! [`SafetyMachine::step`] takes what one cycle saw ([`SafetyInputs`]) and returns what changed
//! ([`SafetyStep`]). No clock, no I/O.
//!
//! ```text
//! Boot --DAQ alive--> PreOperational --valid sample--> Ready --arm--> Running
//!                           ^                            ^  <--disarm--   |
//!                           |                            |                |
//!                           +------- reset (DAQ lost) -- Fault <--fault---+ (also from
//!                                                                 PreOperational and Ready)
//! ```
//!
//! - Boot: the loop runs, the bus is open, no DAQ heartbeat seen yet. Faults are not checked.
//! - PreOperational: the DAQ's heartbeat is seen (the daemon sends NMT start); sensors not yet
//!   valid. Goes to Ready on the first valid sample while no DAQ error (EMCY) is active.
//! - Ready: sensors valid, the valve gets the safe command (u = 0, enable off) every cycle.
//! - Running: control active; only an explicit arm gets here (`--arm` or the command).
//! - Fault: latched; the valve gets the safe command; the fault flags accumulate until a reset.
//!   Reset goes to Ready when the DAQ is alive and this cycle's sample was valid, else to
//!   PreOperational (which then waits for a valid sample again).
//!
//! Which faults are checked in which state is the loop's business (`control_loop`): it passes
//! the faults it detected this cycle in [`SafetyInputs::faults`]. Requests are applied before the
//! faults of the same cycle, so a fault always wins.

use shm_schema::{FaultFlags, MachineState};

/// An operator request that changes the state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum StateRequest {
    /// Ready -> Running.
    Arm,
    /// Running -> Ready (a no-op in other states).
    Disarm,
    /// Fault -> Ready (or PreOperational when the DAQ is not usable right now).
    Reset,
}

/// Why a request could not be applied in the current state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum RequestRefused {
    /// Arm outside Ready.
    #[error("cannot arm in {}", .0.name())]
    CannotArm(MachineState),
    /// Reset outside Fault.
    #[error("nothing to reset in {}", .0.name())]
    NotFaulted(MachineState),
}

/// What one cycle saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub struct SafetyInputs {
    /// The DAQ's heartbeat was seen within its timeout and says operational (or, for the
    /// simulated DAQ, always).
    pub daq_alive: bool,
    /// A DAQ error reported by EMCY is still active (not cleared by EMCY 0x0000): no Ready.
    pub daq_error_active: bool,
    /// This cycle's sample arrived in time and passed its checks.
    pub sample_valid: bool,
    /// Faults detected this cycle (empty: none).
    pub faults: FaultFlags,
    /// An operator request to apply this cycle.
    pub request: Option<StateRequest>,
}

impl SafetyInputs {
    /// Ready can be entered: the DAQ alive, the sample valid, no DAQ error active.
    pub fn ready_possible(&self) -> bool {
        self.daq_alive && self.sample_valid && !self.daq_error_active
    }
}

/// What one [`SafetyMachine::step`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SafetyStep {
    /// The state before the step.
    pub previous: MachineState,
    /// The state after the step.
    pub state: MachineState,
    /// Fault bits latched by this step that were not latched before.
    pub new_faults: FaultFlags,
    /// Fault bits cleared by a reset in this step.
    pub cleared_faults: FaultFlags,
    /// The outcome of the request, if there was one.
    pub request: Option<Result<(), RequestRefused>>,
}

/// The state machine: current state and latched faults. Plain data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SafetyMachine {
    state: MachineState,
    latched: FaultFlags,
}

impl Default for SafetyMachine {
    fn default() -> Self {
        Self::new()
    }
}

impl SafetyMachine {
    /// A machine in Boot.
    pub fn new() -> Self {
        Self {
            state: MachineState::Boot,
            latched: FaultFlags::NONE,
        }
    }

    /// A machine already in Running, as `pneumad simulate` starts (armed at t = 0).
    pub fn running() -> Self {
        Self {
            state: MachineState::Running,
            latched: FaultFlags::NONE,
        }
    }

    /// The current state.
    pub fn state(&self) -> MachineState {
        self.state
    }

    /// The latched faults (empty outside Fault).
    pub fn faults(&self) -> FaultFlags {
        self.latched
    }

    /// Whether the controller drives the valve (Running).
    pub fn control_active(&self) -> bool {
        self.state == MachineState::Running
    }

    /// The request's outcome in the current state (without applying it): what a command
    /// server answers before it queues the request.
    pub fn check(&self, request: StateRequest) -> Result<(), RequestRefused> {
        match (request, self.state) {
            (StateRequest::Arm, MachineState::Ready) => Ok(()),
            (StateRequest::Arm, other) => Err(RequestRefused::CannotArm(other)),
            (StateRequest::Reset, MachineState::Fault) => Ok(()),
            (StateRequest::Reset, other) => Err(RequestRefused::NotFaulted(other)),
            (StateRequest::Disarm, _) => Ok(()),
        }
    }

    /// One cycle: the request, then the faults, then the automatic transitions.
    pub fn step(&mut self, inputs: &SafetyInputs) -> SafetyStep {
        let previous = self.state;
        let mut cleared_faults = FaultFlags::NONE;
        let request = inputs.request.map(|request| {
            let outcome = self.check(request);
            if outcome.is_ok() {
                match request {
                    StateRequest::Arm => self.state = MachineState::Running,
                    StateRequest::Disarm => {
                        if self.state == MachineState::Running {
                            self.state = MachineState::Ready;
                        }
                    }
                    StateRequest::Reset => {
                        cleared_faults = self.latched;
                        self.latched = FaultFlags::NONE;
                        self.state = if inputs.ready_possible() {
                            MachineState::Ready
                        } else {
                            MachineState::PreOperational
                        };
                    }
                }
            }
            outcome
        });

        let mut new_faults = FaultFlags::NONE;
        if !inputs.faults.is_empty() && self.state != MachineState::Boot {
            new_faults = FaultFlags(inputs.faults.0 & !self.latched.0);
            self.latched = self.latched.union(inputs.faults);
            self.state = MachineState::Fault;
        }

        match self.state {
            MachineState::Boot if inputs.daq_alive => {
                self.state = MachineState::PreOperational;
                if inputs.ready_possible() {
                    self.state = MachineState::Ready;
                }
            }
            MachineState::PreOperational if inputs.ready_possible() => {
                self.state = MachineState::Ready;
            }
            _ => {}
        }

        SafetyStep {
            previous,
            state: self.state,
            new_faults,
            cleared_faults,
            request,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn alive(sample_valid: bool) -> SafetyInputs {
        SafetyInputs {
            daq_alive: true,
            sample_valid,
            ..Default::default()
        }
    }

    #[test]
    fn boot_to_running_needs_heartbeat_valid_sample_and_arm() {
        let mut m = SafetyMachine::new();
        // nothing seen: stays in Boot, and an arm is refused
        let step = m.step(&SafetyInputs {
            request: Some(StateRequest::Arm),
            ..Default::default()
        });
        assert_eq!(step.state, MachineState::Boot);
        assert_eq!(
            step.request,
            Some(Err(RequestRefused::CannotArm(MachineState::Boot)))
        );
        // heartbeat, no sample yet
        assert_eq!(m.step(&alive(false)).state, MachineState::PreOperational);
        assert_eq!(m.step(&alive(false)).state, MachineState::PreOperational);
        // a valid sample: Ready, valve still safe
        let step = m.step(&alive(true));
        assert_eq!(step.state, MachineState::Ready);
        assert!(!m.control_active());
        // Ready stays Ready without an arm
        assert_eq!(m.step(&alive(true)).state, MachineState::Ready);
        let step = m.step(&SafetyInputs {
            request: Some(StateRequest::Arm),
            ..alive(true)
        });
        assert_eq!(step.request, Some(Ok(())));
        assert_eq!(step.state, MachineState::Running);
        assert!(m.control_active());
    }

    #[test]
    fn faults_latch_until_reset_and_arm_needs_a_new_request() {
        let mut m = SafetyMachine::running();
        let step = m.step(&SafetyInputs {
            faults: FaultFlags::SENSOR_TIMEOUT,
            ..alive(false)
        });
        assert_eq!(step.state, MachineState::Fault);
        assert_eq!(step.new_faults, FaultFlags::SENSOR_TIMEOUT);
        // the condition is gone, the fault stays latched; more faults accumulate
        assert_eq!(m.step(&alive(true)).state, MachineState::Fault);
        let step = m.step(&SafetyInputs {
            faults: FaultFlags::SENSOR_TIMEOUT.union(FaultFlags::DAQ_EMERGENCY),
            ..alive(true)
        });
        assert_eq!(step.new_faults, FaultFlags::DAQ_EMERGENCY);
        assert_eq!(
            m.faults(),
            FaultFlags::SENSOR_TIMEOUT.union(FaultFlags::DAQ_EMERGENCY)
        );
        // arm while faulted is refused
        let step = m.step(&SafetyInputs {
            request: Some(StateRequest::Arm),
            ..alive(true)
        });
        assert_eq!(
            step.request,
            Some(Err(RequestRefused::CannotArm(MachineState::Fault)))
        );
        // reset: Ready (not Running), faults cleared
        let step = m.step(&SafetyInputs {
            request: Some(StateRequest::Reset),
            ..alive(true)
        });
        assert_eq!(step.state, MachineState::Ready);
        assert_eq!(
            step.cleared_faults,
            FaultFlags::SENSOR_TIMEOUT.union(FaultFlags::DAQ_EMERGENCY)
        );
        assert!(m.faults().is_empty());
    }

    #[test]
    fn reset_without_a_usable_daq_waits_in_pre_operational() {
        let mut m = SafetyMachine::running();
        m.step(&SafetyInputs {
            faults: FaultFlags::HEARTBEAT_LOST,
            ..Default::default()
        });
        let step = m.step(&SafetyInputs {
            request: Some(StateRequest::Reset),
            ..Default::default()
        });
        assert_eq!(step.state, MachineState::PreOperational);
        assert_eq!(m.step(&alive(true)).state, MachineState::Ready);
    }

    #[test]
    fn a_fault_in_the_same_cycle_wins_over_a_reset() {
        let mut m = SafetyMachine::running();
        m.step(&SafetyInputs {
            faults: FaultFlags::BUS_OFF,
            ..alive(true)
        });
        let step = m.step(&SafetyInputs {
            request: Some(StateRequest::Reset),
            faults: FaultFlags::BUS_OFF,
            ..alive(true)
        });
        assert_eq!(step.request, Some(Ok(())));
        assert_eq!(step.state, MachineState::Fault);
        assert_eq!(step.new_faults, FaultFlags::BUS_OFF);
    }

    #[test]
    fn disarm_returns_to_ready_and_boot_ignores_faults() {
        let mut m = SafetyMachine::running();
        let step = m.step(&SafetyInputs {
            request: Some(StateRequest::Disarm),
            ..alive(true)
        });
        assert_eq!(step.state, MachineState::Ready);
        assert_eq!(
            m.check(StateRequest::Reset),
            Err(RequestRefused::NotFaulted(MachineState::Ready))
        );
        let mut boot = SafetyMachine::new();
        let step = boot.step(&SafetyInputs {
            faults: FaultFlags::SENSOR_TIMEOUT,
            ..Default::default()
        });
        assert_eq!(step.state, MachineState::Boot);
        assert!(boot.faults().is_empty());
    }
}
