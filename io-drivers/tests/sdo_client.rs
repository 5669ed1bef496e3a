//! [`SdoClient`] against an [`io_drivers::canopen::SdoServer`] over a [`MemoryBus`], and
//! against scripted servers for every way a transfer fails: aborts from the server, answers
//! out of protocol (the client must abort them on the server), toggle errors and timeouts.

mod common;

use std::cell::RefCell;
use std::time::{Duration, Instant};

use common::dictionary::{Dictionary, ServedNode, DEVICE_NAME};
use io_drivers::canopen::od::MAX_OBJECT_LEN;
use io_drivers::canopen::sdo::{SdoRequest, SdoResponse};
use io_drivers::canopen::{SdoAbortCode, SdoClient, SdoError};
use io_drivers::{Bus, CanFrame, MemoryBus, NodeId};
use proptest::prelude::*;

const TIMEOUT: Duration = Duration::from_secs(2);

fn node() -> NodeId {
    NodeId::new(0x21).unwrap()
}

/// A client bus with a server serving `od` on the other end.
fn served(od: Dictionary) -> (MemoryBus, ServedNode) {
    let (client, server) = MemoryBus::pair();
    (client, ServedNode::start(server, node(), od))
}

#[test]
fn reads_and_writes_expedited_and_segmented() {
    let (mut bus, server) = served(Dictionary::sample());
    let mut client = SdoClient::new(&mut bus, node(), TIMEOUT);
    assert_eq!(client.upload_u32(0x1000, 0).unwrap(), 0x000C_0191);
    assert_eq!(client.upload_u32(0x1001, 0).unwrap(), 0x81);
    assert_eq!(client.upload(0x1008, 0).unwrap(), DEVICE_NAME);
    assert_eq!(client.upload(0x2001, 0).unwrap(), b"");
    client.download_u16(0x1017, 0, 1000).unwrap();
    assert_eq!(client.upload_u32(0x1017, 0).unwrap(), 1000);
    client.download(0x1008, 0, b"valve block 7").unwrap();
    assert_eq!(client.upload(0x1008, 0).unwrap(), b"valve block 7");
    client.download(0x2001, 0, b"").unwrap();
    assert_eq!(client.skipped_frames, 0);
    let od = server.stop();
    assert_eq!(od.objects[&(0x1017, 0)], 1000u16.to_le_bytes());
    assert_eq!(od.objects[&(0x2001, 0)], b"");
}

#[test]
fn server_aborts_are_errors_with_their_code() {
    let (mut bus, server) = served(Dictionary::sample());
    let mut client = SdoClient::new(&mut bus, node(), TIMEOUT);
    let aborted = |result: Result<(), SdoError>| match result {
        Err(SdoError::Aborted {
            node: 0x21, code, ..
        }) => code,
        other => panic!("{other:?}"),
    };
    assert_eq!(
        aborted(client.upload(0x1234, 0).map(drop)),
        SdoAbortCode::OBJECT_DOES_NOT_EXIST
    );
    assert_eq!(
        aborted(client.upload(0x2000, 0).map(drop)),
        SdoAbortCode::WRITE_ONLY
    );
    assert_eq!(
        aborted(client.download_u32(0x1000, 0, 1)),
        SdoAbortCode::READ_ONLY
    );
    assert_eq!(
        aborted(client.download(0x1000, 0, b"segmented")),
        SdoAbortCode::READ_ONLY
    );
    let too_long = vec![0x55; MAX_OBJECT_LEN + 1];
    assert_eq!(
        aborted(client.download(0x1008, 0, &too_long)),
        SdoAbortCode::LENGTH_TOO_HIGH
    );
    let error = client.upload(0x1234, 7).unwrap_err();
    assert_eq!(
        error.to_string(),
        "SDO 0x1234:7: node 33 aborted: 0x06020000 (object does not exist in the object dictionary)"
    );
    // the server is still fine after all that
    assert_eq!(client.upload(0x1008, 0).unwrap(), DEVICE_NAME);
    server.stop();
}

/// A scripted server: `responses` queued for the client before it starts (it reads them in
/// order, one per request); the requests the client sent, after it is done.
struct Script {
    client: MemoryBus,
    server: MemoryBus,
}

impl Script {
    fn new(responses: &[SdoResponse]) -> Script {
        Script::frames(
            &responses
                .iter()
                .map(|r| r.encode(node()))
                .collect::<Vec<_>>(),
        )
    }
    fn frames(frames: &[CanFrame]) -> Script {
        let (client, mut server) = MemoryBus::pair();
        for frame in frames {
            server.send(frame).unwrap();
        }
        Script { client, server }
    }
    fn requests(&mut self) -> Vec<SdoRequest> {
        std::iter::from_fn(|| self.server.recv_deadline(Instant::now()).unwrap())
            .map(|frame| {
                assert_eq!(frame.id(), 0x621);
                SdoRequest::decode(frame.data()).unwrap()
            })
            .collect()
    }
    fn last_request(&mut self) -> SdoRequest {
        *self.requests().last().expect("the client sent requests")
    }
}

fn upload_response(index: u16, sub: u8, size: u32) -> SdoResponse {
    SdoResponse::InitiateUpload {
        index,
        sub,
        expedited: None,
        size: Some(size),
    }
}

fn upload_segment(toggle: bool, bytes: &[u8], last: bool) -> SdoResponse {
    let mut data = [0; 7];
    data[..bytes.len()].copy_from_slice(bytes);
    SdoResponse::UploadSegment {
        toggle,
        data,
        len: bytes.len() as u8,
        last,
    }
}

fn abort(index: u16, sub: u8, code: SdoAbortCode) -> SdoRequest {
    SdoRequest::Abort { index, sub, code }
}

fn protocol_error<T: std::fmt::Debug>(result: Result<T, SdoError>) -> String {
    match result {
        Err(SdoError::Protocol {
            index: 0x1008,
            sub: 0,
            reason,
            ..
        }) => reason,
        other => panic!("{other:?}"),
    }
}

#[test]
fn expedited_uploads_with_and_without_a_size() {
    let mut script = Script::new(&[
        SdoResponse::InitiateUpload {
            index: 0x1008,
            sub: 0,
            expedited: Some(([1, 2, 3, 4], 4)),
            size: None,
        },
        SdoResponse::InitiateUpload {
            index: 0x1008,
            sub: 0,
            expedited: Some(([7, 0, 0, 0], 1)),
            size: Some(1),
        },
        SdoResponse::InitiateUpload {
            index: 0x1008,
            sub: 0,
            expedited: Some(([7, 8, 9, 0], 3)),
            size: Some(3),
        },
    ]);
    let mut client = SdoClient::new(&mut script.client, node(), TIMEOUT);
    assert_eq!(client.upload(0x1008, 0).unwrap(), [1, 2, 3, 4]);
    assert_eq!(client.upload_u32(0x1008, 0).unwrap(), 7);
    let reason = protocol_error(client.upload_u32(0x1008, 0));
    assert!(reason.contains("3 bytes"), "{reason}");
}

#[test]
fn an_upload_segment_with_the_wrong_toggle_is_aborted() {
    let mut script = Script::new(&[
        upload_response(0x1008, 0, 14),
        upload_segment(false, b"0123456", false),
        upload_segment(false, b"0123456", true),
    ]);
    let mut client = SdoClient::new(&mut script.client, node(), TIMEOUT);
    let reason = protocol_error(client.upload(0x1008, 0));
    assert!(reason.contains("toggle"), "{reason}");
    assert_eq!(
        script.last_request(),
        abort(0x1008, 0, SdoAbortCode::TOGGLE_BIT)
    );
}

#[test]
fn a_download_ack_with_the_wrong_toggle_is_aborted() {
    let mut script = Script::new(&[
        SdoResponse::DownloadAck {
            index: 0x1008,
            sub: 0,
        },
        SdoResponse::DownloadSegmentAck { toggle: false },
        SdoResponse::DownloadSegmentAck { toggle: false },
    ]);
    let mut client = SdoClient::new(&mut script.client, node(), TIMEOUT);
    let reason = protocol_error(client.download(0x1008, 0, b"fourteen bytes"));
    assert!(reason.contains("toggle"), "{reason}");
    let requests = script.requests();
    assert_eq!(requests.len(), 4, "{requests:?}");
    assert!(matches!(
        requests[2],
        SdoRequest::DownloadSegment {
            toggle: true,
            len: 7,
            last: true,
            ..
        }
    ));
    assert_eq!(requests[3], abort(0x1008, 0, SdoAbortCode::TOGGLE_BIT));
}

#[test]
fn answers_for_another_object_or_step_are_aborted() {
    let cases: [(SdoResponse, bool); 4] = [
        (upload_response(0x1009, 0, 10), true),
        (upload_response(0x1008, 1, 10), true),
        (
            SdoResponse::DownloadAck {
                index: 0x1008,
                sub: 0,
            },
            true,
        ),
        (
            SdoResponse::DownloadAck {
                index: 0x1018,
                sub: 0,
            },
            false,
        ),
    ];
    for (response, is_upload) in cases {
        let mut script = Script::new(&[response]);
        let mut client = SdoClient::new(&mut script.client, node(), TIMEOUT);
        let result = if is_upload {
            client.upload(0x1008, 0).map(drop)
        } else {
            client.download_u8(0x1008, 0, 1)
        };
        let reason = protocol_error(result);
        assert!(reason.contains("was due"), "{reason}");
        assert_eq!(
            script.last_request(),
            abort(0x1008, 0, SdoAbortCode::GENERAL),
            "{response:?}"
        );
    }
}

#[test]
fn undecodable_answers_are_frame_errors_and_aborted() {
    let cases = [
        (
            CanFrame::new_standard(0x5A1, &[0xC0, 0x08, 0x10, 0, 0, 0, 0, 0]).unwrap(),
            SdoAbortCode::COMMAND_SPECIFIER,
        ),
        (
            CanFrame::new_standard(0x5A1, &[0x43, 0x08, 0x10]).unwrap(),
            SdoAbortCode::GENERAL,
        ),
    ];
    for (frame, code) in cases {
        let mut script = Script::frames(&[frame]);
        let mut client = SdoClient::new(&mut script.client, node(), TIMEOUT);
        assert!(
            matches!(
                client.upload(0x1008, 0),
                Err(SdoError::Frame { index: 0x1008, .. })
            ),
            "{frame}"
        );
        assert_eq!(script.last_request(), abort(0x1008, 0, code));
    }
}

#[test]
fn other_frames_are_skipped_and_counted() {
    let response = SdoResponse::InitiateUpload {
        index: 0x1008,
        sub: 0,
        expedited: Some(([5, 0, 0, 0], 1)),
        size: Some(1),
    };
    let mut script = Script::frames(&[
        CanFrame::new_standard(0x1A1, &[1, 2]).unwrap(),
        // another node's server, the request COB-ID, an extended and a remote frame
        response.encode(NodeId::new(0x22).unwrap()),
        CanFrame::new_standard(0x621, &response.to_bytes()).unwrap(),
        CanFrame::new_extended(0x5A1, &response.to_bytes()).unwrap(),
        CanFrame::new_remote(0x5A1, false, 8).unwrap(),
        response.encode(node()),
    ]);
    let mut client = SdoClient::new(&mut script.client, node(), TIMEOUT);
    assert_eq!(client.upload_u32(0x1008, 0).unwrap(), 5);
    assert_eq!(client.skipped_frames, 5);
}

#[test]
fn a_silent_server_times_out_and_is_told() {
    let mut script = Script::new(&[]);
    let timeout = Duration::from_millis(60);
    let mut client = SdoClient::new(&mut script.client, node(), timeout);
    let start = Instant::now();
    let error = client.upload(0x1008, 0).unwrap_err();
    assert!(start.elapsed() >= timeout);
    assert!(
        matches!(error, SdoError::Timeout { node: 0x21, index: 0x1008, sub: 0, timeout: t } if t == timeout)
    );
    assert_eq!(
        script.requests(),
        [
            SdoRequest::InitiateUpload {
                index: 0x1008,
                sub: 0
            },
            abort(0x1008, 0, SdoAbortCode::TIMEOUT)
        ]
    );

    // silent in the middle of a segmented download
    let mut script = Script::new(&[SdoResponse::DownloadAck {
        index: 0x1008,
        sub: 0,
    }]);
    let mut client = SdoClient::new(&mut script.client, node(), timeout);
    assert!(matches!(
        client.download(0x1008, 0, b"twelve bytes"),
        Err(SdoError::Timeout { .. })
    ));
    assert_eq!(
        script.last_request(),
        abort(0x1008, 0, SdoAbortCode::TIMEOUT)
    );
}

#[test]
fn uploads_off_their_size_or_too_long_are_refused() {
    let mut script = Script::new(&[
        upload_response(0x1008, 0, 9),
        upload_segment(false, b"abc", true),
    ]);
    let mut client = SdoClient::new(&mut script.client, node(), TIMEOUT);
    let reason = protocol_error(client.upload(0x1008, 0));
    assert!(reason.contains("3 bytes uploaded, 9 indicated"), "{reason}");

    let mut script = Script::new(&[upload_response(0x1008, 0, 1 << 20)]);
    let mut client = SdoClient::new(&mut script.client, node(), TIMEOUT);
    protocol_error(client.upload(0x1008, 0));
    assert_eq!(
        script.last_request(),
        abort(0x1008, 0, SdoAbortCode::OUT_OF_MEMORY)
    );

    // a server that never says "last" (no size indicated)
    let mut responses = vec![SdoResponse::InitiateUpload {
        index: 0x1008,
        sub: 0,
        expedited: None,
        size: None,
    }];
    let mut toggle = false;
    for _ in 0..io_drivers::canopen::sdo_client::MAX_UPLOAD_LEN / 7 + 2 {
        responses.push(upload_segment(toggle, b"0123456", false));
        toggle = !toggle;
    }
    let mut script = Script::new(&responses);
    let mut client = SdoClient::new(&mut script.client, node(), TIMEOUT);
    protocol_error(client.upload(0x1008, 0));
    assert_eq!(
        script.last_request(),
        abort(0x1008, 0, SdoAbortCode::OUT_OF_MEMORY)
    );
}

/// Random values of 0..=64 bytes at random objects go down and come back up unchanged,
/// through one server (its state carries over from transfer to transfer).
#[test]
fn random_values_round_trip_through_the_server() {
    let (bus, server) = served(Dictionary {
        open: true,
        ..Dictionary::default()
    });
    let bus = RefCell::new(bus);
    let strategy = (
        proptest::collection::vec(any::<u8>(), 0..=MAX_OBJECT_LEN),
        0x2002u16..,
        any::<u8>(),
    );
    proptest::test_runner::TestRunner::default()
        .run(&strategy, |(value, index, sub)| {
            let mut bus = bus.borrow_mut();
            let mut client = SdoClient::new(&mut *bus, node(), TIMEOUT);
            client.download(index, sub, &value).unwrap();
            prop_assert_eq!(client.upload(index, sub).unwrap(), value);
            Ok(())
        })
        .unwrap();
    let od = server.stop();
    assert!(od.writes >= 256);
}
