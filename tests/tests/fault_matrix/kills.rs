//! The fault matrix's kills: the emulator (DAQ) SIGKILLed mid-run, the daemon SIGKILLed while
//! armed (with a UDP tap timing the DAQ's own RPDO deadline).

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use io_drivers::cannelloni::{validate_udp_packet, UdpFrames};
use pneuma_tests::fault_matrix::{check_recording, last_valid_sample_before, MatrixRow};
use testkit::stack::{faults, stop, Stack};

use crate::{
    axis_name, daemon_config, logs_cell, recording, run_past_early_faults, run_stack,
    spawn_emulator, Clock, ATTEMPTS, MAX_MISSED, NODE_ID, PERIOD_S, REALTIME_RPDO_DEADLINE_PERIODS,
    RPDO_DEADLINE_PERIODS, WALL_CLOCK_ALLOWANCE_PERIODS,
};

/// The emulator SIGKILLed mid-run (sync-stepped): the daemon loses its samples.
pub(crate) fn run_emulator_kill() -> MatrixRow {
    // the kill comes 1.8 s after the daemon's start, past cycle 1000
    let (run, attempts) =
        run_past_early_faults("emulator kill", 1000, Some("sensor_timeout"), |attempt| {
            run_stack(
                &axis_name("emukill", attempt as usize),
                Clock::SyncStepped,
                &[],
                &[],
                RPDO_DEADLINE_PERIODS,
                3.0,
                |_stack, _daemon, emulator| {
                    std::thread::sleep(Duration::from_millis(1800));
                    let _ = emulator.kill();
                    let _ = emulator.wait();
                },
            )
        });
    let raised = faults(&run.stats);
    let mut problems = Vec::new();
    let check = check_recording(&run.rows);
    let first = raised.first().cloned();
    if first.as_ref().map(|(n, _)| n.as_str()) != Some("sensor_timeout") {
        problems.push(format!("expected sensor_timeout first, raised {raised:?}"));
    }
    // The kill lands between two cycles: count from the last valid sample before the Fault.
    let cycles = check
        .fault_cycle
        .and_then(|fault| last_valid_sample_before(&run.rows, fault).map(|last| fault - last - 1));
    let bound = MAX_MISSED + 1;
    if cycles.is_none_or(|c| c > bound) {
        problems.push(format!("cycles to safe {cycles:?} vs bound {bound}"));
    }
    let (logs, logs_ok) = logs_cell(&run, Some("sensor_timeout"));
    if !logs_ok {
        problems.push("logs incomplete".into());
    }
    let row = MatrixRow {
        fault: "emulator (DAQ) killed".into(),
        injection: "SIGKILL to pneuma-plant serve (sync-stepped) 1.8 s after the daemon's start".into(),
        expected: "sensor_timeout (then heartbeat_lost)".into(),
        detected: format!(
            "{}{}",
            raised.iter().map(|(n, c)| format!("{n} @ {c}")).collect::<Vec<_>>().join(", "),
            if attempts > 1 { format!(" (run {attempts})") } else { String::new() }
        ),
        cycles_to_safe: cycles,
        observed_by: "MCAP: cycles from the last valid sample to the first Fault sample with u = 0 (the DAQ is gone: the safe RPDO is the daemon's)".into(),
        bound_cycles: Some(bound),
        bound_note: format!("max_missed_samples + 1 = {MAX_MISSED} + 1"),
        logs,
        passed: problems.is_empty(),
        problem: problems.join("; "),
    };
    run.judge(row, Some("sensor_timeout"))
}

/// A UDP tap between daemon and emulator: forwards both ways and timestamps the daemon's
/// last RPDO1 and the DAQ's first EMCY 0x8250 (RPDO deadline: valve safe) after `armed_kill`.
struct Tap {
    last_rpdo: Mutex<Option<Instant>>,
    safe_emcy: Mutex<Option<Instant>>,
    stop: AtomicBool,
}

fn run_tap(socket: UdpSocket, daemon_port: u16, emulator_port: u16, tap: Arc<Tap>) {
    // The daemon and the DAQ run SCHED_FIFO (80, 70) on 2 CPUs: a normal-priority tap would be
    // starved and lose their frames. Ask for 75; refused (not root), it runs as it can.
    let param = libc::sched_param { sched_priority: 75 };
    // SAFETY: setting the scheduling policy of the calling thread with a valid parameter.
    let refused =
        unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if refused != 0 {
        eprintln!("fault matrix: the UDP tap runs without SCHED_FIFO (error {refused})");
    }
    let _ = socket.set_read_timeout(Some(Duration::from_millis(20)));
    let mut buffer = [0u8; 2048];
    while !tap.stop.load(Ordering::SeqCst) {
        let Ok((len, from)) = socket.recv_from(&mut buffer) else {
            continue;
        };
        let now = Instant::now();
        let packet = &buffer[..len];
        let (to, from_daemon) = if from.port() == daemon_port {
            (emulator_port, true)
        } else {
            (daemon_port, false)
        };
        if let Ok(header) = validate_udp_packet(packet) {
            for frame in UdpFrames::new(packet, header) {
                if from_daemon && frame.id() == 0x200 + NODE_ID {
                    *tap.last_rpdo.lock().unwrap_or_else(|e| e.into_inner()) = Some(now);
                }
                if !from_daemon
                    && frame.id() == 0x80 + NODE_ID
                    && frame.data().starts_with(&[0x50, 0x82])
                {
                    let mut safe = tap.safe_emcy.lock().unwrap_or_else(|e| e.into_inner());
                    if safe.is_none() {
                        *safe = Some(now);
                    }
                }
            }
        }
        let _ = socket.send_to(packet, ("127.0.0.1", to));
    }
}

/// pneumad SIGKILLed while armed (realtime emulator): the DAQ's RPDO deadline makes it safe.
pub(crate) fn run_daemon_kill() -> MatrixRow {
    let mut last_problem = String::new();
    for attempt in 1..=ATTEMPTS {
        let stack = Stack::udp_tapped(&axis_name("dkill", attempt as usize));
        let ports = stack.ports().expect("a UDP stack");
        let tap_port = ports.tap.expect("tapped");
        let tap = Arc::new(Tap {
            last_rpdo: Mutex::new(None),
            safe_emcy: Mutex::new(None),
            stop: AtomicBool::new(false),
        });
        let socket = UdpSocket::bind(("127.0.0.1", tap_port)).expect("bind the tap");
        let tap_thread = {
            let tap = Arc::clone(&tap);
            let (daemon_port, emulator_port) = (ports.daemon, ports.emulator);
            std::thread::spawn(move || run_tap(socket, daemon_port, emulator_port, tap))
        };
        let config = daemon_config(&stack, Clock::Realtime, &[], REALTIME_RPDO_DEADLINE_PERIODS);
        let emulator = spawn_emulator(&stack, Clock::Realtime, &[], REALTIME_RPDO_DEADLINE_PERIODS);
        let logger = stack.spawn_logger("run");
        std::thread::sleep(Duration::from_millis(200));
        let mut daemon = stack.daemon(&config).duration_s(30.0).spawn();
        std::thread::sleep(Duration::from_millis(2000));
        let safe_before_kill = tap
            .safe_emcy
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .is_some();
        let _ = daemon.kill();
        let _ = daemon.wait();
        std::thread::sleep(Duration::from_millis(500));
        tap.stop.store(true, Ordering::SeqCst);
        let _ = tap_thread.join();
        stop(logger, libc::SIGINT);
        stop(emulator, libc::SIGTERM);
        let plant = stack.read_json("plant.json");
        let logger_summary = stack.read_json("run.json");
        let rows = recording(&stack, "run");
        let last_rpdo = *tap.last_rpdo.lock().unwrap_or_else(|e| e.into_inner());
        let safe = *tap.safe_emcy.lock().unwrap_or_else(|e| e.into_inner());
        if safe_before_kill {
            last_problem = "the DAQ went safe before the kill (VM stall)".into();
            if attempt < ATTEMPTS {
                testkit::report::rerun(
                    "fault_matrix",
                    attempt + 1,
                    ATTEMPTS,
                    &format!("daemon kill: {last_problem}"),
                );
            }
            continue;
        }
        let periods = match (last_rpdo, safe) {
            (Some(rpdo), Some(safe)) => {
                Some(safe.saturating_duration_since(rpdo).as_secs_f64() / PERIOD_S)
            }
            _ => None,
        };
        let safe_events = plant["safe_state_events"].as_u64().unwrap_or(0);
        let opening = plant["valve_opening"].as_f64().unwrap_or(f64::NAN);
        let bound = REALTIME_RPDO_DEADLINE_PERIODS + 1;
        let mut problems = Vec::new();
        if safe_events != 1 || opening != 0.0 {
            problems.push(format!(
                "safe_state_events {safe_events}, valve_opening {opening}"
            ));
        }
        let cycles = periods.map(|p| p.round() as u64);
        if cycles.is_none_or(|c| c > bound + WALL_CLOCK_ALLOWANCE_PERIODS) {
            problems.push(format!("EMCY 0x8250 {periods:?} periods after the last RPDO (bound {bound} + {WALL_CLOCK_ALLOWANCE_PERIODS})"));
        }
        let check = check_recording(&rows);
        let gaps = logger_summary["gaps"]["gaps"].as_u64().unwrap_or(u64::MAX);
        if rows.is_empty() || check.missing_before_fault != 0 || gaps != 0 {
            problems.push("recording incomplete".into());
        }
        return MatrixRow {
            fault: "daemon killed while armed".into(),
            injection: "SIGKILL to pneumad run --arm, 2 s in (realtime emulator)".into(),
            expected: "DAQ: RPDO deadline -> safe state, EMCY 0x8250".into(),
            detected: format!(
                "safe_state_events {safe_events}, valve_opening {opening}; EMCY {:.1} periods after the last RPDO{}",
                periods.unwrap_or(f64::NAN),
                if attempt > 1 { format!(" (run {attempt})") } else { String::new() }
            ),
            cycles_to_safe: cycles,
            observed_by: "UDP tap between the two: last RPDO1 -> EMCY 0x8250 (wall time / T)".into(),
            bound_cycles: Some(bound),
            bound_note: format!(
                "rpdo_deadline_periods + 1 = {REALTIME_RPDO_DEADLINE_PERIODS} + 1; asserted with {WALL_CLOCK_ALLOWANCE_PERIODS} periods of VM-stall allowance (wall clock)"
            ),
            logs: format!(
                "MCAP cycles {}..{} gap-free up to the kill ({gaps} gaps); no fault event (the daemon is gone); the emulator's summary has the safe-state event",
                check.first_cycle, check.last_cycle
            ),
            passed: problems.is_empty(),
            problem: problems.join("; "),
        };
    }
    MatrixRow {
        fault: "daemon killed while armed".into(),
        injection: "SIGKILL to pneumad run --arm".into(),
        expected: "DAQ: RPDO deadline -> safe state".into(),
        detected: "-".into(),
        cycles_to_safe: None,
        observed_by: "UDP tap".into(),
        bound_cycles: Some(REALTIME_RPDO_DEADLINE_PERIODS + 1),
        bound_note: String::new(),
        logs: String::new(),
        passed: false,
        problem: last_problem,
    }
}
