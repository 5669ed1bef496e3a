//! Who is who on the DAQ bus: the node id, the COB-IDs and the kinds of message (their DBC
//! names, lengths and which ones carry E2E protection).

/// The DAQ's node id unless configured otherwise.
pub const DEFAULT_NODE_ID: u8 = 0x10;
/// COB-ID of NMT.
pub const COB_NMT: u32 = 0x000;
/// COB-ID of SYNC.
pub const COB_SYNC: u32 = 0x080;
/// COB-ID base of EMCY (+ node id).
pub const COB_EMCY_BASE: u32 = 0x080;
/// COB-ID base of TPDO1 (+ node id).
pub const COB_TPDO1_BASE: u32 = 0x180;
/// COB-ID base of RPDO1 (+ node id).
pub const COB_RPDO1_BASE: u32 = 0x200;
/// COB-ID base of TPDO2 (+ node id).
pub const COB_TPDO2_BASE: u32 = 0x280;
/// COB-ID base of the heartbeat (+ node id).
pub const COB_HEARTBEAT_BASE: u32 = 0x700;

/// A CANopen node id, 1..=127.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub struct NodeId(u8);

/// A node id outside 1..=127.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("node id {0} is outside 1..=127")]
pub struct InvalidNodeId(pub u8);

impl NodeId {
    /// A node id, 1..=127.
    pub fn new(id: u8) -> Result<Self, InvalidNodeId> {
        if (1..=127).contains(&id) {
            Ok(NodeId(id))
        } else {
            Err(InvalidNodeId(id))
        }
    }
    /// The number.
    pub fn get(self) -> u8 {
        self.0
    }
}

impl Default for NodeId {
    fn default() -> Self {
        NodeId(DEFAULT_NODE_ID)
    }
}

impl TryFrom<u8> for NodeId {
    type Error = InvalidNodeId;
    fn try_from(id: u8) -> Result<Self, Self::Error> {
        NodeId::new(id)
    }
}

impl From<NodeId> for u8 {
    fn from(id: NodeId) -> u8 {
        id.0
    }
}

/// The kinds of message of the protocol; `name()` is the DBC message name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MessageKind {
    Nmt,
    Sync,
    Emcy,
    Tpdo1,
    Rpdo1,
    Tpdo2,
    Heartbeat,
}

impl MessageKind {
    /// Every kind, in COB-ID order.
    pub const ALL: [MessageKind; 7] = [
        MessageKind::Nmt,
        MessageKind::Sync,
        MessageKind::Emcy,
        MessageKind::Tpdo1,
        MessageKind::Rpdo1,
        MessageKind::Tpdo2,
        MessageKind::Heartbeat,
    ];

    /// The DBC message name.
    pub fn name(self) -> &'static str {
        match self {
            MessageKind::Nmt => "NMT",
            MessageKind::Sync => "SYNC",
            MessageKind::Emcy => "EMCY",
            MessageKind::Tpdo1 => "TPDO1",
            MessageKind::Rpdo1 => "RPDO1",
            MessageKind::Tpdo2 => "TPDO2",
            MessageKind::Heartbeat => "HEARTBEAT",
        }
    }

    /// The kind with this DBC name (case-insensitive).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|kind| kind.name().eq_ignore_ascii_case(name))
    }

    /// The COB-ID for the DAQ at `node`.
    pub fn cob_id(self, node: NodeId) -> u32 {
        let id = u32::from(node.get());
        match self {
            MessageKind::Nmt => COB_NMT,
            MessageKind::Sync => COB_SYNC,
            MessageKind::Emcy => COB_EMCY_BASE + id,
            MessageKind::Tpdo1 => COB_TPDO1_BASE + id,
            MessageKind::Rpdo1 => COB_RPDO1_BASE + id,
            MessageKind::Tpdo2 => COB_TPDO2_BASE + id,
            MessageKind::Heartbeat => COB_HEARTBEAT_BASE + id,
        }
    }

    /// The payload length in bytes.
    pub fn length(self) -> usize {
        match self {
            MessageKind::Nmt => 2,
            MessageKind::Sync | MessageKind::Heartbeat => 1,
            MessageKind::Emcy | MessageKind::Tpdo1 | MessageKind::Tpdo2 => 8,
            MessageKind::Rpdo1 => 6,
        }
    }

    /// True for the messages with counter and CRC (TPDO1, TPDO2, RPDO1).
    pub fn is_e2e_protected(self) -> bool {
        matches!(
            self,
            MessageKind::Tpdo1 | MessageKind::Tpdo2 | MessageKind::Rpdo1
        )
    }

    /// The kind of a frame on `cob_id` for the DAQ at `node`, if it is one of ours.
    pub fn of_cob_id(cob_id: u32, node: NodeId) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|kind| kind.cob_id(node) == cob_id)
    }
}

impl std::fmt::Display for MessageKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_id_is_validated() {
        assert!(NodeId::new(0).is_err());
        assert!(NodeId::new(128).is_err());
        assert_eq!(NodeId::new(127).unwrap().get(), 127);
    }
}
