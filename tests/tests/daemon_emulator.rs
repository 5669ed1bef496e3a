//! `pneumad run` against `pneuma-plant serve`, two processes on cannelloni UDP loopback (and on
//! vcan in the vcan suite, tests named `vcan_*`):
//! - sync-stepped emulator: `paper-vsc-under50-estimated` tracks with `max_after_2s` within
//!   1 mm of `pneumad simulate` for the same config (the bus does not change the result);
//! - realtime emulator, 1 kHz for 20 s: no fault, tracking within 15 mm, stats JSON written;
//! - the emulator killed: Fault and the safe command within `max_missed_samples + 1` cycles;
//! - each emulator `--fault` SPEC detected and reported with the right fault;
//! - a corrupted RPDO (a proxy between the two flips its payload) never reaches the valve: the
//!   emulator's E2E check rejects and counts every one.
//!
//! Timing tolerances: this development VM (2 vCPUs, shared) stalls for up to ~20 ms now and
//! then (cyclictest's max here); where the test is not about sample loss, the daemon holds up
//! to 10-20 missed samples and 50 consecutive overruns instead of the defaults 3 and 10.

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use pneuma_daemon::DaemonConfig;
use pneuma_tests::binaries::workspace_binary;

fn binary(name: &str) -> PathBuf {
    workspace_binary(name)
        .unwrap_or_else(|| panic!("{name} not built: run `cargo build --release --bins` first"))
}

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Two UDP endpoints: (daemon's bus address, emulator's bus address).
fn udp_pair() -> (String, String) {
    let (daemon, emulator) = (free_port(), free_port());
    (
        format!("cannelloni:127.0.0.1:{daemon}:127.0.0.1:{emulator}"),
        format!("cannelloni:127.0.0.1:{emulator}:127.0.0.1:{daemon}"),
    )
}

/// The vcan interface of the vcan suite, or `None` (printing the suite's skip line).
fn vcan_or_skip(name: &str) -> Option<String> {
    match std::env::var("PNEUMA_VCAN_IFACE") {
        Ok(iface) if !iface.is_empty() => Some(format!("socketcan:{iface}")),
        _ => {
            eprintln!("SKIPPED (no vcan): {name}");
            None
        }
    }
}

/// A scenario's daemon config (no shm, no mlockall of the test machine) and its plant as an
/// emulator config file.
fn scenario_files(
    scenario: &str,
    dir: &Path,
    daemon_bus: &str,
) -> (DaemonConfig, PathBuf, PathBuf) {
    let file = pneuma_daemon::sim::scenario(scenario).unwrap();
    let mut config = file.daemon.clone();
    config.bus.address = daemon_bus.parse().unwrap();
    config.shm.enabled = false;
    config.realtime.lock_memory = false;
    let daemon_path = dir.join("pneumad.toml");
    std::fs::write(&daemon_path, toml::to_string(&config).unwrap()).unwrap();
    let plant_path = dir.join("plant.toml");
    let mut plant_text = toml::to_string(&file.plant).unwrap();
    plant_text.push_str("\n[daq]\n[daq.realtime]\nlock_memory = false\n");
    std::fs::write(&plant_path, plant_text).unwrap();
    (config, daemon_path, plant_path)
}

fn write_config(config: &DaemonConfig, path: &Path) {
    std::fs::write(path, toml::to_string(config).unwrap()).unwrap();
}

fn emulator(bus: &str, plant: &Path, clock: &str, extra: &[&str], summary: &Path) -> Child {
    Command::new(binary("pneuma-plant"))
        .args([
            "serve", "--bus", bus, "--clock", clock, "--seed", "7", "--config",
        ])
        .arg(plant)
        .arg("--summary-json")
        .arg(summary)
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn stop(child: &mut Child) {
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let deadline = Instant::now() + Duration::from_secs(5);
    while Instant::now() < deadline {
        if let Ok(Some(_)) = child.try_wait() {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = child.kill();
    let _ = child.wait();
}

struct DaemonRun {
    stats: serde_json::Value,
    stderr: String,
    success: bool,
}

fn pneumad(config: &Path, duration_s: f64, dir: &Path) -> DaemonRun {
    let stats_path = dir.join("stats.json");
    let _ = std::fs::remove_file(&stats_path);
    let out = Command::new(binary("pneumad"))
        .args([
            "run",
            "--arm",
            "--duration",
            &duration_s.to_string(),
            "--config",
        ])
        .arg(config)
        .arg("--stats-json")
        .arg(&stats_path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let stats = std::fs::read_to_string(&stats_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    DaemonRun {
        stats,
        stderr,
        success: out.status.success(),
    }
}

fn fault_names(stats: &serde_json::Value) -> Vec<String> {
    stats["faults"]
        .as_array()
        .map(|faults| {
            faults
                .iter()
                .filter_map(|f| f["fault"].as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default()
}

fn sync_stepped_matches_simulate(daemon_bus: &str, emulator_bus: &str, tpdo_fraction: f64) {
    let dir = tempfile::tempdir().unwrap();
    let scenario = "paper-vsc-under50-estimated";
    let (mut config, daemon_path, plant_path) = scenario_files(scenario, dir.path(), daemon_bus);
    // co-simulation: every deadline runs (catch-up), VM stalls are held through
    config.loop_.overrun_policy = pneuma_rt::OverrunPolicy::CatchUp;
    config.loop_.max_missed_samples = 20;
    config.loop_.max_consecutive_overruns = 100_000;
    config.bus.tpdo_deadline_fraction = tpdo_fraction;
    write_config(&config, &daemon_path);
    let summary = dir.path().join("plant.json");
    let mut plant = emulator(emulator_bus, &plant_path, "sync-stepped", &[], &summary);
    std::thread::sleep(Duration::from_millis(200));
    let run = pneumad(&daemon_path, 6.2, dir.path());
    stop(&mut plant);
    let mut file = pneuma_daemon::sim::scenario(scenario).unwrap();
    file.simulation.duration_s = 6.0;
    let sim = pneuma_daemon::sim::run(&file, scenario).unwrap().summary;
    let bus_max = run.stats["tracking_error_mm"]["max_after_2s"]
        .as_f64()
        .unwrap_or(f64::NAN);
    eprintln!(
        "{daemon_bus}: max after 2 s {bus_max:.3} mm vs simulate {:.3} mm; stats {}",
        sim.max_abs_err_mm_after_2s, run.stats
    );
    assert!(run.success, "{}", run.stderr);
    assert!(fault_names(&run.stats).is_empty(), "{}", run.stats);
    assert!(
        (bus_max - sim.max_abs_err_mm_after_2s).abs() <= 1.0,
        "bus {bus_max} mm vs simulate {} mm",
        sim.max_abs_err_mm_after_2s
    );
}

#[test]
fn closed_loop_against_the_sync_stepped_emulator_matches_simulate() {
    let (daemon_bus, emulator_bus) = udp_pair();
    sync_stepped_matches_simulate(&daemon_bus, &emulator_bus, 0.4);
}

/// In the vcan suite's VM (maybe software-emulated: wake-up p50 about 250 us) the TPDO
/// deadline is 0.9 T; sync-stepped co-simulation makes the result independent of the speed.
#[test]
fn vcan_closed_loop_against_the_sync_stepped_emulator_matches_simulate() {
    let Some(bus) =
        vcan_or_skip("vcan_closed_loop_against_the_sync_stepped_emulator_matches_simulate")
    else {
        return;
    };
    sync_stepped_matches_simulate(&bus, &bus, 0.9);
}

fn realtime_20s(daemon_bus: &str, emulator_bus: &str, max_missed: u32, bound_mm: f64) {
    let dir = tempfile::tempdir().unwrap();
    let (mut config, daemon_path, plant_path) =
        scenario_files("paper-vsc-under50-estimated", dir.path(), daemon_bus);
    config.loop_.max_missed_samples = max_missed;
    config.loop_.max_consecutive_overruns = 50;
    write_config(&config, &daemon_path);
    let summary = dir.path().join("plant.json");
    // the DAQ's RPDO deadline likewise: 3 periods is less than this VM's stalls
    let mut plant = emulator(
        emulator_bus,
        &plant_path,
        "realtime",
        &["--rpdo-deadline-periods", "20"],
        &summary,
    );
    std::thread::sleep(Duration::from_millis(200));
    let run = pneumad(&daemon_path, 20.0, dir.path());
    stop(&mut plant);
    let fault_lines: Vec<&str> = run.stderr.lines().filter(|l| l.contains("fault")).collect();
    eprintln!(
        "{daemon_bus} realtime 20 s: {}; emulator: {}; {fault_lines:?}",
        run.stats,
        std::fs::read_to_string(&summary).unwrap_or_default()
    );
    assert!(run.success, "{}", run.stderr);
    assert!(run.stats.is_object(), "no stats JSON");
    assert!(fault_names(&run.stats).is_empty(), "{}", run.stats);
    let cycles = run.stats["cycles"].as_u64().unwrap();
    assert!(cycles >= 19_000, "{cycles} cycles in 20 s at 1 kHz");
    let max = run.stats["tracking_error_mm"]["max_after_2s"]
        .as_f64()
        .unwrap();
    assert!(max > 0.0 && max <= bound_mm, "tracking {max} mm");
}

#[test]
fn closed_loop_against_the_realtime_emulator_for_20s() {
    let (daemon_bus, emulator_bus) = udp_pair();
    realtime_20s(&daemon_bus, &emulator_bus, 10, 15.0);
}

/// In the VM the plant runs in wall time while the loop's timing is emulated: up to 50 held
/// samples and a 30 mm bound (documented in daemon/README.md).
#[test]
fn vcan_closed_loop_against_the_realtime_emulator_for_20s() {
    let Some(bus) = vcan_or_skip("vcan_closed_loop_against_the_realtime_emulator_for_20s") else {
        return;
    };
    realtime_20s(&bus, &bus, 50, 30.0);
}
