//! The fault matrix (docs/reliability.md): every fault the project claims to survive, injected into
//! the real processes (`pneumad run`, `pneuma-plant serve`, `pneuma-logger record`, the
//! supervisor) on cannelloni UDP loopback with unique ports and shm axes per case; for each:
//! the expected detection, the cycles from the injection until the valve is safe, the
//! documented bound, and what the logs hold afterwards. The test prints the table (markdown),
//! writes it to `target/fault-matrix/table.md`, and fails unless every fault was detected and
//! the valve safe within its bound. `docs/reliability.md` keeps the table and explains it.
//!
//! Run: `cargo build --release --bins && cargo test -p pneuma-tests --test fault_matrix --
//! --nocapture`.
//!
//! Clocks: the emulator runs `--clock sync-stepped` (each SYNC is one plant period, node time j T
//! at SYNC j, so "cycle" counts are exact and the trace's row j is SYNC j) except where the
//! point is wall-clock timing (the daemon killed: the DAQ's own RPDO deadline; clients killed).
//! The daemon runs `catch-up` against the sync-stepped emulator. Tolerances of this shared
//! 2-vCPU VM (it stalls for 20-50 ms now and then): the daemon holds `MAX_MISSED` missing
//! samples and 50 consecutive overruns (defaults 3 and 10); every bound below is computed from
//! the config the case ran with. A case whose run shows a fault before the injection (a stall,
//! not the fault under test) is run again, at most `ATTEMPTS` times, and the table says so.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use io_drivers::cannelloni::{validate_udp_packet, UdpFrames};
use pneuma_tests::binaries::{target_dir, workspace_binary};
use pneuma_tests::fault_matrix::{
    check_recording, first_following_error_cycle, last_valid_sample_before, parse_plant_trace,
    parse_state_csv, periods_to_safe_valve, render_table, MatrixRow, StateRow,
};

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
/// The DAQ's RPDO deadline, periods (the emulator's default).
const RPDO_DEADLINE_PERIODS: u64 = 3;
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

fn binary(name: &str) -> PathBuf {
    workspace_binary(name)
        .unwrap_or_else(|| panic!("{name} not built: run `cargo build --release --bins` first"))
}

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

use testkit::ports::free_udp_port as free_port;

fn signal(child: &Child, signal: i32) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, signal) };
}

fn stop(child: &mut Child, sig: i32) {
    signal(child, sig);
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = child.kill();
    let _ = child.wait();
}

fn read_json(path: &Path) -> serde_json::Value {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|text| serde_json::from_str(&text).ok())
        .unwrap_or(serde_json::Value::Null)
}

/// The faults of the daemon's stats: (name, cycle), in order.
fn faults(stats: &serde_json::Value) -> Vec<(String, u64)> {
    stats["faults"]
        .as_array()
        .map(|faults| {
            faults
                .iter()
                .filter_map(|f| Some((f["fault"].as_str()?.to_owned(), f["cycle"].as_u64()?)))
                .collect()
        })
        .unwrap_or_default()
}

/// Which emulator clock a case runs.
#[derive(Clone, Copy, PartialEq)]
enum Clock {
    SyncStepped,
    Realtime,
}

/// One case's processes and files (in a temp dir, kept when `PNEUMA_FAULT_MATRIX_KEEP` is set).
struct Stack {
    dir: tempfile::TempDir,
    axis: String,
    daemon_port: u16,
    emulator_port: u16,
    /// The port both sides send to (a tap in between), when tapped.
    tap_port: Option<u16>,
}

impl Stack {
    fn new(axis: &str, tapped: bool) -> Self {
        Self {
            dir: {
                let keep = std::env::var_os("PNEUMA_FAULT_MATRIX_KEEP").is_some();
                let dir = tempfile::Builder::new()
                    .prefix(&format!("{axis}-"))
                    .disable_cleanup(keep)
                    .tempdir()
                    .expect("a temp dir");
                if keep {
                    eprintln!(
                        "fault matrix: {axis} keeps its files in {}",
                        dir.path().display()
                    );
                }
                dir
            },
            axis: axis.to_owned(),
            daemon_port: free_port(),
            emulator_port: free_port(),
            tap_port: tapped.then(free_port),
        }
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// The daemon's config: the example (every default) with this case's bus, axis and the
    /// VM tolerances, plus `limits` overrides.
    fn write_daemon_config(&self, clock: Clock, limits: &[(&str, f64)]) -> PathBuf {
        let example = Path::new(env!("CARGO_MANIFEST_DIR")).join("../daemon/pneumad.example.toml");
        let text = std::fs::read_to_string(example).expect("daemon/pneumad.example.toml");
        let mut config: toml::Table = text.parse().expect("the example config parses");
        let remote = self.tap_port.unwrap_or(self.emulator_port);
        let set = |config: &mut toml::Table, section: &str, key: &str, value: toml::Value| {
            if let Some(toml::Value::Table(table)) = config.get_mut(section) {
                table.insert(key.to_owned(), value);
            }
        };
        set(
            &mut config,
            "bus",
            "address",
            format!(
                "cannelloni:127.0.0.1:{}:127.0.0.1:{remote}",
                self.daemon_port
            )
            .into(),
        );
        set(&mut config, "shm", "axis", self.axis.clone().into());
        set(&mut config, "realtime", "lock_memory", false.into());
        set(
            &mut config,
            "realtime",
            "hold_cpu_dma_latency",
            false.into(),
        );
        set(
            &mut config,
            "loop",
            "max_missed_samples",
            (MAX_MISSED as i64).into(),
        );
        set(&mut config, "loop", "max_consecutive_overruns", 50.into());
        if clock == Clock::SyncStepped {
            set(&mut config, "loop", "overrun_policy", "catch-up".into());
            // the emulator's time advances one period per SYNC
            set(&mut config, "bus", "sample_time", "sync-stepped".into());
        }
        for (key, value) in limits {
            set(&mut config, "limits", key, (*value).into());
        }
        let path = self.path("pneumad.toml");
        std::fs::write(&path, toml::to_string(&config).expect("config encodes"))
            .expect("write config");
        path
    }

    fn spawn_emulator(&self, clock: Clock, faults: &[String], rpdo_deadline_periods: u64) -> Child {
        let plant = self.path("plant.toml");
        std::fs::write(&plant, "[daq]\n[daq.realtime]\nlock_memory = false\n")
            .expect("write plant config");
        let remote = self.tap_port.unwrap_or(self.daemon_port);
        let mut command = Command::new(binary("pneuma-plant"));
        command
            .args(["serve", "--seed", "7", "--bus"])
            .arg(format!(
                "cannelloni:127.0.0.1:{}:127.0.0.1:{remote}",
                self.emulator_port
            ))
            .arg("--clock")
            .arg(match clock {
                Clock::SyncStepped => "sync-stepped",
                Clock::Realtime => "realtime",
            })
            .arg("--config")
            .arg(&plant)
            .arg("--rpdo-deadline-periods")
            .arg(rpdo_deadline_periods.to_string())
            .arg("--summary-json")
            .arg(self.path("plant.json"))
            .arg("--trace-csv")
            .arg(self.path("trace.csv"));
        for fault in faults {
            command.arg("--fault").arg(fault);
        }
        command
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(self.path("plant.stderr.log")).expect("log file"))
            .spawn()
            .expect("start pneuma-plant")
    }

    fn spawn_logger(&self, name: &str) -> Child {
        Command::new(binary("pneuma-logger"))
            .args(["record", "--axis", &self.axis, "--wait", "30", "--out"])
            .arg(self.path(&format!("{name}.mcap")))
            .arg("--summary-json")
            .arg(self.path(&format!("{name}.json")))
            .stdout(Stdio::null())
            .stderr(
                std::fs::File::create(self.path(&format!("{name}.stderr.log"))).expect("log file"),
            )
            .spawn()
            .expect("start pneuma-logger")
    }

    fn spawn_daemon(&self, config: &Path, duration_s: f64) -> Child {
        Command::new(binary("pneumad"))
            .args([
                "run",
                "--arm",
                "--duration",
                &duration_s.to_string(),
                "--config",
            ])
            .arg(config)
            .arg("--stats-json")
            .arg(self.path("stats.json"))
            .env("NO_COLOR", "1")
            .env("RUST_LOG", "info,iceoryx2_bb_loggers=error")
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(self.path("pneumad.stderr.log")).expect("log file"))
            .spawn()
            .expect("start pneumad")
    }

    /// The recording as state rows (`pneuma-logger export`), empty when it cannot be read.
    fn recording(&self, name: &str) -> Vec<StateRow> {
        let csv = self.path(&format!("{name}.csv"));
        let exported = Command::new(binary("pneuma-logger"))
            .args(["export", "--csv"])
            .arg(&csv)
            .arg(self.path(&format!("{name}.mcap")))
            .output()
            .map(|out| out.status.success())
            .unwrap_or(false);
        if !exported {
            return Vec::new();
        }
        std::fs::read_to_string(&csv)
            .ok()
            .and_then(|text| parse_state_csv(&text).ok())
            .unwrap_or_default()
    }

    fn daemon_log(&self) -> String {
        std::fs::read_to_string(self.path("pneumad.stderr.log")).unwrap_or_default()
    }
}

/// What one run of the stack left behind.
struct Run {
    stack: Stack,
    stats: serde_json::Value,
    plant: serde_json::Value,
    logger: serde_json::Value,
    rows: Vec<StateRow>,
    daemon_exit_ok: bool,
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
    let stack = Stack::new(axis, false);
    let config = stack.write_daemon_config(clock, limits);
    let mut emulator = stack.spawn_emulator(clock, faults, rpdo_deadline_periods);
    let mut logger = stack.spawn_logger("run");
    std::thread::sleep(Duration::from_millis(200));
    let mut daemon = stack.spawn_daemon(&config, duration_s);
    during(&stack, &mut daemon, &mut emulator);
    let deadline = Instant::now() + Duration::from_secs_f64(duration_s + 30.0);
    let daemon_exit_ok = loop {
        match daemon.try_wait() {
            Ok(Some(status)) => break status.success(),
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
            _ => {
                stop(&mut daemon, libc::SIGTERM);
                break false;
            }
        }
    };
    stop(&mut logger, libc::SIGINT);
    stop(&mut emulator, libc::SIGTERM);
    let rows = stack.recording("run");
    Run {
        stats: read_json(&stack.path("stats.json")),
        plant: read_json(&stack.path("plant.json")),
        logger: read_json(&stack.path("run.json")),
        rows,
        daemon_exit_ok,
        stack,
    }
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
    if let Some(flag) = expected_flag {
        let line = format!("fault: {flag}");
        let has_line = log.contains(&line);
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

/// An emulator `--fault SPEC` at node time INJECT_S, sync-stepped.
struct SpecCase {
    fault: &'static str,
    spec: &'static str,
    expected: &'static str,
    /// Extra `[limits]` of the daemon.
    limits: &'static [(&'static str, f64)],
    /// The documented bound, cycles from the injection, and its source; None: computed from
    /// the recording (following error).
    bound: Option<(u64, String)>,
    duration_s: f64,
}

fn spec_cases() -> Vec<SpecCase> {
    let m = MAX_MISSED;
    let timeout = |what: &str| Some((m + 1, format!("max_missed_samples + 1 = {m} + 1; {what}")));
    let heartbeat_bound = HEARTBEAT_TIMEOUT_MS * 1000 / (PERIOD_S * 1e6) as u64 + 1;
    vec![
        SpecCase {
            fault: "TPDOs lost",
            spec: "drop-tpdo:1",
            expected: "sensor_timeout",
            limits: &[],
            bound: timeout("every sample missing"),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "TPDOs late (beyond the in-cycle deadline 0.4 T)",
            spec: "delay-tpdo:700us",
            expected: "e2e_error",
            limits: &[],
            bound: timeout("each sample misses its deadline and arrives in the next cycle with a stale counter"),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "TPDO CRC corrupted",
            spec: "corrupt-crc",
            expected: "e2e_error",
            limits: &[],
            bound: timeout("each sample fails E2E"),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "TPDO counter frozen",
            spec: "freeze-counter",
            expected: "e2e_error",
            limits: &[],
            bound: timeout("each sample fails E2E (stale counter)"),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "DAQ silent (sends nothing)",
            spec: "silent",
            expected: "sensor_timeout",
            limits: &[],
            bound: timeout("no sample"),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "DAQ silent after a time",
            spec: "silent-after:1s",
            expected: "sensor_timeout",
            limits: &[],
            bound: timeout("no sample"),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "DAQ heartbeat stops",
            spec: "no-heartbeat",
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
            expected: "daq_emergency",
            limits: &[],
            bound: Some((2, "the EMCY is read in the next cycle's receive, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "sensor out of range: p1 offset +4 bar (reads about 8.6 bar; limits.max_pressure_pa = 8 bar)",
            spec: "offset-sensor:p1:400000",
            expected: "pressure_limit",
            limits: &[("max_pressure_pa", 800_000.0)],
            bound: Some((1, "checked on the sample it arrives in, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "sensor at its end of range: p1 offset +6 bar (reads full scale, 10 bar)",
            spec: "offset-sensor:p1:600000",
            expected: "daq_emergency",
            limits: &[],
            bound: Some((2, "the DAQ's range check sends EMCY 0x5000 with the sample; read in that or the next cycle, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "sensor out of range: p1 wire broken (0 counts = 0 Pa)",
            spec: "dropout-sensor:p1",
            expected: "daq_emergency",
            limits: &[],
            bound: Some((2, "the DAQ's range check sends EMCY 0x5000 with the sample; read in that or the next cycle, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "sensor out of range: position offset +0.5 m (limits 0.02..0.98 m)",
            spec: "offset-sensor:position:0.5",
            expected: "position_limit",
            limits: &[("position_min_m", 0.02), ("position_max_m", 0.98)],
            bound: Some((1, "checked on the sample it arrives in, + 1".into())),
            duration_s: 2.0,
        },
        SpecCase {
            fault: "position sensor stuck",
            spec: "stuck-sensor:position",
            expected: "following_error",
            limits: &[],
            bound: None,
            duration_s: 2.5,
        },
        SpecCase {
            fault: "valve stuck at +0.5",
            spec: "stuck-valve:0.5",
            expected: "following_error",
            limits: &[],
            bound: None,
            duration_s: 2.5,
        },
        SpecCase {
            fault: "TPDOs duplicated",
            spec: "duplicate-tpdo",
            expected: "none: the second copy is discarded",
            limits: &[],
            bound: None,
            duration_s: 2.0,
        },
    ]
}

fn axis_name(prefix: &str, index: usize) -> String {
    format!("fm-{prefix}-{index}-{}", std::process::id())
}

/// One `--fault SPEC` case (with re-runs after a stall before the injection).
fn run_spec_case(index: usize, case: &SpecCase) -> MatrixRow {
    let inject_cycle = (INJECT_S / PERIOD_S).round() as u64;
    let spec = if case.spec.starts_with("silent-after") {
        case.spec.to_owned()
    } else {
        format!("{}@{INJECT_S}s", case.spec)
    };
    let mut attempts = 0;
    let run = loop {
        attempts += 1;
        let run = run_stack(
            &axis_name("spec", index),
            Clock::SyncStepped,
            std::slice::from_ref(&spec),
            case.limits,
            RPDO_DEADLINE_PERIODS,
            case.duration_s,
            |_, _, _| {},
        );
        let early = faults(&run.stats)
            .iter()
            .any(|(_, cycle)| *cycle < inject_cycle);
        if !early || attempts >= ATTEMPTS {
            break run;
        }
        testkit::report::rerun(
            "fault_matrix",
            attempts + 1,
            ATTEMPTS,
            &format!(
                "{spec}: a fault before the injection {:?} (a host stall)",
                faults(&run.stats)
            ),
        );
    };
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
        format!(" (run {attempts}: earlier runs stalled before the injection)")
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
        return MatrixRow {
            fault: case.fault.into(),
            injection: format!("pneuma-plant serve --fault {spec} (sync-stepped)"),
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
    let stuck_valve = case.spec.starts_with("stuck-valve");
    let (cycles_to_safe, observed_by) = if stuck_valve {
        let check = check_recording(&run.rows);
        (
            check.fault_cycle.map(|c| c.saturating_sub(inject_cycle)),
            "MCAP: first Fault sample, u commanded 0 (the DAQ's valve itself stays stuck)"
                .to_owned(),
        )
    } else {
        let trace = std::fs::read_to_string(run.stack.path("trace.csv"))
            .ok()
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
            match first_following_error_cycle(&run.rows, inject_cycle, MAX_FOLLOWING_ERROR_M) {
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
    MatrixRow {
        fault: case.fault.into(),
        injection: format!("pneuma-plant serve --fault {spec} (sync-stepped)"),
        expected: case.expected.into(),
        detected,
        cycles_to_safe,
        observed_by,
        bound_cycles,
        bound_note,
        logs,
        passed: problems.is_empty(),
        problem: problems.join("; "),
    }
}

/// The emulator SIGKILLed mid-run (sync-stepped): the daemon loses its samples.
fn run_emulator_kill() -> MatrixRow {
    let mut attempts = 0;
    let run = loop {
        attempts += 1;
        let run = run_stack(
            &axis_name("emukill", attempts as usize),
            Clock::SyncStepped,
            &[],
            &[],
            RPDO_DEADLINE_PERIODS,
            3.0,
            |_stack, _daemon, emulator| {
                std::thread::sleep(Duration::from_millis(1800));
                signal(emulator, libc::SIGKILL);
                let _ = emulator.wait();
            },
        );
        let raised = faults(&run.stats);
        let early = raised.first().is_some_and(|(_, cycle)| *cycle < 1000);
        if !early || attempts >= ATTEMPTS {
            break run;
        }
        testkit::report::rerun(
            "fault_matrix",
            attempts + 1,
            ATTEMPTS,
            &format!("emulator kill: a fault before the kill {raised:?} (a host stall)"),
        );
    };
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
    MatrixRow {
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
    }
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
fn run_daemon_kill() -> MatrixRow {
    let mut last_problem = String::new();
    for attempt in 1..=ATTEMPTS {
        let stack = Stack::new(&axis_name("dkill", attempt as usize), true);
        let tap_port = stack.tap_port.expect("tapped");
        let tap = Arc::new(Tap {
            last_rpdo: Mutex::new(None),
            safe_emcy: Mutex::new(None),
            stop: AtomicBool::new(false),
        });
        let socket = UdpSocket::bind(("127.0.0.1", tap_port)).expect("bind the tap");
        let tap_thread = {
            let tap = Arc::clone(&tap);
            let (daemon_port, emulator_port) = (stack.daemon_port, stack.emulator_port);
            std::thread::spawn(move || run_tap(socket, daemon_port, emulator_port, tap))
        };
        let config = stack.write_daemon_config(Clock::Realtime, &[]);
        let mut emulator =
            stack.spawn_emulator(Clock::Realtime, &[], REALTIME_RPDO_DEADLINE_PERIODS);
        let mut logger = stack.spawn_logger("run");
        std::thread::sleep(Duration::from_millis(200));
        let mut daemon = stack.spawn_daemon(&config, 30.0);
        std::thread::sleep(Duration::from_millis(2000));
        let safe_before_kill = tap
            .safe_emcy
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .is_some();
        signal(&daemon, libc::SIGKILL);
        let _ = daemon.wait();
        std::thread::sleep(Duration::from_millis(500));
        tap.stop.store(true, Ordering::SeqCst);
        let _ = tap_thread.join();
        stop(&mut logger, libc::SIGINT);
        stop(&mut emulator, libc::SIGTERM);
        let plant = read_json(&stack.path("plant.json"));
        let logger_summary = read_json(&stack.path("run.json"));
        let rows = stack.recording("run");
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

/// One run (sync-stepped emulator, the daemon in real time) with four disturbances that must change nothing: a second logger and the
/// status poller SIGKILLed, a bad config checked by `pneumad check-config` while the daemon
/// runs (there is no reload; the systemd unit's ExecStartPre runs check-config before any
/// restart), and out-of-range commands. Four rows.
fn run_undisturbed() -> Vec<MatrixRow> {
    struct Seen {
        check_config: (Option<i32>, String),
        commands: Vec<(String, Option<i32>, String)>,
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
                    .args(["--axis", &stack.axis, "--wait-s", "30"])
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .spawn()
                    .expect("start the status poller");
                std::thread::sleep(Duration::from_millis(2000));
                signal(&second_logger, libc::SIGKILL);
                signal(&poller, libc::SIGKILL);
                let _ = second_logger.wait();
                let _ = poller.wait();
                std::thread::sleep(Duration::from_millis(500));
                let bad = stack.path("bad.toml");
                let config =
                    std::fs::read_to_string(stack.path("pneumad.toml")).unwrap_or_default();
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
                let axis = stack.axis.as_str();
                for args in [
                    vec![
                        "trajectory",
                        "sine",
                        "--axis",
                        axis,
                        "--amplitude",
                        "2",
                        "--omega",
                        "2",
                    ],
                    vec!["gains", "--axis", axis, "kp=-1"],
                ] {
                    let out = Command::new(binary("pneuma-supervisor"))
                        .args(&args)
                        .output();
                    if let Ok(out) = out {
                        seen.commands.push((
                            args.join(" "),
                            out.status.code(),
                            String::from_utf8_lossy(&out.stdout).trim().to_owned(),
                        ));
                    }
                }
            },
        );
        (run, seen.into_inner().unwrap_or_else(|e| e.into_inner()))
    };
    // A fault in a run where nothing should happen is run again (a VM stall long enough to
    // trip max_missed_samples); a disturbance that really upsets the loop does so every time.
    let mut attempts = 1;
    let (run, seen) = loop {
        let (run, seen) = attempt(attempts);
        if faults(&run.stats).is_empty() || attempts >= ATTEMPTS as usize {
            break (run, seen);
        }
        testkit::report::rerun(
            "fault_matrix",
            attempts as u32 + 1,
            ATTEMPTS,
            &format!(
                "a fault in the undisturbed run {attempts}: {:?} (a host stall)",
                faults(&run.stats)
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
               problem: String| MatrixRow {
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
    let config_ok = *code == Some(2) && names_key && unit_checks && calm;
    let check_config_line = stderr.lines().next().unwrap_or("").replace(
        &run.stack.path("bad.toml").display().to_string(),
        "bad.toml",
    );
    let commands_ok = seen.commands.len() == 2
        && seen
            .commands
            .iter()
            .all(|(_, code, out)| *code == Some(1) && out.contains("rejected"))
        && calm
        && y_d_bounded;
    vec![
        row(
            "logger killed",
            "SIGKILL to a second pneuma-logger record, 2 s in",
            "none: the loop unaffected",
            discarded_note.clone(),
            calm,
            problem_calm.clone(),
        ),
        row(
            "supervisor killed",
            "SIGKILL to the 1 kHz status poller (the supervisor's StatusReport; tests/examples/soak_status_poller.rs), 2 s in",
            "none: the loop unaffected",
            discarded_note.clone(),
            calm,
            problem_calm.clone(),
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
        ),
        row(
            "out-of-range command",
            "pneuma-supervisor trajectory sine --amplitude 2 --omega 2; gains kp=-1",
            "rejected, nothing changes",
            format!(
                "{}; y_d stayed in 0..1 m; {discarded_note}",
                seen.commands
                    .iter()
                    .map(|(args, code, out)| {
                        let args = args.replace(&run.stack.axis, "AXIS");
                        format!("`{args}`: exit {} `{out}`", exit_text(*code))
                    })
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
            commands_ok,
            if commands_ok { String::new() } else { format!("commands {:?}; {problem_calm}", seen.commands) },
        ),
    ]
}

/// An exit code as text ("killed" when a signal ended the process).
fn exit_text(code: Option<i32>) -> String {
    code.map_or("killed".to_owned(), |code| code.to_string())
}

/// Rows of the transport faults that this transport cannot show.
fn bus_off_row() -> MatrixRow {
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

#[test]
fn fault_matrix() {
    let started = Instant::now();
    let cases = spec_cases();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let spec_rows: Mutex<Vec<(usize, MatrixRow)>> = Mutex::new(Vec::new());
    let mut other_rows = Vec::new();
    std::thread::scope(|scope| {
        // Two workers over the --fault cases (the machine has 2 cores), the rest on this thread.
        for _ in 0..2 {
            scope.spawn(|| loop {
                let index = next.fetch_add(1, Ordering::SeqCst);
                let Some(case) = cases.get(index) else { break };
                let row = run_spec_case(index, case);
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
        other_rows.push(run_emulator_kill());
        other_rows.push(run_daemon_kill());
        other_rows.extend(run_undisturbed());
    });
    let mut spec_rows = spec_rows.into_inner().unwrap_or_else(|e| e.into_inner());
    spec_rows.sort_by_key(|(index, _)| *index);
    let mut rows = vec![other_rows.remove(0), other_rows.remove(0)];
    rows.extend(spec_rows.into_iter().map(|(_, row)| row));
    rows.push(bus_off_row());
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
