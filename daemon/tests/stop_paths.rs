//! Every way `pneumad run` is asked to stop ends in the RT loop's safe command
//! (`daemon/src/stop.rs`): each stop signal (SIGTERM, SIGINT, SIGHUP, SIGQUIT, SIGABRT) sets
//! the stop flag and leaves the process running (no default action: no exit under the loop,
//! no core dump); a panic of the service side, and a panic on any other thread, stop the RT
//! loop, which sends the safe command before the panic is reported. The RT thread's own panic
//! is `rt_panic.rs`. One test function: the panic hook is process-wide.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use pneuma_daemon::control_loop::{
    ControlLoop, DaqPort, SampleFault, SimulatedClock, ValveCommand,
};
use pneuma_daemon::run::{rings, rt_loop, RtLoopLimits};
use pneuma_daemon::service::SharedStatus;
use pneuma_daemon::stats::RunAccumulator;
use pneuma_daemon::stop::{install_stop_signals, serve_guarded, stop_on_any_panic, STOP_SIGNALS};
use pneuma_daemon::DaemonConfig;
use pneumatics::Measurement;

/// A DAQ at rest that counts the enabled writes and the shutdowns (the safe RPDO at the end).
#[derive(Default)]
struct CountingDaq {
    enabled_writes: u64,
    shutdowns: u64,
}

impl DaqPort for CountingDaq {
    fn read(&mut self, _cycle: u64) -> Result<Measurement, SampleFault> {
        Ok(Measurement {
            position_m: 0.5,
            pressure_1_pa: 4e5,
            pressure_2_pa: 4e5,
            supply_pressure_pa: 7e5,
            truth: None,
        })
    }
    fn write(&mut self, _cycle: u64, command: ValveCommand) {
        self.enabled_writes += u64::from(command.enable);
    }
    fn safe(&mut self) {}
    fn shutdown(&mut self) {
        self.shutdowns += 1;
    }
}

/// The RT loop on its own thread (simulated clock: it cycles as fast as it can, armed), until
/// `status.stop`; returns (enabled writes, shutdowns).
fn spawn_rt(status: &Arc<SharedStatus>) -> JoinHandle<(u64, u64)> {
    let status = Arc::clone(status);
    std::thread::spawn(move || {
        let mut config = DaemonConfig::default();
        config.trajectory.kind = pneumatics::TrajectoryKind::Hold;
        let mut control =
            ControlLoop::new(&config, CountingDaq::default(), SimulatedClock::default()).unwrap();
        control.arm_when_ready(true);
        let (mut rt_rings, _service_rings) = rings(1000);
        let panic = rt_loop(
            &mut control,
            &mut RunAccumulator::new(),
            &mut rt_rings,
            &status,
            RtLoopLimits::default(),
        );
        assert!(panic.is_none());
        status.rt_finished.store(true, Ordering::Release);
        (control.daq().enabled_writes, control.daq().shutdowns)
    })
}

/// Waits until the RT loop has run `n` cycles.
fn wait_cycles(status: &SharedStatus, n: u64) {
    while status.cycles.load(Ordering::Acquire) < n {
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn every_stop_signal_and_a_panic_on_any_thread_end_in_the_safe_command() {
    // the stop signals: each sets the flag, the process lives on
    let stop = Arc::new(AtomicBool::new(false));
    install_stop_signals(&stop).unwrap();
    for signal in STOP_SIGNALS {
        stop.store(false, Ordering::SeqCst);
        signal_hook::low_level::raise(signal).unwrap();
        assert!(stop.load(Ordering::SeqCst), "signal {signal} did not stop");
    }
    // ... and the RT loop ends through the safe command on one
    let status = Arc::new(SharedStatus::default());
    install_stop_signals(&status.stop).unwrap();
    let rt = spawn_rt(&status);
    wait_cycles(&status, 100);
    signal_hook::low_level::raise(signal_hook::consts::SIGHUP).unwrap();
    let (enabled, shutdowns) = rt.join().unwrap();
    assert!(enabled > 0);
    assert_eq!(shutdowns, 1, "SIGHUP: the safe command");

    // a panic of the service side: the loop stops, the safe command goes out first
    let status = Arc::new(SharedStatus::default());
    let rt = spawn_rt(&status);
    let message = serve_guarded(&status, || {
        wait_cycles(&status, 100);
        panic!("injected bug in the service thread");
    })
    .expect("the panic is reported");
    assert!(message.contains("injected bug"), "{message}");
    assert!(
        status.rt_finished.load(Ordering::Acquire),
        "reported after the RT loop ended"
    );
    let (_, shutdowns) = rt.join().unwrap();
    assert_eq!(shutdowns, 1, "service panic: the safe command");

    // a panic on any other thread (here a helper thread): the hook stops the loop
    let status = Arc::new(SharedStatus::default());
    stop_on_any_panic(Arc::clone(&status.stop));
    let rt = spawn_rt(&status);
    wait_cycles(&status, 100);
    let helper = std::thread::spawn(|| panic!("injected bug in a helper thread"));
    assert!(helper.join().is_err());
    let (_, shutdowns) = rt.join().unwrap();
    assert_eq!(shutdowns, 1, "helper panic: the safe command");
}
