//! `pneumad run` with `bus.profile = "cia401"` against `pneuma-plant serve --profile cia401`,
//! two processes on cannelloni UDP loopback:
//! - sync-stepped emulator (one plant period per SYNC, so the figures do not depend on the
//!   machine's load): the SDO start-up passes, the paper trajectory
//!   (`paper-vsc-under50-estimated`) is tracked within 8 mm after 2 s and Q_hat is within 5 %
//!   of the plant's true flow maxima from 1 s on;
//! - the master lost: the daemon killed with SIGKILL mid-run (no safe RPDO, no shutdown), the
//!   module's heartbeat consumer drives the valve to its error value (the closed centre) within
//!   `cia401.module_consumer_heartbeat_ms` (the emulator on the wall clock: the consumer time
//!   runs while no SYNC comes).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use pneuma_daemon::config::{BusProfile, Protection, Protections, SampleTime};
use pneuma_daemon::DaemonConfig;
use testkit::stack::{fault_names, stop, EmulatorClock, Stack};

/// One test at a time: each runs real-time processes, and two cores cannot host two pairs.
fn exclusive() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

const SCENARIO: &str = "paper-vsc-under50-estimated";

/// The scenario's daemon config as a CiA 401 master on the stack's bus (no shm, no mlockall),
/// the i16 scaling of the emulator's inputs, and its plant as the emulator's config file.
fn cia401_files(stack: &Stack) -> (DaemonConfig, plant_emulator::PlantConfig, PathBuf, PathBuf) {
    let file = pneuma_daemon::sim::scenario(SCENARIO).unwrap();
    let mut config = file.daemon.clone();
    config.bus.profile = BusProfile::Cia401;
    config.bus.address = stack.daemon_bus().parse().unwrap();
    config.shm.enabled = false;
    config.realtime.lock_memory = false;
    config.realtime.hold_cpu_dma_latency = false;
    let example =
        DaemonConfig::parse_run_file(include_str!("../../daemon/pneumad.cia401.example.toml"))
            .unwrap()
            .0;
    config.scaling = example.scaling;
    config.scaling.position.physical = [0.0, file.plant.cylinder.stroke_m];
    let daemon_path = write_config(stack, &config);
    let mut plant_text = toml::to_string(&file.plant).unwrap();
    plant_text.push_str("\n[daq]\n[daq.realtime]\nlock_memory = false\n");
    let plant_path = stack.write("plant.toml", &plant_text);
    (config, file.plant, daemon_path, plant_path)
}

fn write_config(stack: &Stack, config: &DaemonConfig) -> PathBuf {
    stack.write("pneumad.toml", &toml::to_string(config).unwrap())
}

/// Co-simulation against the sync-stepped emulator: every deadline runs (catch-up), the
/// `overruns` protection off on purpose (the plant waits for each SYNC), VM stalls of up to
/// 20 periods held through.
fn co_simulation(config: &mut DaemonConfig) {
    config.loop_.overrun_policy = pneuma_rt::OverrunPolicy::CatchUp;
    config.limits.allow_disabled = Protections::default().with(Protection::Overruns);
    config.loop_.max_missed_samples = 20;
    config.bus.daq_rpdo_deadline_periods = 20;
    config.bus.sample_time = SampleTime::SyncStepped;
    // the in-cycle TPDO deadline is wall time: 0.9 T leaves a loaded host's emulator time to
    // answer (the plant waits for each SYNC, so a later answer costs nothing but the wait)
    config.bus.tpdo_deadline_fraction = 0.9;
    // the module's heartbeat runs on the SYNC-stepped clock too; a VM stall must not lose it
    config.cia401.heartbeat_timeout_ms = Some(2000);
}

fn f64s(value: &serde_json::Value) -> Vec<f64> {
    value
        .as_array()
        .map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect())
        .unwrap_or_default()
}

/// One closed-loop run: (max |e| after 2 s in mm, Q_hat's worst relative error from 1 s on,
/// missed samples, the stats).
fn closed_loop_attempt() -> (f64, f64, u64, serde_json::Value) {
    let stack = Stack::udp("cia401");
    let (mut config, plant, _, plant_path) = cia401_files(&stack);
    co_simulation(&mut config);
    let daemon_path = write_config(&stack, &config);
    let emulator = stack
        .emulator(EmulatorClock::SyncStepped)
        .config(&plant_path)
        .args(["--profile", "cia401"])
        .spawn();
    std::thread::sleep(Duration::from_millis(300));
    let run = stack.daemon(&daemon_path).duration_s(4.3).run();
    stop(emulator, libc::SIGTERM);
    let stats = run.stats;
    eprintln!("stats {stats}");
    assert!(run.success, "{}", run.stderr);
    assert!(
        run.stderr.contains("CiA 401: configured, NMT start sent"),
        "{}",
        run.stderr
    );
    assert_eq!(fault_names(&stats), Vec::<String>::new(), "{stats}");

    let max_after_2s = stats["tracking_error_mm"]["max_after_2s"].as_f64().unwrap();
    // the scenario starts Q_hat at half the truth
    let truth = [
        plant.valve.q1_fill_kgps,
        plant.valve.q1_exh_kgps,
        plant.valve.q2_fill_kgps,
        plant.valve.q2_exh_kgps,
    ];
    let q = &stats["q_hat_kgps"];
    let worst = |values: Vec<f64>| {
        assert_eq!(values.len(), 4, "{q}");
        values
            .iter()
            .zip(truth)
            .map(|(q, t)| ((q - t) / t).abs())
            .fold(0.0, f64::max)
    };
    let at_1s = worst(f64s(&q["at_1s"]));
    let range = worst(f64s(&q["min_after_1s"])).max(worst(f64s(&q["max_after_1s"])));
    let missed = stats["missed_samples"].as_u64().unwrap_or(u64::MAX);
    testkit::report::measured(
        "cia401_closed_loop_tracks_the_paper_trajectory_and_adapts",
        &format!(
            "max |e| after 2 s {max_after_2s:.3} mm (rms {:.3} mm); Q_hat worst relative error \
             at 1 s {:.2} %, from 1 s on {:.2} %; stale TPDOs {}, missed samples {missed}",
            stats["tracking_error_mm"]["rms"]
                .as_f64()
                .unwrap_or(f64::NAN),
            100.0 * at_1s,
            100.0 * range,
            stats["stale_tpdos"],
        ),
    );
    (max_after_2s, range, missed, stats)
}

/// The figures hold in a run where every TPDO made its window; a run that missed samples
/// (the TPDO deadline is wall time: a loaded host delays the emulator's answer, and the loop
/// holds the last command) and misses a figure is run again, at most 3 runs, each noted.
#[test]
fn cia401_closed_loop_tracks_the_paper_trajectory_and_adapts() {
    let _serial = exclusive();
    for attempt in 1..=3 {
        let (max_after_2s, range, missed, _) = closed_loop_attempt();
        if max_after_2s <= 8.0 && range <= 0.05 {
            return;
        }
        assert!(
            missed > 0 && attempt < 3,
            "max |e| after 2 s {max_after_2s} mm (limit 8), Q_hat off by {:.2} % from 1 s on \
             (limit 5 %), {missed} samples missed, run {attempt} of 3",
            100.0 * range
        );
        testkit::report::rerun(
            "cia401_closed_loop_tracks_the_paper_trajectory_and_adapts",
            attempt + 1,
            3,
            &format!("{missed} samples missed (late TPDOs on a loaded host): {max_after_2s:.3} mm"),
        );
    }
}

#[test]
fn cia401_master_killed_the_module_drives_the_error_value() {
    let _serial = exclusive();
    let stack = Stack::udp("cia401-kill");
    let (mut config, _, _, plant_path) = cia401_files(&stack);
    co_simulation(&mut config);
    let consumer_ms = config.cia401.module_consumer_heartbeat_ms;
    let daemon_path = write_config(&stack, &config);
    let emulator = stack
        .emulator(EmulatorClock::SyncStepped)
        .config(&plant_path)
        .args(["--profile", "cia401"])
        .spawn();
    std::thread::sleep(Duration::from_millis(300));
    let daemon = stack.daemon(&daemon_path).duration_s(30.0).spawn();
    // until the daemon runs the trajectory (its log says it armed), at most 20 s
    let started = Instant::now();
    while !stack.daemon_log().contains("-> Running") && started.elapsed() < Duration::from_secs(20)
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    let log_before_kill = stack.daemon_log();
    testkit::process::signal(&daemon, libc::SIGKILL);
    let killed_at = Instant::now();
    let killed_utc = utc_time_of_day(std::time::SystemTime::now());
    let mut daemon = daemon;
    let _ = daemon.wait();
    // the consumer time is wall time in the emulator; then a margin for a loaded machine
    std::thread::sleep(Duration::from_millis(u64::from(consumer_ms)) + Duration::from_secs(1));
    stop(emulator, libc::SIGTERM);
    let summary = stack.read_json("plant.json");
    eprintln!(
        "killed {:?} ago; emulator summary {summary}",
        killed_at.elapsed()
    );
    assert!(
        log_before_kill.contains("CiA 401: configured"),
        "{log_before_kill}"
    );
    assert_eq!(
        summary["heartbeat_consumer_timeouts"].as_u64(),
        Some(1),
        "{summary}"
    );
    assert!(
        summary["error_value_applied"].as_u64() >= Some(1),
        "{summary}"
    );
    assert_eq!(summary["output_raw"].as_i64(), Some(16384), "{summary}");
    assert_eq!(summary["valve_opening"].as_f64(), Some(0.0), "{summary}");
    let plant_log = stack.read("plant.stderr.log");
    testkit::report::measured(
        "cia401_master_killed_the_module_drives_the_error_value",
        &format!(
            "SIGKILL at {killed_utc} UTC: consumer timeouts {}, error value applied {} times, \
             output raw {} (consumer time {consumer_ms} ms); emulator log: {}",
            summary["heartbeat_consumer_timeouts"],
            summary["error_value_applied"],
            summary["output_raw"],
            plant_log
                .lines()
                .filter(|l| l.contains("consumer"))
                .collect::<Vec<_>>()
                .join(" | ")
        ),
    );
}

/// `HH:MM:SS.ffffff` of `time` (UTC), to read against the emulator's log timestamps.
fn utc_time_of_day(time: std::time::SystemTime) -> String {
    let since = time
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    let day_s = since.as_secs() % 86_400;
    format!(
        "{:02}:{:02}:{:02}.{:06}",
        day_s / 3600,
        day_s / 60 % 60,
        day_s % 60,
        since.subsec_micros()
    )
}
