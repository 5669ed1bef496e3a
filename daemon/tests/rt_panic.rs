//! The RT loop's panic path: a DAQ port that panics inside a cycle (standing in for any bug in
//! the cycle body) ends the loop through `catch_unwind`, and the valve still gets the safe
//! command before the loop lets go of the port; the panic's message is reported.

use std::sync::Arc;

use pneuma_daemon::control_loop::{
    ControlLoop, DaqPort, SampleFault, SimulatedClock, ValveCommand,
};
use pneuma_daemon::run::{rings, rt_loop, RtLoopLimits};
use pneuma_daemon::service::SharedStatus;
use pneuma_daemon::stats::RunAccumulator;
use pneuma_daemon::DaemonConfig;
use pneumatics::Measurement;

struct PanickingDaq {
    panic_at: u64,
    enabled_writes: u64,
    shutdowns: u64,
}

impl DaqPort for PanickingDaq {
    fn read(&mut self, cycle: u64) -> Result<Measurement, SampleFault> {
        assert!(cycle < self.panic_at, "injected bug in cycle {cycle}");
        Ok(Measurement {
            position_m: 0.5,
            pressure_1_pa: 4e5,
            pressure_2_pa: 4e5,
            supply_pressure_pa: 7e5,
            truth: None,
        })
    }
    fn write(&mut self, _cycle: u64, command: ValveCommand) {
        self.enabled_writes += u64::from(command.enable);
    }
    fn safe(&mut self) {}
    fn shutdown(&mut self) {
        self.shutdowns += 1;
    }
}

#[test]
fn a_panic_in_the_cycle_still_makes_the_valve_safe() {
    let mut config = DaemonConfig::default();
    config.trajectory.kind = pneumatics::TrajectoryKind::Hold;
    let daq = PanickingDaq {
        panic_at: 50,
        enabled_writes: 0,
        shutdowns: 0,
    };
    let mut control = ControlLoop::new(&config, daq, SimulatedClock::default()).unwrap();
    control.arm_when_ready(true);
    let (mut rt_rings, _service_rings) = rings(1000);
    let status = Arc::new(SharedStatus::default());
    let mut accumulator = RunAccumulator::new();
    let panic = rt_loop(
        &mut control,
        &mut accumulator,
        &mut rt_rings,
        &status,
        RtLoopLimits {
            duration_cycles: Some(1000),
            stall_cycles: None,
        },
    );
    let message = panic.expect("the panic is reported");
    assert!(message.contains("injected bug in cycle 50"), "{message}");
    assert_eq!(
        control.daq().enabled_writes,
        50,
        "the valve was driven until the bug"
    );
    assert_eq!(
        control.daq().shutdowns,
        1,
        "the safe command after the panic"
    );
    assert_eq!(status.cycles.load(std::sync::atomic::Ordering::Relaxed), 50);
}
