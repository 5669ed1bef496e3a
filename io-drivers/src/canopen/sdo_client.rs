//! [`SdoClient`]: a blocking SDO client over a [`Bus`] (expedited and segmented upload and
//! download, a timeout per response, abort codes decoded). For start-up and tools only:
//! it allocates and waits, never inside the RT cycle.
//!
//! SKELETON: filled in by the io-drivers canopen work (issue 15).

use std::time::Duration;

use super::sdo::{SdoAbortCode, SdoFrameError};
use crate::bus::{Bus, BusError};
use crate::protocol::NodeId;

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
    /// Reads `index:sub` (expedited or segmented, as the server answers).
    pub fn upload(&mut self, index: u16, sub: u8) -> Result<Vec<u8>, SdoError> {
        let _ = (index, sub, &mut self.bus, self.node, self.timeout);
        todo!()
    }
    /// Writes `data` to `index:sub` (expedited up to 4 bytes, segmented above).
    pub fn download(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), SdoError> {
        let _ = (index, sub, data);
        todo!()
    }
    /// Reads an unsigned value of 1, 2 or 4 bytes (a `Protocol` error for another length).
    pub fn upload_u32(&mut self, index: u16, sub: u8) -> Result<u32, SdoError> {
        let _ = (index, sub);
        todo!()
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
}
