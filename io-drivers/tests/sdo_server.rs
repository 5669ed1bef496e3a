//! [`SdoServer`] frame by frame: expedited and segmented transfers over a small dictionary,
//! every abort it answers with, and frames it must leave alone.

mod common;

use common::dictionary::{Dictionary, DEVICE_NAME as NAME};
use io_drivers::canopen::od::MAX_OBJECT_LEN;
use io_drivers::canopen::sdo::{SdoRequest, SdoResponse};
use io_drivers::canopen::{SdoAbortCode, SdoServer};
use io_drivers::{CanFrame, NodeId};
use proptest::prelude::*;

const NODE: u8 = 5;

fn node() -> NodeId {
    NodeId::new(NODE).unwrap()
}

/// The server's answer to `request`, decoded (the test fails if it does not answer).
fn ask(server: &mut SdoServer, od: &mut Dictionary, request: SdoRequest) -> SdoResponse {
    let frame = server
        .on_frame(&request.encode(node()), od)
        .expect("an answer");
    assert_eq!(frame.id(), 0x585);
    SdoResponse::decode(frame.data()).expect("a valid response")
}

fn abort(index: u16, sub: u8, code: SdoAbortCode) -> SdoResponse {
    SdoResponse::Abort { index, sub, code }
}

fn segment(bytes: &[u8], toggle: bool, last: bool) -> SdoRequest {
    let mut data = [0; 7];
    data[..bytes.len()].copy_from_slice(bytes);
    SdoRequest::DownloadSegment {
        toggle,
        data,
        len: bytes.len() as u8,
        last,
    }
}

fn initiate_segmented(index: u16, size: Option<u32>) -> SdoRequest {
    SdoRequest::InitiateDownload {
        index,
        sub: 0,
        expedited: None,
        size,
    }
}

#[test]
fn short_values_upload_expedited_with_their_size() {
    let (mut server, mut od) = (SdoServer::new(node()), Dictionary::sample());
    assert_eq!(server.request_cob_id(), 0x605);
    let answer = ask(
        &mut server,
        &mut od,
        SdoRequest::InitiateUpload {
            index: 0x1000,
            sub: 0,
        },
    );
    assert_eq!(
        answer.to_bytes(),
        [0x43, 0x00, 0x10, 0x00, 0x91, 0x01, 0x0C, 0x00]
    );
    let answer = ask(
        &mut server,
        &mut od,
        SdoRequest::InitiateUpload {
            index: 0x1001,
            sub: 0,
        },
    );
    assert_eq!(answer.to_bytes(), [0x4F, 0x01, 0x10, 0x00, 0x81, 0, 0, 0]);
    let answer = ask(
        &mut server,
        &mut od,
        SdoRequest::InitiateUpload {
            index: 0x1017,
            sub: 0,
        },
    );
    assert_eq!(answer.to_bytes()[0], 0x4B);
    assert!(!server.in_transfer());
}

#[test]
fn long_values_upload_in_toggled_segments() {
    let (mut server, mut od) = (SdoServer::new(node()), Dictionary::sample());
    let answer = ask(
        &mut server,
        &mut od,
        SdoRequest::InitiateUpload {
            index: 0x1008,
            sub: 0,
        },
    );
    assert_eq!(
        answer,
        SdoResponse::InitiateUpload {
            index: 0x1008,
            sub: 0,
            expedited: None,
            size: Some(NAME.len() as u32)
        }
    );
    let mut received = Vec::new();
    let mut toggle = false;
    loop {
        match ask(&mut server, &mut od, SdoRequest::UploadSegment { toggle }) {
            SdoResponse::UploadSegment {
                toggle: t,
                data,
                len,
                last,
            } => {
                assert_eq!(t, toggle);
                received.extend_from_slice(&data[..usize::from(len)]);
                if last {
                    break;
                }
            }
            other => panic!("{other:?}"),
        }
        toggle = !toggle;
    }
    assert_eq!(received, NAME);
    assert!(!server.in_transfer());
    // an empty value is a segmented upload of size 0 with one empty last segment
    let answer = ask(
        &mut server,
        &mut od,
        SdoRequest::InitiateUpload {
            index: 0x2001,
            sub: 0,
        },
    );
    assert_eq!(
        answer,
        SdoResponse::InitiateUpload {
            index: 0x2001,
            sub: 0,
            expedited: None,
            size: Some(0)
        }
    );
    let answer = ask(
        &mut server,
        &mut od,
        SdoRequest::UploadSegment { toggle: false },
    );
    assert_eq!(
        answer,
        SdoResponse::UploadSegment {
            toggle: false,
            data: [0; 7],
            len: 0,
            last: true
        }
    );
}

#[test]
fn dictionary_refusals_are_aborts_with_their_code() {
    let (mut server, mut od) = (SdoServer::new(node()), Dictionary::sample());
    let cases = [
        (
            SdoRequest::InitiateUpload {
                index: 0x1234,
                sub: 0,
            },
            abort(0x1234, 0, SdoAbortCode::OBJECT_DOES_NOT_EXIST),
        ),
        (
            SdoRequest::InitiateUpload {
                index: 0x2000,
                sub: 0,
            },
            abort(0x2000, 0, SdoAbortCode::WRITE_ONLY),
        ),
        (
            SdoRequest::InitiateDownload {
                index: 0x1000,
                sub: 0,
                expedited: Some(([1, 0, 0, 0], 1)),
                size: Some(1),
            },
            abort(0x1000, 0, SdoAbortCode::READ_ONLY),
        ),
    ];
    for (request, expected) in cases {
        assert_eq!(ask(&mut server, &mut od, request), expected, "{request:?}");
    }
    // a segmented download the dictionary refuses is aborted on the last segment
    assert_eq!(
        ask(&mut server, &mut od, initiate_segmented(0x1000, Some(5))),
        SdoResponse::DownloadAck {
            index: 0x1000,
            sub: 0
        }
    );
    assert_eq!(
        ask(&mut server, &mut od, segment(b"abcde", false, true)),
        abort(0x1000, 0, SdoAbortCode::READ_ONLY)
    );
}

#[test]
fn expedited_download_writes_at_once() {
    let (mut server, mut od) = (SdoServer::new(node()), Dictionary::sample());
    let request = SdoRequest::InitiateDownload {
        index: 0x1017,
        sub: 0,
        expedited: Some(([0xE8, 0x03, 0, 0], 2)),
        size: Some(2),
    };
    assert_eq!(
        ask(&mut server, &mut od, request),
        SdoResponse::DownloadAck {
            index: 0x1017,
            sub: 0
        }
    );
    assert_eq!(od.objects[&(0x1017, 0)], [0xE8, 0x03]);
    // without the size indicated, all 4 bytes are the value
    let request = SdoRequest::InitiateDownload {
        index: 0x2001,
        sub: 0,
        expedited: Some(([1, 2, 3, 4], 4)),
        size: None,
    };
    assert_eq!(
        ask(&mut server, &mut od, request),
        SdoResponse::DownloadAck {
            index: 0x2001,
            sub: 0
        }
    );
    assert_eq!(od.objects[&(0x2001, 0)], [1, 2, 3, 4]);
}

#[test]
fn segmented_download_writes_on_the_last_segment() {
    let (mut server, mut od) = (SdoServer::new(node()), Dictionary::sample());
    assert_eq!(
        ask(&mut server, &mut od, initiate_segmented(0x1008, Some(10))),
        SdoResponse::DownloadAck {
            index: 0x1008,
            sub: 0
        }
    );
    assert_eq!(
        ask(&mut server, &mut od, segment(b"valve-i", false, false)),
        SdoResponse::DownloadSegmentAck { toggle: false }
    );
    assert_eq!(od.writes, 0, "nothing written before the last segment");
    assert_eq!(
        ask(&mut server, &mut od, segment(b"o 2", true, true)),
        SdoResponse::DownloadSegmentAck { toggle: true }
    );
    assert_eq!(od.objects[&(0x1008, 0)], b"valve-io 2");
    assert_eq!(od.writes, 1);
    assert!(!server.in_transfer());
}

#[test]
fn downloads_past_the_buffer_or_off_their_size_are_aborted() {
    let (mut server, mut od) = (SdoServer::new(node()), Dictionary::sample());
    let too_long = MAX_OBJECT_LEN as u32 + 1;
    assert_eq!(
        ask(
            &mut server,
            &mut od,
            initiate_segmented(0x1008, Some(too_long))
        ),
        abort(0x1008, 0, SdoAbortCode::LENGTH_TOO_HIGH)
    );
    assert!(!server.in_transfer());

    // no size indicated: the 10th full segment passes 64 bytes
    ask(&mut server, &mut od, initiate_segmented(0x1008, None));
    let mut toggle = false;
    for _ in 0..MAX_OBJECT_LEN / 7 {
        assert_eq!(
            ask(&mut server, &mut od, segment(b"0123456", toggle, false)),
            SdoResponse::DownloadSegmentAck { toggle }
        );
        toggle = !toggle;
    }
    assert_eq!(
        ask(&mut server, &mut od, segment(b"0123456", toggle, true)),
        abort(0x1008, 0, SdoAbortCode::LENGTH_TOO_HIGH)
    );
    assert!(!server.in_transfer());

    // exactly 64 bytes without a size pass
    ask(&mut server, &mut od, initiate_segmented(0x1008, None));
    let mut toggle = false;
    for _ in 0..MAX_OBJECT_LEN / 7 {
        ask(&mut server, &mut od, segment(b"0123456", toggle, false));
        toggle = !toggle;
    }
    assert_eq!(
        ask(&mut server, &mut od, segment(b"0", toggle, true)),
        SdoResponse::DownloadSegmentAck { toggle }
    );
    assert_eq!(od.objects[&(0x1008, 0)].len(), MAX_OBJECT_LEN);

    // fewer bytes than indicated
    let writes = od.writes;
    ask(&mut server, &mut od, initiate_segmented(0x1008, Some(9)));
    assert_eq!(
        ask(&mut server, &mut od, segment(b"abc", false, true)),
        abort(0x1008, 0, SdoAbortCode::LENGTH_MISMATCH)
    );
    assert_eq!(od.writes, writes);
}

#[test]
fn a_toggle_that_did_not_alternate_aborts_the_transfer() {
    let (mut server, mut od) = (SdoServer::new(node()), Dictionary::sample());
    ask(
        &mut server,
        &mut od,
        SdoRequest::InitiateUpload {
            index: 0x1008,
            sub: 0,
        },
    );
    assert!(matches!(
        ask(
            &mut server,
            &mut od,
            SdoRequest::UploadSegment { toggle: false }
        ),
        SdoResponse::UploadSegment { .. }
    ));
    assert_eq!(
        ask(
            &mut server,
            &mut od,
            SdoRequest::UploadSegment { toggle: false }
        ),
        abort(0x1008, 0, SdoAbortCode::TOGGLE_BIT)
    );
    assert!(!server.in_transfer());

    ask(&mut server, &mut od, initiate_segmented(0x1008, Some(14)));
    ask(&mut server, &mut od, segment(b"0123456", false, false));
    assert_eq!(
        ask(&mut server, &mut od, segment(b"0123456", false, true)),
        abort(0x1008, 0, SdoAbortCode::TOGGLE_BIT)
    );
    assert_eq!(od.writes, 0);
    // the first segment must have toggle 0
    ask(&mut server, &mut od, initiate_segmented(0x1008, Some(1)));
    assert_eq!(
        ask(&mut server, &mut od, segment(b"x", true, true)),
        abort(0x1008, 0, SdoAbortCode::TOGGLE_BIT)
    );
}

#[test]
fn segments_without_their_transfer_and_block_requests_are_unknown_commands() {
    let (mut server, mut od) = (SdoServer::new(node()), Dictionary::sample());
    assert_eq!(
        ask(
            &mut server,
            &mut od,
            SdoRequest::UploadSegment { toggle: false }
        ),
        abort(0, 0, SdoAbortCode::COMMAND_SPECIFIER)
    );
    assert_eq!(
        ask(&mut server, &mut od, segment(b"x", false, true)),
        abort(0, 0, SdoAbortCode::COMMAND_SPECIFIER)
    );
    // a download segment in an upload ends the upload
    ask(
        &mut server,
        &mut od,
        SdoRequest::InitiateUpload {
            index: 0x1008,
            sub: 0,
        },
    );
    assert_eq!(
        ask(&mut server, &mut od, segment(b"x", false, true)),
        abort(0x1008, 0, SdoAbortCode::COMMAND_SPECIFIER)
    );
    assert!(!server.in_transfer());
    // block download (ccs 6) and block upload (ccs 5) initiates
    for command in [0xC6u8, 0xA4] {
        let frame =
            CanFrame::new_standard(0x605, &[command, 0x08, 0x10, 0x00, 28, 0, 0, 0]).unwrap();
        let answer = server.on_frame(&frame, &mut od).expect("an abort");
        assert_eq!(
            SdoResponse::decode(answer.data()),
            Ok(abort(0x1008, 0, SdoAbortCode::COMMAND_SPECIFIER))
        );
    }
}

#[test]
fn a_new_initiate_replaces_the_transfer_in_progress() {
    let (mut server, mut od) = (SdoServer::new(node()), Dictionary::sample());
    ask(&mut server, &mut od, initiate_segmented(0x1008, Some(14)));
    ask(&mut server, &mut od, segment(b"0123456", false, false));
    // the client starts over with an upload
    let answer = ask(
        &mut server,
        &mut od,
        SdoRequest::InitiateUpload {
            index: 0x1008,
            sub: 0,
        },
    );
    assert!(matches!(
        answer,
        SdoResponse::InitiateUpload { size: Some(28), .. }
    ));
    match ask(
        &mut server,
        &mut od,
        SdoRequest::UploadSegment { toggle: false },
    ) {
        SdoResponse::UploadSegment {
            data,
            len: 7,
            last: false,
            ..
        } => assert_eq!(&data, &NAME[..7]),
        other => panic!("{other:?}"),
    }
    assert_eq!(od.writes, 0, "the dropped download wrote nothing");
}

#[test]
fn a_client_abort_ends_the_transfer_unanswered() {
    let (mut server, mut od) = (SdoServer::new(node()), Dictionary::sample());
    ask(
        &mut server,
        &mut od,
        SdoRequest::InitiateUpload {
            index: 0x1008,
            sub: 0,
        },
    );
    let request = SdoRequest::Abort {
        index: 0x1008,
        sub: 0,
        code: SdoAbortCode::TIMEOUT,
    };
    assert_eq!(server.on_frame(&request.encode(node()), &mut od), None);
    assert!(!server.in_transfer());
}

#[test]
fn frames_of_others_are_ignored_and_wrong_lengths_aborted() {
    let (mut server, mut od) = (SdoServer::new(node()), Dictionary::sample());
    let upload = [0x40, 0x08, 0x10, 0x00, 0, 0, 0, 0];
    let others = [
        CanFrame::new_standard(0x606, &upload).unwrap(),
        CanFrame::new_standard(0x585, &upload).unwrap(),
        CanFrame::new_extended(0x605, &upload).unwrap(),
        CanFrame::new_remote(0x605, false, 8).unwrap(),
        CanFrame::new_error(0x605, upload).unwrap(),
    ];
    for frame in others {
        assert_eq!(server.on_frame(&frame, &mut od), None, "{frame}");
    }
    ask(
        &mut server,
        &mut od,
        SdoRequest::InitiateUpload {
            index: 0x1008,
            sub: 0,
        },
    );
    let short = CanFrame::new_standard(0x605, &[0x60]).unwrap();
    let answer = server.on_frame(&short, &mut od).expect("an abort");
    assert_eq!(
        SdoResponse::decode(answer.data()),
        Ok(abort(0x1008, 0, SdoAbortCode::GENERAL))
    );
    assert!(!server.in_transfer());
    let short = CanFrame::new_standard(0x605, &[0x40, 0x17, 0x10, 0x00]).unwrap();
    let answer = server.on_frame(&short, &mut od).expect("an abort");
    assert_eq!(
        SdoResponse::decode(answer.data()),
        Ok(abort(0x1017, 0, SdoAbortCode::GENERAL))
    );
}

proptest! {
    /// Any sequence of frames on the request COB-ID gets an answer that decodes, or none;
    /// the server never panics and never writes more than it may hold.
    #[test]
    fn arbitrary_frames_never_panic(frames in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..=8), 1..20)) {
        let (mut server, mut od) = (SdoServer::new(node()), Dictionary::sample());
        for bytes in frames {
            let frame = CanFrame::new_standard(0x605, &bytes).unwrap();
            if let Some(answer) = server.on_frame(&frame, &mut od) {
                prop_assert_eq!(answer.id(), 0x585);
                prop_assert!(SdoResponse::decode(answer.data()).is_ok());
            }
        }
        prop_assert!(od.objects.values().all(|value| value.len() <= MAX_OBJECT_LEN));
    }
}
