//! The RT thread's steady-state work over the bus allocates nothing: a counting global
//! allocator (counting on the loop's thread only) sees zero allocations in 10 000 cycles of
//! `ControlLoop<CanDaq, RtClock>` over cannelloni UDP against the in-test DAQ, each cycle also
//! recorded into the run statistics, pushed into the sample ring, with commands applied; and
//! over cannelloni TCP with the connection cut and made again in the middle (the reconnect is
//! the connector thread's, `io-drivers/src/cannelloni_tcp_connector.rs`).

mod common;

use std::time::Duration;

use common::{scenario_config, Behaviour, Responder};
use pneuma_daemon::can_daq::{CanDaq, RtClock};
use pneuma_daemon::control_loop::ControlLoop;
use pneuma_daemon::service::RingSample;
use pneuma_daemon::stats::RunAccumulator;
use shm_schema::{Command, ControlLaw, MachineState};

#[global_allocator]
static GLOBAL: testkit::alloc::CountingAllocator = testkit::alloc::CountingAllocator;

use testkit::alloc::allocations_during;

/// A stalled (loaded, virtual) machine must not fault the loop out of Running: these tests are
/// about allocations in the running cycle, the fault paths are tested elsewhere. The most the
/// config bounds allow: 0.25 s of samples (the responder has no RPDO deadline of its own, so
/// the daemon's is set to its ceiling), 1 s of overruns, following error off on purpose.
fn stall_tolerant(config: &mut pneuma_daemon::DaemonConfig) {
    config.bus.daq_rpdo_deadline_periods = 1000;
    config.loop_.max_missed_samples = 500;
    config.loop_.max_consecutive_overruns = 1000;
    config.bus.heartbeat_timeout_ms = 60_000;
    config.limits.allow_disabled = pneuma_daemon::config::Protections::default()
        .with(pneuma_daemon::config::Protection::FollowingError);
}

#[test]
fn ten_thousand_cycles_over_the_bus_allocate_nothing() {
    let (mut config, plant) = scenario_config("paper-vsc-under50-estimated");
    // 2 kHz keeps the test at about 5 s; the loop's code path is the same at any period
    config.loop_.period_us = 500;
    stall_tolerant(&mut config);
    let responder = Responder::start(plant, config.loop_.period_s(), 11, Behaviour::default());
    config.bus.address = responder.daemon_address().parse().unwrap();

    let bus = io_drivers::open_bus(&config.bus.address).unwrap();
    let daq = CanDaq::new(bus, &config).unwrap();
    let mut control =
        ControlLoop::new(&config, daq, RtClock::starting_in(Duration::from_millis(1))).unwrap();
    control.arm_when_ready(true);
    let mut stats = RunAccumulator::new();
    let (mut producer, mut consumer) = rtrb::RingBuffer::<RingSample>::new(64);
    let (mut command_tx, mut command_rx) = rtrb::RingBuffer::<Command>::new(4);

    // start-up: boot, NMT start, Ready, armed, estimators settled
    for _ in 0..1000 {
        control.run_cycle();
    }
    assert_eq!(control.state(), MachineState::Running);

    let mut running_cycles = 0u64;
    let mut law_switches = 0u64;
    let counted = allocations_during(|| {
        for sequence in 0..10_000u64 {
            if sequence % 1000 == 500 {
                // the service thread's side of the command ring, here on the same thread
                let law = if law_switches.is_multiple_of(2) {
                    ControlLaw::VariableStructure
                } else {
                    ControlLaw::Proportional
                };
                let _ = command_tx.push(Command::SetLaw(law));
                law_switches += 1;
            }
            let sample = control.run_cycle();
            stats.record(&sample);
            let _ = producer.push(RingSample::of(sequence, sample));
            let _ = consumer.pop();
            while let Ok(command) = command_rx.pop() {
                let _ = control.apply_command(command);
            }
            running_cycles += u64::from(sample.state == MachineState::Running);
        }
    });
    control.make_safe();
    let report = responder.stop();
    eprintln!(
        "{counted} allocations in 10 000 cycles ({running_cycles} running, {} RPDOs applied, \
         {law_switches} law switches)",
        report.rpdo_applied
    );
    assert_eq!(running_cycles, 10_000);
    assert!(report.rpdo_applied >= 10_000, "{report:?}");
    assert_eq!(counted, 0, "allocations in the steady-state cycle");

    // the counter does count on this thread
    let n = allocations_during(|| {
        let v: Vec<u64> = std::hint::black_box(Vec::with_capacity(8));
        std::hint::black_box(&v);
    });
    assert!(n > 0);
}

/// A TCP proxy between the daemon (client) and the DAQ's server that can cut the connection:
/// on `cut` it shuts both sides down and accepts the daemon's next connection.
fn spawn_proxy(
    listener: std::net::TcpListener,
    upstream: std::net::SocketAddr,
    cut: std::sync::Arc<std::sync::atomic::AtomicBool>,
) {
    use std::sync::atomic::Ordering;
    std::thread::spawn(move || {
        for client in listener.incoming() {
            let Ok(client) = client else { return };
            let Ok(server) = std::net::TcpStream::connect(upstream) else {
                return;
            };
            let _ = client.set_nodelay(true);
            let _ = server.set_nodelay(true);
            let pipe = |mut from: std::net::TcpStream, mut to: std::net::TcpStream| {
                std::thread::spawn(move || {
                    let _ = std::io::copy(&mut from, &mut to);
                    let _ = to.shutdown(std::net::Shutdown::Both);
                })
            };
            let a = pipe(client.try_clone().unwrap(), server.try_clone().unwrap());
            let b = pipe(server.try_clone().unwrap(), client.try_clone().unwrap());
            while !cut.swap(false, Ordering::SeqCst) && !a.is_finished() && !b.is_finished() {
                std::thread::sleep(Duration::from_millis(1));
            }
            let _ = client.shutdown(std::net::Shutdown::Both);
            let _ = server.shutdown(std::net::Shutdown::Both);
            let _ = (a.join(), b.join());
        }
    });
}

#[test]
fn cycles_over_tcp_with_a_reconnect_allocate_nothing() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;

    let (mut config, plant) = scenario_config("paper-vsc-under50-estimated");
    config.loop_.period_us = 500;
    // a reconnect that loses more samples than the tolerance faults the loop, and the fault
    // path must not allocate either
    stall_tolerant(&mut config);
    // the DAQ: a TCP server on loopback; the daemon connects through the proxy
    let server =
        io_drivers::cannelloni_tcp::CannelloniTcpBus::listen("127.0.0.1:0".parse().unwrap())
            .unwrap();
    let upstream = server.local_addr().unwrap();
    let responder = Responder::start_on(
        Box::new(server),
        String::new(),
        plant,
        config.loop_.period_s(),
        11,
        Behaviour::default(),
    );
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let proxy = listener.local_addr().unwrap();
    let cut = Arc::new(AtomicBool::new(false));
    spawn_proxy(listener, upstream, Arc::clone(&cut));
    config.bus.address = format!("cannelloni-tcp:{proxy}").parse().unwrap();

    let bus = io_drivers::open_bus(&config.bus.address).unwrap();
    let daq = CanDaq::new(bus, &config).unwrap();
    let mut control =
        ControlLoop::new(&config, daq, RtClock::starting_in(Duration::from_millis(1))).unwrap();
    control.arm_when_ready(true);
    let mut stats = RunAccumulator::new();
    let (mut producer, mut consumer) = rtrb::RingBuffer::<RingSample>::new(64);
    for _ in 0..2000 {
        control.run_cycle();
    }
    assert_eq!(control.state(), MachineState::Running);
    let connections_before = control.daq().bus().counters().connections;

    let mut running_cycles = 0u64;
    let counted = allocations_during(|| {
        for sequence in 0..10_000u64 {
            if sequence == 2000 {
                cut.store(true, Ordering::SeqCst);
            }
            let sample = control.run_cycle();
            stats.record(&sample);
            let _ = producer.push(RingSample::of(sequence, sample));
            let _ = consumer.pop();
            running_cycles += u64::from(sample.state == MachineState::Running);
        }
    });
    let connections = control.daq().bus().counters().connections;
    let missed = control.run_cycle().missed_samples;
    control.make_safe();
    drop(responder);
    eprintln!(
        "{counted} allocations in 10 000 cycles over TCP ({running_cycles} running, \
         connections {connections_before} -> {connections}, {missed} samples missed)"
    );
    assert_eq!(connections, connections_before + 1, "one reconnect");
    assert!(missed > 0, "the cut lost samples");
    // Running up to the cut at least; whether the loop rode the reconnect out or faulted on
    // the samples it lost, every cycle of both paths was counted
    assert!(running_cycles >= 2000, "{running_cycles} running cycles");
    assert_eq!(
        counted, 0,
        "allocations in the cycle over TCP with a reconnect"
    );
}
