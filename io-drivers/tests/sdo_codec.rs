//! The SDO codec (CiA 301 7.2.4) against frames written out by hand from the standard's
//! layouts, its round trips, the abort-code table, and decoding arbitrary bytes without a
//! panic.

use io_drivers::canopen::sdo::{multiplexer, SdoFrameError, SdoRequest, SdoResponse};
use io_drivers::canopen::SdoAbortCode;
use io_drivers::NodeId;
use proptest::prelude::*;

fn node(id: u8) -> NodeId {
    NodeId::new(id).unwrap()
}

#[test]
fn requests_have_the_cia301_bytes() {
    let cases: [(SdoRequest, [u8; 8]); 9] = [
        (
            SdoRequest::InitiateUpload {
                index: 0x1018,
                sub: 1,
            },
            [0x40, 0x18, 0x10, 0x01, 0, 0, 0, 0],
        ),
        (
            SdoRequest::InitiateDownload {
                index: 0x1017,
                sub: 0,
                expedited: Some(([0xE8, 0x03, 0, 0], 2)),
                size: Some(2),
            },
            [0x2B, 0x17, 0x10, 0x00, 0xE8, 0x03, 0, 0],
        ),
        (
            SdoRequest::InitiateDownload {
                index: 0x6443,
                sub: 2,
                expedited: Some(([1, 0, 0, 0], 1)),
                size: Some(1),
            },
            [0x2F, 0x43, 0x64, 0x02, 1, 0, 0, 0],
        ),
        (
            SdoRequest::InitiateDownload {
                index: 0x1800,
                sub: 1,
                expedited: Some(([0x85, 0x01, 0, 0x80], 4)),
                size: Some(4),
            },
            [0x23, 0x00, 0x18, 0x01, 0x85, 0x01, 0, 0x80],
        ),
        (
            SdoRequest::InitiateDownload {
                index: 0x2000,
                sub: 0,
                expedited: Some(([1, 2, 3, 4], 4)),
                size: None,
            },
            [0x22, 0x00, 0x20, 0x00, 1, 2, 3, 4],
        ),
        (
            SdoRequest::InitiateDownload {
                index: 0x1008,
                sub: 0,
                expedited: None,
                size: Some(10),
            },
            [0x21, 0x08, 0x10, 0x00, 10, 0, 0, 0],
        ),
        (
            SdoRequest::DownloadSegment {
                toggle: true,
                data: [b'a', b'b', b'c', 0, 0, 0, 0],
                len: 3,
                last: true,
            },
            // ccs 0, t=1, n=4 (bytes without data), c=1
            [0x19, b'a', b'b', b'c', 0, 0, 0, 0],
        ),
        (
            SdoRequest::UploadSegment { toggle: true },
            [0x70, 0, 0, 0, 0, 0, 0, 0],
        ),
        (
            SdoRequest::Abort {
                index: 0x1008,
                sub: 0,
                code: SdoAbortCode::TIMEOUT,
            },
            [0x80, 0x08, 0x10, 0x00, 0x00, 0x00, 0x04, 0x05],
        ),
    ];
    for (request, bytes) in cases {
        let frame = request.encode(node(5));
        assert_eq!(frame.id(), 0x605, "{request:?}");
        assert_eq!(frame.data(), bytes, "{request:?}");
        assert_eq!(SdoRequest::decode(&bytes), Ok(request), "{bytes:02X?}");
    }
}

#[test]
fn responses_have_the_cia301_bytes() {
    let cases: [(SdoResponse, [u8; 8]); 7] = [
        (
            SdoResponse::InitiateUpload {
                index: 0x1000,
                sub: 0,
                expedited: Some(([0x91, 0x01, 0x0C, 0x00], 4)),
                size: Some(4),
            },
            [0x43, 0x00, 0x10, 0x00, 0x91, 0x01, 0x0C, 0x00],
        ),
        (
            SdoResponse::InitiateUpload {
                index: 0x1001,
                sub: 0,
                expedited: Some(([0x81, 0, 0, 0], 1)),
                size: Some(1),
            },
            [0x4F, 0x01, 0x10, 0x00, 0x81, 0, 0, 0],
        ),
        (
            SdoResponse::InitiateUpload {
                index: 0x1008,
                sub: 0,
                expedited: None,
                size: Some(28),
            },
            [0x41, 0x08, 0x10, 0x00, 28, 0, 0, 0],
        ),
        (
            SdoResponse::DownloadAck {
                index: 0x1017,
                sub: 0,
            },
            [0x60, 0x17, 0x10, 0x00, 0, 0, 0, 0],
        ),
        (
            SdoResponse::DownloadSegmentAck { toggle: true },
            [0x30, 0, 0, 0, 0, 0, 0, 0],
        ),
        (
            SdoResponse::UploadSegment {
                toggle: false,
                data: *b"pneuma ",
                len: 7,
                last: false,
            },
            [0x00, b'p', b'n', b'e', b'u', b'm', b'a', b' '],
        ),
        (
            SdoResponse::Abort {
                index: 0x6401,
                sub: 9,
                code: SdoAbortCode::SUB_INDEX_DOES_NOT_EXIST,
            },
            [0x80, 0x01, 0x64, 0x09, 0x11, 0x00, 0x09, 0x06],
        ),
    ];
    for (response, bytes) in cases {
        let frame = response.encode(node(0x7F));
        assert_eq!(frame.id(), 0x5FF, "{response:?}");
        assert_eq!(frame.data(), bytes, "{response:?}");
        assert_eq!(SdoResponse::decode(&bytes), Ok(response), "{bytes:02X?}");
    }
    // the last segment: n = 7 - len, c = 1
    let last = SdoResponse::UploadSegment {
        toggle: true,
        data: [1, 2, 0, 0, 0, 0, 0],
        len: 2,
        last: true,
    };
    assert_eq!(last.to_bytes()[0], 0x10 | (5 << 1) | 1);
}

#[test]
fn block_transfer_and_wrong_lengths_are_errors() {
    // ccs 5 block upload, 6 block download, 7 undefined
    for command in [0xA0u8, 0xC0, 0xC6, 0xE0] {
        let bytes = [command, 0x08, 0x10, 0, 0, 0, 0, 0];
        assert_eq!(
            SdoRequest::decode(&bytes),
            Err(SdoFrameError::CommandSpecifier(command >> 5))
        );
        assert_eq!(
            SdoResponse::decode(&bytes),
            Err(SdoFrameError::CommandSpecifier(command >> 5))
        );
    }
    for len in [0usize, 1, 4, 7, 9] {
        let bytes = vec![0x40; len];
        assert_eq!(SdoRequest::decode(&bytes), Err(SdoFrameError::Length(len)));
        assert_eq!(SdoResponse::decode(&bytes), Err(SdoFrameError::Length(len)));
    }
    assert_eq!(multiplexer(&[0x40, 0x18, 0x10, 0x02]), (0x1018, 2));
    assert_eq!(multiplexer(&[0x40, 0x18]), (0, 0));
}

#[test]
fn every_cia301_abort_code_has_its_text() {
    let expected = [
        (0x0503_0000, "toggle bit not alternated"),
        (0x0504_0000, "SDO protocol timed out"),
        (
            0x0504_0001,
            "client/server command specifier not valid or unknown",
        ),
        (0x0504_0002, "invalid block size"),
        (0x0504_0003, "invalid sequence number"),
        (0x0504_0004, "CRC error"),
        (0x0504_0005, "out of memory"),
        (0x0601_0000, "unsupported access"),
        (0x0601_0001, "attempt to read a write only object"),
        (0x0601_0002, "attempt to write a read only object"),
        (0x0602_0000, "object does not exist"),
        (0x0604_0041, "object cannot be mapped to the PDO"),
        (0x0604_0042, "would exceed PDO length"),
        (0x0604_0043, "general parameter incompatibility"),
        (0x0604_0047, "general internal incompatibility"),
        (0x0606_0000, "access failed due to a hardware error"),
        (
            0x0607_0010,
            "does not match, length of service parameter does not match",
        ),
        (0x0607_0012, "too high"),
        (0x0607_0013, "too low"),
        (0x0609_0011, "sub-index does not exist"),
        (0x0609_0030, "invalid value for parameter"),
        (0x0609_0031, "value of parameter written too high"),
        (0x0609_0032, "value of parameter written too low"),
        (0x0609_0036, "maximum value is less than minimum value"),
        (0x060A_0023, "resource not available: SDO connection"),
        (0x0800_0000, "general error"),
        (
            0x0800_0020,
            "cannot be transferred or stored to the application",
        ),
        (0x0800_0021, "because of local control"),
        (0x0800_0022, "because of the present device state"),
        (0x0800_0023, "no object dictionary is present"),
        (0x0800_0024, "no data available"),
    ];
    assert_eq!(SdoAbortCode::TABLE.len(), expected.len());
    for (code, text) in expected {
        let got = SdoAbortCode(code).text();
        assert!(got.contains(text), "{code:#010x}: {got:?} lacks {text:?}");
    }
    for unknown in [0, 0x0503_0001, 0x0602_0001, 0x0800_0025, u32::MAX] {
        assert_eq!(SdoAbortCode(unknown).text(), "unknown abort code");
    }
    assert_eq!(
        SdoAbortCode::OBJECT_DOES_NOT_EXIST.to_string(),
        "0x06020000 (object does not exist in the object dictionary)"
    );
}

fn expedited() -> impl Strategy<Value = (Option<([u8; 4], u8)>, Option<u32>)> {
    prop_oneof![
        (any::<[u8; 4]>(), 1u8..=4).prop_map(|(mut data, len)| {
            data[usize::from(len)..].fill(0);
            (Some((data, len)), Some(u32::from(len)))
        }),
        any::<[u8; 4]>().prop_map(|data| (Some((data, 4)), None)),
        any::<u32>().prop_map(|size| (None, Some(size))),
        Just((None, None)),
    ]
}

fn segment() -> impl Strategy<Value = ([u8; 7], u8)> {
    (any::<[u8; 7]>(), 0u8..=7).prop_map(|(mut data, len)| {
        data[usize::from(len)..].fill(0);
        (data, len)
    })
}

fn request() -> impl Strategy<Value = SdoRequest> {
    prop_oneof![
        (any::<u16>(), any::<u8>(), expedited()).prop_map(|(index, sub, (expedited, size))| {
            SdoRequest::InitiateDownload {
                index,
                sub,
                expedited,
                size,
            }
        }),
        (any::<bool>(), segment(), any::<bool>()).prop_map(|(toggle, (data, len), last)| {
            SdoRequest::DownloadSegment {
                toggle,
                data,
                len,
                last,
            }
        }),
        (any::<u16>(), any::<u8>())
            .prop_map(|(index, sub)| SdoRequest::InitiateUpload { index, sub }),
        any::<bool>().prop_map(|toggle| SdoRequest::UploadSegment { toggle }),
        (any::<u16>(), any::<u8>(), any::<u32>()).prop_map(|(index, sub, code)| {
            SdoRequest::Abort {
                index,
                sub,
                code: SdoAbortCode(code),
            }
        }),
    ]
}

fn response() -> impl Strategy<Value = SdoResponse> {
    prop_oneof![
        (any::<u16>(), any::<u8>())
            .prop_map(|(index, sub)| SdoResponse::DownloadAck { index, sub }),
        any::<bool>().prop_map(|toggle| SdoResponse::DownloadSegmentAck { toggle }),
        (any::<u16>(), any::<u8>(), expedited()).prop_map(|(index, sub, (expedited, size))| {
            SdoResponse::InitiateUpload {
                index,
                sub,
                expedited,
                size,
            }
        }),
        (any::<bool>(), segment(), any::<bool>()).prop_map(|(toggle, (data, len), last)| {
            SdoResponse::UploadSegment {
                toggle,
                data,
                len,
                last,
            }
        }),
        (any::<u16>(), any::<u8>(), any::<u32>()).prop_map(|(index, sub, code)| {
            SdoResponse::Abort {
                index,
                sub,
                code: SdoAbortCode(code),
            }
        }),
    ]
}

proptest! {
    #[test]
    fn requests_round_trip(request in request(), id in 1u8..=127) {
        let frame = request.encode(node(id));
        prop_assert_eq!(frame.id(), 0x600 + u32::from(id));
        prop_assert_eq!(SdoRequest::decode(frame.data()), Ok(request));
    }

    #[test]
    fn responses_round_trip(response in response(), id in 1u8..=127) {
        let frame = response.encode(node(id));
        prop_assert_eq!(frame.id(), 0x580 + u32::from(id));
        prop_assert_eq!(SdoResponse::decode(frame.data()), Ok(response));
    }

    /// Any payload decodes or is an error; an 8-byte one that decodes re-encodes to a frame
    /// that decodes the same (the codec reads nothing it does not write).
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..=12)) {
        if let Ok(request) = SdoRequest::decode(&bytes) {
            prop_assert_eq!(SdoRequest::decode(&request.to_bytes()), Ok(request));
        }
        if let Ok(response) = SdoResponse::decode(&bytes) {
            prop_assert_eq!(SdoResponse::decode(&response.to_bytes()), Ok(response));
        }
        let _ = multiplexer(&bytes);
    }
}
