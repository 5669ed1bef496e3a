//! [`SdoClient`]: a blocking SDO client over a [`Bus`] (expedited and segmented upload and
//! download, a timeout per response, abort codes decoded). For start-up and tools only:
//! it allocates and waits, never inside the RT cycle.
//!
//! How it answers what the server does:
//! - Frames other than classic data frames on 0x580 + node are skipped (counted in
//!   [`SdoClient::skipped_frames`]); they do not extend the wait.
//! - An abort from the server is [`SdoError::Aborted`] with its code.
//! - A response for another index or sub-index, of the wrong kind, or one that does not
//!   decode, is [`SdoError::Protocol`] (or [`SdoError::Frame`]) and the client aborts the
//!   transfer on the server ([`SdoAbortCode::GENERAL`], or
//!   [`SdoAbortCode::COMMAND_SPECIFIER`] for a specifier it does not know); a segment with
//!   the wrong toggle bit likewise, with [`SdoAbortCode::TOGGLE_BIT`].
//! - No response within the timeout: the client aborts the transfer on the server
//!   ([`SdoAbortCode::TIMEOUT`]) and returns [`SdoError::Timeout`].
//! - An upload that passes [`MAX_UPLOAD_LEN`] bytes is aborted
//!   ([`SdoAbortCode::OUT_OF_MEMORY`]): a server that never says "last" cannot keep it
//!   looping.

use std::time::{Duration, Instant};

use super::sdo::{SdoAbortCode, SdoFrameError, SdoRequest, SdoResponse, COB_SDO_TX_BASE};
use crate::bus::{Bus, BusError};
use crate::frame::{CanFrame, FrameKind};
use crate::protocol::NodeId;

/// Longest value an upload accepts, bytes.
pub const MAX_UPLOAD_LEN: usize = 4096;

/// Why an SDO transfer failed; each names the object.
#[derive(Debug, thiserror::Error)]
pub enum SdoError {
    #[error("SDO {index:#06x}:{sub}: node {node} aborted: {code}")]
    Aborted {
        node: u8,
        index: u16,
        sub: u8,
        code: SdoAbortCode,
    },
    #[error("SDO {index:#06x}:{sub}: no answer from node {node} within {timeout:?}")]
    Timeout {
        node: u8,
        index: u16,
        sub: u8,
        timeout: Duration,
    },
    #[error("SDO {index:#06x}:{sub}: node {node} answered out of protocol: {reason}")]
    Protocol {
        node: u8,
        index: u16,
        sub: u8,
        reason: String,
    },
    #[error("SDO {index:#06x}:{sub}: bad frame from node {node}: {source}")]
    Frame {
        node: u8,
        index: u16,
        sub: u8,
        source: SdoFrameError,
    },
    #[error("SDO {index:#06x}:{sub}: bus: {source}")]
    Bus {
        index: u16,
        sub: u8,
        source: BusError,
    },
}

/// A blocking SDO client of one node on a bus it borrows. Frames that are not this node's
/// SDO responses are skipped (and counted) while it waits.
pub struct SdoClient<'bus> {
    bus: &'bus mut dyn Bus,
    node: NodeId,
    timeout: Duration,
    /// Frames met while waiting that were not this server's responses.
    pub skipped_frames: u64,
}

impl<'bus> SdoClient<'bus> {
    /// A client of `node`'s server with `timeout` for each response.
    pub fn new(bus: &'bus mut dyn Bus, node: NodeId, timeout: Duration) -> Self {
        SdoClient {
            bus,
            node,
            timeout,
            skipped_frames: 0,
        }
    }
    /// The node whose server this client talks to.
    pub fn node(&self) -> NodeId {
        self.node
    }
    /// Reads `index:sub` (expedited or segmented, as the server answers).
    pub fn upload(&mut self, index: u16, sub: u8) -> Result<Vec<u8>, SdoError> {
        let transfer = Transfer { index, sub };
        let (expedited, size) = match self
            .exchange(transfer, SdoRequest::InitiateUpload { index, sub })?
        {
            SdoResponse::InitiateUpload {
                index: i,
                sub: s,
                expedited,
                size,
            } if (i, s) == (index, sub) => (expedited, size),
            other => return Err(self.unexpected(transfer, other, "an initiate upload response")),
        };
        if let Some((data, len)) = expedited {
            return Ok(data[..usize::from(len).min(4)].to_vec());
        }
        let expected = size.map(|size| size as usize);
        if let Some(size) = expected.filter(|size| *size > MAX_UPLOAD_LEN) {
            let reason = format!("{size} bytes announced, more than {MAX_UPLOAD_LEN}");
            return Err(self.refuse(transfer, SdoAbortCode::OUT_OF_MEMORY, reason));
        }
        let mut value = Vec::with_capacity(expected.unwrap_or(16));
        let mut toggle = false;
        loop {
            let (data, len, last) =
                match self.exchange(transfer, SdoRequest::UploadSegment { toggle })? {
                    SdoResponse::UploadSegment {
                        toggle: t,
                        data,
                        len,
                        last,
                    } if t == toggle => (data, len, last),
                    SdoResponse::UploadSegment { .. } => {
                        let reason = format!(
                            "upload segment {} has the wrong toggle bit",
                            value.len() / 7
                        );
                        return Err(self.refuse(transfer, SdoAbortCode::TOGGLE_BIT, reason));
                    }
                    other => return Err(self.unexpected(transfer, other, "an upload segment")),
                };
            value.extend_from_slice(&data[..usize::from(len).min(7)]);
            if value.len() > MAX_UPLOAD_LEN {
                let reason = format!("more than {MAX_UPLOAD_LEN} bytes");
                return Err(self.refuse(transfer, SdoAbortCode::OUT_OF_MEMORY, reason));
            }
            if last {
                break;
            }
            toggle = !toggle;
        }
        match expected {
            Some(size) if size != value.len() => Err(self.protocol(
                transfer,
                format!("{} bytes uploaded, {size} indicated", value.len()),
            )),
            _ => Ok(value),
        }
    }
    /// Writes `data` to `index:sub` (expedited up to 4 bytes, segmented above and for an
    /// empty value).
    pub fn download(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), SdoError> {
        let transfer = Transfer { index, sub };
        if (1..=4).contains(&data.len()) {
            let mut bytes = [0; 4];
            bytes[..data.len()].copy_from_slice(data);
            let len = data.len() as u8;
            let request = SdoRequest::InitiateDownload {
                index,
                sub,
                expedited: Some((bytes, len)),
                size: Some(u32::from(len)),
            };
            return self.expect_download_ack(transfer, request);
        }
        let size = u32::try_from(data.len())
            .map_err(|_| self.protocol(transfer, "value too long".into()))?;
        self.expect_download_ack(
            transfer,
            SdoRequest::InitiateDownload {
                index,
                sub,
                expedited: None,
                size: Some(size),
            },
        )?;
        let mut chunks = data.chunks(7).peekable();
        let mut toggle = false;
        loop {
            let chunk = chunks.next().unwrap_or(&[]);
            let last = chunks.peek().is_none();
            let mut bytes = [0; 7];
            bytes[..chunk.len()].copy_from_slice(chunk);
            let request = SdoRequest::DownloadSegment {
                toggle,
                data: bytes,
                len: chunk.len() as u8,
                last,
            };
            match self.exchange(transfer, request)? {
                SdoResponse::DownloadSegmentAck { toggle: t } if t == toggle => {}
                SdoResponse::DownloadSegmentAck { .. } => {
                    let reason =
                        "download segment acknowledged with the wrong toggle bit".to_string();
                    return Err(self.refuse(transfer, SdoAbortCode::TOGGLE_BIT, reason));
                }
                other => {
                    return Err(self.unexpected(transfer, other, "a download segment response"))
                }
            }
            if last {
                return Ok(());
            }
            toggle = !toggle;
        }
    }
    /// Reads an unsigned value of 1, 2 or 4 bytes (a `Protocol` error for another length).
    pub fn upload_u32(&mut self, index: u16, sub: u8) -> Result<u32, SdoError> {
        let value = self.upload(index, sub)?;
        match value[..] {
            [a] => Ok(u32::from(a)),
            [a, b] => Ok(u32::from(u16::from_le_bytes([a, b]))),
            [a, b, c, d] => Ok(u32::from_le_bytes([a, b, c, d])),
            _ => Err(self.protocol(
                Transfer { index, sub },
                format!("{} bytes for an unsigned value of 1, 2 or 4", value.len()),
            )),
        }
    }
    /// Writes a u8.
    pub fn download_u8(&mut self, index: u16, sub: u8, value: u8) -> Result<(), SdoError> {
        self.download(index, sub, &[value])
    }
    /// Writes a u16.
    pub fn download_u16(&mut self, index: u16, sub: u8, value: u16) -> Result<(), SdoError> {
        self.download(index, sub, &value.to_le_bytes())
    }
    /// Writes a u32.
    pub fn download_u32(&mut self, index: u16, sub: u8, value: u32) -> Result<(), SdoError> {
        self.download(index, sub, &value.to_le_bytes())
    }

    fn expect_download_ack(
        &mut self,
        transfer: Transfer,
        request: SdoRequest,
    ) -> Result<(), SdoError> {
        match self.exchange(transfer, request)? {
            SdoResponse::DownloadAck { index, sub }
                if (index, sub) == (transfer.index, transfer.sub) =>
            {
                Ok(())
            }
            other => Err(self.unexpected(transfer, other, "an initiate download response")),
        }
    }

    /// Sends `request` and waits for the server's response: an abort is an error, frames of
    /// others are skipped, a timeout aborts the transfer on the server.
    fn exchange(
        &mut self,
        transfer: Transfer,
        request: SdoRequest,
    ) -> Result<SdoResponse, SdoError> {
        self.send(transfer, request)?;
        let deadline = Instant::now() + self.timeout;
        let response_cob_id = COB_SDO_TX_BASE + u32::from(self.node.get());
        let (index, sub, node) = (transfer.index, transfer.sub, self.node.get());
        loop {
            let received = self
                .bus
                .recv_deadline(deadline)
                .map_err(|source| SdoError::Bus { index, sub, source })?;
            let Some(frame) = received else {
                // The server may still be in the transfer: tell it the client gave up.
                let _ = self.send(transfer, transfer.abort(SdoAbortCode::TIMEOUT));
                return Err(SdoError::Timeout {
                    node,
                    index,
                    sub,
                    timeout: self.timeout,
                });
            };
            if !is_response(&frame, response_cob_id) {
                self.skipped_frames += 1;
                continue;
            }
            return match SdoResponse::decode(frame.data()) {
                Ok(SdoResponse::Abort { code, .. }) => Err(SdoError::Aborted {
                    node,
                    index,
                    sub,
                    code,
                }),
                Ok(response) => Ok(response),
                Err(source) => {
                    let code = match source {
                        SdoFrameError::CommandSpecifier(_) => SdoAbortCode::COMMAND_SPECIFIER,
                        SdoFrameError::Length(_) => SdoAbortCode::GENERAL,
                    };
                    let _ = self.send(transfer, transfer.abort(code));
                    Err(SdoError::Frame {
                        node,
                        index,
                        sub,
                        source,
                    })
                }
            };
        }
    }

    fn send(&mut self, transfer: Transfer, request: SdoRequest) -> Result<(), SdoError> {
        let (index, sub) = (transfer.index, transfer.sub);
        self.bus
            .send(&request.encode(self.node))
            .map_err(|source| SdoError::Bus { index, sub, source })
    }

    fn protocol(&self, transfer: Transfer, reason: String) -> SdoError {
        SdoError::Protocol {
            node: self.node.get(),
            index: transfer.index,
            sub: transfer.sub,
            reason,
        }
    }

    /// Aborts the transfer on the server with `code`; the protocol error.
    fn refuse(&mut self, transfer: Transfer, code: SdoAbortCode, reason: String) -> SdoError {
        let _ = self.send(transfer, transfer.abort(code));
        self.protocol(transfer, reason)
    }

    /// A response that does not belong to this step of the transfer: abort it on the server.
    fn unexpected(&mut self, transfer: Transfer, response: SdoResponse, wanted: &str) -> SdoError {
        self.refuse(
            transfer,
            SdoAbortCode::GENERAL,
            format!("{response:?} where {wanted} was due"),
        )
    }
}

/// The object a transfer is about.
#[derive(Debug, Clone, Copy)]
struct Transfer {
    index: u16,
    sub: u8,
}

impl Transfer {
    fn abort(self, code: SdoAbortCode) -> SdoRequest {
        SdoRequest::Abort {
            index: self.index,
            sub: self.sub,
            code,
        }
    }
}

/// True for a classic data frame on the server's response COB-ID.
fn is_response(frame: &CanFrame, response_cob_id: u32) -> bool {
    frame.kind() == FrameKind::Data && !frame.is_extended() && frame.id() == response_cob_id
}
