//! [`SdoServer`]: the server side of SDO over an [`ObjectDictionary`] (expedited and
//! segmented upload and download, toggle checks, abort on any protocol error). Pure: the
//! caller passes each request frame and sends the returned response.
//!
//! SKELETON: filled in by the io-drivers canopen work (issue 15).

use super::od::{ObjectDictionary, MAX_OBJECT_LEN};
use crate::frame::CanFrame;
use crate::protocol::NodeId;

/// One node's SDO server. No allocation: a segmented transfer buffers into a fixed
/// [`MAX_OBJECT_LEN`] array.
pub struct SdoServer {
    node: NodeId,
    buffer: [u8; MAX_OBJECT_LEN],
}

impl SdoServer {
    /// The server of `node` (listens on 0x600 + node, answers on 0x580 + node).
    pub fn new(node: NodeId) -> Self {
        SdoServer {
            node,
            buffer: [0; MAX_OBJECT_LEN],
        }
    }
    /// The COB-ID this server listens on.
    pub fn request_cob_id(&self) -> u32 {
        super::sdo::COB_SDO_RX_BASE + u32::from(self.node.get())
    }
    /// Handles one frame: `None` unless it is addressed to this server; otherwise the
    /// response (data, acknowledge or abort).
    pub fn on_frame(
        &mut self,
        frame: &CanFrame,
        od: &mut dyn ObjectDictionary,
    ) -> Option<CanFrame> {
        let _ = (frame, od, &self.buffer);
        todo!()
    }
}
