//! Unit tests of the control loop: sample loss, boot and arm, EMCY, overruns.

use super::*;
use shm_schema::Command;

/// A DAQ that reports a fixed plant at rest and can drop samples.
struct FixedDaq {
    drop_from: u64,
    writes: u32,
    safes: u32,
}

impl FixedDaq {
    /// A DAQ that never drops a sample.
    fn steady() -> Self {
        Self {
            drop_from: u64::MAX,
            writes: 0,
            safes: 0,
        }
    }
}

/// The default config with the reference held (the loop's checks without a trajectory).
fn hold_config() -> DaemonConfig {
    let mut cfg = DaemonConfig::default();
    cfg.trajectory.kind = pneumatics::TrajectoryKind::Hold;
    cfg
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
    let cfg = hold_config();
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
    fn health(&self) -> DaqHealth {
        DaqHealth {
            alive: self.cycle >= self.alive_from,
            emergency_code: (self.emergency_at == Some(self.cycle)).then_some(0x7300),
            ..DaqHealth::default()
        }
    }
}

#[test]
fn boot_waits_for_the_daq_arms_once_and_an_emcy_makes_the_valve_safe() {
    let cfg = hold_config();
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
    let daq = FixedDaq::steady();
    let mut lp = ControlLoop::new_running(&cfg, daq, SlowClock { now: 0 }).unwrap();
    let s = lp.run_cycle();
    assert_eq!(s.execution_ns, 2_500_000);
    // ended at 2.5 ms: deadlines 1 and 2 missed, next is 3
    assert_eq!(lp.next_cycle(), 3);
    assert_eq!(s.overruns, 2);
}

/// Traces and summaries name a cycle's faults by the first flag in the schema's order.
#[test]
fn the_first_fault_name_follows_the_schemas_order() {
    assert_eq!(first_fault_name(FaultFlags::NONE), "none");
    assert_eq!(
        first_fault_name(FaultFlags::SENSOR_TIMEOUT),
        "sensor_timeout"
    );
    let (first, _) = FaultFlags::NAMED[0];
    let (_, last_name) = FaultFlags::NAMED[FaultFlags::NAMED.len() - 1];
    let (last, _) = FaultFlags::NAMED[FaultFlags::NAMED.len() - 1];
    assert_eq!(first_fault_name(last), last_name);
    assert_eq!(first_fault_name(first.union(last)), FaultFlags::NAMED[0].1);
}

/// `make_safe` (the shutdown and panic paths) hands the DAQ its safe command at once, outside a
/// cycle, whatever the state.
#[test]
fn make_safe_commands_the_safe_valve_outside_a_cycle() {
    let cfg = hold_config();
    let daq = FixedDaq::steady();
    let mut lp = ControlLoop::new_running(&cfg, daq, SimulatedClock::default()).unwrap();
    for _ in 0..3 {
        lp.run_cycle();
    }
    let (writes, safes) = (lp.daq().writes, lp.daq().safes);
    lp.make_safe();
    assert_eq!((lp.daq().writes, lp.daq().safes), (writes, safes + 1));
}

/// The sample's clock fields and the missed-sample count: time = cycle x T from the loop's
/// start, run time from the arm, and one missed sample counted per cycle without one while the
/// samples are checked (Ready, Running), none in Fault.
#[test]
fn time_run_time_and_missed_samples_are_counted_per_cycle() {
    let cfg = hold_config();
    let period_s = cfg.loop_.period_s();
    let daq = FixedDaq {
        drop_from: 5,
        writes: 0,
        safes: 0,
    };
    let mut lp = ControlLoop::new_running(&cfg, daq, SimulatedClock::default()).unwrap();
    let samples: Vec<CycleSample> = (0..12).map(|_| lp.run_cycle()).collect();
    for s in &samples {
        assert!(
            (s.time_s - s.cycle as f64 * period_s).abs() < 1e-12,
            "{}",
            s.time_s
        );
    }
    assert!((samples[4].run_time_s - samples[4].cycle as f64 * period_s).abs() < 1e-12);
    let missed: Vec<u64> = samples.iter().map(|s| s.missed_samples).collect();
    // cycles 5..=8 miss their sample (the 4th latches the fault), then Fault counts none
    assert_eq!(missed, [0, 0, 0, 0, 0, 1, 2, 3, 4, 4, 4, 4]);
}

/// The following-error check trips only past the limit: |y - y_d| equal to
/// `limits.max_following_error_m` is no fault, a step beyond it is (exact binary fractions,
/// no rounding).
#[test]
fn the_following_error_limit_is_exclusive() {
    let mut cfg = hold_config();
    cfg.limits.max_following_error_m = 0.125;
    let daq = FixedDaq::steady();
    let lp = ControlLoop::new_running(&cfg, daq, SimulatedClock::default()).unwrap();
    let at_rest = |position_m: f64| Measurement {
        position_m,
        pressure_1_pa: 4e5,
        pressure_2_pa: 4e5,
        supply_pressure_pa: 7e5,
        truth: None,
    };
    let reference = pneumatics::Reference::hold(0.25);
    let after_grace_s = cfg.limits.following_error_grace_s;
    assert_eq!(
        lp.limit_faults(&at_rest(0.375), &reference, after_grace_s),
        FaultFlags::NONE
    );
    assert_eq!(
        lp.limit_faults(&at_rest(0.375 + 1.0 / 1024.0), &reference, after_grace_s),
        FaultFlags::FOLLOWING_ERROR
    );
    // inside the grace period nothing trips
    assert_eq!(
        lp.limit_faults(&at_rest(0.5), &reference, after_grace_s * 0.5),
        FaultFlags::NONE
    );
}

/// `loop.max_consecutive_overruns` late cycles in a row are tolerated; one more latches
/// `overruns`.
#[test]
fn the_overrun_tolerance_is_exclusive() {
    let cfg = hold_config();
    let daq = FixedDaq::steady();
    let mut lp = ControlLoop::new_running(&cfg, daq, SimulatedClock::default()).unwrap();
    lp.run_cycle();
    lp.state.consecutive_overruns = lp.max_consecutive_overruns;
    let s = lp.run_cycle();
    assert_eq!(s.state, MachineState::Running, "at the tolerance: {s:?}");
    lp.state.consecutive_overruns = lp.max_consecutive_overruns + 1;
    let s = lp.run_cycle();
    assert_eq!(s.state, MachineState::Fault);
    assert!(lp.state.machine.faults().contains(FaultFlags::OVERRUNS));
}

/// A cycle that ends exactly at the next deadline is on time; one nanosecond later is an
/// overrun, which skip-missed counts and steps past.
#[test]
fn a_cycle_ending_at_the_next_deadline_is_not_an_overrun() {
    use crate::replay::ReplayClock;
    let cfg = hold_config();
    let daq = FixedDaq::steady();
    let period_ns = u64::from(cfg.loop_.period_us) * 1000;
    let mut lp = ControlLoop::new_running(&cfg, daq, ReplayClock::default()).unwrap();
    lp.clock_mut().load(0, period_ns);
    let s = lp.run_cycle();
    assert_eq!(
        (s.overruns, lp.next_cycle()),
        (0, 1),
        "ends at the deadline: on time"
    );
    lp.clock_mut().load(0, period_ns + 1);
    let s = lp.run_cycle();
    assert_eq!(
        (s.overruns, lp.next_cycle()),
        (1, 3),
        "1 ns late: the next deadline skipped"
    );
}

/// Under catch-up every late cycle counts one overrun and no deadline is skipped.
#[test]
fn catch_up_counts_each_late_cycle_and_runs_every_deadline() {
    use crate::replay::ReplayClock;
    let mut cfg = hold_config();
    cfg.loop_.overrun_policy = OverrunPolicy::CatchUp;
    let daq = FixedDaq::steady();
    let period_ns = u64::from(cfg.loop_.period_us) * 1000;
    let mut lp = ControlLoop::new_running(&cfg, daq, ReplayClock::default()).unwrap();
    lp.clock_mut().load(0, 3 * period_ns);
    let overruns: Vec<u64> = (0..3).map(|_| lp.run_cycle().overruns).collect();
    assert_eq!(overruns, vec![1, 2, 3]);
    assert_eq!(lp.next_cycle(), 3, "every deadline run, late");
}

/// A DAQ whose sample clock stands still or steps back (a broken DAQ clock): the controller
/// integrates over the nominal period, never over zero or a wrapped interval.
struct StuckClockDaq {
    sample_times_ns: [u64; 4],
    reads: usize,
}

impl DaqPort for StuckClockDaq {
    fn read(&mut self, _cycle: u64) -> Result<Measurement, SampleFault> {
        self.reads += 1;
        Ok(Measurement {
            position_m: 0.5,
            pressure_1_pa: 4e5,
            pressure_2_pa: 4e5,
            supply_pressure_pa: 7e5,
            truth: None,
        })
    }
    fn sample_time_ns(&self) -> Option<u64> {
        let i = self
            .reads
            .saturating_sub(1)
            .min(self.sample_times_ns.len() - 1);
        Some(self.sample_times_ns[i])
    }
    fn write(&mut self, _cycle: u64, _command: ValveCommand) {}
    fn safe(&mut self) {}
}

#[test]
fn a_standing_or_backward_sample_clock_integrates_over_the_period() {
    let cfg = hold_config();
    let period_s = cfg.loop_.period_s();
    let daq = StuckClockDaq {
        // forward one period, stands still, steps back
        sample_times_ns: [10_000_000, 11_000_000, 11_000_000, 10_500_000],
        reads: 0,
    };
    let mut lp = ControlLoop::new_running(&cfg, daq, SimulatedClock::default()).unwrap();
    let intervals: Vec<f64> = (0..4).map(|_| lp.run_cycle().sample_interval_s).collect();
    assert_eq!(intervals[0], period_s, "first sample: the nominal period");
    assert!((intervals[1] - 1e-3).abs() < 1e-12, "{intervals:?}");
    assert_eq!(intervals[2], period_s, "a standing clock: {intervals:?}");
    assert_eq!(intervals[3], period_s, "a backward clock: {intervals:?}");
}

/// Either chamber out of `[limits.min_pressure_pa, limits.max_pressure_pa]` latches
/// `pressure_limit`, the other in range or not.
#[test]
fn one_chamber_out_of_its_pressure_range_is_a_pressure_limit() {
    let cfg = hold_config();
    let daq = FixedDaq::steady();
    let lp = ControlLoop::new_running(&cfg, daq, SimulatedClock::default()).unwrap();
    let too_high = cfg.limits.max_pressure_pa * 1.01;
    let chambers = |p1: f64, p2: f64| Measurement {
        position_m: 0.5,
        pressure_1_pa: p1,
        pressure_2_pa: p2,
        supply_pressure_pa: 7e5,
        truth: None,
    };
    let reference = pneumatics::Reference::hold(0.5);
    let check = |m: Measurement| lp.limit_faults(&m, &reference, 0.0);
    assert_eq!(check(chambers(4e5, 4e5)), FaultFlags::NONE);
    assert_eq!(check(chambers(too_high, 4e5)), FaultFlags::PRESSURE_LIMIT);
    assert_eq!(check(chambers(4e5, too_high)), FaultFlags::PRESSURE_LIMIT);
    assert_eq!(
        check(chambers(too_high, too_high)),
        FaultFlags::PRESSURE_LIMIT
    );
}
