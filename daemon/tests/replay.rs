//! Record and replay in process: a run of the loop over the simulated plant, recorded exactly
//! as the service thread and the logger encode it, replays bit for bit through the same loop,
//! with operator commands mid-run (gains, law, trajectory, adaptation reset), held samples and
//! a latched fault, from its first keyframe and from a mid-run one; a changed gain, a changed
//! input or a changed recorded byte is seen. The RT side of recording (a cycle, its commands,
//! a keyframe) does not allocate.

use std::ops::Range;

use pneuma_daemon::control_loop::{ControlLoop, SimulatedClock};
use pneuma_daemon::port::{CycleClock, DaqHealth, DaqPort, SampleFault, ValveCommand};
use pneuma_daemon::replay::capture::Recorder;
use pneuma_daemon::replay::{replay, ReplayOptions, RunLog};
use pneuma_daemon::run::rt_step;
use pneuma_daemon::service::QueuedCommand;
use pneuma_daemon::sim::{scenario, SimulatedDaq};
use pneumatics::Measurement;
use shm_schema::{AdaptationMode, Command, ControlLaw, FaultFlags, GainKey, GainSet, MachineState};

#[global_allocator]
static GLOBAL: testkit::alloc::CountingAllocator = testkit::alloc::CountingAllocator;

/// The simulated plant, with a window of lost samples and, from a cycle on, a position far
/// outside the stroke (a limit fault).
struct FaultyDaq {
    inner: SimulatedDaq,
    lost: Range<u64>,
    breach_from: u64,
}

impl DaqPort for FaultyDaq {
    fn read(&mut self, cycle: u64) -> Result<Measurement, SampleFault> {
        let read = self.inner.read(cycle);
        if self.lost.contains(&cycle) {
            return Err(SampleFault::Timeout);
        }
        if cycle >= self.breach_from {
            return read.map(|m| Measurement {
                position_m: 5.0,
                ..m
            });
        }
        read
    }
    fn sample_time_ns(&self) -> Option<u64> {
        self.inner.sample_time_ns()
    }
    fn write(&mut self, cycle: u64, command: ValveCommand) {
        self.inner.write(cycle, command);
    }
    fn safe(&mut self) {
        self.inner.safe();
    }
    fn health(&self) -> DaqHealth {
        self.inner.health()
    }
}

const CYCLES: u64 = 2000;
const BREACH_CYCLE: u64 = 1800;

/// The operator's commands, by the cycle they follow.
fn commands() -> Vec<(u64, Command)> {
    vec![
        (
            300,
            Command::SetGains(
                GainSet::default()
                    .with(GainKey::Kp, 50.0)
                    .with(GainKey::Lambda, 25.0),
            ),
        ),
        (700, Command::SetLaw(ControlLaw::VariableStructure)),
        (
            900,
            Command::TrajectorySine {
                amplitude_m: 0.2,
                omega_rad_s: 2.0,
                offset_m: 0.5,
            },
        ),
        (1200, Command::Adaptation(AdaptationMode::Reset)),
        // refused (armed already): its outcome is recorded and replayed too
        (1300, Command::Arm),
    ]
}

type Loop = ControlLoop<FaultyDaq, SimulatedClock>;

fn new_loop() -> (Loop, pneuma_daemon::DaemonConfig) {
    let file = scenario("paper-prop-under50-estimated").expect("scenario");
    let mut config = file.daemon.clone();
    config.shm.keyframe_interval_s = 0.25;
    let inner = SimulatedDaq::new(
        file.plant,
        file.simulation.measurement,
        file.simulation.seed,
        config.loop_.period_s(),
    )
    .unwrap();
    let daq = FaultyDaq {
        inner,
        lost: 500..502,
        breach_from: BREACH_CYCLE,
    };
    let mut control = ControlLoop::new(&config, daq, SimulatedClock::default()).unwrap();
    control.arm_when_ready(true);
    (control, config)
}

/// Runs the loop as the RT thread does and records it as the service thread and logger do.
fn record_run() -> RunLog {
    let (mut control, config) = new_loop();
    let interval = config.shm.keyframe_interval_cycles(config.loop_.period_s());
    let mut recorder = Recorder::new(&config, "axis0", 1_000_000_000).unwrap();
    recorder.keyframe(0, control.keyframe()).unwrap();
    let commands = commands();
    for sequence in 0..CYCLES {
        let mut due: Vec<QueuedCommand> = commands
            .iter()
            .filter(|(at, _)| *at == sequence)
            .map(|(_, command)| QueuedCommand {
                id: sequence,
                command: *command,
                expires_ns: u64::MAX,
            })
            .collect();
        let ring = rt_step(&mut control, sequence, || due.pop(), |_| {});
        recorder.cycle(&ring);
        if (sequence + 1) % interval == 0 {
            recorder.keyframe(sequence + 1, control.keyframe()).unwrap();
        }
    }
    assert_eq!(
        control.state(),
        MachineState::Fault,
        "the run ends in its fault"
    );
    assert!(control.faults().contains(FaultFlags::POSITION_LIMIT));
    recorder.finish()
}

#[test]
fn a_run_with_commands_held_samples_and_a_fault_replays_bit_identically() {
    let log = record_run();
    let result = replay(&log, &ReplayOptions::default()).unwrap();
    let s = &result.summary;
    assert!(s.bit_identical, "{s:#?}");
    assert_eq!(
        (s.cycles, s.first_cycle, s.last_cycle),
        (CYCLES, 0, CYCLES - 1)
    );
    assert_eq!(s.max_abs_u_diff, 0.0);
    assert_eq!(s.commands_applied, 5);
    let states: Vec<u32> = result.rows.iter().map(|r| r.state_replayed).collect();
    assert!(states.contains(&(MachineState::Running as u32)));
    assert_eq!(*states.last().unwrap(), MachineState::Fault as u32);
    let fault_row = result
        .rows
        .iter()
        .find(|r| r.faults_replayed != 0)
        .expect("a fault");
    assert!(FaultFlags(fault_row.faults_replayed).contains(FaultFlags::POSITION_LIMIT));
    assert_eq!(
        fault_row.cycle, BREACH_CYCLE,
        "latched in the cycle of the breach"
    );
    assert_eq!(fault_row.faults_recorded, fault_row.faults_replayed);
}

#[test]
fn a_replay_from_a_mid_run_keyframe_is_bit_identical_from_there() {
    let log = record_run();
    let options = ReplayOptions {
        from_cycle: Some(1100),
        to_cycle: Some(1900),
        ..ReplayOptions::default()
    };
    let s = replay(&log, &options).unwrap().summary;
    assert!(s.bit_identical, "{s:#?}");
    assert_eq!(
        s.keyframe_cycle, 1000,
        "the last keyframe at or before the start"
    );
    assert_eq!((s.first_cycle, s.last_cycle, s.cycles), (1100, 1900, 801));
}

#[test]
fn a_changed_gain_changes_the_command_and_says_so() {
    let log = record_run();
    let options = ReplayOptions {
        overrides: vec!["controller.k_p_per_s=80".into()],
        ..ReplayOptions::default()
    };
    let s = replay(&log, &options).unwrap().summary;
    assert!(!s.bit_identical);
    assert!(s.max_abs_u_diff > 0.0, "{s:#?}");
    assert!(
        s.fields_differing.contains(&"u".to_string()),
        "{:?}",
        s.fields_differing
    );
    assert!(s.note.contains("open-loop"), "{}", s.note);
}

#[test]
fn a_changed_input_or_recorded_byte_is_not_identical() {
    let mut log = record_run();
    // one input nudged by one ulp: the controller's arithmetic sees it
    let input = log.inputs.get_mut(&1000).unwrap();
    input.position_m = f64::from_bits(input.position_m.to_bits() + 1);
    let s = replay(&log, &ReplayOptions::default()).unwrap().summary;
    assert!(!s.bit_identical);
    assert_eq!(s.first_difference.as_ref().map(|d| d.cycle), Some(1000));

    let mut log = record_run();
    let bytes = log.states.get_mut(&10).unwrap();
    *bytes = String::from_utf8(bytes.clone())
        .unwrap()
        .replace("\"exec_time_ns\":0", "\"exec_time_ns\":1")
        .into_bytes();
    let s = replay(&log, &ReplayOptions::default()).unwrap().summary;
    assert_eq!(s.cycles_differing, 1);
    assert_eq!(
        s.first_difference.map(|d| (d.cycle, d.fields)),
        Some((10, vec!["exec_time_ns".to_string()]))
    );
}

#[test]
fn a_bad_override_names_its_key() {
    let log = record_run();
    for (set, expected) in [
        ("controller.k_p_per_s", "KEY=VALUE"),
        ("controller.no_such_gain=1", "no_such_gain"),
        ("loop.period_us=500", "period"),
        ("controller.k_p_per_s=-1", "controller.k_p_per_s"),
    ] {
        let options = ReplayOptions {
            overrides: vec![set.into()],
            ..ReplayOptions::default()
        };
        let error = replay(&log, &options).unwrap_err().to_string();
        assert!(error.contains(expected), "--set {set}: {error}");
    }
}

#[test]
fn recording_a_cycle_with_a_command_and_a_keyframe_does_not_allocate() {
    let (mut control, _config) = new_loop();
    for sequence in 0..50 {
        rt_step(&mut control, sequence, || None, |_| {});
    }
    let mut keyframes = Vec::with_capacity(4);
    let allocations = testkit::alloc::allocations_during(|| {
        for sequence in 50..150u64 {
            let mut command = (sequence % 10 == 0).then_some(QueuedCommand {
                id: sequence,
                command: Command::SetLaw(ControlLaw::VariableStructure),
                expires_ns: u64::MAX,
            });
            let ring = rt_step(&mut control, sequence, || command.take(), |_| {});
            std::hint::black_box(ring);
            if sequence % 50 == 0 {
                keyframes.push(control.keyframe());
            }
        }
    });
    assert_eq!(allocations, 0);
    assert_eq!(keyframes.len(), 2);
    let _ = SimulatedClock::default().now_ns();
}

#[test]
fn a_gap_in_the_inputs_resumes_at_the_next_keyframe_and_is_counted() {
    // a logger that attached late: the first cycles' inputs are missing
    let mut log = record_run();
    for sequence in 0..5 {
        log.inputs.remove(&sequence);
    }
    let s = replay(&log, &ReplayOptions::default()).unwrap().summary;
    assert!(s.bit_identical, "{s:#?}");
    assert_eq!(s.first_cycle, 250, "the next keyframe (every 0.25 s)");
    assert_eq!(s.gaps.len(), 1);

    // a gap mid-run: resumed, compared, and not called identical over the whole log
    let mut log = record_run();
    for sequence in 700..710 {
        log.inputs.remove(&sequence);
    }
    let s = replay(&log, &ReplayOptions::default()).unwrap().summary;
    assert_eq!(s.cycles_differing, 0, "{s:#?}");
    assert_eq!(
        s.gaps,
        vec![pneuma_daemon::replay::engine::Gap {
            missing_from: 700,
            resumed_at: 750
        }]
    );
    assert_eq!(s.recorded_cycles_not_replayed, 50);
    assert!(!s.bit_identical);
    assert!(
        s.note.contains("resumed at the keyframe of cycle 750"),
        "{}",
        s.note
    );
}

#[test]
fn a_keyframe_of_the_shipped_configs_fits_with_room_to_spare() {
    use pneuma_daemon::replay::record::{config_text, encode_state, keyframe_config};
    use pneuma_daemon::rings::KeyframeSlot;
    for text in [
        include_str!("../pneumad.example.toml"),
        include_str!("../pneumad.cia401.example.toml"),
    ] {
        let (config, problems) = pneuma_daemon::DaemonConfig::parse_run_file(text).unwrap();
        assert!(problems.is_empty(), "{problems:?}");
        let toml = config_text(&config).unwrap();
        assert_eq!(
            keyframe_config(toml.as_bytes()).unwrap(),
            config,
            "the config round-trips"
        );
        let control =
            ControlLoop::new(&config, FaultyDaq::quiet(), SimulatedClock::default()).unwrap();
        let state = encode_state(&control.keyframe()).unwrap();
        let slot = KeyframeSlot {
            sequence: 0,
            state: control.keyframe(),
        };
        pneuma_daemon::replay::record::keyframe(&slot, 0, &toml).unwrap();
        let used = toml.len() + state.len();
        testkit::report::measured(
            "replay",
            &format!(
                "keyframe: config {} B + state {} B of {}",
                toml.len(),
                state.len(),
                shm_schema::replay::KEYFRAME_BYTES
            ),
        );
        assert!(
            used * 2 < shm_schema::replay::KEYFRAME_BYTES,
            "{used} bytes"
        );
    }
}

impl FaultyDaq {
    /// The reference plant without faults.
    fn quiet() -> Self {
        let file = scenario("paper-prop-under50-estimated").expect("scenario");
        Self {
            inner: SimulatedDaq::new(file.plant, file.simulation.measurement, 1, 0.001).unwrap(),
            lost: 0..0,
            breach_from: u64::MAX,
        }
    }
}
