//! [`Cia301Frame`]: any frame of a CiA 301 network classified by its COB-ID's function code
//! (NMT, SYNC, EMCY, TIME, PDOs, SDOs, heartbeat), with a one-line text for tools such as
//! `pneuma-can dump --profile cia401`. The `Display` of [`SdoRequest`] and [`SdoResponse`]
//! lives here too. Pure; for tools and logs, not for the RT path.

use std::fmt;

use super::pdo::PdoDirection;
use super::sdo::{SdoFrameError, SdoRequest, SdoResponse, COB_SDO_RX_BASE, COB_SDO_TX_BASE};
use crate::frame::{CanFrame, FrameKind};
use crate::protocol::{NmtCommand, NmtState};

/// One frame of a CiA 301 network, by its predefined connection set (CiA 301 7.3.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cia301Frame {
    /// 0x000: NMT command to `node` (0 = all nodes).
    Nmt { command: NmtCommand, node: u8 },
    /// 0x080: SYNC, with the counter when it has one.
    Sync { counter: Option<u8> },
    /// 0x080 + node: emergency.
    Emcy {
        node: u8,
        error_code: u16,
        error_register: u8,
        detail: [u8; 5],
    },
    /// 0x100: TIME.
    Time,
    /// 0x180.. 0x57F: PDO `number` (1..=4) of `node` in its default COB-ID.
    Pdo {
        direction: PdoDirection,
        number: u8,
        node: u8,
    },
    /// 0x600 + node: a request to `node`'s SDO server.
    SdoRequest {
        node: u8,
        request: Result<SdoRequest, SdoFrameError>,
    },
    /// 0x580 + node: a response of `node`'s SDO server.
    SdoResponse {
        node: u8,
        response: Result<SdoResponse, SdoFrameError>,
    },
    /// 0x700 + node: heartbeat (or boot-up) with the node's state.
    Heartbeat {
        node: u8,
        state: NmtState,
        toggle: bool,
    },
    /// A frame on a predefined COB-ID with a length its service does not have.
    Malformed { service: &'static str, len: usize },
    /// Anything else: extended, remote, error and CAN FD frames, unassigned COB-IDs.
    Other,
}

impl Cia301Frame {
    /// The frame's service.
    pub fn classify(frame: &CanFrame) -> Cia301Frame {
        if frame.kind() != FrameKind::Data || frame.is_extended() {
            return Cia301Frame::Other;
        }
        let (id, data) = (frame.id(), frame.data());
        let node = (id & 0x7F) as u8;
        let malformed = |service| Cia301Frame::Malformed {
            service,
            len: data.len(),
        };
        match (id & 0x780, node) {
            (0x000, 0) => match data {
                [command, node] => Cia301Frame::Nmt {
                    command: NmtCommand::from_byte(*command),
                    node: *node,
                },
                _ => malformed("NMT"),
            },
            (0x080, 0) => match data {
                [] => Cia301Frame::Sync { counter: None },
                [counter] => Cia301Frame::Sync {
                    counter: Some(*counter),
                },
                _ => malformed("SYNC"),
            },
            (0x080, node) => match data {
                [lo, hi, register, a, b, c, d, e] => Cia301Frame::Emcy {
                    node,
                    error_code: u16::from_le_bytes([*lo, *hi]),
                    error_register: *register,
                    detail: [*a, *b, *c, *d, *e],
                },
                _ => malformed("EMCY"),
            },
            (0x100, 0) => Cia301Frame::Time,
            (function @ 0x180..=0x500, node) if node != 0 => {
                let step = (function - 0x180) / 0x80; // TPDO1 RPDO1 TPDO2 RPDO2 ...
                let direction = if step % 2 == 0 {
                    PdoDirection::Tpdo
                } else {
                    PdoDirection::Rpdo
                };
                Cia301Frame::Pdo {
                    direction,
                    number: (step / 2 + 1) as u8,
                    node,
                }
            }
            (0x580, node) if id == COB_SDO_TX_BASE + u32::from(node) && node != 0 => {
                Cia301Frame::SdoResponse {
                    node,
                    response: SdoResponse::decode(data),
                }
            }
            (0x600, node) if id == COB_SDO_RX_BASE + u32::from(node) && node != 0 => {
                Cia301Frame::SdoRequest {
                    node,
                    request: SdoRequest::decode(data),
                }
            }
            (0x700, node) if node != 0 => match data {
                [byte] => Cia301Frame::Heartbeat {
                    node,
                    state: NmtState::from_byte(byte & 0x7F),
                    toggle: byte & 0x80 != 0,
                },
                _ => malformed("heartbeat"),
            },
            _ => Cia301Frame::Other,
        }
    }
}

/// The name of an NMT command.
pub fn nmt_command_name(command: NmtCommand) -> String {
    match command {
        NmtCommand::Start => "start".into(),
        NmtCommand::Stop => "stop".into(),
        NmtCommand::EnterPreOperational => "enter-pre-operational".into(),
        NmtCommand::ResetNode => "reset-node".into(),
        NmtCommand::ResetCommunication => "reset-communication".into(),
        NmtCommand::Other(byte) => format!("unknown-command-0x{byte:02X}"),
    }
}

/// The name of an NMT state.
pub fn nmt_state_name(state: NmtState) -> String {
    match state {
        NmtState::BootUp => "boot-up".into(),
        NmtState::Stopped => "stopped".into(),
        NmtState::Operational => "operational".into(),
        NmtState::PreOperational => "pre-operational".into(),
        NmtState::Other(byte) => format!("unknown-state-0x{byte:02X}"),
    }
}

impl fmt::Display for Cia301Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Cia301Frame::Nmt { command, node: 0 } => {
                write!(f, "NMT {} all nodes", nmt_command_name(*command))
            }
            Cia301Frame::Nmt { command, node } => {
                write!(f, "NMT {} node {node}", nmt_command_name(*command))
            }
            Cia301Frame::Sync { counter: None } => write!(f, "SYNC"),
            Cia301Frame::Sync {
                counter: Some(counter),
            } => write!(f, "SYNC counter={counter}"),
            Cia301Frame::Emcy {
                node,
                error_code: 0,
                error_register,
                ..
            } => {
                write!(
                    f,
                    "EMCY node {node} error reset register=0x{error_register:02X}"
                )
            }
            Cia301Frame::Emcy {
                node,
                error_code,
                error_register,
                detail,
            } => {
                write!(f, "EMCY node {node} code=0x{error_code:04X} register=0x{error_register:02X} detail=")?;
                write_hex(f, detail)
            }
            Cia301Frame::Time => write!(f, "TIME"),
            Cia301Frame::Pdo {
                direction: PdoDirection::Tpdo,
                number,
                node,
            } => write!(f, "TPDO{number} node {node}"),
            Cia301Frame::Pdo {
                direction: PdoDirection::Rpdo,
                number,
                node,
            } => write!(f, "RPDO{number} node {node}"),
            Cia301Frame::SdoRequest {
                node,
                request: Ok(request),
            } => write!(f, "SDO request node {node} {request}"),
            Cia301Frame::SdoRequest {
                node,
                request: Err(error),
            } => write!(f, "SDO request node {node} invalid: {error}"),
            Cia301Frame::SdoResponse {
                node,
                response: Ok(response),
            } => write!(f, "SDO response node {node} {response}"),
            Cia301Frame::SdoResponse {
                node,
                response: Err(error),
            } => {
                write!(f, "SDO response node {node} invalid: {error}")
            }
            Cia301Frame::Heartbeat {
                node,
                state: NmtState::BootUp,
                ..
            } => write!(f, "HEARTBEAT node {node} boot-up"),
            Cia301Frame::Heartbeat {
                node,
                state,
                toggle,
            } => {
                write!(f, "HEARTBEAT node {node} {}", nmt_state_name(*state))?;
                if *toggle {
                    write!(f, " toggle")?;
                }
                Ok(())
            }
            Cia301Frame::Malformed { service, len } => {
                write!(f, "{service} with a wrong length ({len} bytes)")
            }
            Cia301Frame::Other => write!(f, "not CiA 301"),
        }
    }
}

fn write_hex(f: &mut fmt::Formatter<'_>, bytes: &[u8]) -> fmt::Result {
    bytes.iter().try_for_each(|byte| write!(f, "{byte:02X}"))
}

/// `data=..` of expedited bytes, with the unsigned value.
fn write_expedited(f: &mut fmt::Formatter<'_>, data: &[u8]) -> fmt::Result {
    write!(f, " data=")?;
    write_hex(f, data)?;
    let mut le = [0; 4];
    le[..data.len()].copy_from_slice(data);
    write!(f, " ({})", u32::from_le_bytes(le))
}

fn write_segment(f: &mut fmt::Formatter<'_>, toggle: bool, data: &[u8], last: bool) -> fmt::Result {
    write!(f, "segment t={} data=", u8::from(toggle))?;
    write_hex(f, data)?;
    if last {
        write!(f, " last")?;
    }
    Ok(())
}

impl fmt::Display for SdoRequest {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            SdoRequest::InitiateDownload {
                index,
                sub,
                expedited: Some((data, len)),
                ..
            } => {
                write!(f, "download 0x{index:04X}:{sub}")?;
                write_expedited(f, &data[..usize::from(len).min(4)])
            }
            SdoRequest::InitiateDownload {
                index,
                sub,
                expedited: None,
                size,
            } => {
                write!(f, "download 0x{index:04X}:{sub} segmented")?;
                size.map_or(Ok(()), |size| write!(f, " size={size}"))
            }
            SdoRequest::DownloadSegment {
                toggle,
                data,
                len,
                last,
            } => {
                write!(f, "download ")?;
                write_segment(f, toggle, &data[..usize::from(len).min(7)], last)
            }
            SdoRequest::InitiateUpload { index, sub } => write!(f, "upload 0x{index:04X}:{sub}"),
            SdoRequest::UploadSegment { toggle } => {
                write!(f, "upload segment t={}", u8::from(toggle))
            }
            SdoRequest::Abort { index, sub, code } => write!(f, "abort 0x{index:04X}:{sub} {code}"),
        }
    }
}

impl fmt::Display for SdoResponse {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            SdoResponse::DownloadAck { index, sub } => write!(f, "download 0x{index:04X}:{sub} ok"),
            SdoResponse::DownloadSegmentAck { toggle } => {
                write!(f, "download segment t={} ok", u8::from(toggle))
            }
            SdoResponse::InitiateUpload {
                index,
                sub,
                expedited: Some((data, len)),
                ..
            } => {
                write!(f, "upload 0x{index:04X}:{sub}")?;
                write_expedited(f, &data[..usize::from(len).min(4)])
            }
            SdoResponse::InitiateUpload {
                index,
                sub,
                expedited: None,
                size,
            } => {
                write!(f, "upload 0x{index:04X}:{sub} segmented")?;
                size.map_or(Ok(()), |size| write!(f, " size={size}"))
            }
            SdoResponse::UploadSegment {
                toggle,
                data,
                len,
                last,
            } => {
                write!(f, "upload ")?;
                write_segment(f, toggle, &data[..usize::from(len).min(7)], last)
            }
            SdoResponse::Abort { index, sub, code } => {
                write!(f, "abort 0x{index:04X}:{sub} {code}")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(id: u32, data: &[u8]) -> String {
        Cia301Frame::classify(&CanFrame::new_standard(id, data).unwrap()).to_string()
    }

    #[test]
    fn each_service_has_its_line() {
        let cases: [(u32, &[u8], &str); 16] = [
            (0x000, &[0x01, 0x05], "NMT start node 5"),
            (0x000, &[0x82, 0x00], "NMT reset-communication all nodes"),
            (0x000, &[0x80], "NMT with a wrong length (1 bytes)"),
            (0x080, &[], "SYNC"),
            (0x080, &[7], "SYNC counter=7"),
            (0x085, &[0x30, 0x81, 0x11, 0, 0, 0, 0, 1], "EMCY node 5 code=0x8130 register=0x11 detail=0000000001"),
            (0x085, &[0, 0, 0, 0, 0, 0, 0, 0], "EMCY node 5 error reset register=0x00"),
            (0x185, &[1, 2], "TPDO1 node 5"),
            (0x505, &[1, 2], "RPDO4 node 5"),
            (0x285, &[], "TPDO2 node 5"),
            (0x705, &[0x05], "HEARTBEAT node 5 operational"),
            (0x705, &[0x00], "HEARTBEAT node 5 boot-up"),
            (0x705, &[0xFF], "HEARTBEAT node 5 pre-operational toggle"),
            (0x605, &[0x40, 0x08, 0x10, 0, 0, 0, 0, 0], "SDO request node 5 upload 0x1008:0"),
            (0x585, &[0x4B, 0x17, 0x10, 0, 0xE8, 0x03, 0, 0], "SDO response node 5 upload 0x1017:0 data=E803 (1000)"),
            (
                0x585,
                &[0x80, 0x00, 0x20, 0x01, 0x00, 0x00, 0x02, 0x06],
                "SDO response node 5 abort 0x2000:1 0x06020000 (object does not exist in the object dictionary)",
            ),
        ];
        for (id, data, expected) in cases {
            assert_eq!(text(id, data), expected, "{id:03X}");
        }
        assert_eq!(
            text(0x605, &[0x21, 0x08, 0x10, 0, 10, 0, 0, 0]),
            "SDO request node 5 download 0x1008:0 segmented size=10"
        );
        assert_eq!(
            text(0x605, &[0x1B, b'a', b'b', 0, 0, 0, 0, 0]),
            "SDO request node 5 download segment t=1 data=6162 last"
        );
        assert_eq!(
            text(0x585, &[0x60, 0x08, 0x10, 0, 0, 0, 0, 0]),
            "SDO response node 5 download 0x1008:0 ok"
        );
        assert_eq!(
            text(0x585, &[0x43, 0x08]),
            "SDO response node 5 invalid: SDO frame has 2 bytes, not 8"
        );
        assert_eq!(text(0x7E5, &[0]), "not CiA 301");
        let extended = CanFrame::new_extended(0x185, &[0]).unwrap();
        assert_eq!(Cia301Frame::classify(&extended), Cia301Frame::Other);
    }
}
