//! The fault matrix's CiA 401 rows: `pneumad run` with `bus.profile = "cia401"`
//! (`daemon/pneumad.cia401.example.toml`) against `pneuma-plant serve --profile cia401`.
//! What differs from the pneuma profile: the TPDO has no counter and no CRC, its freshness is
//! only that it arrived in this cycle's SYNC window (`bus.tpdo_deadline_fraction` x T after
//! the SYNC; a later one is counted stale, never used), so a late or lost TPDO is a missing
//! sample (`sensor_timeout`), never an `e2e_error`; and the module has no RPDO deadline: its
//! watchdog is the heartbeat consumer (0x1016), which drives the output's error value (0x6444,
//! the closed centre, raw 16384, u = 0) `cia401.module_consumer_heartbeat_ms` after the
//! daemon's last heartbeat.
//!
//! - TPDO lost, module silent, TPDO outside the SYNC window: emulator `--fault`s at node time
//!   `INJECT_S`, sync-stepped, judged as the pneuma `--fault` rows ([`run_spec_case_with`]);
//! - the daemon killed: the realtime emulator's log stamps the consumer timeout, its summary
//!   the error value applied; the time from the SIGKILL is measured on the wall clock.

use std::process::Child;
use std::time::{Duration, Instant, SystemTime};

use pneuma_tests::fault_matrix::{check_recording, MatrixRow};
use testkit::stack::{stop, Stack};

use crate::spec_cases::{run_spec_case_with, SpecCase};
use crate::{
    axis_name, recording, run_processes, Clock, Run, ATTEMPTS, MAX_MISSED, PERIOD_S,
    WALL_CLOCK_ALLOWANCE_PERIODS,
};

/// `cia401.module_heartbeat_ms` of the example (the module's producer heartbeat).
const MODULE_HEARTBEAT_MS: u64 = 50;
/// `cia401.master_heartbeat_ms` of the example (the daemon's heartbeat, consumed by the module).
const MASTER_HEARTBEAT_MS: u64 = 20;
/// `cia401.module_consumer_heartbeat_ms` of the example (the default).
const CONSUMER_HEARTBEAT_MS: u64 = 100;
/// `bus.tpdo_deadline_fraction` of the example: the SYNC window is 0.4 T.
const TPDO_DEADLINE_FRACTION: f64 = 0.4;

/// The daemon's CiA 401 config of a case: the example with this VM's tolerances (as the
/// pneuma rows: `MAX_MISSED` samples, 50 overruns), sync-stepped (`catch-up`, node time one
/// period per SYNC) or on the wall clock (the example's `sync-sent`).
fn daemon_config(stack: &Stack, clock: Clock) -> std::path::PathBuf {
    let mut edits: Vec<(&str, &str, toml::Value)> = vec![
        ("loop", "max_missed_samples", (MAX_MISSED as i64).into()),
        ("loop", "max_consecutive_overruns", 50.into()),
        (
            "bus",
            "daq_rpdo_deadline_periods",
            (MAX_MISSED as i64).into(),
        ),
        (
            "bus",
            "tpdo_deadline_fraction",
            TPDO_DEADLINE_FRACTION.into(),
        ),
    ];
    if clock == Clock::SyncStepped {
        edits.push(("loop", "overrun_policy", "catch-up".into()));
        edits.push(("bus", "sample_time", "sync-stepped".into()));
    }
    stack.daemon_config_from_cia401_example(&edits)
}

/// `pneuma-plant serve --profile cia401` with `faults` and its trace.
fn spawn_emulator(stack: &Stack, clock: Clock, faults: &[String]) -> Child {
    let mut emulator = stack.emulator(clock).args(["--profile", "cia401"]).trace();
    for fault in faults {
        emulator = emulator.fault(fault);
    }
    emulator.spawn()
}

/// One sync-stepped run of the CiA 401 stack with `faults`.
fn run_cia401(axis: &str, faults: &[String], duration_s: f64) -> Run {
    let stack = Stack::udp(axis);
    let config = daemon_config(&stack, Clock::SyncStepped);
    let emulator = spawn_emulator(&stack, Clock::SyncStepped, faults);
    run_processes(stack, &config, emulator, duration_s, &[], |_, _, _| {})
}

fn sensor_timeout_case(
    fault: &'static str,
    spec: &'static str,
    expected: &'static str,
    why: &str,
) -> SpecCase {
    SpecCase {
        fault,
        spec,
        also: &[],
        observe_daemon: false,
        expected,
        limits: &[],
        bound: Some((
            MAX_MISSED + 1,
            format!("max_missed_samples + 1 = {MAX_MISSED} + 1; {why}"),
        )),
        duration_s: 2.0,
    }
}

/// The sync-stepped CiA 401 rows and the daemon-kill row.
pub(crate) fn run_cia401_rows() -> Vec<MatrixRow> {
    let heartbeat_timeout_ms = 3 * MODULE_HEARTBEAT_MS;
    let cases = [
        sensor_timeout_case(
            "CiA 401: TPDO lost",
            "drop-tpdo:1",
            "sensor_timeout",
            "no TPDO in any SYNC window",
        ),
        sensor_timeout_case(
            "CiA 401: module silent (sends nothing, still listens)",
            "silent",
            "sensor_timeout",
            &format!(
                "no TPDO; sensor_timeout comes first: {MAX_MISSED} + 1 cycles ({} ms) is \
                 sooner than heartbeat_lost, cia401.heartbeat_timeout_ms = 3 x \
                 module_heartbeat_ms = {heartbeat_timeout_ms} ms after the last heartbeat",
                (MAX_MISSED + 1) as f64 * PERIOD_S * 1e3
            ),
        ),
        sensor_timeout_case(
            "CiA 401: TPDO outside the SYNC window (700 us late, window 0.4 T = 400 us)",
            "delay-tpdo:700us",
            "sensor_timeout",
            "every TPDO arrives after the window: counted stale (stale_tpdos), never used",
        ),
    ];
    let mut rows = Vec::new();
    for (index, case) in cases.iter().enumerate() {
        // A delayed TPDO the emulator itself sent only after the next SYNC (it was late: a host
        // stall) arrives inside that SYNC's window and is, for any master, a fresh TPDO: it
        // resets the missed-sample count, and the bound no longer holds through no fault of
        // the daemon's. Such a run is run again; if every run had one, the row has no verdict.
        let mut attempt = 1;
        let (mut row, run) = loop {
            let (row, run) =
                run_spec_case_with(case, "pneuma-plant serve --profile cia401", |specs| {
                    run_cia401(
                        &axis_name(&format!("cia401a{attempt}"), index),
                        specs,
                        case.duration_s,
                    )
                });
            let overdue = run.plant["fault_effects"]["tpdo_delayed_overdue_at_sync"]
                .as_u64()
                .unwrap_or(0);
            // only the bound is explained by such TPDOs; any other problem is judged as is
            let bound_only =
                row.problem.starts_with("cycles to safe") && !row.problem.contains(';');
            if row.passed || overdue == 0 || !bound_only {
                break (row, run);
            }
            let why = format!(
                "{}: {} (the emulator sent {overdue} delayed TPDOs only after the next SYNC; {})",
                row.fault, row.problem, run.host
            );
            if attempt >= ATTEMPTS {
                let mut row = row;
                row.problem = format!("no verdict: every run had such TPDOs; the last: {why}");
                row.passed = true;
                testkit::report::skip("fault_matrix", &row.problem);
                break (row, run);
            }
            attempt += 1;
            testkit::report::rerun("fault_matrix", attempt, ATTEMPTS, &why);
        };
        let stale = run.stats["stale_tpdos"].as_u64().unwrap_or(0);
        row.detected.push_str(&format!("; stale_tpdos {stale}"));
        if case.spec.starts_with("delay-tpdo") && stale == 0 {
            row.passed = false;
            let problem = "no stale TPDO counted (stale_tpdos 0)";
            row.problem = if row.problem.is_empty() {
                problem.to_owned()
            } else {
                format!("{}; {problem}", row.problem)
            };
        }
        eprintln!(
            "fault matrix: cia401 {} -> {}",
            case.spec,
            if row.passed { "ok" } else { &row.problem }
        );
        rows.push(row);
    }
    rows.push(run_cia401_daemon_kill());
    rows
}

/// Seconds since midnight UTC of `time`.
fn utc_seconds_of_day(time: SystemTime) -> f64 {
    let since = time
        .duration_since(SystemTime::UNIX_EPOCH)
        .unwrap_or_default();
    (since.as_secs() % 86_400) as f64 + f64::from(since.subsec_nanos()) * 1e-9
}

/// Seconds since midnight UTC of a log line's RFC 3339 timestamp
/// (`2026-12-17T10:52:47.123456Z  WARN ...`).
fn log_line_seconds_of_day(line: &str) -> Option<f64> {
    let stamp = line.split_whitespace().next()?;
    let time = stamp.split('T').nth(1)?.trim_end_matches('Z');
    let mut parts = time.split(':');
    let hours: f64 = parts.next()?.parse().ok()?;
    let minutes: f64 = parts.next()?.parse().ok()?;
    let seconds: f64 = parts.next()?.parse().ok()?;
    Some(hours * 3600.0 + minutes * 60.0 + seconds)
}

/// pneumad SIGKILLed while Running (realtime emulator): no safe RPDO, no shutdown; the
/// module's heartbeat consumer drives the error value. Run again (at most `ATTEMPTS`) when the
/// daemon faulted before the kill, or when the consumer fired late and the stall watcher saw
/// a host stall covering the lateness.
fn run_cia401_daemon_kill() -> MatrixRow {
    let allowance_ms = WALL_CLOCK_ALLOWANCE_PERIODS as f64 * PERIOD_S * 1e3;
    let bound_ms = CONSUMER_HEARTBEAT_MS as f64;
    let mut last_problem = String::new();
    for attempt in 1..=ATTEMPTS {
        let stack = Stack::udp(&axis_name("cia401-kill", attempt as usize));
        let config = daemon_config(&stack, Clock::Realtime);
        let emulator = spawn_emulator(&stack, Clock::Realtime, &[]);
        let logger = stack.spawn_logger("run");
        std::thread::sleep(Duration::from_millis(200));
        let mut daemon = stack.daemon(&config).duration_s(30.0).spawn();
        // until the daemon runs the trajectory, at most 20 s (the SDO start-up comes first)
        let started = Instant::now();
        while !stack.daemon_log().contains("-> Running")
            && started.elapsed() < Duration::from_secs(20)
        {
            std::thread::sleep(Duration::from_millis(50));
        }
        std::thread::sleep(Duration::from_millis(500));
        let log_before_kill = stack.daemon_log();
        let watcher = testkit::stall::Watcher::start();
        let _ = daemon.kill();
        let killed_at = SystemTime::now();
        let _ = daemon.wait();
        // the consumer time runs on the emulator's wall clock; then room for a loaded machine
        std::thread::sleep(Duration::from_millis(CONSUMER_HEARTBEAT_MS + 1000));
        let host = watcher.stop_load();
        stop(logger, libc::SIGINT);
        stop(emulator, libc::SIGTERM);
        let summary = stack.read_json("plant.json");
        let plant_log = stack.read("plant.stderr.log");
        let rows = recording(&stack, "run");
        let logger_summary = stack.read_json("run.json");

        let faulted_before = log_before_kill.contains("fault: ");
        let mut problems = Vec::new();
        if !log_before_kill.contains("-> Running") || faulted_before {
            last_problem = format!(
                "the daemon {} before the kill",
                if faulted_before {
                    "faulted (a VM stall)"
                } else {
                    "was not Running"
                }
            );
            if attempt < ATTEMPTS {
                testkit::report::rerun(
                    "fault_matrix",
                    attempt + 1,
                    ATTEMPTS,
                    &format!("cia401 daemon kill: {last_problem}"),
                );
                continue;
            }
            problems.push(last_problem.clone());
        }
        let timeout_line = plant_log
            .lines()
            .find(|l| l.contains("heartbeat consumer timeout"));
        let measured_ms = timeout_line
            .and_then(log_line_seconds_of_day)
            .map(|at| (at - utc_seconds_of_day(killed_at)) * 1e3);
        let consumer_timeouts = summary["heartbeat_consumer_timeouts"].as_u64();
        let error_value_applied = summary["error_value_applied"].as_u64().unwrap_or(0);
        let output_raw = summary["output_raw"].as_i64();
        let opening = summary["valve_opening"].as_f64();
        if consumer_timeouts != Some(1) || error_value_applied < 1 {
            problems.push(format!(
                "heartbeat_consumer_timeouts {consumer_timeouts:?}, error_value_applied \
                 {error_value_applied}"
            ));
        }
        if output_raw != Some(16384) || opening != Some(0.0) {
            problems.push(format!(
                "output_raw {output_raw:?}, valve_opening {opening:?} (the error value is raw \
                 16384, u = 0)"
            ));
        }
        match measured_ms {
            Some(ms) if ms <= bound_ms + allowance_ms => {}
            Some(ms) => {
                let late_us = (ms - bound_ms) * 1e3;
                last_problem = format!("consumer timeout {ms:.1} ms after the kill");
                if host.explains(late_us) && attempt < ATTEMPTS {
                    testkit::report::rerun(
                        "fault_matrix",
                        attempt + 1,
                        ATTEMPTS,
                        &format!(
                            "cia401 daemon kill: consumer timeout {ms:.1} ms after the kill \
                             ({host})"
                        ),
                    );
                    continue;
                }
                problems.push(format!(
                    "consumer timeout {ms:.1} ms after the kill (bound {bound_ms} + \
                     {allowance_ms} ms; {host})"
                ));
            }
            None => problems.push("no consumer timeout line in the emulator's log".into()),
        }
        let check = check_recording(&rows);
        let gaps = logger_summary["gaps"]["gaps"].as_u64().unwrap_or(u64::MAX);
        if rows.is_empty() || check.missing_before_fault != 0 || gaps != 0 {
            problems.push("recording incomplete".into());
        }
        let measured_text = measured_ms.map_or("-".to_owned(), |ms| format!("{ms:.1} ms"));
        testkit::report::measured(
            "fault_matrix cia401 daemon kill",
            &format!(
                "SIGKILL to the consumer timeout (error value applied): {measured_text} \
                 (consumer time {CONSUMER_HEARTBEAT_MS} ms, the daemon's heartbeat every \
                 {MASTER_HEARTBEAT_MS} ms; {host})"
            ),
        );
        return MatrixRow {
            fault: "CiA 401: daemon killed while Running".into(),
            injection: "SIGKILL to pneumad run --arm (bus.profile cia401), 0.5 s into Running \
                        (realtime emulator --profile cia401)"
                .into(),
            expected: "module: heartbeat consumer timeout -> EMCY 0x8130, output error value \
                       (raw 16384, u = 0)"
                .into(),
            detected: format!(
                "heartbeat_consumer_timeouts {}, error_value_applied {error_value_applied}, \
                 output_raw {}, valve_opening {}; consumer timeout {measured_text} after the \
                 SIGKILL{}",
                consumer_timeouts.map_or("-".into(), |c| c.to_string()),
                output_raw.map_or("-".into(), |r| r.to_string()),
                opening.map_or("-".into(), |o| o.to_string()),
                if attempt > 1 {
                    format!(" (run {attempt})")
                } else {
                    String::new()
                }
            ),
            cycles_to_safe: measured_ms.map(|ms| (ms / (PERIOD_S * 1e3)).round().max(0.0) as u64),
            observed_by: "emulator log: the consumer-timeout line's timestamp minus the \
                          SIGKILL's (wall time / T); its summary: error value applied, output raw"
                .into(),
            bound_cycles: Some((bound_ms / (PERIOD_S * 1e3)) as u64),
            bound_note: format!(
                "cia401.module_consumer_heartbeat_ms = {CONSUMER_HEARTBEAT_MS} ms (from the \
                 daemon's last heartbeat, at most {MASTER_HEARTBEAT_MS} ms before the kill); \
                 asserted with {allowance_ms} ms of VM-stall allowance (wall clock), a later \
                 timeout run again when the stall watcher saw a host stall as long"
            ),
            logs: format!(
                "MCAP cycles {}..{} gap-free up to the kill ({gaps} gaps); no fault event (the \
                 daemon is gone); the emulator's log has the consumer timeout, its summary the \
                 error value",
                check.first_cycle, check.last_cycle
            ),
            passed: problems.is_empty(),
            problem: problems.join("; "),
        };
    }
    MatrixRow {
        fault: "CiA 401: daemon killed while Running".into(),
        injection: "SIGKILL to pneumad run --arm (bus.profile cia401)".into(),
        expected: "module: heartbeat consumer timeout -> output error value".into(),
        detected: "-".into(),
        cycles_to_safe: None,
        observed_by: "emulator log and summary".into(),
        bound_cycles: Some(CONSUMER_HEARTBEAT_MS),
        bound_note: String::new(),
        logs: String::new(),
        passed: false,
        problem: last_problem,
    }
}
