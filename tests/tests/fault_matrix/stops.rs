//! The fault matrix's rows about the daemon's own process: a stall (SIGSTOP) longer than the
//! DAQ's RPDO deadline, and the stop signals that must end the run through the safe command.

use std::time::Duration;

use pneuma_tests::fault_matrix::{check_recording, MatrixRow};
use testkit::stack::faults;

use crate::{
    axis_name, logs_cell, run_past_early_faults, run_stack, Clock, PERIOD_S,
    REALTIME_RPDO_DEADLINE_PERIODS, RPDO_DEADLINE_PERIODS,
};

/// How long the daemon is stopped: well past the DAQ's deadline of the realtime cases.
const STALL_MS: u64 = 60;

/// pneumad SIGSTOPped for [`STALL_MS`] while Running against the realtime emulator: its first
/// cycle after SIGCONT latches `stall` and commands the safe valve; the DAQ meanwhile went safe
/// on its own deadline.
pub(crate) fn run_stall() -> MatrixRow {
    let (run, attempts) = run_past_early_faults("stall", 1000, Some("stall"), |attempt| {
        run_stack(
            &axis_name("stall", attempt as usize),
            Clock::Realtime,
            &[],
            &[],
            REALTIME_RPDO_DEADLINE_PERIODS,
            3.0,
            |_stack, daemon, _emulator| {
                std::thread::sleep(Duration::from_millis(1500));
                testkit::process::signal(daemon, libc::SIGSTOP);
                std::thread::sleep(Duration::from_millis(STALL_MS));
                testkit::process::signal(daemon, libc::SIGCONT);
            },
        )
    });
    let raised = faults(&run.stats);
    let mut problems = Vec::new();
    let first_cycle = raised.first().map(|(_, cycle)| *cycle);
    let at_first: Vec<&str> = raised
        .iter()
        .filter(|(_, cycle)| Some(*cycle) == first_cycle)
        .map(|(name, _)| name.as_str())
        .collect();
    if !at_first.contains(&"stall") {
        problems.push(format!(
            "expected stall in the first faulted cycle, raised {raised:?}"
        ));
    }
    // the first cycle after the stall is the Fault row: cycles from the last row before it
    let check = check_recording(&run.rows);
    let cycles = check.fault_cycle.and_then(|fault| {
        run.rows
            .iter()
            .rev()
            .find(|row| row.cycle < fault)
            .map(|before| fault - before.cycle)
    });
    let bound = 1;
    if cycles.is_none_or(|c| c > bound) {
        problems.push(format!("cycles to safe {cycles:?} vs bound {bound}"));
    }
    let daq_safe = run.plant["safe_state_events"].as_u64().unwrap_or(0);
    if daq_safe == 0 {
        problems.push("the DAQ did not go safe on its own deadline during the stall".into());
    }
    let (logs, logs_ok) = logs_cell(&run, Some("stall"));
    if !logs_ok {
        problems.push("logs incomplete".into());
    }
    let row = MatrixRow {
        fault: format!("daemon stalled {STALL_MS} ms while Running"),
        injection: format!(
            "SIGSTOP to pneumad run --arm 1.5 s in, SIGCONT {STALL_MS} ms later (realtime emulator, RPDO deadline {REALTIME_RPDO_DEADLINE_PERIODS} periods on both sides)"
        ),
        expected: "stall (with daq_emergency: the DAQ's own EMCY 0x8250 in the same cycle)".into(),
        detected: format!(
            "{}; the DAQ went safe on its deadline {daq_safe} time(s){}",
            raised
                .iter()
                .map(|(name, cycle)| format!("{name} @ {cycle}"))
                .collect::<Vec<_>>()
                .join(", "),
            if attempts > 1 {
                format!(" (run {attempts})")
            } else {
                String::new()
            }
        ),
        cycles_to_safe: cycles,
        observed_by: "MCAP: cycles from the last row before the stall to the Fault row with u = 0"
            .into(),
        bound_cycles: Some(bound),
        bound_note: format!(
            "the first cycle after the stall (wake-ups more than daq_rpdo_deadline_periods = {REALTIME_RPDO_DEADLINE_PERIODS} periods apart, {:.0} ms)",
            REALTIME_RPDO_DEADLINE_PERIODS as f64 * PERIOD_S * 1e3
        ),
        logs,
        passed: problems.is_empty(),
        problem: problems.join("; "),
    };
    run.judge(row, Some("stall"))
}

/// `signal` to an armed pneumad (sync-stepped emulator): it stops like SIGTERM, its last RPDO
/// the safe command (enable clear, u = 0), exit 0, no fault.
pub(crate) fn run_stop_signal(name: &str, signal: i32) -> MatrixRow {
    let run = run_stack(
        &axis_name(&name.to_lowercase(), 0),
        Clock::SyncStepped,
        &[],
        &[],
        RPDO_DEADLINE_PERIODS,
        30.0,
        |_stack, daemon, _emulator| {
            std::thread::sleep(Duration::from_millis(1500));
            testkit::process::signal(daemon, signal);
        },
    );
    let raised = faults(&run.stats);
    let opening = run.plant["valve_opening"].as_f64().unwrap_or(f64::NAN);
    let disables = run.plant["rpdo_disables"].as_u64().unwrap_or(0);
    let deadline_safe = run.plant["safe_state_events"].as_u64().unwrap_or(0);
    let mut problems = Vec::new();
    if !run.daemon_exit_ok {
        problems.push("pneumad did not exit 0".to_owned());
    }
    if !raised.is_empty() {
        problems.push(format!("raised {raised:?}"));
    }
    let safe_by_daemon = opening == 0.0 && disables >= 1 && deadline_safe == 0;
    if !safe_by_daemon {
        problems.push(format!(
            "valve_opening {opening}, rpdo_disables {disables}, safe_state_events {deadline_safe}"
        ));
    }
    let (logs, logs_ok) = logs_cell(&run, None);
    if !logs_ok {
        problems.push("recording incomplete".into());
    }
    let row = MatrixRow {
        fault: format!("{name} to the daemon while armed"),
        injection: format!("{name} to pneumad run --arm, 1.5 s in (sync-stepped emulator)"),
        expected: "stop as on SIGTERM: the last RPDO the safe command, exit 0".into(),
        detected: format!(
            "exit 0: {}; emulator: valve_opening {opening}, enable cleared by an RPDO {disables} time(s), RPDO-deadline safe states {deadline_safe}",
            run.daemon_exit_ok
        ),
        cycles_to_safe: safe_by_daemon.then_some(1),
        observed_by: "emulator summary: the valve at 0 by the daemon's enable-clear RPDO, not by the DAQ's deadline".into(),
        bound_cycles: Some(1),
        bound_note: "the shutdown RPDO (one, after a fresh SYNC)".into(),
        logs,
        passed: problems.is_empty(),
        problem: problems.join("; "),
    };
    run.judge(row, None)
}
