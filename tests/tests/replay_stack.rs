//! Record and replay with the real processes (docs/replay.md): `pneuma-plant serve`
//! (sync-stepped, so the run does not depend on the machine's load), `pneumad run` armed,
//! `pneuma-logger record`, and the operator's commands mid-run through `pneuma-supervisor`
//! (a gain set, the law switch, a trajectory, an adaptation reset), then a position sensor
//! offset that latches `following_error`. `pneumad replay` of the logger's MCAP is bit-identical
//! over every recorded cycle, through the fault; with a changed gain it differs and says how;
//! the closed-loop what-if tracks the recorded positions. With `PNEUMA_REPLAY_CORPUS=FILE`
//! the log is copied to FILE (scripts/replay-corpus).

use std::process::Command;
use std::time::Duration;

use testkit::stack::{binary, faults, stop, EmulatorClock, Stack};

/// The supervisor's commands, each after the previous one's answer: (wall time before, args).
const COMMANDS: [(u64, &[&str]); 4] = [
    (700, &["gains", "kp=50", "lambda=40"]),
    (300, &["law", "vsc"]),
    (
        300,
        &[
            "trajectory",
            "sine",
            "--amplitude",
            "0.2",
            "--omega",
            "2",
            "--offset",
            "0.5",
        ],
    ),
    (300, &["adaptation", "reset"]),
];

/// What one recorded run left: its stack (the log in it), the first fault and its cycle,
/// the supervisor commands accepted, what the stall watcher saw.
struct RecordedRun {
    stack: Stack,
    first_fault: String,
    fault_cycle: u64,
    accepted: u32,
    host: testkit::stall::HostLoad,
}

/// The injection's cycle: the offset at 3 s of node time.
const INJECT_CYCLE: u64 = 3000;

/// Runs of the stack at most: a stall fault before the injection leaves the commands and
/// the injected fault out of the log (a starved CI host latched e2e_error at cycle 459), so
/// it is run again.
const ATTEMPTS: u32 = 3;

fn record_run(attempt: u32) -> RecordedRun {
    let stack = Stack::udp(&format!("replay-{}-{attempt}", std::process::id()));
    let config = stack.daemon_config_from_example(&[
        ("loop", "max_missed_samples", 10.into()),
        ("loop", "max_consecutive_overruns", 50.into()),
        ("loop", "overrun_policy", "catch-up".into()),
        ("bus", "sample_time", "sync-stepped".into()),
        ("bus", "daq_rpdo_deadline_periods", 10.into()),
    ]);
    let emulator = stack
        .emulator(EmulatorClock::SyncStepped)
        .args(["--rpdo-deadline-periods", "10"])
        .fault("offset-sensor:position:2@3s")
        .spawn();
    let logger = stack.spawn_logger("run");
    std::thread::sleep(Duration::from_millis(200));
    let watcher = testkit::stall::Watcher::start();
    let daemon = stack.daemon(&config).duration_s(4.0).spawn();
    let mut accepted = 0;
    for (wait_ms, args) in COMMANDS {
        std::thread::sleep(Duration::from_millis(wait_ms));
        let out = Command::new(binary("pneuma-supervisor"))
            .args(args)
            .args(["--axis", stack.axis()])
            .output()
            .expect("pneuma-supervisor");
        accepted += u32::from(out.status.success());
    }
    let run = stack.wait_daemon(daemon, 4.0);
    let host = watcher.stop_load();
    stop(logger, libc::SIGINT);
    stop(emulator, libc::SIGTERM);
    // The injected offset saturates the sensor at the stroke's end (following_error at
    // cycle 3000); a host stall may latch sensor_timeout or e2e_error first. Either is a
    // latched fault the replay must go through.
    let (first_fault, fault_cycle) = faults(&run.stats)
        .first()
        .cloned()
        .expect("the run latches a fault");
    RecordedRun {
        stack,
        first_fault,
        fault_cycle,
        accepted,
        host,
    }
}

#[test]
fn a_run_with_commands_and_a_fault_replays_bit_identically() {
    let mut attempt = 1;
    let recorded_run = loop {
        let run = record_run(attempt);
        let early = run.fault_cycle < INJECT_CYCLE;
        if !early || attempt == ATTEMPTS {
            break run;
        }
        attempt += 1;
        testkit::report::rerun(
            "a_run_with_commands_and_a_fault_replays_bit_identically",
            attempt,
            ATTEMPTS,
            &format!(
                "{} at cycle {}, before the injection at {INJECT_CYCLE} (a stall; {})",
                run.first_fault, run.fault_cycle, run.host
            ),
        );
    };
    let RecordedRun {
        stack,
        first_fault,
        fault_cycle,
        accepted,
        host,
    } = recorded_run;
    testkit::report::measured(
        "replay_stack",
        &format!(
            "first fault {first_fault} at cycle {fault_cycle} (the injection at {INJECT_CYCLE})"
        ),
    );
    let full_run = fault_cycle >= INJECT_CYCLE;
    if !full_run {
        // every attempt faulted early: the checks below that need the commands and the
        // injected fault in the log have no verdict on a starved host (a failure elsewhere)
        testkit::stall::last_attempt_failed(
            "a_run_with_commands_and_a_fault_replays_bit_identically",
            &format!(
                "{ATTEMPTS} runs faulted before the injection, the last with {first_fault} at \
                 cycle {fault_cycle}: the replay is checked over what was recorded"
            ),
            &host,
        );
    }
    let recorded = stack.read_json("run.json")["samples"].as_u64().unwrap_or(0);
    if let Ok(corpus) = std::env::var("PNEUMA_REPLAY_CORPUS") {
        // scripts/replay-corpus: this run's log becomes a regression log
        std::fs::copy(stack.path("run.mcap"), &corpus).expect("copy the log into the corpus");
    }

    let replay = stack.replay("run", &["--require-identical"]);
    println!("replay: {replay}");
    assert_eq!(replay["bit_identical"], true, "{replay}");
    assert_eq!(
        replay["cycles"].as_u64(),
        Some(recorded),
        "every recorded cycle"
    );
    // each command the loop took (accepted, or refused by the loop) is applied again
    assert!(
        replay["commands_applied"].as_u64().unwrap_or(0) >= u64::from(accepted),
        "{accepted} accepted: {replay}"
    );
    if full_run {
        assert!(
            accepted >= 3,
            "{accepted} of {} commands accepted",
            COMMANDS.len()
        );
    }

    // the gain is in use until the law switch: the command differs
    let changed = stack.replay("run", &["--set", "controller.k_p_per_s=80"]);
    if full_run {
        assert_eq!(changed["bit_identical"], false, "{changed}");
        assert!(
            changed["max_abs_u_diff"].as_f64().unwrap_or(0.0) > 0.0,
            "{changed}"
        );
    }

    let what_if = stack.replay("run", &["--closed-loop"]);
    println!("closed-loop what-if: {what_if}");
    assert_eq!(what_if["kind"], "simulation");
    let max_diff_m = what_if["max_abs_y_diff_m"].as_f64().unwrap_or(f64::MAX);
    testkit::report::measured(
        "replay_stack",
        &format!(
            "closed-loop what-if: max |y_sim - y_rec| {:.3} mm",
            max_diff_m * 1e3
        ),
    );
    // the sync-stepped emulator and the plant library are one model on one grid: the what-if
    // follows the recording up to the recorded fault (the injected offset is not in the plant)
    // (a run that a stall faulted early on every attempt has no verdict on this)
    if full_run {
        assert!(
            what_if["running_cycles"].as_u64().unwrap_or(0) > 1000,
            "{what_if}"
        );
    }
    assert_eq!(
        what_if["recorded_fault_cycle"].as_u64(),
        Some(fault_cycle),
        "{what_if}"
    );
    assert!(
        max_diff_m < 1e-3,
        "within 1 mm of the recorded positions: {what_if}"
    );
}
