//! [`SdoServer`]: the server side of SDO over an [`ObjectDictionary`] (expedited and
//! segmented upload and download, toggle checks, abort on any protocol error). Pure: the
//! caller passes each request frame and sends the returned response.
//!
//! Rules (CiA 301 7.2.4.3):
//! - Values of up to 4 bytes are uploaded expedited (size indicated); longer ones, and empty
//!   ones, segmented with the size indicated. A segmented download is buffered and written
//!   to the dictionary once, on its last segment; past [`MAX_OBJECT_LEN`] bytes (indicated or
//!   received) it is aborted with [`SdoAbortCode::LENGTH_TOO_HIGH`], and a last segment that
//!   leaves fewer or more bytes than the indicated size with
//!   [`SdoAbortCode::LENGTH_MISMATCH`].
//! - A segment whose toggle bit did not alternate aborts the transfer
//!   ([`SdoAbortCode::TOGGLE_BIT`]); a segment without a transfer in progress, a segment of
//!   the wrong direction, and any block-transfer request are answered with
//!   [`SdoAbortCode::COMMAND_SPECIFIER`].
//! - A new initiate drops any transfer in progress (the client started over) and is served.
//! - A client's abort ends the transfer in progress; it is not answered.
//! - Frames not on the request COB-ID (0x600 + node), remote, error, extended and CAN FD
//!   frames are not this server's: `None`.
//! - A frame on the request COB-ID that is not 8 bytes long is answered with an abort
//!   ([`SdoAbortCode::GENERAL`]) and ends the transfer in progress: it is addressed to this
//!   server, so a client is waiting, and an abort tells it at once instead of letting it
//!   run into its timeout; a silent server would also leave a segmented transfer half-done.
//!
//! No allocation: a segmented transfer buffers into a fixed [`MAX_OBJECT_LEN`] array.

use super::od::{ObjectDictionary, MAX_OBJECT_LEN};
use super::sdo::{multiplexer, SdoAbortCode, SdoFrameError, SdoRequest, SdoResponse};
use crate::frame::{CanFrame, FrameKind};
use crate::protocol::NodeId;

/// The transfer a server is in the middle of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Transfer {
    Idle,
    /// A segmented download: `received` bytes of `index:sub` in the buffer, the next segment
    /// with `toggle`; `size` as the initiate indicated it.
    Download {
        index: u16,
        sub: u8,
        size: Option<u32>,
        received: usize,
        toggle: bool,
    },
    /// A segmented upload of the `len` bytes in the buffer, `sent` of them sent, the next
    /// segment request with `toggle`.
    Upload {
        index: u16,
        sub: u8,
        len: usize,
        sent: usize,
        toggle: bool,
    },
}

/// One node's SDO server. No allocation: a segmented transfer buffers into a fixed
/// [`MAX_OBJECT_LEN`] array.
pub struct SdoServer {
    node: NodeId,
    buffer: [u8; MAX_OBJECT_LEN],
    transfer: Transfer,
}

impl SdoServer {
    /// The server of `node` (listens on 0x600 + node, answers on 0x580 + node).
    pub fn new(node: NodeId) -> Self {
        SdoServer {
            node,
            buffer: [0; MAX_OBJECT_LEN],
            transfer: Transfer::Idle,
        }
    }
    /// The COB-ID this server listens on.
    pub fn request_cob_id(&self) -> u32 {
        super::sdo::COB_SDO_RX_BASE + u32::from(self.node.get())
    }
    /// The COB-ID this server answers on.
    pub fn response_cob_id(&self) -> u32 {
        super::sdo::COB_SDO_TX_BASE + u32::from(self.node.get())
    }
    /// True while a segmented transfer is in progress.
    pub fn in_transfer(&self) -> bool {
        self.transfer != Transfer::Idle
    }
    /// Handles one frame: `None` unless it is addressed to this server; otherwise the
    /// response (data, acknowledge or abort).
    pub fn on_frame(
        &mut self,
        frame: &CanFrame,
        od: &mut dyn ObjectDictionary,
    ) -> Option<CanFrame> {
        if frame.kind() != FrameKind::Data
            || frame.is_extended()
            || frame.id() != self.request_cob_id()
        {
            return None;
        }
        let response = match SdoRequest::decode(frame.data()) {
            Ok(request) => self.on_request(request, od)?,
            Err(SdoFrameError::Length(_)) => {
                let (index, sub) = self
                    .transfer_multiplexer()
                    .unwrap_or_else(|| multiplexer(frame.data()));
                self.abort(index, sub, SdoAbortCode::GENERAL)
            }
            Err(SdoFrameError::CommandSpecifier(_)) => {
                let (index, sub) = multiplexer(frame.data());
                self.abort(index, sub, SdoAbortCode::COMMAND_SPECIFIER)
            }
        };
        Some(response.encode(self.node))
    }

    fn transfer_multiplexer(&self) -> Option<(u16, u8)> {
        match self.transfer {
            Transfer::Idle => None,
            Transfer::Download { index, sub, .. } | Transfer::Upload { index, sub, .. } => {
                Some((index, sub))
            }
        }
    }

    /// Ends the transfer in progress; the abort response.
    fn abort(&mut self, index: u16, sub: u8, code: SdoAbortCode) -> SdoResponse {
        self.transfer = Transfer::Idle;
        SdoResponse::Abort { index, sub, code }
    }

    /// Aborts the transfer in progress (its multiplexer, else 0:0) with `code`.
    fn abort_transfer(&mut self, code: SdoAbortCode) -> SdoResponse {
        let (index, sub) = self.transfer_multiplexer().unwrap_or((0, 0));
        self.abort(index, sub, code)
    }

    fn on_request(
        &mut self,
        request: SdoRequest,
        od: &mut dyn ObjectDictionary,
    ) -> Option<SdoResponse> {
        Some(match request {
            SdoRequest::InitiateUpload { index, sub } => self.initiate_upload(index, sub, od),
            SdoRequest::UploadSegment { toggle } => self.upload_segment(toggle),
            SdoRequest::InitiateDownload {
                index,
                sub,
                expedited,
                size,
            } => self.initiate_download(index, sub, expedited, size, od),
            SdoRequest::DownloadSegment {
                toggle,
                data,
                len,
                last,
            } => self.download_segment(toggle, &data[..usize::from(len)], last, od),
            SdoRequest::Abort { .. } => {
                self.transfer = Transfer::Idle;
                return None;
            }
        })
    }

    fn initiate_upload(
        &mut self,
        index: u16,
        sub: u8,
        od: &mut dyn ObjectDictionary,
    ) -> SdoResponse {
        self.transfer = Transfer::Idle;
        let len = match od.read(index, sub, &mut self.buffer) {
            Ok(len) if len <= MAX_OBJECT_LEN => len,
            // The dictionary claims more bytes than it can have written: its bug, not the
            // client's.
            Ok(_) => return self.abort(index, sub, SdoAbortCode::INTERNAL_INCOMPATIBILITY),
            Err(code) => return self.abort(index, sub, code),
        };
        if (1..=4).contains(&len) {
            let mut data = [0; 4];
            data[..len].copy_from_slice(&self.buffer[..len]);
            return SdoResponse::InitiateUpload {
                index,
                sub,
                expedited: Some((data, len as u8)),
                size: Some(len as u32),
            };
        }
        self.transfer = Transfer::Upload {
            index,
            sub,
            len,
            sent: 0,
            toggle: false,
        };
        SdoResponse::InitiateUpload {
            index,
            sub,
            expedited: None,
            size: Some(len as u32),
        }
    }

    fn upload_segment(&mut self, toggle: bool) -> SdoResponse {
        let Transfer::Upload {
            index,
            sub,
            len,
            sent,
            toggle: expected,
        } = self.transfer
        else {
            return self.abort_transfer(SdoAbortCode::COMMAND_SPECIFIER);
        };
        if toggle != expected {
            return self.abort(index, sub, SdoAbortCode::TOGGLE_BIT);
        }
        let chunk = (len - sent).min(7);
        let mut data = [0; 7];
        data[..chunk].copy_from_slice(&self.buffer[sent..sent + chunk]);
        let last = sent + chunk == len;
        self.transfer = if last {
            Transfer::Idle
        } else {
            Transfer::Upload {
                index,
                sub,
                len,
                sent: sent + chunk,
                toggle: !toggle,
            }
        };
        SdoResponse::UploadSegment {
            toggle,
            data,
            len: chunk as u8,
            last,
        }
    }

    fn initiate_download(
        &mut self,
        index: u16,
        sub: u8,
        expedited: Option<([u8; 4], u8)>,
        size: Option<u32>,
        od: &mut dyn ObjectDictionary,
    ) -> SdoResponse {
        self.transfer = Transfer::Idle;
        if let Some((data, len)) = expedited {
            let len = usize::from(len).min(4);
            return match od.write(index, sub, &data[..len]) {
                Ok(()) => SdoResponse::DownloadAck { index, sub },
                Err(code) => self.abort(index, sub, code),
            };
        }
        if size.is_some_and(|size| size > MAX_OBJECT_LEN as u32) {
            return self.abort(index, sub, SdoAbortCode::LENGTH_TOO_HIGH);
        }
        self.transfer = Transfer::Download {
            index,
            sub,
            size,
            received: 0,
            toggle: false,
        };
        SdoResponse::DownloadAck { index, sub }
    }

    fn download_segment(
        &mut self,
        toggle: bool,
        data: &[u8],
        last: bool,
        od: &mut dyn ObjectDictionary,
    ) -> SdoResponse {
        let Transfer::Download {
            index,
            sub,
            size,
            received,
            toggle: expected,
        } = self.transfer
        else {
            return self.abort_transfer(SdoAbortCode::COMMAND_SPECIFIER);
        };
        if toggle != expected {
            return self.abort(index, sub, SdoAbortCode::TOGGLE_BIT);
        }
        let total = received + data.len();
        if total > MAX_OBJECT_LEN {
            return self.abort(index, sub, SdoAbortCode::LENGTH_TOO_HIGH);
        }
        self.buffer[received..total].copy_from_slice(data);
        if !last {
            self.transfer = Transfer::Download {
                index,
                sub,
                size,
                received: total,
                toggle: !toggle,
            };
            return SdoResponse::DownloadSegmentAck { toggle };
        }
        self.transfer = Transfer::Idle;
        if size.is_some_and(|size| size as usize != total) {
            return self.abort(index, sub, SdoAbortCode::LENGTH_MISMATCH);
        }
        match od.write(index, sub, &self.buffer[..total]) {
            Ok(()) => SdoResponse::DownloadSegmentAck { toggle },
            Err(code) => self.abort(index, sub, code),
        }
    }
}
