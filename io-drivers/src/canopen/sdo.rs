//! SDO frames (CiA 301 7.2.4): client -> server on 0x600 + node, server -> client on
//! 0x580 + node, 8 bytes each. Expedited (up to 4 bytes in the initiate frame) and segmented
//! (7 bytes a segment, toggle bit) upload and download; abort with a 32-bit code.
//! Block transfer is not supported (a server aborts it with
//! [`SdoAbortCode::COMMAND_SPECIFIER`]).
//!
//! SKELETON: filled in by the io-drivers canopen work (issue 15).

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
    pub const UNSUPPORTED_ACCESS: SdoAbortCode = SdoAbortCode(0x0601_0000);
    pub const WRITE_ONLY: SdoAbortCode = SdoAbortCode(0x0601_0001);
    pub const READ_ONLY: SdoAbortCode = SdoAbortCode(0x0601_0002);
    pub const OBJECT_DOES_NOT_EXIST: SdoAbortCode = SdoAbortCode(0x0602_0000);
    pub const CANNOT_MAP: SdoAbortCode = SdoAbortCode(0x0604_0041);
    pub const PDO_LENGTH_EXCEEDED: SdoAbortCode = SdoAbortCode(0x0604_0042);
    pub const GENERAL_INCOMPATIBILITY: SdoAbortCode = SdoAbortCode(0x0604_0043);
    pub const LENGTH_MISMATCH: SdoAbortCode = SdoAbortCode(0x0607_0010);
    pub const LENGTH_TOO_HIGH: SdoAbortCode = SdoAbortCode(0x0607_0012);
    pub const LENGTH_TOO_LOW: SdoAbortCode = SdoAbortCode(0x0607_0013);
    pub const SUB_INDEX_DOES_NOT_EXIST: SdoAbortCode = SdoAbortCode(0x0609_0011);
    pub const VALUE_RANGE: SdoAbortCode = SdoAbortCode(0x0609_0030);
    pub const VALUE_TOO_HIGH: SdoAbortCode = SdoAbortCode(0x0609_0031);
    pub const VALUE_TOO_LOW: SdoAbortCode = SdoAbortCode(0x0609_0032);
    pub const GENERAL: SdoAbortCode = SdoAbortCode(0x0800_0000);
    pub const CANNOT_STORE: SdoAbortCode = SdoAbortCode(0x0800_0020);
    pub const CANNOT_STORE_DEVICE_STATE: SdoAbortCode = SdoAbortCode(0x0800_0022);

    /// The code's meaning as CiA 301 words it ("object does not exist in the object
    /// dictionary"), or "unknown abort code" for a code CiA 301 does not define.
    pub fn text(self) -> &'static str {
        todo!()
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

impl SdoRequest {
    /// The frame to `node`'s server (COB-ID 0x600 + node).
    pub fn encode(&self, node: NodeId) -> CanFrame {
        let _ = node;
        todo!()
    }
    /// The request in an 8-byte payload.
    pub fn decode(data: &[u8]) -> Result<SdoRequest, SdoFrameError> {
        let _ = data;
        todo!()
    }
}

impl SdoResponse {
    /// The frame from `node`'s server (COB-ID 0x580 + node).
    pub fn encode(&self, node: NodeId) -> CanFrame {
        let _ = node;
        todo!()
    }
    /// The response in an 8-byte payload.
    pub fn decode(data: &[u8]) -> Result<SdoResponse, SdoFrameError> {
        let _ = data;
        todo!()
    }
}
