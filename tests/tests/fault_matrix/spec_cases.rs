//! The emulator `--fault SPEC` cases of the fault matrix: each switched on at node time
//! `INJECT_S` (sync-stepped), its expected first fault and the documented cycles-to-safe bound.

use pneuma_tests::fault_matrix::{
    check_recording, first_following_error_cycle, parse_plant_trace, periods_to_safe_valve,
    MatrixRow,
};
use testkit::stack::faults;

use crate::{
    axis_name, logs_cell, run_past_early_faults, run_stack, Clock, Run, HEARTBEAT_TIMEOUT_MS,
    INJECT_S, MAX_FOLLOWING_ERROR_M, MAX_MISSED, PERIOD_S, RPDO_DEADLINE_PERIODS,
};

/// An emulator `--fault SPEC` at node time INJECT_S, sync-stepped.
pub(crate) struct SpecCase {
    pub(crate) fault: &'static str,
    pub(crate) spec: &'static str,
    /// Further `--fault` specs active from the start (e.g. `no-emcy`).
    pub(crate) also: &'static [&'static str],
    /// Cycles to safe from the daemon's first Fault row (u commanded 0) in the MCAP instead of
    /// the emulator's applied opening: where the DAQ's valve is at 0 (or stuck) by the fault
    /// itself, what counts is that the daemon saw it.
    pub(crate) observe_daemon: bool,
    pub(crate) expected: &'static str,
    /// Extra `[limits]` of the daemon.
    pub(crate) limits: &'static [(&'static str, f64)],
    /// The documented bound, cycles from the injection, and its source; None: computed from
    /// the recording (following error).
    pub(crate) bound: Option<(u64, String)>,
    pub(crate) duration_s: f64,
}

pub(crate) fn spec_cases() -> Vec<SpecCase> {
    let m = MAX_MISSED;
    let timeout = |what: &str| Some((m + 1, format!("max_missed_samples + 1 = {m} + 1; {what}")));
    let heartbeat_bound = HEARTBEAT_TIMEOUT_MS * 1000 / (PERIOD_S * 1e6) as u64 + 1;
    vec![
        SpecCase {
            fault: "TPDOs lost",
            spec: "drop-tpdo:1",
            also: &[],
            observe_daemon: false,
            expected: "sensor_timeout",
            limits: &[],
            bound: timeout("every sample missing"),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "TPDOs late (beyond the in-cycle deadline 0.4 T)",
            spec: "delay-tpdo:700us",
            also: &[],
            observe_daemon: false,
            expected: "e2e_error",
            limits: &[],
            bound: timeout("each sample misses its deadline and arrives in the next cycle with a stale counter"),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "TPDO CRC corrupted",
            spec: "corrupt-crc",
            also: &[],
            observe_daemon: false,
            expected: "e2e_error",
            limits: &[],
            bound: timeout("each sample fails E2E"),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "TPDO counter frozen",
            spec: "freeze-counter",
            also: &[],
            observe_daemon: false,
            expected: "e2e_error",
            limits: &[],
            bound: timeout("each sample fails E2E (stale counter)"),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "DAQ silent (sends nothing)",
            spec: "silent",
            also: &[],
            observe_daemon: false,
            expected: "sensor_timeout",
            limits: &[],
            bound: timeout("no sample"),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "DAQ silent after a time",
            spec: "silent-after:1s",
            also: &[],
            observe_daemon: false,
            expected: "sensor_timeout",
            limits: &[],
            bound: timeout("no sample"),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "DAQ heartbeat stops",
            spec: "no-heartbeat",
            also: &[],
            observe_daemon: false,
            expected: "heartbeat_lost",
            limits: &[],
            bound: Some((
                heartbeat_bound,
                format!("heartbeat_timeout_ms / T + 1 = {HEARTBEAT_TIMEOUT_MS} + 1 (the last heartbeat came up to 100 ms before)"),
            )),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "DAQ emergency",
            spec: "emcy:0x7300",
            also: &[],
            observe_daemon: false,
            expected: "daq_emergency",
            limits: &[],
            bound: Some((2, "the EMCY is read in the next cycle's receive, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "sensor out of range: p1 offset +4 bar (reads about 8.6 bar; limits.max_pressure_pa = 8 bar)",
            spec: "offset-sensor:p1:400000",
            also: &[],
            observe_daemon: false,
            expected: "pressure_limit",
            limits: &[("max_pressure_pa", 800_000.0)],
            bound: Some((1, "checked on the sample it arrives in, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "sensor at its end of range: p1 offset +6 bar (reads full scale, 10 bar)",
            spec: "offset-sensor:p1:600000",
            also: &[],
            observe_daemon: false,
            expected: "daq_emergency",
            limits: &[],
            bound: Some((2, "the DAQ's range check sends EMCY 0x7300 with the sample; read in that or the next cycle, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "sensor out of range: p1 wire broken (0 counts = 0 Pa)",
            spec: "dropout-sensor:p1",
            also: &[],
            observe_daemon: false,
            expected: "daq_emergency",
            limits: &[],
            bound: Some((2, "the DAQ's range check sends EMCY 0x7300 with the sample; read in that or the next cycle, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "sensor out of range: position offset +0.5 m (limits 0.02..0.98 m)",
            spec: "offset-sensor:position:0.5",
            also: &[],
            observe_daemon: false,
            expected: "position_limit",
            limits: &[("position_min_m", 0.02), ("position_max_m", 0.98)],
            bound: Some((1, "checked on the sample it arrives in, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "position sensor stuck",
            spec: "stuck-sensor:position",
            also: &[],
            observe_daemon: false,
            expected: "following_error",
            limits: &[],
            bound: None,
            duration_s: 2.5,
        },
        SpecCase {
            fault: "valve stuck at +0.5",
            spec: "stuck-valve:0.5",
            also: &[],
            observe_daemon: true,
            expected: "following_error",
            limits: &[],
            bound: None,
            duration_s: 2.5,
        },
        SpecCase {
            fault: "DAQ in safe state while Running (its EMCY 0x8250 arrives)",
            spec: "safe-state",
            also: &[],
            observe_daemon: true,
            expected: "daq_emergency",
            limits: &[],
            bound: Some((2, "the EMCY is read in this or the next cycle's receive, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "DAQ in safe state while Running, EMCY 0x8250 lost",
            spec: "safe-state",
            also: &["no-emcy"],
            observe_daemon: true,
            expected: "daq_not_following",
            limits: &[],
            bound: Some((2, "the first TPDO2 with the safe-state bit, one cycle tolerated, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "DAQ ignores the enable",
            spec: "ignore-enable",
            also: &[],
            observe_daemon: true,
            expected: "daq_not_following",
            limits: &[],
            bound: Some((3, "the next TPDO2 shows enable clear, one cycle tolerated, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "second master on the bus (an RPDO1 the daemon did not send)",
            spec: "second-master",
            also: &[],
            observe_daemon: false,
            expected: "second_master",
            limits: &[],
            bound: Some((1, "the cycle that reads the RPDO1, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "supply pressure low: offset -4 bar (reads about 3 bar; limits.min_supply_pa = 5 bar)",
            spec: "offset-sensor:supply:-400000",
            also: &[],
            observe_daemon: false,
            expected: "supply_pressure",
            limits: &[],
            bound: Some((1, "checked on the sample it arrives in, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "TPDOs duplicated",
            spec: "duplicate-tpdo",
            also: &[],
            observe_daemon: false,
            expected: "none: the second copy is discarded",
            limits: &[],
            bound: None,
            duration_s: 2.0,
        },
    ]
}

/// One `--fault SPEC` case (with re-runs after a stall before the injection).
pub(crate) fn run_spec_case(index: usize, case: &SpecCase) -> MatrixRow {
    let (row, _) = run_spec_case_with(case, "pneuma-plant serve", |specs| {
        run_stack(
            &axis_name("spec", index),
            Clock::SyncStepped,
            specs,
            case.limits,
            RPDO_DEADLINE_PERIODS,
            case.duration_s,
            |_, _, _| {},
        )
    });
    row
}

/// A `--fault SPEC` case judged from the runs of `run` (given the `--fault` specs; run again
/// after a stall before the injection), the emulator named `emulator` in the row; the row and
/// the last run.
pub(crate) fn run_spec_case_with(
    case: &SpecCase,
    emulator: &str,
    mut run: impl FnMut(&[String]) -> Run,
) -> (MatrixRow, Run) {
    let inject_cycle = (INJECT_S / PERIOD_S).round() as u64;
    let spec = if case.spec.starts_with("silent-after") {
        case.spec.to_owned()
    } else {
        format!("{}@{INJECT_S}s", case.spec)
    };
    let mut specs = vec![spec.clone()];
    specs.extend(case.also.iter().map(|also| also.to_string()));
    let expected = (!case.expected.starts_with("none")).then_some(case.expected);
    let (run, attempts) = run_past_early_faults(&spec, inject_cycle, expected, |_| run(&specs));
    let raised = faults(&run.stats);
    let mut problems = Vec::new();
    if raised.iter().any(|(_, cycle)| *cycle < inject_cycle) {
        problems.push(format!("fault before the injection: {raised:?}"));
    }
    let injected = run.plant["fault_activations"]
        .as_array()
        .is_some_and(|list| !list.is_empty());
    if !injected {
        problems.push("the emulator reports no fault activation".to_owned());
    }
    let retry_note = if attempts > 1 {
        format!(" (run {attempts}: earlier runs stalled)")
    } else {
        String::new()
    };
    let e2e = run.stats["e2e_errors"].as_u64().unwrap_or(0);
    let missed = run.stats["missed_samples"].as_u64().unwrap_or(0);

    if case.expected.starts_with("none") {
        // Duplicates: nothing may be raised; the loop keeps Running.
        if !raised.is_empty() {
            problems.push(format!("raised {raised:?}"));
        }
        let duplicated = run.plant["fault_effects"]["tpdo_duplicated"]
            .as_u64()
            .unwrap_or(0);
        if duplicated == 0 {
            problems.push("no TPDO was duplicated".into());
        }
        let (logs, logs_ok) = logs_cell(&run, None);
        if !logs_ok {
            problems.push("recording incomplete".into());
        }
        if !run.daemon_exit_ok {
            problems.push("pneumad did not exit 0".into());
        }
        let row = MatrixRow {
            fault: case.fault.into(),
            injection: format!("{emulator} --fault {spec} (sync-stepped)"),
            expected: case.expected.into(),
            detected: format!(
                "no fault; {duplicated} extra TPDO copies sent, e2e_errors {e2e}, missed {missed}{retry_note}"
            ),
            cycles_to_safe: None,
            observed_by: "daemon stats (still Running)".into(),
            bound_cycles: None,
            bound_note: "n/a: the valve stays controlled".into(),
            logs,
            passed: problems.is_empty(),
            problem: problems.join("; "),
        };
        return (run.judge(row, None), run);
    }

    let first = raised
        .iter()
        .find(|(_, cycle)| *cycle >= inject_cycle)
        .cloned();
    match &first {
        Some((name, _)) if name == case.expected => {}
        other => problems.push(format!(
            "expected {}, first raised {other:?}",
            case.expected
        )),
    }
    let detected = format!(
        "{} (cycle {}; e2e_errors {e2e}, missed {missed}){retry_note}",
        raised
            .iter()
            .map(|(n, _)| n.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        first.as_ref().map_or("-".into(), |(_, c)| c.to_string()),
    );
    // Cycles to the safe valve: the DAQ's applied opening (trace), except for a stuck valve,
    // which by definition never closes: there, the cycle the daemon commanded u = 0 (MCAP).
    let (cycles_to_safe, observed_by) = if case.observe_daemon {
        let check = check_recording(&run.rows);
        (
            check.fault_cycle.map(|c| c.saturating_sub(inject_cycle)),
            if case.spec.starts_with("stuck-valve") {
                "MCAP: first Fault sample, u commanded 0 (the DAQ's valve itself stays stuck)"
            } else {
                "MCAP: first Fault sample, u commanded 0 (the DAQ's valve already at 0)"
            }
            .to_owned(),
        )
    } else {
        let trace = Some(run.stack.read("trace.csv"))
            .and_then(|text| parse_plant_trace(&text).ok())
            .unwrap_or_default();
        (
            periods_to_safe_valve(&trace, INJECT_S, PERIOD_S),
            "emulator trace: first SYNC after which the applied opening is 0".to_owned(),
        )
    };
    let (bound_cycles, bound_note) = match &case.bound {
        Some((bound, note)) => (Some(*bound), note.clone()),
        None => {
            // Following error: the first recorded cycle where |y - y_d| > max exceeds, + 1.
            match first_following_error_cycle(&run.rows, inject_cycle, MAX_FOLLOWING_ERROR_M, PERIOD_S) {
                Some(cycle) => (
                    Some(cycle - inject_cycle + 1),
                    format!(
                        "first cycle with abs(y - y_d) > {MAX_FOLLOWING_ERROR_M} m in the MCAP ({cycle}) + 1"
                    ),
                ),
                None => (None, "the condition never held in the MCAP".to_owned()),
            }
        }
    };
    match (cycles_to_safe, bound_cycles) {
        (Some(cycles), Some(bound)) if cycles <= bound => {}
        (cycles, bound) => problems.push(format!("cycles to safe {cycles:?} vs bound {bound:?}")),
    }
    let (logs, logs_ok) = logs_cell(&run, Some(case.expected));
    if !logs_ok {
        problems.push("logs incomplete".into());
    }
    if !run.daemon_exit_ok {
        problems.push("pneumad did not exit 0".into());
    }
    let row = MatrixRow {
        fault: case.fault.into(),
        injection: format!(
            "{emulator} {} (sync-stepped)",
            specs
                .iter()
                .map(|spec| format!("--fault {spec}"))
                .collect::<Vec<_>>()
                .join(" ")
        ),
        expected: case.expected.into(),
        detected,
        cycles_to_safe,
        observed_by,
        bound_cycles,
        bound_note,
        logs,
        passed: problems.is_empty(),
        problem: problems.join("; "),
    };
    (run.judge(row, Some(case.expected)), run)
}
