//! `watch --remote`'s feed against a zenoh publisher in this process (no terminal, no bridge):
//! the bridge's envelopes reach the UI's model, a gap in `seq` is said on the status line, a
//! silence shows the waiting screen, and a command nobody answers says so.

use std::time::{Duration, Instant};

use pneuma_logger::remote::session::{Mode, SessionOptions};
use pneuma_logger::remote::wire::{Envelope, Keys};
use pneuma_supervisor::remote::{RemoteFeed, RemoteTarget};
use pneuma_supervisor::tui::{App, Feed};
use shm_schema::{Command, StateSample};
use zenoh::Wait;

/// Pumps `feed` into `app` until `done` holds (10 s at most: a loaded host is slow, not wrong).
fn pump_until(feed: &mut RemoteFeed, app: &mut App, done: impl Fn(&App) -> bool) -> bool {
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        feed.pump(app);
        if done(app) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    false
}

fn envelope(seq: u64) -> Vec<u8> {
    let message = StateSample {
        cycle: seq,
        t_s: seq as f64 * 0.02,
        ..StateSample::default()
    };
    serde_json::to_vec(&Envelope { seq, message }).unwrap()
}

#[test]
fn the_remote_feed_takes_state_says_gaps_and_silence_and_unanswered_commands() {
    let endpoint = format!("tcp/127.0.0.1:{}", testkit::ports::free_tcp_port());
    let bridge_side = SessionOptions {
        mode: Mode::Peer,
        listen: vec![endpoint.clone()],
        ..SessionOptions::default()
    }
    .open()
    .expect("a peer session on loopback");
    let keys = Keys::new("lab", "axis0").unwrap();
    let publisher = bridge_side.declare_publisher(keys.state()).wait().unwrap();
    let target = RemoteTarget {
        endpoint,
        keys,
        user: None,
    };
    let mut feed = RemoteFeed::open(&target).expect("a client session to the peer");
    let mut app = App::new("lab/axis0");
    assert!(!app.is_attached());

    // until the subscription has reached the publisher, messages go nowhere: publish in order
    // until the first arrives (no gap: the counter starts at the first one received)
    let mut seq = 0;
    let arrived = {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            seq += 1;
            publisher.put(envelope(seq)).wait().unwrap();
            feed.pump(&mut app);
            if app.samples_seen() > 0 || Instant::now() > deadline {
                break app.samples_seen() > 0;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    assert!(arrived, "no state message reached the feed");
    assert!(app.is_attached());
    // connected in the background first, then the state
    assert_eq!(app.message(), "receiving from the bridge");

    // five in order, then three missing
    for _ in 0..5 {
        seq += 1;
        publisher.put(envelope(seq)).wait().unwrap();
    }
    seq += 4;
    publisher.put(envelope(seq)).wait().unwrap();
    let expected = format!("gap: 3 state messages lost on the way (seq {seq})");
    assert!(
        pump_until(&mut feed, &mut app, |app| app.message() == expected),
        "status line: {:?}, expected {expected:?}",
        app.message()
    );
    // an undecodable message is said, not taken
    let seen = app.samples_seen();
    publisher.put(b"not json".to_vec()).wait().unwrap();
    assert!(pump_until(&mut feed, &mut app, |app| app
        .message()
        .starts_with("undecodable message on pneuma/lab/axis0/state")));
    assert_eq!(app.samples_seen(), seen);

    // silence: the waiting screen
    assert!(pump_until(&mut feed, &mut app, |app| !app.is_attached()));
    assert_eq!(app.message(), "no state from the bridge for 1.0 s");

    // nobody answers the command key here: said, not hung
    let answer = feed.send(&Command::Disarm, Duration::from_millis(300));
    assert!(
        answer.starts_with("disarm: no answer on pneuma/lab/axis0/command/disarm"),
        "{answer}"
    );
}

#[test]
fn an_unreachable_endpoint_is_said_and_retried_not_waited_for() {
    // nobody listens on this port: the UI opens at once and says it cannot reach it yet
    let endpoint = format!("tcp/127.0.0.1:{}", testkit::ports::free_tcp_port());
    let target = RemoteTarget {
        endpoint: endpoint.clone(),
        keys: Keys::new("lab", "axis0").unwrap(),
        user: None,
    };
    let mut feed = RemoteFeed::open(&target).expect("opening does not wait for the endpoint");
    let mut app = App::new("lab/axis0");
    let prefix = format!("cannot reach {endpoint} yet (retrying every 2 s)");
    assert!(
        pump_until(&mut feed, &mut app, |app| app
            .message()
            .starts_with(&prefix)),
        "status line: {:?}",
        app.message()
    );
    assert!(!app.is_attached());
    let answer = feed.send(&Command::Arm, Duration::from_millis(100));
    assert_eq!(
        answer,
        format!("arm: not connected to {endpoint} yet: not sent")
    );
    // a malformed endpoint is a usage error at once, not a retry
    let bad = RemoteTarget {
        endpoint: "not an endpoint".to_owned(),
        ..target
    };
    assert!(matches!(
        RemoteFeed::open(&bad),
        Err(pneuma_supervisor::remote::RemoteError::BadConfig(_))
    ));
}
