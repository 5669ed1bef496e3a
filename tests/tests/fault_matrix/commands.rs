//! The fault matrix's operator-edge rows: trajectory commands repeated while the position
//! sensor is stuck (following-error supervision must not restart with them), and a flood of
//! commands from several clients while systemd's watchdog must keep getting its pings.

use std::os::unix::net::UnixDatagram;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use pneuma_tests::fault_matrix::{
    first_following_error_cycle, parse_plant_trace, periods_to_safe_valve, MatrixRow,
};
use shm_schema::{AdaptationMode, AxisName, ClientNode, Command};
use testkit::stack::{binary, faults, Stack};

use crate::{
    axis_name, logs_cell, run_on_stack, run_stack, Clock, INJECT_S, MAX_FOLLOWING_ERROR_M,
    PERIOD_S, RPDO_DEADLINE_PERIODS,
};

/// The supervisor's trajectory of the row (inside every limit: a peak of about 1.3 m/s), sent
/// again and again: each one starts a new move from the present reference, so the reference
/// keeps heading for 0.3 m while the reading stays stuck near the top of the paper sine (0.9 m
/// at 1 s). The second command comes 0.85 s in: a grace restarted by it would hold supervision
/// off until 1.35 s; the fault comes within the bound of the condition instead.
const MOVE: [&str; 5] = ["move", "--to", "0.3", "--time", "1"];
/// Commands: the first at 0.6 s, then every 0.25 s.
const COMMANDS: u32 = 10;

/// The position sensor stuck at 1 s while an operator sends the same trajectory every 0.25 s
/// (from 0.6 s, wall time of the sync-stepped co-simulation): each is accepted until the fault
/// and starts bumplessly, and `following_error` still latches within its bound, counted from
/// the arm (a command that restarted the grace would hold it off for as long as they come).
pub(crate) fn run_repeated_trajectories_stuck_sensor() -> MatrixRow {
    let spec = format!("stuck-sensor:position@{INJECT_S}s");
    let accepted = AtomicU64::new(0);
    let sent = AtomicU64::new(0);
    let run = run_stack(
        &axis_name("trajrepeat", 0),
        Clock::SyncStepped,
        std::slice::from_ref(&spec),
        &[],
        RPDO_DEADLINE_PERIODS,
        4.0,
        |stack, _daemon, _emulator| {
            std::thread::sleep(Duration::from_millis(600));
            for _ in 0..COMMANDS {
                let out = std::process::Command::new(binary("pneuma-supervisor"))
                    .args(["trajectory", MOVE[0], "--axis", stack.axis()])
                    .args(&MOVE[1..])
                    .output();
                sent.fetch_add(1, Ordering::Relaxed);
                if out.is_ok_and(|out| out.status.success()) {
                    accepted.fetch_add(1, Ordering::Relaxed);
                }
                std::thread::sleep(Duration::from_millis(250));
            }
        },
    );
    let inject_cycle = (INJECT_S / PERIOD_S).round() as u64;
    let raised = faults(&run.stats);
    let mut problems = Vec::new();
    if raised.first().map(|(name, _)| name.as_str()) != Some("following_error") {
        problems.push(format!("expected following_error first, raised {raised:?}"));
    }
    let (sent, accepted) = (sent.into_inner(), accepted.into_inner());
    if accepted == 0 {
        problems.push(format!("no trajectory command accepted of {sent}"));
    }
    let trace = parse_plant_trace(&run.stack.read("trace.csv")).unwrap_or_default();
    let cycles = periods_to_safe_valve(&trace, INJECT_S, PERIOD_S);
    let condition =
        first_following_error_cycle(&run.rows, inject_cycle, MAX_FOLLOWING_ERROR_M, PERIOD_S);
    let bound = condition.map(|cycle| cycle - inject_cycle + 1);
    match (cycles, bound) {
        (Some(cycles), Some(bound)) if cycles <= bound => {}
        (cycles, bound) => problems.push(format!("cycles to safe {cycles:?} vs bound {bound:?}")),
    }
    let (logs, logs_ok) = logs_cell(&run, Some("following_error"));
    if !logs_ok {
        problems.push("logs incomplete".into());
    }
    let row = MatrixRow {
        fault: "position sensor stuck while trajectory commands keep coming".into(),
        injection: format!(
            "pneuma-plant serve --fault {spec}; `pneuma-supervisor trajectory {}` every 0.25 s from 0.6 s",
            MOVE.join(" ")
        ),
        expected: "following_error: the grace runs from the arm, no command restarts it".into(),
        detected: format!(
            "{} ({accepted} of {sent} commands accepted, the rest refused in Fault)",
            raised
                .iter()
                .map(|(name, cycle)| format!("{name} @ {cycle}"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        cycles_to_safe: cycles,
        observed_by: "emulator trace: first SYNC after which the applied opening is 0".into(),
        bound_cycles: bound,
        bound_note: match condition {
            Some(cycle) => format!(
                "first cycle with abs(y - y_d) > {MAX_FOLLOWING_ERROR_M} m in the MCAP ({cycle}) + 1"
            ),
            None => "the condition never held in the MCAP".into(),
        },
        logs,
        passed: problems.is_empty(),
        problem: problems.join("; "),
    };
    run.judge(row, Some("following_error"))
}

/// systemd's watchdog interval of the flood row, us; pneumad pings every half of it.
const WATCHDOG_USEC: u64 = 200_000;
/// Clients flooding and how long.
const FLOOD_CLIENTS: usize = 4;
const FLOOD_S: f64 = 2.0;

/// Four shm clients keep requests in flight back to back for 2 s while Running (an arm, which
/// Running refuses, and "adaptation on", which changes nothing): sample draining, the MCAP and
/// WATCHDOG=1 must go on as without them, and the loop keeps Running. systemd would abort
/// the daemon after `WATCHDOG_USEC` without a ping.
pub(crate) fn run_command_flood() -> MatrixRow {
    let stack = Stack::udp(&axis_name("flood", 0));
    let socket_path = stack.path("notify.sock");
    let socket = UnixDatagram::bind(&socket_path).expect("bind the notify socket");
    let _ = socket.set_read_timeout(Some(Duration::from_millis(20)));
    let pings: Arc<Mutex<Vec<Instant>>> = Arc::default();
    let stop_listening = Arc::new(AtomicBool::new(false));
    let listener = {
        let (pings, stop_listening) = (Arc::clone(&pings), Arc::clone(&stop_listening));
        std::thread::spawn(move || {
            let mut buffer = [0u8; 512];
            while !stop_listening.load(Ordering::Relaxed) {
                if let Ok(n) = socket.recv(&mut buffer) {
                    if String::from_utf8_lossy(&buffer[..n]).contains("WATCHDOG=1") {
                        pings
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .push(Instant::now());
                    }
                }
            }
        })
    };
    let answered = AtomicU64::new(0);
    let window: Mutex<Option<(Instant, Instant)>> = Mutex::new(None);
    let axis = stack.axis().to_owned();
    let run = run_on_stack(
        stack,
        Clock::SyncStepped,
        &[],
        &[],
        RPDO_DEADLINE_PERIODS,
        4.0,
        &[
            ("NOTIFY_SOCKET", socket_path.display().to_string()),
            ("WATCHDOG_USEC", WATCHDOG_USEC.to_string()),
        ],
        |_stack, _daemon, _emulator| {
            std::thread::sleep(Duration::from_millis(1000));
            let start = Instant::now();
            std::thread::scope(|scope| {
                for client in 0..FLOOD_CLIENTS {
                    let (axis, answered) = (&axis, &answered);
                    scope.spawn(move || {
                        let Ok(axis) = AxisName::new(axis) else {
                            return;
                        };
                        let Ok(node) = ClientNode::new(&axis, &format!("flood{client}")) else {
                            return;
                        };
                        let Ok(mut commands) = node.open_commands() else {
                            return;
                        };
                        let command = if client % 2 == 0 {
                            Command::Arm
                        } else {
                            Command::Adaptation(AdaptationMode::On)
                        };
                        while start.elapsed().as_secs_f64() < FLOOD_S {
                            if commands.send(&command, Duration::from_millis(500)).is_ok() {
                                answered.fetch_add(1, Ordering::Relaxed);
                            }
                        }
                    });
                }
            });
            *window.lock().unwrap_or_else(|e| e.into_inner()) = Some((start, Instant::now()));
        },
    );
    stop_listening.store(true, Ordering::Relaxed);
    let _ = listener.join();
    let pings = pings.lock().unwrap_or_else(|e| e.into_inner()).clone();
    let answered = answered.into_inner();
    let (start, end) = window
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .unwrap_or_else(|| (Instant::now(), Instant::now()));
    // the longest time without a ping across the flood window (from the ping before it to
    // the one after it)
    let before = pings.iter().rev().find(|t| **t <= start).copied();
    let after = pings.iter().find(|t| **t >= end).copied();
    let during: Vec<Instant> = pings
        .iter()
        .copied()
        .filter(|t| *t > start && *t < end)
        .collect();
    let mut marks: Vec<Instant> = before.into_iter().chain(during.iter().copied()).collect();
    marks.extend(after);
    let longest_gap_ms = marks
        .windows(2)
        .map(|pair| (pair[1] - pair[0]).as_secs_f64() * 1e3)
        .fold(0.0, f64::max);
    let raised = faults(&run.stats);
    let mut problems = Vec::new();
    if before.is_none() || after.is_none() || during.is_empty() {
        problems.push(format!(
            "pings around the flood: before {}, during {}, after {}",
            before.is_some(),
            during.len(),
            after.is_some()
        ));
    }
    let limit_ms = WATCHDOG_USEC as f64 / 1e3;
    // a host stall can delay a ping by as long as it lasts: only what it does not explain counts
    let explained_ms = limit_ms / 2.0 + run.host.longest_us / 1e3;
    if longest_gap_ms > limit_ms && longest_gap_ms > explained_ms {
        problems.push(format!(
            "{longest_gap_ms:.0} ms without WATCHDOG=1 (systemd aborts after {limit_ms:.0} ms)"
        ));
    }
    if !raised.is_empty() {
        problems.push(format!("raised {raised:?}"));
    }
    if answered < 100 {
        problems.push(format!("only {answered} requests answered"));
    }
    let (logs, logs_ok) = logs_cell(&run, None);
    if !logs_ok {
        problems.push("recording incomplete".into());
    }
    let still_running = run.rows.last().is_some_and(|r| r.machine_state == 3);
    if !still_running || !run.daemon_exit_ok {
        problems.push(format!(
            "Running at the end {still_running}, exit ok {}",
            run.daemon_exit_ok
        ));
    }
    let row = MatrixRow {
        fault: "command flood while Running".into(),
        injection: format!(
            "{FLOOD_CLIENTS} shm command clients back to back for {FLOOD_S} s (arm, adaptation on), systemd watchdog {limit_ms:.0} ms"
        ),
        expected: "none: samples drained, MCAP gap-free, WATCHDOG=1 on time".into(),
        detected: format!(
            "{answered} requests answered; {} pings during the flood, longest gap {longest_gap_ms:.0} ms (pinged every {:.0} ms); faults {raised:?}",
            during.len(),
            limit_ms / 2.0
        ),
        cycles_to_safe: None,
        observed_by: "the notify socket's WATCHDOG=1 times, daemon stats, MCAP".into(),
        bound_cycles: None,
        bound_note: format!("n/a: no fault; the watchdog's bound is {limit_ms:.0} ms"),
        logs,
        passed: problems.is_empty(),
        problem: problems.join("; "),
    };
    run.judge(row, None)
}
