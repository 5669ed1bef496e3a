//! `pneumad run` stops on SIGHUP, SIGQUIT and SIGABRT (systemd's watchdog abort) as on SIGTERM:
//! the armed loop ends through the safe command (the in-test DAQ sees an enable-clear RPDO
//! after the enabled ones) and the process exits 0, without a core dump. The in-process
//! side of the same paths (the flag, the panics) is `stop_paths.rs`.

mod common;

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{scenario_config, Behaviour, Responder};

fn stops_through_the_safe_command_on(signal: libc::c_int, name: &str) {
    let (mut config, plant) = scenario_config("paper-vsc-under50-estimated");
    config.trajectory.kind = pneumatics::TrajectoryKind::Hold;
    // this VM's stalls held through; max_missed_samples x T must fit the DAQ's RPDO deadline,
    // stated alike (the responder counts its deadline in SYNCs, kept by the held command)
    config.loop_.max_missed_samples = 20;
    config.bus.daq_rpdo_deadline_periods = 20;
    let responder = Responder::start(plant, config.loop_.period_s(), 3, Behaviour::default());
    config.bus.address = responder.daemon_address().parse().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let config_path = dir.path().join("pneumad.toml");
    std::fs::write(&config_path, toml::to_string(&config).unwrap()).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_pneumad"))
        .args(["run", "--arm", "--duration", "30", "--config"])
        .arg(&config_path)
        .env_remove("NOTIFY_SOCKET")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // armed and driving the valve
    let end = Instant::now() + Duration::from_secs(20);
    while responder.report().rpdo_applied < 200 {
        assert!(Instant::now() < end, "{name}: the loop never ran armed");
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(responder.report().first_disable_at_sync.is_none());
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, signal) };
    let status = child.wait().unwrap();
    let report = responder.stop();
    let mut stderr = String::new();
    if let Some(mut pipe) = child.stderr.take() {
        use std::io::Read;
        let _ = pipe.read_to_string(&mut stderr);
    }
    assert!(status.success(), "{name}: {status:?}\n{stderr}");
    assert!(
        report.first_disable_at_sync.is_some(),
        "{name}: no safe RPDO after the enabled ones: {report:?}"
    );
}

#[test]
fn sighup_sigquit_and_sigabrt_stop_the_loop_through_the_safe_command() {
    let _exclusive = common::exclusive();
    for (signal, name) in [
        (libc::SIGHUP, "SIGHUP"),
        (libc::SIGQUIT, "SIGQUIT"),
        (libc::SIGABRT, "SIGABRT"),
    ] {
        stops_through_the_safe_command_on(signal, name);
    }
}
