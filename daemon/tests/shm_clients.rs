//! Shared-memory clients come and go without disturbing the loop: `pneumad run` (a process)
//! against the in-test DAQ, with `pneuma-logger record` and the `pneuma-supervisor watch` TUI
//! attached and SIGKILLed mid-run, then both attached again. The loop keeps cycling (this
//! test's own subscriber sees every cycle number), latches no fault, skips no sizeable share
//! of its deadlines, and the re-attached logger records and the supervisor reports. The share
//! of skipped deadlines is a wall-clock figure: a run that breaks it is rerun only on a host
//! stall the stall watcher saw (`testkit::stall`), and every rerun is printed in the report.

mod common;

use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{scenario_config, Behaviour, Responder};
use shm_schema::{AxisName, ClientNode, MachineState, StateSample, StateSubscriber};

/// A workspace binary (release when built, else debug).
fn workspace_binary(name: &str) -> PathBuf {
    testkit::binaries::workspace_binary(name)
        .unwrap_or_else(|| panic!("{name} not built: run `cargo build --bins` first"))
}

fn kill9_group(child: &mut Child) {
    // SAFETY: kill(2) on the process group of our own child (spawned with process_group(0)).
    unsafe { libc::kill(-(child.id() as i32), libc::SIGKILL) };
    let _ = child.wait();
}

/// Receives for `duration`, checking the cycle numbers are consecutive; returns the samples
/// seen and the last one.
fn follow(
    state: &StateSubscriber,
    duration: Duration,
    last_cycle: &mut Option<u64>,
) -> Vec<StateSample> {
    let mut seen = Vec::new();
    let end = Instant::now() + duration;
    while Instant::now() < end {
        while let Some(sample) = state.receive().unwrap() {
            if let Some(last) = *last_cycle {
                assert_eq!(sample.cycle, last + 1, "gap in the state stream");
            }
            *last_cycle = Some(sample.cycle);
            seen.push(sample);
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    seen
}

/// A run whose skipped deadlines exceed the bound (5 %, or twice the quiet second's share)
/// runs again (noted in the test report) only when the stall watcher saw the machine itself
/// stall for at least this long in it, or saw it starved throughout ([`testkit::stall::HostLoad::explains`]): a host stall delays the loop
/// and every client alike. Without one the failure stands at once: a client slowing the loop
/// down is the regression this test is for.
const HOST_STALL_FOR_RERUN_US: f64 = 5_000.0;

#[test]
fn sigkilled_logger_and_supervisor_leave_the_loop_unaffected_and_reattach() {
    let _serial = common::exclusive();
    const RUNS: u32 = 3;
    const TEST: &str =
        "shm_clients::sigkilled_logger_and_supervisor_leave_the_loop_unaffected_and_reattach";
    for attempt in 1..=RUNS {
        let watcher = testkit::stall::Watcher::start();
        let outcome = clients_come_and_go(attempt);
        let host = watcher.stop_load();
        let Err(problem) = outcome else {
            return;
        };
        let problem = format!("{problem} (run {attempt})");
        if !host.explains(HOST_STALL_FOR_RERUN_US) {
            panic!("{problem} ({host})");
        }
        if attempt == RUNS {
            return testkit::stall::last_attempt_failed(TEST, &problem, &host);
        }
        testkit::report::rerun(TEST, attempt + 1, RUNS, &format!("{problem}; {host}"));
    }
}

/// One run of the test above. Every check panics but the share of skipped deadlines, which
/// is returned as an error for the caller to tell a host stall from a regression.
fn clients_come_and_go(attempt: u32) -> Result<(), String> {
    let (mut config, plant) = scenario_config("paper-vsc-under50-estimated");
    // this shared 2-vCPU VM stalls a whole vCPU for up to ~20 ms now and then (cyclictest's
    // max here): hold through such stalls; the point is what the clients do
    config.loop_.max_missed_samples = 20;
    // max_missed_samples x T must fit the DAQ's RPDO deadline: the responder's (sync-stepped,
    // 3 SYNCs) is kept by the held command, so the bound is stated as 20 periods here
    config.bus.daq_rpdo_deadline_periods = 20;
    config.loop_.max_consecutive_overruns = 50;
    config.shm.enabled = true;
    config.shm.axis = format!("killtest{}r{attempt}", std::process::id());
    let axis = AxisName::new(&config.shm.axis).unwrap();
    let responder = Responder::start(plant, config.loop_.period_s(), 4, Behaviour::default());
    config.bus.address = responder.daemon_address().parse().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let config_path = dir.path().join("pneumad.toml");
    std::fs::write(&config_path, toml::to_string(&config).unwrap()).unwrap();
    let stats_path = dir.path().join("stats.json");
    let daemon = Command::new(env!("CARGO_BIN_EXE_pneumad"))
        .args(["run", "--arm", "--duration", "9", "--config"])
        .arg(&config_path)
        .arg("--stats-json")
        .arg(&stats_path)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();

    let node = {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            if let Ok(node) = ClientNode::new(&axis, "killtest") {
                if node.open_state(4096).is_ok() {
                    break node;
                }
            }
            assert!(
                Instant::now() < deadline,
                "daemon's services did not appear"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    let state = node.open_state(4096).unwrap();
    let mut last_cycle = None;
    // settle into Running, then one quiet second as the baseline
    let deadline = Instant::now() + Duration::from_secs(3);
    while !follow(&state, Duration::from_millis(50), &mut last_cycle)
        .iter()
        .any(|s| s.machine_state() == Some(MachineState::Running))
    {
        assert!(Instant::now() < deadline, "not Running");
    }
    let quiet = follow(&state, Duration::from_secs(1), &mut last_cycle);
    let overruns_at = |samples: &[StateSample]| samples.last().map_or(0, |s| s.overruns);
    let baseline = overruns_at(&quiet) - quiet.first().map_or(0, |s| s.overruns);

    let logger = workspace_binary("pneuma-logger");
    let supervisor = workspace_binary("pneuma-supervisor");
    let mcap1 = dir.path().join("first.mcap");
    let mut first_logger = Command::new(&logger)
        .args(["record", "--axis", axis.as_str(), "--out"])
        .arg(&mcap1)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap();
    // the TUI needs a terminal: `script` gives it one
    let mut first_tui = Command::new("script")
        .args(["-qfec"])
        .arg(format!(
            "{} --axis {} watch",
            supervisor.display(),
            axis.as_str()
        ))
        .arg("/dev/null")
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap();
    let attached = follow(&state, Duration::from_millis(1500), &mut last_cycle);
    kill9_group(&mut first_logger);
    kill9_group(&mut first_tui);
    let after_kill = follow(&state, Duration::from_millis(1500), &mut last_cycle);

    // both attach again
    let mcap2 = dir.path().join("second.mcap");
    let mut second_logger = Command::new(&logger)
        .args([
            "record",
            "--axis",
            axis.as_str(),
            "--duration",
            "1",
            "--out",
        ])
        .arg(&mcap2)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let reattached = follow(&state, Duration::from_millis(1300), &mut last_cycle);
    let logger_status = second_logger.wait().unwrap();
    let status = Command::new(&supervisor)
        .args(["--axis", axis.as_str(), "status", "--json"])
        .output()
        .unwrap();
    let daemon_out = daemon.wait_with_output().unwrap();
    let report = responder.stop();

    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&stats_path).unwrap()).unwrap();
    let during = overruns_at(&reattached) - overruns_at(&quiet);
    eprintln!(
        "overruns: {baseline} in the quiet second, {during} in the 4.3 s with clients coming and \
         going; samples seen {} / {} / {}; daemon faults {}; RPDOs applied {}",
        attached.len(),
        after_kill.len(),
        reattached.len(),
        stats["faults"],
        report.rpdo_applied
    );
    assert!(
        daemon_out.status.success(),
        "{}",
        String::from_utf8_lossy(&daemon_out.stderr)
    );
    assert_eq!(stats["faults"].as_array().map(Vec::len), Some(0), "{stats}");
    for phase in [&attached, &after_kill, &reattached] {
        assert!(
            phase.len() > 1000,
            "the loop slowed down: {} samples",
            phase.len()
        );
        assert!(phase
            .iter()
            .all(|s| s.machine_state() == Some(MachineState::Running)));
    }
    // Overruns are reported above, not compared with the quiet second: on a shared 2-vCPU
    // machine, starting `script`, the TUI and the logger takes CPU from the loop's core, and
    // the count then measures the host's scheduler, not the clients (CI saw 0 vs 13 once).
    // What a client could do to the loop itself - a publisher blocking on a dead subscriber,
    // per-sample work growing with subscribers - shows as a stalled stream (the gap and
    // sample-count checks above), a latched overrun fault (none, above), or overruns in a
    // sizeable share of the cycles, which this bound catches: 5 %, or twice the quiet
    // second's share where the host alone already skips more (a starved host skipped 11 % in
    // the quiet second and 7 % with clients once in CI).
    // (under skip-missed an overrun is a skipped deadline: the deadlines that passed are the
    // cycles run plus those skipped)
    let deadlines_with_clients =
        (attached.len() + after_kill.len() + reattached.len()) as u64 + during;
    let quiet_deadlines = quiet.len() as u64 + baseline;
    let quiet_share = baseline as f64 / quiet_deadlines.max(1) as f64;
    let bound_share = (2.0 * quiet_share).max(0.05);
    let skipped_share = if during as f64 <= bound_share * deadlines_with_clients as f64 {
        Ok(())
    } else {
        Err(format!(
            "{during} deadlines skipped of {deadlines_with_clients} with clients (more than \
             {:.1} %; {baseline} of {quiet_deadlines} in the quiet second)",
            100.0 * bound_share
        ))
    };
    assert!(logger_status.success());
    assert!(std::fs::metadata(&mcap2)
        .map(|m| m.len() > 1000)
        .unwrap_or(false));
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let text = String::from_utf8_lossy(&status.stdout);
    assert!(text.contains("Running"), "{text}");
    skipped_share
}

/// A SIGKILLed daemon leaves its shm resources behind; the next start on the same axis
/// cleans them up and serves the axis (it is not refused as "already served").
#[test]
fn a_restart_after_sigkill_serves_the_same_axis() {
    let _serial = common::exclusive();
    let mut config = pneuma_daemon::DaemonConfig::default();
    config.shm.axis = format!("restart{}", std::process::id());
    config.realtime.lock_memory = false;
    config.realtime.hold_cpu_dma_latency = false;
    let (local, remote) = common::free_ports();
    config.bus.address = format!("cannelloni:127.0.0.1:{local}:127.0.0.1:{remote}")
        .parse()
        .unwrap();
    let axis = AxisName::new(&config.shm.axis).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let config_path = dir.path().join("pneumad.toml");
    std::fs::write(&config_path, toml::to_string(&config).unwrap()).unwrap();
    let start = |duration: &str| {
        Command::new(env!("CARGO_BIN_EXE_pneumad"))
            .args(["run", "--duration", duration, "--config"])
            .arg(&config_path)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let mut first = start("30");
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let served = ClientNode::new(&axis, "restart")
            .and_then(|node| node.open_state(16).map(|s| s.publisher_connected()))
            .unwrap_or(false);
        if served {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "first daemon never served the axis"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    first.kill().unwrap();
    first.wait().unwrap();
    let second = start("0.5").wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(second.status.success(), "restart refused: {stderr}");
    assert!(!stderr.contains("already served"), "{stderr}");
}
