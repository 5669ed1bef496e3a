//! Stalls of the loop (docs/design.md#safety-state-machine, `stall`): two consecutive
//! wake-ups at least `bus.daq_rpdo_deadline_periods` + 1 periods apart while Running - by then
//! a DAQ on the wall clock has gone safe on its own - latch `stall`, whether the loop woke that
//! late or skipped that many deadlines; a shorter one does not. The controller integrates over
//! at most `loop.max_dt_periods` periods. Simulated time with a scripted clock: no wall clock.

use std::cell::Cell;
use std::rc::Rc;

use pneuma_daemon::config::SampleTime;
use pneuma_daemon::{ControlLoop, CycleClock, DaemonConfig, DaqPort, SampleFault, ValveCommand};
use pneumatics::Measurement;
use shm_schema::{FaultFlags, MachineState};

const PERIOD_NS: u64 = 1_000_000;
/// The cycle that stalls.
const STALL_CYCLE: u64 = 100;

/// Simulated time; the deadline of [`STALL_CYCLE`] wakes `late_ns` late, and that cycle's
/// body takes `busy_ns` (so that the deadlines after it are skipped).
struct ScriptedClock {
    now: Rc<Cell<u64>>,
    late_ns: u64,
    busy_ns: u64,
    busy_pending: bool,
}

impl CycleClock for ScriptedClock {
    fn wait_until(&mut self, deadline_ns: u64) -> u64 {
        let stalled = deadline_ns == STALL_CYCLE * PERIOD_NS;
        self.busy_pending = stalled;
        let wake = deadline_ns + if stalled { self.late_ns } else { 0 };
        self.now.set(self.now.get().max(wake));
        self.now.get() - deadline_ns
    }
    fn now_ns(&mut self) -> u64 {
        if std::mem::take(&mut self.busy_pending) {
            self.now.set(self.now.get() + self.busy_ns);
        }
        self.now.get()
    }
}

/// A plant at rest, sampled at the clock's instant.
struct RestingDaq {
    now: Rc<Cell<u64>>,
    sample_ns: u64,
}

impl DaqPort for RestingDaq {
    fn read(&mut self, _cycle: u64) -> Result<Measurement, SampleFault> {
        self.sample_ns = self.now.get();
        Ok(Measurement {
            position_m: 0.5,
            pressure_1_pa: 4e5,
            pressure_2_pa: 4e5,
            supply_pressure_pa: 7e5,
            truth: None,
        })
    }
    fn sample_time_ns(&self) -> Option<u64> {
        Some(self.sample_ns)
    }
    fn write(&mut self, _cycle: u64, _command: ValveCommand) {}
    fn safe(&mut self) {}
}

fn config() -> DaemonConfig {
    let mut config = DaemonConfig::default();
    config.trajectory.kind = pneumatics::TrajectoryKind::Hold;
    assert_eq!(config.bus.daq_rpdo_deadline_periods, 3);
    assert_eq!(config.loop_.period_us, 1000);
    config
}

/// Runs 200 cycles' worth of deadlines with the stall; the samples.
fn run(
    config: &DaemonConfig,
    running: bool,
    late_ns: u64,
    busy_ns: u64,
) -> Vec<pneuma_daemon::CycleSample> {
    let now = Rc::new(Cell::new(0));
    let daq = RestingDaq {
        now: Rc::clone(&now),
        sample_ns: 0,
    };
    let clock = ScriptedClock {
        now: Rc::clone(&now),
        late_ns,
        busy_ns,
        busy_pending: false,
    };
    let mut control = if running {
        ControlLoop::new_running(config, daq, clock).unwrap()
    } else {
        ControlLoop::new(config, daq, clock).unwrap()
    };
    let mut samples = Vec::new();
    while control.next_cycle() < 200 {
        samples.push(control.run_cycle());
    }
    samples
}

fn first_fault(samples: &[pneuma_daemon::CycleSample]) -> Option<(u64, FaultFlags)> {
    samples
        .iter()
        .find(|s| !s.new_faults.is_empty())
        .map(|s| (s.cycle, s.new_faults))
}

#[test]
fn a_wake_up_the_daqs_rpdo_deadline_late_is_a_stall_one_just_short_of_it_is_not() {
    let config = config();
    // 3 periods late: 4 periods since the previous SYNC, the DAQ's deadline
    let samples = run(&config, true, 3 * PERIOD_NS, 0);
    assert_eq!(
        first_fault(&samples),
        Some((STALL_CYCLE, FaultFlags::STALL))
    );
    let stalled = samples.iter().find(|s| s.cycle == STALL_CYCLE).unwrap();
    assert!(
        !stalled.command.enable,
        "the valve safe in the stalled cycle"
    );
    // 1 ns less: the DAQ's deadline has not passed
    let samples = run(&config, true, 3 * PERIOD_NS - 1, 0);
    assert_eq!(first_fault(&samples), None);
    assert_eq!(samples.last().unwrap().state, MachineState::Running);
}

#[test]
fn as_many_deadlines_skipped_in_a_row_as_the_daqs_deadline_is_a_stall() {
    let config = config();
    // a body of 3.5 periods: deadlines 101..=103 skipped, the next wake-up 4 periods later
    let samples = run(&config, true, 0, 3 * PERIOD_NS + PERIOD_NS / 2);
    assert_eq!(
        first_fault(&samples),
        Some((STALL_CYCLE + 4, FaultFlags::STALL))
    );
    // 2.5 periods: two skipped, 3 periods between the wake-ups
    let samples = run(&config, true, 0, 2 * PERIOD_NS + PERIOD_NS / 2);
    assert_eq!(first_fault(&samples), None);
    assert!(samples.last().unwrap().overruns >= 2);
}

#[test]
fn no_stall_outside_running_nor_against_a_daq_on_the_sync_counted_clock() {
    let mut config = config();
    // Ready: the DAQ's deadline does not run (enable off)
    let samples = run(&config, false, 10 * PERIOD_NS, 0);
    assert_eq!(samples.last().unwrap().state, MachineState::Ready);
    assert_eq!(first_fault(&samples), None);
    // sync-stepped: the DAQ's deadline counts SYNCs, which a stall does not skip
    config.bus.sample_time = SampleTime::SyncStepped;
    let samples = run(&config, true, 10 * PERIOD_NS, 0);
    assert_eq!(first_fault(&samples), None);
}

#[test]
fn the_controller_integrates_over_at_most_max_dt_periods() {
    let mut config = config();
    config.bus.daq_rpdo_deadline_periods = 100; // no stall fault: this is about dt
    let late_ns = 50 * PERIOD_NS;
    let interval = |samples: &[pneuma_daemon::CycleSample]| {
        samples
            .iter()
            .find(|s| s.cycle == STALL_CYCLE)
            .unwrap()
            .sample_interval_s
    };
    assert_eq!(config.loop_.max_dt_periods, 10);
    let clamped = run(&config, true, late_ns, 0);
    assert_eq!(first_fault(&clamped), None);
    assert_eq!(interval(&clamped), 10.0 * 1e-3);
    config.loop_.max_dt_periods = 100;
    let unclamped = run(&config, true, late_ns, 0);
    assert!((interval(&unclamped) - 51e-3).abs() < 1e-12);
}
