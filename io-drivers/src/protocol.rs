//! The DAQ protocol of `pneuma-daq.dbc` (the source of truth; the test `dbc_matches_codec`
//! checks this file against it): CANopen-style frames between the daemon and the DAQ node.
//!
//! | message   | COB-ID      | bytes | payload (little endian) |
//! |-----------|-------------|-------|-------------------------|
//! | NMT       | 0x000       | 2 | command u8, node id u8 (0 = all) |
//! | SYNC      | 0x080       | 1 | counter u8 (1..=240, wraps) |
//! | EMCY      | 0x080 + id  | 8 | error code u16, error register u8, 5 bytes detail |
//! | TPDO1     | 0x180 + id  | 8 | position u16, p1 u16, p2 u16, counter u8, CRC-8 u8 |
//! | RPDO1     | 0x200 + id  | 6 | valve command i16, control u8 (bit 0 enable), reserved u8, counter u8, CRC-8 u8 |
//! | TPDO2     | 0x280 + id  | 8 | supply u16, temperature i16, status u8, reserved u8, counter u8, CRC-8 u8 |
//! | HEARTBEAT | 0x700 + id  | 1 | NMT state u8 |
//!
//! E2E protection of TPDO1, TPDO2 and RPDO1: the counter echoes the SYNC counter the frame
//! answers; the CRC is CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF, as AUTOSAR E2E
//! profile 1) over the COB-ID as two bytes little endian, then the payload bytes before the CRC,
//! so a frame on the wrong identifier fails its CRC. What it catches: every error burst of up
//! to 8 bits (e.g. any change within one byte); a corruption spread over more bytes passes it
//! with probability 1/256 (then the counter, the value's plausibility in the loop and, on a
//! real bus, CAN's own CRC-15 remain: E2E guards the path above the controller, not the wire).

use crate::frame::CanFrame;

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
/// Smallest SYNC counter value.
pub const COUNTER_MIN: u8 = 1;
/// Largest SYNC counter value; the next one is [`COUNTER_MIN`] again.
pub const COUNTER_MAX: u8 = 240;
/// Full scale of the valve command: raw ±32767 = u = ±1.
pub const VALVE_FULL_SCALE_RAW: i16 = 32767;

/// TPDO2 status bit 0: the DAQ has a valid enable and follows the RPDO1 valve command.
pub const STATUS_ENABLED: u8 = 0x01;
/// TPDO2 status bit 1: the DAQ holds the valve at the safe command (closed centre, u = 0) because
/// no valid RPDO1 arrived within its deadline; it needs a new enable.
pub const STATUS_SAFE_STATE: u8 = 0x02;
/// TPDO2 status bit 2: a sensor reading is invalid (out of range, open wire).
pub const STATUS_SENSOR_FAULT: u8 = 0x04;

/// EMCY error code: error reset / no error (CiA 301 0x0000).
pub const EMCY_NO_ERROR: u16 = 0x0000;
/// EMCY error code: sensor fault (CiA 301 0x7300).
pub const EMCY_SENSOR: u16 = 0x7300;
/// EMCY error code: communication, generic (CiA 301 0x8100): RPDO1 failed its E2E check.
pub const EMCY_COMMUNICATION: u16 = 0x8100;
/// EMCY error code: PDO not processed due to length error (CiA 301 0x8210).
pub const EMCY_PDO_LENGTH: u16 = 0x8210;
/// EMCY error code: RPDO timeout (CiA 301 0x8250): the valve went to the safe command.
pub const EMCY_RPDO_TIMEOUT: u16 = 0x8250;

/// The next SYNC counter after `counter` (1..=240, wrapping to 1).
pub fn next_counter(counter: u8) -> u8 {
    if (COUNTER_MIN..COUNTER_MAX).contains(&counter) {
        counter + 1
    } else {
        COUNTER_MIN
    }
}

/// CRC-8/SAE-J1850: poly 0x1D, init 0xFF, xorout 0xFF, not reflected (check value of
/// "123456789" is 0x4B).
pub fn crc8_sae_j1850(bytes: &[u8]) -> u8 {
    crc8_update(0xFF, bytes) ^ 0xFF
}

fn crc8_update(mut crc: u8, bytes: &[u8]) -> u8 {
    for byte in bytes {
        crc ^= byte;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x1D
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// The E2E CRC of a frame: over the COB-ID (2 bytes, little endian) then `payload_before_crc`.
pub fn e2e_crc(cob_id: u32, payload_before_crc: &[u8]) -> u8 {
    let id_bytes = (cob_id as u16).to_le_bytes();
    crc8_update(crc8_update(0xFF, &id_bytes), payload_before_crc) ^ 0xFF
}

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

/// What is wrong with a received frame. `code()` is a short stable name for logs and counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CheckError {
    #[error("unknown ID: 0x{cob_id:03X} is not a message of node {node}")]
    UnknownId { cob_id: u32, node: u8 },
    #[error(
        "wrong frame type: {message} must be a classic data frame with an 11-bit ID, got a {what}"
    )]
    WrongFrameType {
        message: MessageKind,
        what: &'static str,
    },
    #[error("wrong length: {message} has {actual} bytes, expected {expected}")]
    WrongLength {
        message: MessageKind,
        expected: usize,
        actual: usize,
    },
    #[error("wrong CRC: {message} carries 0x{actual:02X}, expected 0x{expected:02X}")]
    WrongCrc {
        message: MessageKind,
        expected: u8,
        actual: u8,
    },
    #[error("counter out of range: {message} counter {counter} is outside 1..=240")]
    CounterOutOfRange { message: MessageKind, counter: u8 },
    #[error("repeated counter: {message} counter {counter} was already received")]
    RepeatedCounter { message: MessageKind, counter: u8 },
    #[error("stale counter: {message} counter {actual}, expected {expected} (the last SYNC)")]
    StaleCounter {
        message: MessageKind,
        expected: u8,
        actual: u8,
    },
}

impl CheckError {
    /// A short stable name (`wrong-crc`, `stale-counter`, ...).
    pub fn code(&self) -> &'static str {
        match self {
            CheckError::UnknownId { .. } => "unknown-id",
            CheckError::WrongFrameType { .. } => "wrong-frame-type",
            CheckError::WrongLength { .. } => "wrong-length",
            CheckError::WrongCrc { .. } => "wrong-crc",
            CheckError::CounterOutOfRange { .. } => "counter-out-of-range",
            CheckError::RepeatedCounter { .. } => "repeated-counter",
            CheckError::StaleCounter { .. } => "stale-counter",
        }
    }
}

/// TPDO1, DAQ -> daemon: the fast sensors, sampled at SYNC.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Tpdo1 {
    /// Piston position, raw counts (scaling: [`crate::scaling::SensorScaling::position`]).
    pub position_raw: u16,
    /// Chamber 1 pressure, raw counts (absolute).
    pub p1_raw: u16,
    /// Chamber 2 pressure, raw counts (absolute).
    pub p2_raw: u16,
    /// Echo of the SYNC counter this frame answers.
    pub counter: u8,
}

/// TPDO2, DAQ -> daemon: the slow sensors and the DAQ status, sampled at SYNC.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Tpdo2 {
    /// Supply pressure, raw counts (absolute).
    pub supply_raw: u16,
    /// Air temperature, raw (DBC default: 0.01 K per count, offset 273.15 K).
    pub temperature_raw: i16,
    /// Status bits: [`STATUS_ENABLED`], [`STATUS_SAFE_STATE`], [`STATUS_SENSOR_FAULT`].
    pub status: u8,
    /// Echo of the SYNC counter this frame answers.
    pub counter: u8,
}

/// RPDO1, daemon -> DAQ: the valve command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Rpdo1 {
    /// Valve command, -32767..=32767 for u = -1..=1 (0 = closed centre).
    pub valve_raw: i16,
    /// Control bit 0: the valve may follow the command (else the DAQ holds the safe command).
    pub enable: bool,
    /// Echo of the SYNC counter of the cycle that computed this command.
    pub counter: u8,
}

impl Rpdo1 {
    /// The raw command for a normalized valve command `u` (clamped to [-1, 1]; NaN gives 0).
    pub fn valve_raw_from_command(u: f64) -> i16 {
        if u.is_nan() {
            return 0;
        }
        (u.clamp(-1.0, 1.0) * f64::from(VALVE_FULL_SCALE_RAW)).round() as i16
    }
    /// The normalized valve command of this frame, in [-1, 1] (raw -32768 is read as -1).
    pub fn valve_command(&self) -> f64 {
        (f64::from(self.valve_raw) / f64::from(VALVE_FULL_SCALE_RAW)).clamp(-1.0, 1.0)
    }
}

/// SYNC, daemon -> all: start of a cycle; the DAQ samples and answers with TPDO1 and TPDO2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sync {
    /// 1..=240, wrapping.
    pub counter: u8,
}

/// NMT state of a heartbeat (CiA 301).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtState {
    BootUp,
    Stopped,
    Operational,
    PreOperational,
    /// A value CiA 301 does not define.
    Other(u8),
}

impl NmtState {
    /// The byte on the wire.
    pub fn to_byte(self) -> u8 {
        match self {
            NmtState::BootUp => 0x00,
            NmtState::Stopped => 0x04,
            NmtState::Operational => 0x05,
            NmtState::PreOperational => 0x7F,
            NmtState::Other(byte) => byte,
        }
    }
    /// The state of a byte on the wire.
    pub fn from_byte(byte: u8) -> Self {
        match byte {
            0x00 => NmtState::BootUp,
            0x04 => NmtState::Stopped,
            0x05 => NmtState::Operational,
            0x7F => NmtState::PreOperational,
            other => NmtState::Other(other),
        }
    }
}

/// Heartbeat, DAQ -> daemon, every 100 ms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Heartbeat {
    pub state: NmtState,
}

/// NMT command (CiA 301).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtCommand {
    Start,
    Stop,
    EnterPreOperational,
    ResetNode,
    ResetCommunication,
    /// A value CiA 301 does not define.
    Other(u8),
}

impl NmtCommand {
    /// The byte on the wire.
    pub fn to_byte(self) -> u8 {
        match self {
            NmtCommand::Start => 0x01,
            NmtCommand::Stop => 0x02,
            NmtCommand::EnterPreOperational => 0x80,
            NmtCommand::ResetNode => 0x81,
            NmtCommand::ResetCommunication => 0x82,
            NmtCommand::Other(byte) => byte,
        }
    }
    /// The command of a byte on the wire.
    pub fn from_byte(byte: u8) -> Self {
        match byte {
            0x01 => NmtCommand::Start,
            0x02 => NmtCommand::Stop,
            0x80 => NmtCommand::EnterPreOperational,
            0x81 => NmtCommand::ResetNode,
            0x82 => NmtCommand::ResetCommunication,
            other => NmtCommand::Other(other),
        }
    }
}

/// NMT, daemon -> node(s).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Nmt {
    pub command: NmtCommand,
    /// Addressed node, 0 = all nodes.
    pub target_node: u8,
}

/// EMCY, DAQ -> daemon: an error appeared or was cleared.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Emcy {
    /// CiA 301 error code ([`EMCY_RPDO_TIMEOUT`], ...).
    pub error_code: u16,
    /// CiA 301 error register (bit 0 generic error).
    pub error_register: u8,
    /// Manufacturer-specific detail.
    pub detail: [u8; 5],
}

/// Any message of the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DaqMessage {
    Nmt(Nmt),
    Sync(Sync),
    Emcy(Emcy),
    Tpdo1(Tpdo1),
    Rpdo1(Rpdo1),
    Tpdo2(Tpdo2),
    Heartbeat(Heartbeat),
}

fn frame_with(cob_id: u32, payload: &[u8]) -> CanFrame {
    // Every COB-ID here is below 0x800 and every payload at most 8 bytes.
    CanFrame::new_standard(cob_id, payload)
        .unwrap_or_else(|_| unreachable!("protocol frames are valid"))
}

/// Builds an E2E-protected frame: `payload` without its last byte, which becomes the CRC.
fn protected_frame<const N: usize>(cob_id: u32, mut payload: [u8; N]) -> CanFrame {
    payload[N - 1] = e2e_crc(cob_id, &payload[..N - 1]);
    frame_with(cob_id, &payload)
}

impl Tpdo1 {
    /// The frame for the DAQ at `node`, CRC filled in.
    pub fn encode(&self, node: NodeId) -> CanFrame {
        let [a, b] = self.position_raw.to_le_bytes();
        let [c, d] = self.p1_raw.to_le_bytes();
        let [e, f] = self.p2_raw.to_le_bytes();
        protected_frame(
            MessageKind::Tpdo1.cob_id(node),
            [a, b, c, d, e, f, self.counter, 0],
        )
    }
}

impl Tpdo2 {
    /// The frame for the DAQ at `node`, CRC filled in.
    pub fn encode(&self, node: NodeId) -> CanFrame {
        let [a, b] = self.supply_raw.to_le_bytes();
        let [c, d] = self.temperature_raw.to_le_bytes();
        protected_frame(
            MessageKind::Tpdo2.cob_id(node),
            [a, b, c, d, self.status, 0, self.counter, 0],
        )
    }
}

impl Rpdo1 {
    /// The frame for the DAQ at `node`, CRC filled in.
    pub fn encode(&self, node: NodeId) -> CanFrame {
        let [a, b] = self.valve_raw.to_le_bytes();
        protected_frame(
            MessageKind::Rpdo1.cob_id(node),
            [a, b, u8::from(self.enable), 0, self.counter, 0],
        )
    }
}

impl Sync {
    /// The SYNC frame (the same for every node).
    pub fn encode(&self) -> CanFrame {
        frame_with(COB_SYNC, &[self.counter])
    }
}

impl Heartbeat {
    /// The heartbeat frame of `node`.
    pub fn encode(&self, node: NodeId) -> CanFrame {
        frame_with(MessageKind::Heartbeat.cob_id(node), &[self.state.to_byte()])
    }
}

impl Nmt {
    /// The NMT frame.
    pub fn encode(&self) -> CanFrame {
        frame_with(COB_NMT, &[self.command.to_byte(), self.target_node])
    }
}

impl Emcy {
    /// The EMCY frame of `node`.
    pub fn encode(&self, node: NodeId) -> CanFrame {
        let [a, b] = self.error_code.to_le_bytes();
        let d = self.detail;
        frame_with(
            MessageKind::Emcy.cob_id(node),
            &[a, b, self.error_register, d[0], d[1], d[2], d[3], d[4]],
        )
    }
}

impl DaqMessage {
    /// The kind of message.
    pub fn kind(&self) -> MessageKind {
        match self {
            DaqMessage::Nmt(_) => MessageKind::Nmt,
            DaqMessage::Sync(_) => MessageKind::Sync,
            DaqMessage::Emcy(_) => MessageKind::Emcy,
            DaqMessage::Tpdo1(_) => MessageKind::Tpdo1,
            DaqMessage::Rpdo1(_) => MessageKind::Rpdo1,
            DaqMessage::Tpdo2(_) => MessageKind::Tpdo2,
            DaqMessage::Heartbeat(_) => MessageKind::Heartbeat,
        }
    }

    /// The E2E counter (TPDO1, TPDO2, RPDO1) or the SYNC counter.
    pub fn counter(&self) -> Option<u8> {
        match self {
            DaqMessage::Tpdo1(m) => Some(m.counter),
            DaqMessage::Tpdo2(m) => Some(m.counter),
            DaqMessage::Rpdo1(m) => Some(m.counter),
            DaqMessage::Sync(m) => Some(m.counter),
            _ => None,
        }
    }

    /// The frame of this message for the DAQ at `node` (CRC filled in where there is one).
    pub fn encode(&self, node: NodeId) -> CanFrame {
        match self {
            DaqMessage::Nmt(m) => m.encode(),
            DaqMessage::Sync(m) => m.encode(),
            DaqMessage::Emcy(m) => m.encode(node),
            DaqMessage::Tpdo1(m) => m.encode(node),
            DaqMessage::Rpdo1(m) => m.encode(node),
            DaqMessage::Tpdo2(m) => m.encode(node),
            DaqMessage::Heartbeat(m) => m.encode(node),
        }
    }

    /// Reads the fields of a frame, checking only identifier, frame type and length (not CRC or
    /// counter): for tools that show what a broken frame says.
    pub fn decode_fields(frame: &CanFrame, node: NodeId) -> Result<DaqMessage, CheckError> {
        let kind = if frame.is_extended() || frame.is_error() {
            None
        } else {
            MessageKind::of_cob_id(frame.id(), node)
        };
        let Some(kind) = kind else {
            return Err(CheckError::UnknownId {
                cob_id: frame.linux_can_id(),
                node: node.get(),
            });
        };
        let what = match frame.kind() {
            crate::frame::FrameKind::Remote => Some("remote frame"),
            crate::frame::FrameKind::Fd => Some("CAN FD frame"),
            _ => None,
        };
        if let Some(what) = what {
            return Err(CheckError::WrongFrameType {
                message: kind,
                what,
            });
        }
        let data = frame.data();
        if data.len() != kind.length() {
            return Err(CheckError::WrongLength {
                message: kind,
                expected: kind.length(),
                actual: data.len(),
            });
        }
        let u16_at = |at: usize| u16::from_le_bytes([data[at], data[at + 1]]);
        Ok(match kind {
            MessageKind::Nmt => DaqMessage::Nmt(Nmt {
                command: NmtCommand::from_byte(data[0]),
                target_node: data[1],
            }),
            MessageKind::Sync => DaqMessage::Sync(Sync { counter: data[0] }),
            MessageKind::Emcy => DaqMessage::Emcy(Emcy {
                error_code: u16_at(0),
                error_register: data[2],
                detail: [data[3], data[4], data[5], data[6], data[7]],
            }),
            MessageKind::Tpdo1 => DaqMessage::Tpdo1(Tpdo1 {
                position_raw: u16_at(0),
                p1_raw: u16_at(2),
                p2_raw: u16_at(4),
                counter: data[6],
            }),
            MessageKind::Rpdo1 => DaqMessage::Rpdo1(Rpdo1 {
                valve_raw: u16_at(0) as i16,
                enable: data[2] & 0x01 != 0,
                counter: data[4],
            }),
            MessageKind::Tpdo2 => DaqMessage::Tpdo2(Tpdo2 {
                supply_raw: u16_at(0),
                temperature_raw: u16_at(2) as i16,
                status: data[4],
                counter: data[6],
            }),
            MessageKind::Heartbeat => DaqMessage::Heartbeat(Heartbeat {
                state: NmtState::from_byte(data[0]),
            }),
        })
    }

    /// Decodes a frame and checks everything a single frame can show: identifier, frame type,
    /// length, CRC and counter range. The counter's relation to the SYNC is checked by
    /// [`crate::e2e::E2eChecker`].
    pub fn decode(frame: &CanFrame, node: NodeId) -> Result<DaqMessage, CheckError> {
        let message = Self::decode_fields(frame, node)?;
        let kind = message.kind();
        if kind.is_e2e_protected() {
            let data = frame.data();
            let (body, crc) = data.split_at(data.len() - 1);
            let expected = e2e_crc(frame.id(), body);
            if crc[0] != expected {
                return Err(CheckError::WrongCrc {
                    message: kind,
                    expected,
                    actual: crc[0],
                });
            }
        }
        if let Some(counter) = message.counter() {
            if !(COUNTER_MIN..=COUNTER_MAX).contains(&counter) {
                return Err(CheckError::CounterOutOfRange {
                    message: kind,
                    counter,
                });
            }
        }
        Ok(message)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node() -> NodeId {
        NodeId::default()
    }

    #[test]
    fn crc8_sae_j1850_check_value() {
        assert_eq!(crc8_sae_j1850(b"123456789"), 0x4B);
        assert_eq!(
            e2e_crc(0x190, &[1, 2, 3]),
            crc8_sae_j1850(&[0x90, 0x01, 1, 2, 3])
        );
    }

    /// The claim of the module doc: any change confined to one byte of an RPDO1 payload (all
    /// 5 bytes before the CRC, all 255 other values) fails the CRC; two-byte changes do not
    /// always (about 1 in 256 passes).
    #[test]
    fn crc8_detects_every_single_byte_change_but_not_every_two_byte_change() {
        let payload = [0x32, 0x10, 0x01, 0x00, 0x2A];
        let crc = e2e_crc(0x210, &payload);
        for position in 0..payload.len() {
            for value in 0..=255u8 {
                let mut changed = payload;
                if changed[position] == value {
                    continue;
                }
                changed[position] = value;
                assert_ne!(
                    e2e_crc(0x210, &changed),
                    crc,
                    "byte {position} = {value:#04x}"
                );
            }
        }
        let mut passing = 0u32;
        for high in 0..=255u8 {
            for low in 0..=255u8 {
                let mut changed = payload;
                changed[0] = low;
                changed[1] = high;
                if changed != payload && e2e_crc(0x210, &changed) == crc {
                    passing += 1;
                }
            }
        }
        // 65535 two-byte changes, each CRC value equally often: 255 of them collide
        assert_eq!(passing, 255);
    }

    #[test]
    fn counter_wraps_from_240_to_1() {
        assert_eq!(next_counter(1), 2);
        assert_eq!(next_counter(239), 240);
        assert_eq!(next_counter(240), 1);
        assert_eq!(next_counter(0), 1);
        assert_eq!(next_counter(255), 1);
    }

    #[test]
    fn every_message_round_trips() {
        let messages = [
            DaqMessage::Nmt(Nmt {
                command: NmtCommand::Start,
                target_node: 0x10,
            }),
            DaqMessage::Nmt(Nmt {
                command: NmtCommand::ResetCommunication,
                target_node: 0,
            }),
            DaqMessage::Sync(Sync { counter: 240 }),
            DaqMessage::Emcy(Emcy {
                error_code: EMCY_RPDO_TIMEOUT,
                error_register: 0x11,
                detail: [1, 2, 3, 4, 5],
            }),
            DaqMessage::Tpdo1(Tpdo1 {
                position_raw: 32768,
                p1_raw: 26214,
                p2_raw: 19661,
                counter: 7,
            }),
            DaqMessage::Tpdo1(Tpdo1 {
                position_raw: u16::MAX,
                p1_raw: 0,
                p2_raw: 1,
                counter: 1,
            }),
            DaqMessage::Tpdo2(Tpdo2 {
                supply_raw: 45875,
                temperature_raw: -2000,
                status: STATUS_ENABLED | STATUS_SENSOR_FAULT,
                counter: 200,
            }),
            DaqMessage::Rpdo1(Rpdo1 {
                valve_raw: -32767,
                enable: true,
                counter: 240,
            }),
            DaqMessage::Rpdo1(Rpdo1 {
                valve_raw: 12,
                enable: false,
                counter: 3,
            }),
            DaqMessage::Heartbeat(Heartbeat {
                state: NmtState::Operational,
            }),
            DaqMessage::Heartbeat(Heartbeat {
                state: NmtState::Other(0x33),
            }),
        ];
        for node_id in [1u8, 0x10, 127] {
            let node = NodeId::new(node_id).unwrap();
            for message in messages {
                let frame = message.encode(node);
                assert_eq!(frame.len(), message.kind().length());
                assert_eq!(DaqMessage::decode(&frame, node), Ok(message), "{frame}");
            }
        }
    }

    #[test]
    fn tpdo1_bytes_are_as_documented() {
        let frame = Tpdo1 {
            position_raw: 0x1234,
            p1_raw: 0x5678,
            p2_raw: 0x9ABC,
            counter: 7,
        }
        .encode(node());
        assert_eq!(frame.id(), 0x190);
        let expected_crc = crc8_sae_j1850(&[0x90, 0x01, 0x34, 0x12, 0x78, 0x56, 0xBC, 0x9A, 7]);
        assert_eq!(
            frame.data(),
            &[0x34, 0x12, 0x78, 0x56, 0xBC, 0x9A, 7, expected_crc]
        );
    }

    #[test]
    fn each_static_failure_is_detected() {
        let good = Tpdo1 {
            position_raw: 1,
            p1_raw: 2,
            p2_raw: 3,
            counter: 5,
        }
        .encode(node());
        let mut data = [0u8; 8];
        data.copy_from_slice(good.data());

        let short = CanFrame::new_standard(0x190, &data[..7]).unwrap();
        assert!(matches!(
            DaqMessage::decode(&short, node()),
            Err(CheckError::WrongLength {
                expected: 8,
                actual: 7,
                ..
            })
        ));

        let mut corrupted = data;
        corrupted[0] ^= 0x01;
        let corrupted = CanFrame::new_standard(0x190, &corrupted).unwrap();
        assert!(matches!(
            DaqMessage::decode(&corrupted, node()),
            Err(CheckError::WrongCrc { .. })
        ));

        // The same bytes on TPDO1 of another node fail the CRC: the COB-ID is protected.
        let moved = CanFrame::new_standard(0x191, &data).unwrap();
        let other_node = NodeId::new(0x11).unwrap();
        assert!(matches!(
            DaqMessage::decode(&moved, other_node),
            Err(CheckError::WrongCrc { .. })
        ));

        let unknown = CanFrame::new_standard(0x123, &data).unwrap();
        assert_eq!(
            DaqMessage::decode(&unknown, node()),
            Err(CheckError::UnknownId {
                cob_id: 0x123,
                node: 0x10
            })
        );
        let extended = CanFrame::new_extended(0x190, &data).unwrap();
        assert!(matches!(
            DaqMessage::decode(&extended, node()),
            Err(CheckError::UnknownId { .. })
        ));
        let remote = CanFrame::new_remote(0x190, false, 8).unwrap();
        assert!(matches!(
            DaqMessage::decode(&remote, node()),
            Err(CheckError::WrongFrameType { .. })
        ));

        let zero_counter = Tpdo1 {
            counter: 0,
            ..Default::default()
        }
        .encode(node());
        assert_eq!(
            DaqMessage::decode(&zero_counter, node()),
            Err(CheckError::CounterOutOfRange {
                message: MessageKind::Tpdo1,
                counter: 0
            })
        );
        let big_sync = Sync { counter: 241 }.encode();
        assert!(matches!(
            DaqMessage::decode(&big_sync, node()),
            Err(CheckError::CounterOutOfRange { .. })
        ));
    }

    #[test]
    fn valve_command_scaling() {
        assert_eq!(Rpdo1::valve_raw_from_command(1.0), 32767);
        assert_eq!(Rpdo1::valve_raw_from_command(-1.5), -32767);
        assert_eq!(Rpdo1::valve_raw_from_command(0.0), 0);
        assert_eq!(Rpdo1::valve_raw_from_command(f64::NAN), 0);
        assert_eq!(Rpdo1::valve_raw_from_command(0.5), 16384);
        let rpdo = Rpdo1 {
            valve_raw: i16::MIN,
            enable: true,
            counter: 1,
        };
        assert_eq!(rpdo.valve_command(), -1.0);
    }

    #[test]
    fn node_id_is_validated() {
        assert!(NodeId::new(0).is_err());
        assert!(NodeId::new(128).is_err());
        assert_eq!(NodeId::new(127).unwrap().get(), 127);
    }
}
