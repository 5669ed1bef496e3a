//! The service thread under a command flood (daemon/src/service.rs): clients keep requests in
//! flight while the test plays the RT thread on its own thread, cycle by cycle. Every service
//! iteration drains every sample, WATCHDOG=1 keeps coming while the RT cycle counter advances
//! (and stops when it stops, flood or not), commands are answered once the loop acknowledges
//! them, after the iteration that queued them (the service never waits for the loop), and a
//! request whose client deadline has passed is answered `expired` and never reaches the loop.

use std::os::unix::net::UnixDatagram;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use pneuma_daemon::notify::Notifier;
use pneuma_daemon::port::CycleSample;
use pneuma_daemon::service::{
    CommandAck, QueuedCommand, RingSample, Service, SharedStatus, COMMAND_RING_CAPACITY,
    SAMPLE_RING_CAPACITY,
};
use shm_schema::{
    AxisName, ClientNode, Command, CommandLimits, ControlLaw, RejectReason, ShmNode, ShmNodeOptions,
};

/// One real cycle sample (a simulated loop's first), to push into the ring.
fn a_sample() -> CycleSample {
    let file = pneuma_daemon::sim::scenario("paper-prop-under50").unwrap();
    let mut lp = pneuma_daemon::sim::build_loop(&file).unwrap();
    lp.run_cycle()
}

fn watchdog_pings(socket: &UnixDatagram) -> usize {
    let mut buffer = [0u8; 512];
    let mut pings = 0;
    while let Ok(n) = socket.recv(&mut buffer) {
        if String::from_utf8_lossy(&buffer[..n]).contains("WATCHDOG=1") {
            pings += 1;
        }
    }
    pings
}

#[test]
fn a_command_flood_delays_neither_samples_nor_the_watchdog_and_stale_commands_expire() {
    let axis = AxisName::new(&format!("flood{}", std::process::id())).unwrap();
    let shm = ShmNode::create(&axis, &ShmNodeOptions::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notify");
    let socket = UnixDatagram::bind(&path).unwrap();
    socket.set_nonblocking(true).unwrap();
    let notifier =
        Notifier::connect(path.to_str().unwrap(), Some(Duration::from_millis(2))).unwrap();
    let (mut sample_tx, sample_rx) = rtrb::RingBuffer::<RingSample>::new(SAMPLE_RING_CAPACITY);
    let (command_tx, mut command_rx) =
        rtrb::RingBuffer::<QueuedCommand>::new(COMMAND_RING_CAPACITY);
    let (mut ack_tx, ack_rx) = rtrb::RingBuffer::<CommandAck>::new(COMMAND_RING_CAPACITY);
    let status = Arc::new(SharedStatus::default());
    let mut service = Service::new(
        Some(shm),
        notifier,
        sample_rx,
        command_tx,
        ack_rx,
        Arc::clone(&status),
        CommandLimits::default(),
        0,
        1_000_000,
    );

    // the flood: four clients, each with a request in flight all the time
    let stop = Arc::new(AtomicBool::new(false));
    let accepted = Arc::new(AtomicU64::new(0));
    let busy = Arc::new(AtomicU64::new(0));
    let flooders: Vec<_> = (0..4)
        .map(|i| {
            let (axis, stop, accepted, busy) = (
                axis.clone(),
                Arc::clone(&stop),
                Arc::clone(&accepted),
                Arc::clone(&busy),
            );
            std::thread::spawn(move || {
                let node = ClientNode::new(&axis, &format!("flood{i}")).unwrap();
                let mut client = node.open_commands().unwrap();
                let command = Command::SetLaw(ControlLaw::VariableStructure);
                while !stop.load(Ordering::Relaxed) {
                    if let Ok(response) = client.send(&command, Duration::from_millis(50)) {
                        if response.is_accepted() {
                            accepted.fetch_add(1, Ordering::Relaxed);
                        }
                        if response.reject_reason() == Some(RejectReason::Busy) {
                            busy.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
            })
        })
        .collect();
    // a request whose deadline passed before it was sent
    let stale = {
        let axis = axis.clone();
        std::thread::spawn(move || {
            let node = ClientNode::new(&axis, "stale").unwrap();
            let mut client = node.open_commands().unwrap();
            let request = Command::SetLaw(ControlLaw::Proportional)
                .to_request(0)
                .with_deadline(shm_schema::monotonic_now_ns() - 1_000_000);
            client
                .send_request(request, Duration::from_secs(5))
                .unwrap()
        })
    };

    let sample = a_sample();
    let mut sequence = 0u64;
    let mut applied = 0u64;
    let mut polls = 0u64;
    let mut saw_stale = false;
    let mut pings = 0;
    // the RT thread's side, cycle by cycle, until the flood got answers and the stale
    // request its own
    while polls < 300 || accepted.load(Ordering::Relaxed) < 10 || !stale.is_finished() {
        assert!(polls < 20_000, "the flood got {accepted:?} answers");
        // a service that waited in its iteration for the loop's acknowledgement (which comes
        // only after the iteration here) would answer `busy`
        assert_eq!(busy.load(Ordering::Relaxed), 0, "answered busy");
        for _ in 0..3 {
            sample_tx.push(RingSample::of(sequence, sample)).unwrap();
            sequence += 1;
        }
        status.cycles.store(sequence, Ordering::Release);
        service.poll();
        polls += 1;
        assert_eq!(
            sample_tx.slots(),
            SAMPLE_RING_CAPACITY,
            "iteration {polls} left samples in the ring"
        );
        while let Ok(queued) = command_rx.pop() {
            saw_stale |= queued.command == Command::SetLaw(ControlLaw::Proportional);
            applied += 1;
            ack_tx
                .push(CommandAck {
                    id: queued.id,
                    outcome: Ok(()),
                    state: sample.state,
                })
                .unwrap();
        }
        pings += watchdog_pings(&socket);
        std::thread::sleep(Duration::from_micros(500));
    }
    let stale = stale.join().unwrap();
    assert_eq!(
        stale.reject_reason(),
        Some(RejectReason::Expired),
        "{stale:?}"
    );
    assert!(!saw_stale, "the stale command reached the loop");
    assert!(applied >= 10, "{applied} commands reached the loop");
    assert!(
        pings >= 1,
        "no WATCHDOG=1 in {polls} iterations of the flood"
    );

    // the RT cycle counter stops: no more pings, flood or not
    service.poll();
    std::thread::sleep(Duration::from_millis(3));
    service.poll();
    watchdog_pings(&socket);
    for _ in 0..20 {
        service.poll();
        std::thread::sleep(Duration::from_millis(2));
    }
    assert_eq!(watchdog_pings(&socket), 0, "a ping without RT progress");

    stop.store(true, Ordering::Relaxed);
    for flooder in flooders {
        // the flooders' last requests expire unanswered by the loop
        for _ in 0..100 {
            service.poll();
            if flooder.is_finished() {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        flooder.join().unwrap();
    }
    eprintln!(
        "{polls} service iterations, {sequence} samples drained, {applied} commands applied, \
         {} answered accepted, {pings} watchdog pings",
        accepted.load(Ordering::Relaxed)
    );
}

/// The RT thread's side: a command whose deadline passed while it waited in the ring is
/// acknowledged `expired` and not applied; one still in time is applied.
#[test]
fn the_loop_drops_a_command_whose_deadline_passed_in_the_ring() {
    use pneuma_daemon::run::{rings, rt_loop, RtLoopLimits};
    use pneuma_daemon::stats::RunAccumulator;
    use pneumatics::LawKind;

    let file = pneuma_daemon::sim::scenario("paper-prop-under50").unwrap();
    let mut control = pneuma_daemon::sim::build_loop(&file).unwrap();
    assert_eq!(control.controller().law(), LawKind::Proportional);
    let (mut rt_rings, service_rings) = rings(1000);
    let mut command_tx = service_rings.commands;
    let mut ack_rx = service_rings.acks;
    let now = shm_schema::monotonic_now_ns();
    command_tx
        .push(QueuedCommand {
            id: 1,
            command: Command::SetLaw(ControlLaw::VariableStructure),
            expires_ns: now - 1,
        })
        .unwrap();
    let status = SharedStatus::default();
    let mut accumulator = RunAccumulator::new();
    let limits = RtLoopLimits {
        duration_cycles: Some(3),
        stall_cycles: None,
    };
    let panic = rt_loop(
        &mut control,
        &mut accumulator,
        &mut rt_rings,
        &status,
        limits,
    );
    assert!(panic.is_none());
    let ack = ack_rx.pop().unwrap();
    assert_eq!((ack.id, ack.outcome), (1, Err(RejectReason::Expired)));
    assert_eq!(control.controller().law(), LawKind::Proportional, "applied");
    // in time: applied
    command_tx
        .push(QueuedCommand {
            id: 2,
            command: Command::SetLaw(ControlLaw::VariableStructure),
            expires_ns: shm_schema::monotonic_now_ns() + 10_000_000_000,
        })
        .unwrap();
    let limits = RtLoopLimits {
        duration_cycles: Some(6),
        stall_cycles: None,
    };
    rt_loop(
        &mut control,
        &mut accumulator,
        &mut rt_rings,
        &status,
        limits,
    );
    assert_eq!(ack_rx.pop().unwrap().outcome, Ok(()));
    assert_eq!(control.controller().law(), LawKind::VariableStructure);
}
