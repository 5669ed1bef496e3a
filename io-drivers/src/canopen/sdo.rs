//! SDO frames (CiA 301 7.2.4): client -> server on 0x600 + node, server -> client on
//! 0x580 + node, 8 bytes each. Expedited (up to 4 bytes in the initiate frame) and segmented
//! (7 bytes a segment, toggle bit) upload and download; abort with a 32-bit code.
//! Block transfer is not supported (a server aborts it with
//! [`SdoAbortCode::COMMAND_SPECIFIER`]).
//!
//! Byte 0 of every SDO frame is the command specifier (bits 7..5) and its flags; bytes 1..=2
//! the index (little endian), byte 3 the sub-index ("multiplexer"), bytes 4..=7 the data, size
//! or abort code. Segments carry 7 data bytes in bytes 1..=7. Decoding never panics: any
//! payload other than 8 bytes is [`SdoFrameError::Length`], an unknown or block-transfer
//! specifier [`SdoFrameError::CommandSpecifier`].
//!
//! In the initiate frames `expedited: Some((data, len))` carries `len` (1..=4) valid bytes;
//! `size` says whether the size is indicated. Expedited with the size indicated encodes `len`
//! (the frame's `n` bits) and decodes as `size: Some(len)`; expedited without it carries all 4
//! bytes (`len` 4, `size: None`). A segmented initiate (`expedited: None`) carries the size in
//! bytes 4..=7 when `size` is `Some`.

use crate::frame::CanFrame;
use crate::protocol::NodeId;

/// COB-ID base of client -> server SDOs (+ node id).
pub const COB_SDO_RX_BASE: u32 = 0x600;
/// COB-ID base of server -> client SDOs (+ node id).
pub const COB_SDO_TX_BASE: u32 = 0x580;

/// An SDO abort code (CiA 301 table 22).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SdoAbortCode(pub u32);

impl SdoAbortCode {
    pub const TOGGLE_BIT: SdoAbortCode = SdoAbortCode(0x0503_0000);
    pub const TIMEOUT: SdoAbortCode = SdoAbortCode(0x0504_0000);
    pub const COMMAND_SPECIFIER: SdoAbortCode = SdoAbortCode(0x0504_0001);
    pub const INVALID_BLOCK_SIZE: SdoAbortCode = SdoAbortCode(0x0504_0002);
    pub const INVALID_SEQUENCE_NUMBER: SdoAbortCode = SdoAbortCode(0x0504_0003);
    pub const CRC_ERROR: SdoAbortCode = SdoAbortCode(0x0504_0004);
    pub const OUT_OF_MEMORY: SdoAbortCode = SdoAbortCode(0x0504_0005);
    pub const UNSUPPORTED_ACCESS: SdoAbortCode = SdoAbortCode(0x0601_0000);
    pub const WRITE_ONLY: SdoAbortCode = SdoAbortCode(0x0601_0001);
    pub const READ_ONLY: SdoAbortCode = SdoAbortCode(0x0601_0002);
    pub const OBJECT_DOES_NOT_EXIST: SdoAbortCode = SdoAbortCode(0x0602_0000);
    pub const CANNOT_MAP: SdoAbortCode = SdoAbortCode(0x0604_0041);
    pub const PDO_LENGTH_EXCEEDED: SdoAbortCode = SdoAbortCode(0x0604_0042);
    pub const GENERAL_INCOMPATIBILITY: SdoAbortCode = SdoAbortCode(0x0604_0043);
    pub const INTERNAL_INCOMPATIBILITY: SdoAbortCode = SdoAbortCode(0x0604_0047);
    pub const HARDWARE_ERROR: SdoAbortCode = SdoAbortCode(0x0606_0000);
    pub const LENGTH_MISMATCH: SdoAbortCode = SdoAbortCode(0x0607_0010);
    pub const LENGTH_TOO_HIGH: SdoAbortCode = SdoAbortCode(0x0607_0012);
    pub const LENGTH_TOO_LOW: SdoAbortCode = SdoAbortCode(0x0607_0013);
    pub const SUB_INDEX_DOES_NOT_EXIST: SdoAbortCode = SdoAbortCode(0x0609_0011);
    pub const VALUE_RANGE: SdoAbortCode = SdoAbortCode(0x0609_0030);
    pub const VALUE_TOO_HIGH: SdoAbortCode = SdoAbortCode(0x0609_0031);
    pub const VALUE_TOO_LOW: SdoAbortCode = SdoAbortCode(0x0609_0032);
    pub const MAX_LESS_THAN_MIN: SdoAbortCode = SdoAbortCode(0x0609_0036);
    pub const RESOURCE_NOT_AVAILABLE: SdoAbortCode = SdoAbortCode(0x060A_0023);
    pub const GENERAL: SdoAbortCode = SdoAbortCode(0x0800_0000);
    pub const CANNOT_STORE: SdoAbortCode = SdoAbortCode(0x0800_0020);
    pub const CANNOT_STORE_LOCAL_CONTROL: SdoAbortCode = SdoAbortCode(0x0800_0021);
    pub const CANNOT_STORE_DEVICE_STATE: SdoAbortCode = SdoAbortCode(0x0800_0022);
    pub const NO_OBJECT_DICTIONARY: SdoAbortCode = SdoAbortCode(0x0800_0023);
    pub const NO_DATA: SdoAbortCode = SdoAbortCode(0x0800_0024);

    /// Every abort code CiA 301 defines, with its text (the one table [`Self::text`] reads).
    pub const TABLE: [(SdoAbortCode, &'static str); 31] = [
        (Self::TOGGLE_BIT, "toggle bit not alternated"),
        (Self::TIMEOUT, "SDO protocol timed out"),
        (
            Self::COMMAND_SPECIFIER,
            "client/server command specifier not valid or unknown",
        ),
        (
            Self::INVALID_BLOCK_SIZE,
            "invalid block size (block mode only)",
        ),
        (
            Self::INVALID_SEQUENCE_NUMBER,
            "invalid sequence number (block mode only)",
        ),
        (Self::CRC_ERROR, "CRC error (block mode only)"),
        (Self::OUT_OF_MEMORY, "out of memory"),
        (Self::UNSUPPORTED_ACCESS, "unsupported access to an object"),
        (Self::WRITE_ONLY, "attempt to read a write only object"),
        (Self::READ_ONLY, "attempt to write a read only object"),
        (
            Self::OBJECT_DOES_NOT_EXIST,
            "object does not exist in the object dictionary",
        ),
        (Self::CANNOT_MAP, "object cannot be mapped to the PDO"),
        (
            Self::PDO_LENGTH_EXCEEDED,
            "the number and length of the objects to be mapped would exceed PDO length",
        ),
        (
            Self::GENERAL_INCOMPATIBILITY,
            "general parameter incompatibility reason",
        ),
        (
            Self::INTERNAL_INCOMPATIBILITY,
            "general internal incompatibility in the device",
        ),
        (
            Self::HARDWARE_ERROR,
            "access failed due to a hardware error",
        ),
        (
            Self::LENGTH_MISMATCH,
            "data type does not match, length of service parameter does not match",
        ),
        (
            Self::LENGTH_TOO_HIGH,
            "data type does not match, length of service parameter too high",
        ),
        (
            Self::LENGTH_TOO_LOW,
            "data type does not match, length of service parameter too low",
        ),
        (Self::SUB_INDEX_DOES_NOT_EXIST, "sub-index does not exist"),
        (
            Self::VALUE_RANGE,
            "invalid value for parameter (download only)",
        ),
        (
            Self::VALUE_TOO_HIGH,
            "value of parameter written too high (download only)",
        ),
        (
            Self::VALUE_TOO_LOW,
            "value of parameter written too low (download only)",
        ),
        (
            Self::MAX_LESS_THAN_MIN,
            "maximum value is less than minimum value",
        ),
        (
            Self::RESOURCE_NOT_AVAILABLE,
            "resource not available: SDO connection",
        ),
        (Self::GENERAL, "general error"),
        (
            Self::CANNOT_STORE,
            "data cannot be transferred or stored to the application",
        ),
        (
            Self::CANNOT_STORE_LOCAL_CONTROL,
            "data cannot be transferred or stored to the application because of local control",
        ),
        (
            Self::CANNOT_STORE_DEVICE_STATE,
            "data cannot be transferred or stored to the application because of the present \
             device state",
        ),
        (
            Self::NO_OBJECT_DICTIONARY,
            "object dictionary dynamic generation fails or no object dictionary is present",
        ),
        (Self::NO_DATA, "no data available"),
    ];

    /// The code's meaning as CiA 301 words it ("object does not exist in the object
    /// dictionary"), or "unknown abort code" for a code CiA 301 does not define.
    pub fn text(self) -> &'static str {
        Self::TABLE
            .iter()
            .find(|(code, _)| *code == self)
            .map_or("unknown abort code", |(_, text)| text)
    }
}

impl std::fmt::Display for SdoAbortCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "0x{:08X} ({})", self.0, self.text())
    }
}

/// A client -> server SDO frame, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoRequest {
    /// Initiate download (ccs 1): expedited with up to 4 bytes, or segmented with the size.
    InitiateDownload {
        index: u16,
        sub: u8,
        expedited: Option<([u8; 4], u8)>,
        size: Option<u32>,
    },
    /// Download segment (ccs 0): up to 7 bytes, toggle, last.
    DownloadSegment {
        toggle: bool,
        data: [u8; 7],
        len: u8,
        last: bool,
    },
    /// Initiate upload (ccs 2).
    InitiateUpload { index: u16, sub: u8 },
    /// Upload segment request (ccs 3).
    UploadSegment { toggle: bool },
    /// Abort (cs 4).
    Abort {
        index: u16,
        sub: u8,
        code: SdoAbortCode,
    },
}

/// A server -> client SDO frame, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SdoResponse {
    /// Initiate download response (scs 3).
    DownloadAck { index: u16, sub: u8 },
    /// Download segment response (scs 1).
    DownloadSegmentAck { toggle: bool },
    /// Initiate upload response (scs 2): expedited data, or the size of a segmented upload.
    InitiateUpload {
        index: u16,
        sub: u8,
        expedited: Option<([u8; 4], u8)>,
        size: Option<u32>,
    },
    /// Upload segment response (scs 0).
    UploadSegment {
        toggle: bool,
        data: [u8; 7],
        len: u8,
        last: bool,
    },
    /// Abort (cs 4).
    Abort {
        index: u16,
        sub: u8,
        code: SdoAbortCode,
    },
}

/// A frame that is not a valid SDO of the expected direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SdoFrameError {
    #[error("SDO frame has {0} bytes, not 8")]
    Length(usize),
    #[error("SDO command specifier {0:#04x} is not one this side understands")]
    CommandSpecifier(u8),
}

/// Command specifier of an abort, both directions.
const CS_ABORT: u8 = 4;
/// Client command specifiers.
const CCS_DOWNLOAD_SEGMENT: u8 = 0;
const CCS_INITIATE_DOWNLOAD: u8 = 1;
const CCS_INITIATE_UPLOAD: u8 = 2;
const CCS_UPLOAD_SEGMENT: u8 = 3;
/// Server command specifiers.
const SCS_UPLOAD_SEGMENT: u8 = 0;
const SCS_DOWNLOAD_SEGMENT: u8 = 1;
const SCS_INITIATE_UPLOAD: u8 = 2;
const SCS_INITIATE_DOWNLOAD: u8 = 3;
/// Toggle bit of a segment (and its acknowledge).
const TOGGLE: u8 = 0x10;
/// "No more segments" bit of a segment.
const LAST: u8 = 0x01;
/// Expedited bit of an initiate.
const EXPEDITED: u8 = 0x02;
/// Size-indicated bit of an initiate.
const SIZE_INDICATED: u8 = 0x01;

/// The index and sub-index ("multiplexer") in bytes 1..=3 of an SDO payload; 0:0 when the
/// payload is too short to hold one. For aborting a frame that does not decode.
pub fn multiplexer(data: &[u8]) -> (u16, u8) {
    match data {
        [_, lo, hi, sub, ..] => (u16::from_le_bytes([*lo, *hi]), *sub),
        _ => (0, 0),
    }
}

fn frame(cob_id: u32, bytes: &[u8; 8]) -> CanFrame {
    match CanFrame::new_standard(cob_id, bytes) {
        Ok(frame) => frame,
        // 0x580/0x600 + a node id (1..=127) fits in 11 bits and 8 bytes is a classic length.
        Err(error) => unreachable!("SDO frame {cob_id:#x}: {error}"),
    }
}

fn with_multiplexer(command: u8, index: u16, sub: u8, tail: [u8; 4]) -> [u8; 8] {
    let [lo, hi] = index.to_le_bytes();
    [command, lo, hi, sub, tail[0], tail[1], tail[2], tail[3]]
}

/// Byte 0 and bytes 4..=7 of an initiate (download request or upload response).
fn initiate(command: u8, expedited: Option<([u8; 4], u8)>, size: Option<u32>) -> (u8, [u8; 4]) {
    let base = command << 5;
    match (expedited, size) {
        (Some((data, len)), Some(_)) => {
            let len = len.clamp(1, 4);
            let mut tail = [0; 4];
            tail[..usize::from(len)].copy_from_slice(&data[..usize::from(len)]);
            (base | ((4 - len) << 2) | EXPEDITED | SIZE_INDICATED, tail)
        }
        (Some((data, _)), None) => (base | EXPEDITED, data),
        (None, Some(size)) => (base | SIZE_INDICATED, size.to_le_bytes()),
        (None, None) => (base, [0; 4]),
    }
}

type Initiate = (u16, u8, Option<([u8; 4], u8)>, Option<u32>);

fn decode_initiate(bytes: &[u8; 8]) -> Initiate {
    let (index, sub) = multiplexer(bytes);
    let tail = [bytes[4], bytes[5], bytes[6], bytes[7]];
    let flags = bytes[0];
    match (flags & EXPEDITED != 0, flags & SIZE_INDICATED != 0) {
        (true, true) => {
            let len = 4 - ((flags >> 2) & 0x03);
            let mut data = [0; 4];
            data[..usize::from(len)].copy_from_slice(&tail[..usize::from(len)]);
            (index, sub, Some((data, len)), Some(u32::from(len)))
        }
        (true, false) => (index, sub, Some((tail, 4)), None),
        (false, true) => (index, sub, None, Some(u32::from_le_bytes(tail))),
        (false, false) => (index, sub, None, None),
    }
}

/// Byte 0 and bytes 1..=7 of a segment.
fn segment(command: u8, toggle: bool, data: [u8; 7], len: u8, last: bool) -> [u8; 8] {
    let len = len.min(7);
    let mut bytes = [0; 8];
    bytes[0] = (command << 5) | ((7 - len) << 1);
    if toggle {
        bytes[0] |= TOGGLE;
    }
    if last {
        bytes[0] |= LAST;
    }
    bytes[1..1 + usize::from(len)].copy_from_slice(&data[..usize::from(len)]);
    bytes
}

fn decode_segment(bytes: &[u8; 8]) -> (bool, [u8; 7], u8, bool) {
    let len = 7 - ((bytes[0] >> 1) & 0x07);
    let mut data = [0; 7];
    data[..usize::from(len)].copy_from_slice(&bytes[1..1 + usize::from(len)]);
    (bytes[0] & TOGGLE != 0, data, len, bytes[0] & LAST != 0)
}

fn eight_bytes(data: &[u8]) -> Result<&[u8; 8], SdoFrameError> {
    data.try_into()
        .map_err(|_| SdoFrameError::Length(data.len()))
}

fn abort_bytes(index: u16, sub: u8, code: SdoAbortCode) -> [u8; 8] {
    with_multiplexer(CS_ABORT << 5, index, sub, code.0.to_le_bytes())
}

fn decode_abort(bytes: &[u8; 8]) -> (u16, u8, SdoAbortCode) {
    let (index, sub) = multiplexer(bytes);
    (
        index,
        sub,
        SdoAbortCode(u32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]])),
    )
}

impl SdoRequest {
    /// The frame to `node`'s server (COB-ID 0x600 + node).
    pub fn encode(&self, node: NodeId) -> CanFrame {
        frame(COB_SDO_RX_BASE + u32::from(node.get()), &self.to_bytes())
    }
    /// The 8 payload bytes.
    pub fn to_bytes(&self) -> [u8; 8] {
        match *self {
            SdoRequest::InitiateDownload {
                index,
                sub,
                expedited,
                size,
            } => {
                let (command, tail) = initiate(CCS_INITIATE_DOWNLOAD, expedited, size);
                with_multiplexer(command, index, sub, tail)
            }
            SdoRequest::DownloadSegment {
                toggle,
                data,
                len,
                last,
            } => segment(CCS_DOWNLOAD_SEGMENT, toggle, data, len, last),
            SdoRequest::InitiateUpload { index, sub } => {
                with_multiplexer(CCS_INITIATE_UPLOAD << 5, index, sub, [0; 4])
            }
            SdoRequest::UploadSegment { toggle } => {
                let mut bytes = [0; 8];
                bytes[0] = (CCS_UPLOAD_SEGMENT << 5) | if toggle { TOGGLE } else { 0 };
                bytes
            }
            SdoRequest::Abort { index, sub, code } => abort_bytes(index, sub, code),
        }
    }
    /// The request in an 8-byte payload.
    pub fn decode(data: &[u8]) -> Result<SdoRequest, SdoFrameError> {
        let bytes = eight_bytes(data)?;
        Ok(match bytes[0] >> 5 {
            CCS_DOWNLOAD_SEGMENT => {
                let (toggle, data, len, last) = decode_segment(bytes);
                SdoRequest::DownloadSegment {
                    toggle,
                    data,
                    len,
                    last,
                }
            }
            CCS_INITIATE_DOWNLOAD => {
                let (index, sub, expedited, size) = decode_initiate(bytes);
                SdoRequest::InitiateDownload {
                    index,
                    sub,
                    expedited,
                    size,
                }
            }
            CCS_INITIATE_UPLOAD => {
                let (index, sub) = multiplexer(bytes);
                SdoRequest::InitiateUpload { index, sub }
            }
            CCS_UPLOAD_SEGMENT => SdoRequest::UploadSegment {
                toggle: bytes[0] & TOGGLE != 0,
            },
            CS_ABORT => {
                let (index, sub, code) = decode_abort(bytes);
                SdoRequest::Abort { index, sub, code }
            }
            // 5 block upload, 6 block download, 7 undefined
            other => return Err(SdoFrameError::CommandSpecifier(other)),
        })
    }
}

impl SdoResponse {
    /// The frame from `node`'s server (COB-ID 0x580 + node).
    pub fn encode(&self, node: NodeId) -> CanFrame {
        frame(COB_SDO_TX_BASE + u32::from(node.get()), &self.to_bytes())
    }
    /// The 8 payload bytes.
    pub fn to_bytes(&self) -> [u8; 8] {
        match *self {
            SdoResponse::DownloadAck { index, sub } => {
                with_multiplexer(SCS_INITIATE_DOWNLOAD << 5, index, sub, [0; 4])
            }
            SdoResponse::DownloadSegmentAck { toggle } => {
                let mut bytes = [0; 8];
                bytes[0] = (SCS_DOWNLOAD_SEGMENT << 5) | if toggle { TOGGLE } else { 0 };
                bytes
            }
            SdoResponse::InitiateUpload {
                index,
                sub,
                expedited,
                size,
            } => {
                let (command, tail) = initiate(SCS_INITIATE_UPLOAD, expedited, size);
                with_multiplexer(command, index, sub, tail)
            }
            SdoResponse::UploadSegment {
                toggle,
                data,
                len,
                last,
            } => segment(SCS_UPLOAD_SEGMENT, toggle, data, len, last),
            SdoResponse::Abort { index, sub, code } => abort_bytes(index, sub, code),
        }
    }
    /// The response in an 8-byte payload.
    pub fn decode(data: &[u8]) -> Result<SdoResponse, SdoFrameError> {
        let bytes = eight_bytes(data)?;
        Ok(match bytes[0] >> 5 {
            SCS_UPLOAD_SEGMENT => {
                let (toggle, data, len, last) = decode_segment(bytes);
                SdoResponse::UploadSegment {
                    toggle,
                    data,
                    len,
                    last,
                }
            }
            SCS_DOWNLOAD_SEGMENT => SdoResponse::DownloadSegmentAck {
                toggle: bytes[0] & TOGGLE != 0,
            },
            SCS_INITIATE_UPLOAD => {
                let (index, sub, expedited, size) = decode_initiate(bytes);
                SdoResponse::InitiateUpload {
                    index,
                    sub,
                    expedited,
                    size,
                }
            }
            SCS_INITIATE_DOWNLOAD => {
                let (index, sub) = multiplexer(bytes);
                SdoResponse::DownloadAck { index, sub }
            }
            CS_ABORT => {
                let (index, sub, code) = decode_abort(bytes);
                SdoResponse::Abort { index, sub, code }
            }
            // 5 block download response, 6 block upload response, 7 undefined
            other => return Err(SdoFrameError::CommandSpecifier(other)),
        })
    }
}
