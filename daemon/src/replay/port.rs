//! The replay's port and clock: a [`DaqPort`] that returns a recorded cycle's inputs, and a
//! [`CycleClock`] that returns its recorded timing, so that [`crate::control_loop::ControlLoop`]
//! runs exactly the cycle the daemon ran (docs/replay.md).

use pneumatics::Measurement;

use crate::port::{CycleClock, CycleInputs, DaqHealth, DaqPort, SampleFault, ValveCommand};

/// A port a replay hands each recorded cycle's inputs before the cycle runs.
pub trait RecordedInputs {
    /// The recorded inputs of the next cycle.
    fn load(&mut self, inputs: CycleInputs);
}

/// A DAQ port that plays back one recorded cycle at a time ([`RecordedInputs::load`]).
#[derive(Debug, Clone, Copy)]
pub struct ReplayDaq {
    inputs: CycleInputs,
}

impl Default for ReplayDaq {
    fn default() -> Self {
        Self {
            inputs: CycleInputs {
                read: Err(SampleFault::Timeout),
                sample_time_ns: None,
                health: DaqHealth::default(),
            },
        }
    }
}

impl RecordedInputs for ReplayDaq {
    fn load(&mut self, inputs: CycleInputs) {
        self.inputs = inputs;
    }
}

impl DaqPort for ReplayDaq {
    fn read(&mut self, _cycle: u64) -> Result<Measurement, SampleFault> {
        self.inputs.read
    }

    fn sample_time_ns(&self) -> Option<u64> {
        self.inputs.sample_time_ns
    }

    fn write(&mut self, _cycle: u64, _command: ValveCommand) {}

    fn safe(&mut self) {}

    fn health(&self) -> DaqHealth {
        self.inputs.health
    }
}

/// A clock that replays one cycle's recorded timing: the wait returns the recorded wake-up
/// latency, and the time at the cycle's end is the wake-up plus the recorded execution time.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReplayClock {
    wake_latency_ns: u64,
    execution_ns: u64,
    woke_ns: u64,
}

impl ReplayClock {
    /// The timing of the next cycle.
    pub fn load(&mut self, wake_latency_ns: u64, execution_ns: u64) {
        self.wake_latency_ns = wake_latency_ns;
        self.execution_ns = execution_ns;
    }
}

impl CycleClock for ReplayClock {
    fn wait_until(&mut self, deadline_ns: u64) -> u64 {
        self.woke_ns = deadline_ns + self.wake_latency_ns;
        self.wake_latency_ns
    }

    fn now_ns(&mut self) -> u64 {
        self.woke_ns + self.execution_ns
    }
}
