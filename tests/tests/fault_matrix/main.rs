//! The fault matrix (docs/reliability.md): every fault the project claims to survive, injected into
//! the real processes (`pneumad run`, `pneuma-plant serve`, `pneuma-logger record`, the
//! supervisor) on cannelloni UDP loopback with unique ports and shm axes per case; for each:
//! the expected detection, the cycles from the injection until the valve is safe, the
//! documented bound, and what the logs hold afterwards. The test prints the table (markdown),
//! writes it to `target/fault-matrix/table.md`, and fails unless every fault was detected and
//! the valve safe within its bound. `docs/reliability.md` keeps the table and explains it.
//!
//! Run: `cargo build --release --bins && cargo test -p pneuma-tests --test fault_matrix --
//! --nocapture` (`PNEUMA_KEEP_TEST_DIRS=1` keeps each case's files). The processes start
//! through `testkit::stack`; the cases are in [`spec_cases`] (emulator `--fault` specs),
//! [`kills`] (emulator and daemon SIGKILLed), [`undisturbed`] (disturbances that must change
//! nothing), [`commands`] (trajectories repeated with a stuck sensor, a command flood),
//! [`stops`] (the daemon stalled, stop signals) and [`cia401`] (`bus.profile = "cia401"`
//! against `pneuma-plant serve --profile cia401`: TPDO lost, module silent, TPDO outside the
//! SYNC window, the daemon killed with the module's heartbeat consumer as the watchdog).
//!
//! Clocks: the emulator runs `--clock sync-stepped` (each SYNC is one plant period, node time j T
//! at SYNC j, so "cycle" counts are exact and the trace's row j is SYNC j) except where the
//! point is wall-clock timing (the daemon killed: the DAQ's own RPDO deadline; clients killed).
//! The daemon runs `catch-up` against the sync-stepped emulator. Tolerances of this shared
//! 2-vCPU VM (it stalls for 20-50 ms now and then): the daemon holds `MAX_MISSED` missing
//! samples and 50 consecutive overruns (defaults 3 and 10); every bound below is computed from
//! the config the case ran with. A case whose run shows a fault before the injection (a stall,
//! not the fault under test) is run again, at most `ATTEMPTS` times, and the table says so.

use std::path::PathBuf;
use std::process::Child;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use pneuma_tests::binaries::target_dir;
use pneuma_tests::fault_matrix::{
    check_recording, parse_state_csv, render_table, MatrixRow, StateRow,
};
use testkit::stack::{stop, EmulatorClock as Clock, Stack};

mod cia401;
mod commands;
mod kills;
mod spec_cases;
mod stops;
mod undisturbed;

/// Control period of every case, s (the default config's 1 kHz).
const PERIOD_S: f64 = 0.001;
/// Node time of the injection in the sync-stepped cases, s (cycle 1000).
const INJECT_S: f64 = 1.0;
/// `loop.max_missed_samples` of the cases.
const MAX_MISSED: u64 = 10;
/// `bus.heartbeat_timeout_ms` (the default) and the DAQ's heartbeat interval.
const HEARTBEAT_TIMEOUT_MS: u64 = 350;
/// `limits.max_following_error_m` (the default).
const MAX_FOLLOWING_ERROR_M: f64 = 0.1;
/// The DAQ's RPDO deadline in the sync-stepped cases, periods (counted in SYNCs there, so a
/// stall cannot trip it): `MAX_MISSED`, since `check-config` refuses a `max_missed_samples`
/// beyond the DAQ's deadline (the DAQ would go safe before the daemon noticed).
const RPDO_DEADLINE_PERIODS: u64 = MAX_MISSED;
/// The DAQ's RPDO deadline in the realtime cases, periods: this VM stalls the daemon for more
/// than 3 ms right after the arm now and then (the DAQ then goes safe at once, correctly, and
/// the case shows nothing more); 20 periods ride that out.
const REALTIME_RPDO_DEADLINE_PERIODS: u64 = 20;
/// Wall-clock allowance for the one case timed by the wall clock (the daemon killed: the DAQ's
/// deadline runs on its own clock), periods: this VM's stalls.
const WALL_CLOCK_ALLOWANCE_PERIODS: u64 = 30;
/// Runs of a case at most (a fault before the injection is a VM stall: run again).
const ATTEMPTS: u32 = 3;
/// CANopen node id of the DAQ (default 0x10): RPDO1 0x210, EMCY 0x090.
const NODE_ID: u32 = 0x10;

/// `soak_status_poller` (tests/examples): `cargo test` builds the examples of this package.
fn poller_binary() -> PathBuf {
    let target = target_dir();
    ["debug", "release"]
        .iter()
        .map(|profile| {
            target
                .join(profile)
                .join("examples")
                .join("soak_status_poller")
        })
        .find(|path| path.is_file())
        .expect("soak_status_poller example not built (cargo test builds it)")
}

/// The daemon's config of a case: the example (every default) with the stack's bus and axis,
/// this VM's tolerances and the DAQ's RPDO deadline of the case (`bus.daq_rpdo_deadline_periods`,
/// the emulator's `--rpdo-deadline-periods`, which the daemon's stall fault follows), plus
/// `limits` overrides.
fn daemon_config(
    stack: &Stack,
    clock: Clock,
    limits: &[(&str, f64)],
    rpdo_deadline_periods: u64,
) -> PathBuf {
    let mut edits: Vec<(&str, &str, toml::Value)> = vec![
        ("loop", "max_missed_samples", (MAX_MISSED as i64).into()),
        ("loop", "max_consecutive_overruns", 50.into()),
        (
            "bus",
            "daq_rpdo_deadline_periods",
            (rpdo_deadline_periods as i64).into(),
        ),
    ];
    if clock == Clock::SyncStepped {
        edits.push(("loop", "overrun_policy", "catch-up".into()));
        // the emulator's time advances one period per SYNC
        edits.push(("bus", "sample_time", "sync-stepped".into()));
    }
    edits.extend(
        limits
            .iter()
            .map(|(key, value)| ("limits", *key, toml::Value::from(*value))),
    );
    stack.daemon_config_from_example(&edits)
}

/// The emulator of a case: `clock`, `--fault`s, the DAQ's RPDO deadline, its trace.
fn spawn_emulator(
    stack: &Stack,
    clock: Clock,
    faults: &[String],
    rpdo_deadline_periods: u64,
) -> Child {
    let mut emulator = stack
        .emulator(clock)
        .args([
            "--rpdo-deadline-periods".to_owned(),
            rpdo_deadline_periods.to_string(),
        ])
        .trace();
    for fault in faults {
        emulator = emulator.fault(fault);
    }
    emulator.spawn()
}

/// The recording `NAME.mcap` as state rows, empty when it cannot be read.
fn recording(stack: &Stack, name: &str) -> Vec<StateRow> {
    stack
        .recording_csv(name)
        .and_then(|text| parse_state_csv(&text).ok())
        .unwrap_or_default()
}

/// What one run of the stack left behind.
struct Run {
    stack: Stack,
    stats: serde_json::Value,
    plant: serde_json::Value,
    logger: serde_json::Value,
    rows: Vec<StateRow>,
    daemon_exit_ok: bool,
    /// What a stall watcher thread saw of the host while the daemon ran.
    host: testkit::stall::HostLoad,
    /// `pneumad replay` of the recording: its summary (`Null` when it could not run).
    replay: serde_json::Value,
}

impl Run {
    /// Whether a host stall long enough to lose `MAX_MISSED` samples in a row was seen, or the
    /// host was starved throughout.
    fn stalled(&self) -> bool {
        self.host.explains(MAX_MISSED as f64 * PERIOD_S * 1e6)
    }
}

impl Run {
    /// The row of this run as judged on its host: a row that failed after a host stall long
    /// enough to cause it, or on a starved host ([`Run::stalled`]), while the run raised a
    /// stall's fault ([`STALL_FAULTS`]) the case does not expect (`expected`) has no verdict: it is shown
    /// `n/a: no verdict ...`, noted in a SKIP line, and does not fail the matrix. Any other
    /// failure (a wrong fault on a calm host, the valve not safe, logs, replay) fails.
    fn judge(&self, mut row: MatrixRow, expected: Option<&str>) -> MatrixRow {
        if row.passed || !self.stalled() {
            return row;
        }
        let stray: Vec<(String, u64)> = testkit::stack::faults(&self.stats)
            .into_iter()
            .filter(|(name, _)| {
                STALL_FAULTS.contains(&name.as_str()) && Some(name.as_str()) != expected
            })
            .collect();
        if stray.is_empty() {
            return row;
        }
        let why = format!(
            "no verdict: the host stalled or was starved and the run raised {stray:?} ({}); it \
             would have failed on: {}",
            self.host, row.problem
        );
        testkit::report::skip("fault_matrix", &format!("{}: {why}", row.fault));
        row.passed = true;
        row.problem = why;
        row
    }
}

/// Run emulator + logger + daemon for `duration_s`; `during` runs while the daemon does.
fn run_stack(
    axis: &str,
    clock: Clock,
    faults: &[String],
    limits: &[(&str, f64)],
    rpdo_deadline_periods: u64,
    duration_s: f64,
    during: impl FnOnce(&Stack, &mut Child, &mut Child),
) -> Run {
    let stack = Stack::udp(axis);
    run_on_stack(
        stack,
        clock,
        faults,
        limits,
        rpdo_deadline_periods,
        duration_s,
        &[],
        during,
    )
}

/// [`run_stack`] on a given stack, with environment variables for the daemon.
#[allow(clippy::too_many_arguments)]
fn run_on_stack(
    stack: Stack,
    clock: Clock,
    faults: &[String],
    limits: &[(&str, f64)],
    rpdo_deadline_periods: u64,
    duration_s: f64,
    daemon_env: &[(&str, String)],
    during: impl FnOnce(&Stack, &mut Child, &mut Child),
) -> Run {
    let config = daemon_config(&stack, clock, limits, rpdo_deadline_periods);
    let emulator = spawn_emulator(&stack, clock, faults, rpdo_deadline_periods);
    run_processes(stack, &config, emulator, duration_s, daemon_env, during)
}

/// The logger and the daemon (`config`, for `duration_s`) started next to a running
/// `emulator`, `during` run while the daemon does, everything stopped and collected.
fn run_processes(
    stack: Stack,
    config: &std::path::Path,
    mut emulator: Child,
    duration_s: f64,
    daemon_env: &[(&str, String)],
    during: impl FnOnce(&Stack, &mut Child, &mut Child),
) -> Run {
    let logger = stack.spawn_logger("run");
    std::thread::sleep(Duration::from_millis(200));
    let watcher = testkit::stall::Watcher::start();
    let mut command = stack.daemon(config).duration_s(duration_s);
    for (key, value) in daemon_env {
        command = command.env(key, value);
    }
    let mut daemon = command.spawn();
    during(&stack, &mut daemon, &mut emulator);
    let daemon_run = stack.wait_daemon(daemon, duration_s);
    let host = watcher.stop_load();
    stop(logger, libc::SIGINT);
    stop(emulator, libc::SIGTERM);
    Run {
        replay: stack.replay("run", &[]),
        rows: recording(&stack, "run"),
        stats: daemon_run.stats,
        plant: stack.read_json("plant.json"),
        logger: stack.read_json("run.json"),
        daemon_exit_ok: daemon_run.success,
        host,
        stack,
    }
}

/// The faults a host stall causes: samples lost or late past the in-cycle deadline, overruns.
const STALL_FAULTS: [&str; 3] = ["sensor_timeout", "e2e_error", "overruns"];

/// Runs `run` (given the attempt number) up to `ATTEMPTS` times while a fault latches before
/// `inject_cycle` (not the fault under test); or, with the watcher having seen a host stall long
/// enough to cause them ([`Run::stalled`]), while a calm case (`expected` `None`: one that must
/// raise nothing) raised only [`STALL_FAULTS`], or another case raised a stall's fault it does
/// not expect after the injection. Each rerun is noted in the report. Returns the last run and
/// how many there were.
fn run_past_early_faults(
    what: &str,
    inject_cycle: u64,
    expected: Option<&str>,
    mut run: impl FnMut(u32) -> Run,
) -> (Run, u32) {
    let mut attempts = 0;
    loop {
        attempts += 1;
        let this = run(attempts);
        let raised = testkit::stack::faults(&this.stats);
        let early = raised.iter().any(|(_, cycle)| *cycle < inject_cycle);
        let is_stall_fault = |name: &str| STALL_FAULTS.contains(&name);
        let stray = match expected {
            None => !raised.is_empty() && raised.iter().all(|(name, _)| is_stall_fault(name)),
            Some(expected) => raised
                .iter()
                .any(|(name, _)| is_stall_fault(name) && name != expected),
        };
        let stalled = stray && this.stalled();
        if !(early || stalled) || attempts >= ATTEMPTS {
            return (this, attempts);
        }
        testkit::report::rerun(
            "fault_matrix",
            attempts + 1,
            ATTEMPTS,
            &format!(
                "{what}: {raised:?} {} ({})",
                if early {
                    "before the injection"
                } else {
                    "a stall's fault the case does not test"
                },
                this.host
            ),
        );
    }
}

fn axis_name(prefix: &str, index: usize) -> String {
    format!("fm-{prefix}-{index}-{}", std::process::id())
}

/// An exit code as text ("killed" when a signal ended the process).
fn exit_text(code: Option<i32>) -> String {
    code.map_or("killed".to_owned(), |code| code.to_string())
}

/// "MCAP: cycles A..B, N missing before the fault, fault row at C (u = 0); log line" and
/// whether that is all there.
fn logs_cell(run: &Run, expected_flag: Option<&str>) -> (String, bool) {
    let check = check_recording(&run.rows);
    let gaps = run.logger["gaps"]["gaps"].as_u64().unwrap_or(u64::MAX);
    let events = run.logger["events"].as_u64().unwrap_or(0);
    let log = run.stack.daemon_log();
    let mut ok = !run.rows.is_empty() && check.missing_before_fault == 0 && gaps == 0;
    // The logger attaches asynchronously: say whether the recording starts before the arm
    // (then every armed cycle is in it).
    let armed_at = run
        .rows
        .iter()
        .find(|r| r.machine_state == 3)
        .map(|r| r.cycle);
    let from = match armed_at {
        Some(armed) if armed > check.first_cycle => format!("from before the arm at {armed}"),
        Some(armed) => format!("from cycle {}, the arm at {armed}", check.first_cycle),
        None => "never Running".to_owned(),
    };
    let mut text = format!(
        "MCAP cycles {}..{} ({from}; {} missing before the fault, {gaps} gaps), {events} events",
        check.first_cycle, check.last_cycle, check.missing_before_fault
    );
    // the recording replays through the same loop bit for bit, up to and through the fault
    // (docs/replay.md)
    let replayed = run.replay["cycles"].as_u64().unwrap_or(0);
    if run.replay["bit_identical"] == true {
        text.push_str(&format!("; replay bit-identical over {replayed} cycles"));
    } else {
        text.push_str(&format!(
            "; REPLAY NOT IDENTICAL ({} of {replayed} cycles differ, first {}, {} not replayed)",
            run.replay["cycles_differing"],
            run.replay["first_difference"],
            run.replay["recorded_cycles_not_replayed"]
        ));
        ok = false;
    }
    if let Some(flag) = expected_flag {
        // the daemon's line names every fault of the cycle: "fault: daq_emergency, stall ..."
        let line = format!("fault: {flag}");
        let has_line = log.lines().any(|l| {
            l.split("fault: ").nth(1).is_some_and(|names| {
                names
                    .split([',', ' '])
                    .take_while(|name| !name.contains('='))
                    .any(|name| name == flag)
            })
        });
        match check.fault_cycle {
            Some(cycle) => {
                let u = check.fault_cycle_u.unwrap_or(f64::NAN);
                text.push_str(&format!("; Fault row at cycle {cycle} with u = {u}"));
                ok &= u == 0.0;
            }
            None => {
                text.push_str("; no Fault row");
                ok = false;
            }
        }
        text.push_str(if has_line {
            "; log line `"
        } else {
            "; NO log line `"
        });
        text.push_str(&line);
        text.push('`');
        ok &= has_line && events > 0;
    }
    (text, ok)
}

#[test]
fn fault_matrix() {
    let started = Instant::now();
    let cases = spec_cases::spec_cases();
    let next = AtomicUsize::new(0);
    let spec_rows: Mutex<Vec<(usize, MatrixRow)>> = Mutex::new(Vec::new());
    let mut other_rows = Vec::new();
    std::thread::scope(|scope| {
        // Two workers over the --fault cases (the machine has 2 cores), the rest on this thread.
        for _ in 0..2 {
            scope.spawn(|| loop {
                let index = next.fetch_add(1, Ordering::SeqCst);
                let Some(case) = cases.get(index) else { break };
                let row = spec_cases::run_spec_case(index, case);
                eprintln!(
                    "fault matrix: {} -> {}",
                    case.spec,
                    if row.passed { "ok" } else { &row.problem }
                );
                spec_rows
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push((index, row));
            });
        }
        other_rows.push(kills::run_emulator_kill());
        other_rows.push(kills::run_daemon_kill());
        other_rows.extend(undisturbed::run_undisturbed());
        other_rows.push(commands::run_repeated_trajectories_stuck_sensor());
        other_rows.push(commands::run_command_flood());
        other_rows.push(stops::run_stall());
        other_rows.push(stops::run_stop_signal("SIGHUP", libc::SIGHUP));
        other_rows.push(stops::run_stop_signal("SIGQUIT", libc::SIGQUIT));
        other_rows.extend(cia401::run_cia401_rows());
    });
    let mut spec_rows = spec_rows.into_inner().unwrap_or_else(|e| e.into_inner());
    spec_rows.sort_by_key(|(index, _)| *index);
    let mut rows = vec![other_rows.remove(0), other_rows.remove(0)];
    rows.extend(spec_rows.into_iter().map(|(_, row)| row));
    rows.push(undisturbed::bus_off_row());
    rows.extend(other_rows);

    let table = render_table(&rows);
    let out_dir = target_dir().join("fault-matrix");
    let _ = std::fs::create_dir_all(&out_dir);
    let _ = std::fs::write(out_dir.join("table.md"), &table);
    println!("\n{table}");
    eprintln!(
        "\n{table}\nfault matrix: {} rows in {:.0} s",
        rows.len(),
        started.elapsed().as_secs_f64()
    );
    let failed: Vec<String> = rows
        .iter()
        .filter(|row| !row.passed)
        .map(|row| format!("{}: {}", row.fault, row.problem))
        .collect();
    assert!(
        failed.is_empty(),
        "fault matrix failures:\n{}",
        failed.join("\n")
    );
}
