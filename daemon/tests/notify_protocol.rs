//! pneumad's systemd protocol against a real notify socket: the test binds a Unix datagram
//! socket, starts `pneumad run` with `NOTIFY_SOCKET` and `WATCHDOG_USEC` pointing at it (and an
//! in-test DAQ on UDP), and reads the datagrams: `READY=1` once the loop runs, `WATCHDOG=1`
//! pings while it runs, none after the RT loop stalls (`--debug-stall-after`), `STOPPING=1` on
//! SIGTERM, then a clean exit.

mod common;

use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{scenario_config, Behaviour, Responder};

#[test]
fn ready_watchdog_while_running_none_after_a_stall_stopping_on_sigterm() {
    let (mut config, plant) = scenario_config("paper-vsc-under50-estimated");
    config.trajectory.kind = pneumatics::TrajectoryKind::Hold;
    config.loop_.max_missed_samples = 20;
    // max_missed_samples x T must fit the DAQ's RPDO deadline: the responder's (sync-stepped,
    // 3 SYNCs) is kept by the held command, so the bound is stated as 20 periods here
    config.bus.daq_rpdo_deadline_periods = 20;
    let responder = Responder::start(plant, config.loop_.period_s(), 2, Behaviour::default());
    config.bus.address = responder.daemon_address().parse().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let config_path = dir.path().join("pneumad.toml");
    std::fs::write(&config_path, toml::to_string(&config).unwrap()).unwrap();
    let socket_path = dir.path().join("notify.sock");
    let socket = UnixDatagram::bind(&socket_path).unwrap();
    socket
        .set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();

    let started = Instant::now();
    let child = Command::new(env!("CARGO_BIN_EXE_pneumad"))
        .args(["run", "--arm", "--debug-stall-after", "2", "--config"])
        .arg(&config_path)
        .env("NOTIFY_SOCKET", &socket_path)
        .env("WATCHDOG_USEC", "200000")
        .env_remove("WATCHDOG_PID")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();

    let mut messages: Vec<(f64, String)> = Vec::new();
    let mut syncs_at_ready = None;
    let mut sigterm_at = None;
    let mut buffer = [0u8; 4096];
    while started.elapsed() < Duration::from_secs(8) {
        if let Ok(n) = socket.recv(&mut buffer) {
            let text = String::from_utf8_lossy(&buffer[..n]).into_owned();
            if text.contains("READY=1") {
                syncs_at_ready = Some(responder.report().sync_frames);
            }
            let stopping = text.contains("STOPPING=1");
            messages.push((started.elapsed().as_secs_f64(), text));
            if stopping {
                break;
            }
        }
        if sigterm_at.is_none() && started.elapsed() > Duration::from_millis(3500) {
            // SAFETY: kill(2) on our own child's pid.
            unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
            sigterm_at = Some(started.elapsed().as_secs_f64());
        }
    }
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    let report = responder.stop();
    let pings: Vec<f64> = messages
        .iter()
        .filter(|(_, m)| m.contains("WATCHDOG=1"))
        .map(|(t, _)| *t)
        .collect();
    let at = |key: &str| {
        messages
            .iter()
            .find(|(_, m)| m.contains(key))
            .map(|(t, _)| *t)
    };
    eprintln!(
        "READY at {:?} s (SYNCs sent by then: {syncs_at_ready:?}), {} pings from {:?} to {:?} s, \
         SIGTERM at {sigterm_at:?} s, STOPPING at {:?} s",
        at("READY=1"),
        pings.len(),
        pings.first(),
        pings.last(),
        at("STOPPING=1")
    );
    assert!(output.status.success(), "{stderr}");
    let ready = at("READY=1").expect("READY=1");
    assert!(
        syncs_at_ready.unwrap_or(0) >= 1,
        "READY=1 before the loop ran"
    );
    assert!(
        pings.first().is_some_and(|&t| t >= ready),
        "a ping before READY=1"
    );
    // every half WATCHDOG_USEC (0.1 s) while running: at least 8 in the first 2 s of the loop
    assert!(pings.iter().filter(|&&t| t < 2.0).count() >= 8, "{pings:?}");
    // the loop stalls at 2 s of loop time: no ping afterwards (allow start-up and one interval)
    let last = *pings.last().unwrap();
    assert!(
        last < 2.0 + 0.5,
        "pinged at {last} s after the stall: {pings:?}"
    );
    assert!(last > 1.5, "pings stopped early: {pings:?}");
    let stopping = at("STOPPING=1").expect("STOPPING=1");
    assert!(stopping >= sigterm_at.unwrap(), "STOPPING=1 before SIGTERM");
    assert!(stderr.contains("no watchdog ping"), "{stderr}");
    // the stall put the valve to the safe command
    assert!(report.first_disable_at_sync.is_some(), "{report:?}");
}
