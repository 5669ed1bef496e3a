//! The shared-memory services between a daemon node and client nodes (in one process; the
//! multi-process tests live in the logger and the supervisor).

use std::time::Duration;

use shm_schema::iceoryx2::prelude::*;
use shm_schema::node::ShmService;
use shm_schema::{
    AxisName, ClientNode, Command, CommandResponse, ControlLaw, EventKind, GainKey, MachineState,
    RejectReason, ServiceNames, ShmError, ShmNode, ShmNodeOptions, StateSample, SCHEMA_VERSION,
};

/// A fresh axis name per test so that parallel tests never share services.
fn unique_axis(tag: &str) -> AxisName {
    AxisName::new(&format!("t{}-{tag}", std::process::id())).unwrap()
}

fn sample(cycle: u64) -> StateSample {
    StateSample {
        cycle,
        y: 0.001 * cycle as f64,
        machine_state: MachineState::Running as u32,
        ..StateSample::default()
    }
}

#[test]
fn state_samples_arrive_in_order_and_full_buffers_are_counted() {
    let axis = unique_axis("state");
    let mut daemon = ShmNode::create(&axis, &ShmNodeOptions::default()).unwrap();
    let client = ClientNode::new(&axis, "test").unwrap();
    let subscriber = client.open_state(4).unwrap();
    assert!(subscriber.publisher_connected());

    for cycle in 0..3 {
        assert_eq!(daemon.publish_state(&sample(cycle)), 1);
    }
    for cycle in 0..3 {
        let received = subscriber.receive().unwrap().unwrap();
        assert_eq!(received.cycle, cycle);
        assert_eq!(received.y, 0.001 * cycle as f64);
    }
    assert_eq!(subscriber.receive().unwrap(), None);

    // Nobody reads: the buffer of 4 fills, the next 6 are discarded (not waited for) and counted.
    for cycle in 3..13 {
        daemon.publish_state(&sample(cycle));
    }
    assert_eq!(daemon.stats().state_discarded, 6);
    let kept: Vec<u64> = std::iter::from_fn(|| subscriber.receive().unwrap())
        .map(|s| s.cycle)
        .collect();
    assert_eq!(kept, vec![3, 4, 5, 6]);
}

#[test]
fn state_ready_wakes_a_waiting_client_once_per_notification() {
    let axis = unique_axis("ready");
    let mut daemon = ShmNode::create(&axis, &ShmNodeOptions::default()).unwrap();
    let client = ClientNode::new(&axis, "test").unwrap();
    let subscriber = client.open_state(16).unwrap();
    let ready = client.open_state_ready().unwrap();
    // nothing notified: the wait ends on its timeout, not notified
    assert!(!ready.wait(Duration::from_millis(5)).unwrap());
    // a batch of three and one notification: one wake-up, then the three samples
    for cycle in 0..3 {
        daemon.publish_state(&sample(cycle));
    }
    daemon.notify_state_ready();
    assert!(ready.wait(Duration::from_secs(5)).unwrap());
    let cycles: Vec<u64> = std::iter::from_fn(|| subscriber.receive().unwrap())
        .map(|s| s.cycle)
        .collect();
    assert_eq!(cycles, vec![0, 1, 2]);
    // the pending notifications were all collected by that wait
    assert!(!ready.wait(Duration::from_millis(5)).unwrap());
    // a waiter in another thread wakes on the next notification
    std::thread::scope(|scope| {
        let waiter = scope.spawn(|| ready.wait(Duration::from_secs(10)).unwrap());
        std::thread::sleep(Duration::from_millis(20));
        daemon.publish_state(&sample(3));
        daemon.notify_state_ready();
        assert!(waiter.join().unwrap());
    });
    assert_eq!(subscriber.receive().unwrap().map(|s| s.cycle), Some(3));
}

#[test]
fn commands_are_answered_and_logged_as_events() {
    let axis = unique_axis("cmd");
    let mut daemon = ShmNode::create(&axis, &ShmNodeOptions::default()).unwrap();
    daemon.publish_state(&StateSample {
        machine_state: MachineState::Ready as u32,
        ..StateSample::default()
    });
    let client = ClientNode::new(&axis, "test").unwrap();
    let events = client.open_events().unwrap();
    let mut commands = client.open_commands().unwrap();

    let server = std::thread::spawn(move || {
        let mut answered = 0;
        let mut gain_kp = 100.0;
        while answered < 3 {
            answered += daemon
                .poll_commands(|command| match command {
                    Command::SetGain {
                        key: GainKey::Kp,
                        value,
                    } if value > 0.0 => {
                        gain_kp = value;
                        CommandResponse::accepted(0, MachineState::Ready, "kp set")
                    }
                    other => match other.validate(&Default::default()) {
                        Ok(()) => CommandResponse::accepted(0, MachineState::Ready, "ok"),
                        Err(rejection) => {
                            CommandResponse::rejected(0, MachineState::Ready, &rejection)
                        }
                    },
                })
                .unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
        (daemon, gain_kp)
    });

    let timeout = Duration::from_secs(5);
    let accepted = commands
        .send(
            &Command::SetGain {
                key: GainKey::Kp,
                value: 42.0,
            },
            timeout,
        )
        .unwrap();
    assert!(accepted.is_accepted(), "{accepted:?}");
    assert_eq!(accepted.text.as_str(), "kp set");
    let rejected = commands
        .send(
            &Command::SetGain {
                key: GainKey::Kd,
                value: -1.0,
            },
            timeout,
        )
        .unwrap();
    assert_eq!(
        rejected.reject_reason(),
        Some(RejectReason::NonPositiveGain)
    );
    // An unknown law code never reaches the handler: rejected while decoding.
    let mut bad_law = Command::SetLaw(ControlLaw::Proportional).to_request(0);
    bad_law.arg_code = 77;
    let unknown = commands.send_request(bad_law, timeout).unwrap();
    assert_eq!(unknown.reject_reason(), Some(RejectReason::UnknownLaw));
    let (daemon, gain_kp) = server.join().unwrap();
    assert_eq!(gain_kp, 42.0);
    daemon.update_connections();

    let kinds: Vec<EventKind> = std::iter::from_fn(|| events.receive().unwrap())
        .filter_map(|event| event.event_kind())
        .collect();
    assert_eq!(
        kinds,
        vec![
            EventKind::CommandAccepted,
            EventKind::CommandRejected,
            EventKind::CommandRejected
        ]
    );
}

#[test]
fn late_subscribers_get_the_event_history_and_the_latest_diagnostics() {
    let axis = unique_axis("hist");
    let mut daemon = ShmNode::create(&axis, &ShmNodeOptions::default()).unwrap();
    for index in 0..3 {
        daemon.publish_event(EventKind::Info, index, 0, &format!("event {index}"));
    }
    daemon
        .publish_diagnostics(&shm_schema::Diagnostics {
            cycle: 7,
            ..Default::default()
        })
        .unwrap();
    daemon
        .publish_diagnostics(&shm_schema::Diagnostics {
            cycle: 8,
            ..Default::default()
        })
        .unwrap();

    let client = ClientNode::new(&axis, "late").unwrap();
    let events = client.open_events().unwrap();
    let diagnostics = client.open_diagnostics().unwrap();
    daemon.update_connections();
    let texts: Vec<String> = std::iter::from_fn(|| events.receive().unwrap())
        .map(|e| e.text.to_string())
        .collect();
    assert_eq!(texts, vec!["event 0", "event 1", "event 2"]);
    assert_eq!(diagnostics.receive().unwrap().map(|d| d.cycle), Some(8));
}

#[test]
fn no_daemon_and_a_second_daemon_are_reported() {
    let axis = unique_axis("none");
    let client = ClientNode::new(&axis, "test").unwrap();
    assert!(matches!(
        client.open_state(16),
        Err(ShmError::DaemonNotRunning { .. })
    ));
    assert!(matches!(
        client.open_commands(),
        Err(ShmError::DaemonNotRunning { .. })
    ));

    let _first = ShmNode::create(&axis, &ShmNodeOptions::default()).unwrap();
    let second = ShmNode::create(&axis, &ShmNodeOptions::default());
    assert!(
        matches!(second, Err(ShmError::AlreadyServed { .. })),
        "{second:?}"
    );
}

#[test]
fn another_schema_version_is_refused_with_a_clear_error() {
    let axis = unique_axis("ver");
    // A "future" daemon publishing schema v(N+1) under its own names.
    let future = ServiceNames::for_axis_version(&axis, SCHEMA_VERSION + 1);
    let node = NodeBuilder::new().create::<ShmService>().unwrap();
    let _service = node
        .service_builder(&ServiceName::new(&future.state).unwrap())
        .publish_subscribe::<[u8; 16]>()
        .create()
        .unwrap();

    let client = ClientNode::new(&axis, "old").unwrap();
    let error = client.open_state(16).err().unwrap();
    assert_eq!(
        error,
        ShmError::SchemaMismatch {
            axis: axis.clone(),
            found: vec![SCHEMA_VERSION + 1],
            expected: SCHEMA_VERSION
        }
    );
    assert!(
        error
            .to_string()
            .contains(&format!("v[{}]", SCHEMA_VERSION + 1)),
        "{error}"
    );
}

#[test]
fn a_payload_with_another_version_is_not_misread() {
    let axis = unique_axis("hdr");
    let mut daemon = ShmNode::create(&axis, &ShmNodeOptions::default()).unwrap();
    let client = ClientNode::new(&axis, "test").unwrap();
    let subscriber = client.open_state(4).unwrap();
    daemon.publish_state(&StateSample {
        schema_version: SCHEMA_VERSION + 1,
        ..StateSample::default()
    });
    assert!(matches!(
        subscriber.receive(),
        Err(ShmError::PayloadVersion { .. })
    ));
}
