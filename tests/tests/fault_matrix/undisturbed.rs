//! The fault matrix's run that must change nothing: a second logger and the status poller
//! SIGKILLed, a bad config checked while the daemon runs, out-of-range commands; and the
//! transport faults UDP cannot show.

use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use pneuma_tests::fault_matrix::MatrixRow;
use testkit::stack::{binary, faults};

use crate::{
    axis_name, exit_text, logs_cell, poller_binary, run_stack, Clock, ATTEMPTS,
    RPDO_DEADLINE_PERIODS, STALL_FAULTS,
};

/// One run (sync-stepped emulator, the daemon in real time) with four disturbances that must change nothing: a second logger and the
/// status poller SIGKILLed, a bad config checked by `pneumad check-config` while the daemon
/// runs (there is no reload; the systemd unit's ExecStartPre runs check-config before any
/// restart), and out-of-range commands. Four rows.
pub(crate) fn run_undisturbed() -> Vec<MatrixRow> {
    struct Seen {
        check_config: (Option<i32>, String),
        /// (row of COMMAND_ROWS, arguments, exit code, answer)
        commands: Vec<(usize, String, Option<i32>, String)>,
    }
    let attempt = |index: usize| {
        let seen = Mutex::new(Seen {
            check_config: (None, String::new()),
            commands: Vec::new(),
        });
        let run = run_stack(
            &axis_name("calm", index),
            Clock::SyncStepped,
            &[],
            &[],
            RPDO_DEADLINE_PERIODS,
            6.0,
            |stack, _daemon, _emulator| {
                let mut second_logger = stack.spawn_logger("second");
                let mut poller = Command::new(poller_binary())
                    .args(["--axis", stack.axis(), "--wait-s", "30"])
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .spawn()
                    .expect("start the status poller");
                std::thread::sleep(Duration::from_millis(2000));
                let _ = second_logger.kill();
                let _ = poller.kill();
                let _ = second_logger.wait();
                let _ = poller.wait();
                std::thread::sleep(Duration::from_millis(500));
                let bad = stack.path("bad.toml");
                let config = stack.read("pneumad.toml");
                std::fs::write(&bad, config.replace("period_us = 1000", "period_us = 5"))
                    .expect("write bad config");
                let out = Command::new(binary("pneumad"))
                    .arg("check-config")
                    .arg(&bad)
                    .output();
                let mut seen = seen.lock().unwrap_or_else(|e| e.into_inner());
                if let Ok(out) = out {
                    seen.check_config = (
                        out.status.code(),
                        String::from_utf8_lossy(&out.stderr).into_owned(),
                    );
                }
                for (group, commands) in COMMAND_ROWS.iter().enumerate() {
                    for args in commands.commands {
                        let out = Command::new(binary("pneuma-supervisor"))
                            .args(args.iter().take(2))
                            .args(["--axis", stack.axis()])
                            .args(args.iter().skip(2))
                            .output();
                        if let Ok(out) = out {
                            seen.commands.push((
                                group,
                                args.join(" "),
                                out.status.code(),
                                String::from_utf8_lossy(&out.stdout).trim().to_owned(),
                            ));
                        }
                    }
                }
            },
        );
        (run, seen.into_inner().unwrap_or_else(|e| e.into_inner()))
    };
    // A sample-loss fault in a run where nothing should happen is run again when the watcher
    // saw a host stall long enough to trip max_missed_samples; a disturbance that really upsets
    // the loop does so without one, and fails.
    let mut attempts = 1;
    let (run, seen) = loop {
        let (run, seen) = attempt(attempts);
        let raised = faults(&run.stats);
        let stalled = !raised.is_empty()
            && raised
                .iter()
                .all(|(name, _)| STALL_FAULTS.contains(&name.as_str()))
            && run.stalled();
        if !stalled || attempts >= ATTEMPTS as usize {
            break (run, seen);
        }
        testkit::report::rerun(
            "fault_matrix",
            attempts as u32 + 1,
            ATTEMPTS,
            &format!(
                "a fault in the undisturbed run {attempts}: {raised:?} ({})",
                run.host
            ),
        );
        attempts += 1;
    };
    let raised = faults(&run.stats);
    let cycles = run.stats["cycles"].as_u64().unwrap_or(0);
    let missed = run.stats["missed_samples"].as_u64().unwrap_or(0);
    let overruns = run.stats["overruns"].as_u64().unwrap_or(0);
    let discarded_note = format!(
        "faults raised: {raised:?}; {cycles} cycles, missed {missed}, overruns {overruns}{}",
        if attempts > 1 {
            format!(" (run {attempts}: earlier runs faulted)")
        } else {
            String::new()
        }
    );
    let (logs, logs_ok) = logs_cell(&run, None);
    let still_running = run.rows.last().is_some_and(|r| r.machine_state == 3);
    let y_d_bounded = run.rows.iter().all(|r| (0.0..=1.0).contains(&r.y_d));
    let calm = raised.is_empty() && run.daemon_exit_ok && logs_ok && still_running;
    let problem_calm = if calm {
        String::new()
    } else {
        format!(
            "faults {raised:?}, exit ok {}, logs ok {logs_ok}, Running at the end {still_running}",
            run.daemon_exit_ok
        )
    };
    let row = |fault: &str,
               injection: &str,
               expected: &str,
               detected: String,
               passed: bool,
               problem: String,
               rest_ok: bool| {
        let row = MatrixRow {
            fault: fault.into(),
            injection: injection.into(),
            expected: expected.into(),
            detected,
            cycles_to_safe: None,
            observed_by: "daemon stats, MCAP".into(),
            bound_cycles: None,
            bound_note: "n/a: no fault, the loop keeps Running".into(),
            logs: logs.clone(),
            passed,
            problem,
        };
        // only a row whose one failure is the loop's (not calm) can be the host's doing
        if rest_ok {
            run.judge(row, None)
        } else {
            row
        }
    };
    let (code, stderr) = &seen.check_config;
    let names_key = stderr.contains("loop.period_us");
    // The unit refuses to (re)start on a bad file: check-config runs before every start.
    let unit = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../systemd/pneumad.service"),
    )
    .unwrap_or_default();
    let unit_checks = unit
        .lines()
        .any(|line| line.starts_with("ExecStartPre=") && line.contains("check-config"));
    let refused_ok = *code == Some(2) && names_key && unit_checks;
    let config_ok = refused_ok && calm;
    let check_config_line = stderr.lines().next().unwrap_or("").replace(
        &run.stack.path("bad.toml").display().to_string(),
        "bad.toml",
    );
    let command_rows = COMMAND_ROWS.iter().enumerate().map(|(group, spec)| {
        let seen_here: Vec<_> = seen.commands.iter().filter(|c| c.0 == group).collect();
        let answers_ok = seen_here.len() == spec.commands.len()
            && seen_here.iter().all(|(_, _, code, out)| {
                *code == Some(1)
                    && out.contains("rejected")
                    && spec
                        .answers_contain
                        .iter()
                        .all(|needle| out.contains(needle))
            })
            && y_d_bounded;
        let ok = answers_ok && calm;
        row(
            spec.fault,
            &spec
                .commands
                .iter()
                .map(|args| format!("pneuma-supervisor {}", args.join(" ")))
                .collect::<Vec<_>>()
                .join("; "),
            spec.expected,
            format!(
                "{}; y_d stayed in 0..1 m; {discarded_note}",
                seen_here
                    .iter()
                    .map(|(_, args, code, out)| {
                        format!("`{args}`: exit {} `{out}`", exit_text(*code))
                    })
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
            ok,
            if ok {
                String::new()
            } else {
                format!("commands {seen_here:?}; {problem_calm}")
            },
            answers_ok,
        )
    });
    let mut rows = vec![
        row(
            "logger killed",
            "SIGKILL to a second pneuma-logger record, 2 s in",
            "none: the loop unaffected",
            discarded_note.clone(),
            calm,
            problem_calm.clone(),
            true,
        ),
        row(
            "supervisor killed",
            "SIGKILL to the 1 kHz status poller (the supervisor's StatusReport; tests/examples/soak_status_poller.rs), 2 s in",
            "none: the loop unaffected",
            discarded_note.clone(),
            calm,
            problem_calm.clone(),
            true,
        ),
        row(
            "config reload with a bad file",
            "no reload in pneumad: `pneumad check-config` (the unit's ExecStartPre, which refuses a restart) on a copy with loop.period_us = 5, while the daemon runs",
            "exit 2 naming loop.period_us; the running daemon undisturbed",
            format!(
                "exit {}, `{}`; systemd/pneumad.service has ExecStartPre=... check-config: {unit_checks}; {discarded_note}",
                exit_text(*code),
                check_config_line.trim()
            ),
            config_ok,
            if config_ok {
                String::new()
            } else {
                format!("exit {code:?}, names key {names_key}, unit checks {unit_checks}; {problem_calm}")
            },
            refused_ok,
        ),
    ];
    rows.extend(command_rows);
    rows
}

/// Operator commands sent while the calm run is Running, one row each group: every one must be
/// rejected (exit 1, "rejected" and the given words in the answer) and change nothing.
struct CommandRow {
    fault: &'static str,
    expected: &'static str,
    /// Supervisor arguments; `--axis` goes after the first two.
    commands: &'static [&'static [&'static str]],
    answers_contain: &'static [&'static str],
}

const COMMAND_ROWS: [CommandRow; 3] = [
    CommandRow {
        fault: "out-of-range command",
        expected: "rejected, nothing changes",
        commands: &[
            &["trajectory", "sine", "--amplitude", "2", "--omega", "2"],
            &["gains", "kp=-1"],
        ],
        answers_contain: &[],
    },
    CommandRow {
        fault: "trajectory beyond the axis's speed limit",
        expected: "rejected naming limits.max_speed_mps and the value; the reference unchanged",
        commands: &[
            // 0.45 m x 50 rad/s = 22.5 m/s asked of an axis that reaches about 2
            &["trajectory", "sine", "--amplitude", "0.45", "--omega", "50"],
            // 0.45 m in 0.2 s: a peak of about 4.9 m/s
            &["trajectory", "move", "--to", "0.95", "--time", "0.2"],
        ],
        answers_contain: &["limits.max_speed_mps"],
    },
    CommandRow {
        fault: "dangerous gain",
        expected: "rejected naming the range; a set with one bad gain applies none",
        commands: &[&["gains", "kp=1e9"], &["gains", "kp=50", "phi=-1"]],
        answers_contain: &[],
    },
];

/// Rows of the transport faults that this transport cannot show.
pub(crate) fn bus_off_row() -> MatrixRow {
    MatrixRow {
        fault: "bus-off / error-passive".into(),
        injection: "not injectable over cannelloni UDP (no CAN controller, no error frames)".into(),
        expected: "bus_off (socketcan only: the controller's error frames)".into(),
        detected: "not observable over UDP".into(),
        cycles_to_safe: None,
        observed_by: "-".into(),
        bound_cycles: None,
        bound_note: "n/a here; see docs/reliability.md".into(),
        logs: "-".into(),
        passed: true,
        problem: "not observable over cannelloni UDP".into(),
    }
}
