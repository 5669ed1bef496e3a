//! Switching the DAQ node's faults at run time: the fault control frame, and [`FaultCode`],
//! the typed kind codes it carries (one table for encoding, decoding and switching off).
//!
//! Besides `--fault` (scheduled by START), faults are switched while the node runs by a
//! private frame on COB-ID [`FAULT_CONTROL_BASE`] + node id (0x690 for node 0x10; 0x680..0x6DF
//! is unassigned in CiA 301's predefined connection set), 8 bytes:
//!
//! | byte | meaning |
//! |---|---|
//! | 0 | operation: 0x01 switch on, 0x00 switch this kind off, 0xFF switch every fault off |
//! | 1 | kind code ([`FaultCode`]: 1 drop-tpdo, 2 duplicate-tpdo, 3 delay-tpdo, 4 corrupt-crc, 5 freeze-counter, 6 stuck-sensor, 7 offset-sensor, 8 dropout-sensor, 9 silent, 10 no-heartbeat, 11 stuck-valve, 12 emcy, 13 ignore-enable, 14 no-emcy, 15 safe-state, 16 second-master) |
//! | 2 | channel (0 position, 1 p1, 2 p2, 3 supply) for the sensor kinds, else 0 |
//! | 3 | reserved, 0 |
//! | 4..8 | parameter, f32 little endian, SI (fraction, seconds, m or Pa, probability, opening, or the EMCY code) |
//!
//! `pneuma-plant fault-frame SPEC` prints that frame as `ID#HEX` for `pneuma-can send`.
//! A silent node still obeys the control frame (it listens), so `silent` can be switched off.

use io_drivers::{CanFrame, NodeId};

use super::fault_spec::{FaultKind, MAX_TPDO_DELAY_S};
use crate::sensors::SensorChannel;

/// COB-ID base of the fault control frame (+ node id).
pub const FAULT_CONTROL_BASE: u32 = 0x680;
/// Fault control operation: switch every fault off.
pub const FAULT_OP_CLEAR_ALL: u8 = 0xFF;
/// Fault control operation: switch a fault on.
pub const FAULT_OP_ON: u8 = 0x01;
/// Fault control operation: switch a fault kind off.
pub const FAULT_OP_OFF: u8 = 0x00;

/// The kind code of the fault control frame (byte 1), one per [`FaultKind`] variant. The
/// numbers are written here once; [`FaultKind::code`], [`FaultControl::decode`] and the node's
/// switching off go through this type, never through the bare byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum FaultCode {
    /// `drop-tpdo`
    DropTpdo = 1,
    /// `duplicate-tpdo`
    DuplicateTpdo = 2,
    /// `delay-tpdo`
    DelayTpdo = 3,
    /// `corrupt-crc`
    CorruptCrc = 4,
    /// `freeze-counter`
    FreezeCounter = 5,
    /// `stuck-sensor`
    StuckSensor = 6,
    /// `offset-sensor`
    OffsetSensor = 7,
    /// `dropout-sensor`
    DropoutSensor = 8,
    /// `silent`
    Silent = 9,
    /// `no-heartbeat`
    NoHeartbeat = 10,
    /// `stuck-valve`
    StuckValve = 11,
    /// `emcy`
    Emcy = 12,
    /// `ignore-enable`
    IgnoreEnable = 13,
    /// `no-emcy`
    NoEmcy = 14,
    /// `safe-state`
    SafeState = 15,
    /// `second-master`
    SecondMaster = 16,
}

impl FaultCode {
    /// Every code, in byte order.
    pub const ALL: [FaultCode; 16] = [
        FaultCode::DropTpdo,
        FaultCode::DuplicateTpdo,
        FaultCode::DelayTpdo,
        FaultCode::CorruptCrc,
        FaultCode::FreezeCounter,
        FaultCode::StuckSensor,
        FaultCode::OffsetSensor,
        FaultCode::DropoutSensor,
        FaultCode::Silent,
        FaultCode::NoHeartbeat,
        FaultCode::StuckValve,
        FaultCode::Emcy,
        FaultCode::IgnoreEnable,
        FaultCode::NoEmcy,
        FaultCode::SafeState,
        FaultCode::SecondMaster,
    ];

    /// The byte on the wire.
    pub fn byte(self) -> u8 {
        self as u8
    }

    /// The code of a byte, if it is one.
    pub fn from_byte(byte: u8) -> Option<FaultCode> {
        Self::ALL.into_iter().find(|code| code.byte() == byte)
    }

    /// The kind's name in specs (`drop-tpdo`, ...).
    pub fn name(self) -> &'static str {
        match self {
            FaultCode::DropTpdo => "drop-tpdo",
            FaultCode::DuplicateTpdo => "duplicate-tpdo",
            FaultCode::DelayTpdo => "delay-tpdo",
            FaultCode::CorruptCrc => "corrupt-crc",
            FaultCode::FreezeCounter => "freeze-counter",
            FaultCode::StuckSensor => "stuck-sensor",
            FaultCode::OffsetSensor => "offset-sensor",
            FaultCode::DropoutSensor => "dropout-sensor",
            FaultCode::Silent => "silent",
            FaultCode::NoHeartbeat => "no-heartbeat",
            FaultCode::StuckValve => "stuck-valve",
            FaultCode::Emcy => "emcy",
            FaultCode::IgnoreEnable => "ignore-enable",
            FaultCode::NoEmcy => "no-emcy",
            FaultCode::SafeState => "safe-state",
            FaultCode::SecondMaster => "second-master",
        }
    }

    /// A parameter every kind of this code accepts (for validating an "off" request).
    fn neutral_parameter(self) -> f64 {
        match self {
            FaultCode::DelayTpdo => 1e-3,
            _ => 0.0,
        }
    }
}

/// A fault control frame that cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("fault control frame: {0}")]
pub struct FaultControlError(pub String);

/// What a fault control frame asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultControl {
    /// Switch this fault on now.
    On(FaultKind),
    /// Switch off the fault of this kind code (for sensor kinds: on this channel).
    Off {
        code: FaultCode,
        channel: Option<SensorChannel>,
    },
    /// Switch every fault off.
    ClearAll,
}

impl FaultKind {
    /// The kind code of the fault control frame.
    pub fn code(&self) -> FaultCode {
        match self {
            FaultKind::DropTpdo { .. } => FaultCode::DropTpdo,
            FaultKind::DuplicateTpdo => FaultCode::DuplicateTpdo,
            FaultKind::DelayTpdo { .. } => FaultCode::DelayTpdo,
            FaultKind::CorruptCrc => FaultCode::CorruptCrc,
            FaultKind::FreezeCounter => FaultCode::FreezeCounter,
            FaultKind::StuckSensor { .. } => FaultCode::StuckSensor,
            FaultKind::OffsetSensor { .. } => FaultCode::OffsetSensor,
            FaultKind::DropoutSensor { .. } => FaultCode::DropoutSensor,
            FaultKind::Silent => FaultCode::Silent,
            FaultKind::NoHeartbeat => FaultCode::NoHeartbeat,
            FaultKind::StuckValve { .. } => FaultCode::StuckValve,
            FaultKind::Emcy { .. } => FaultCode::Emcy,
            FaultKind::IgnoreEnable => FaultCode::IgnoreEnable,
            FaultKind::NoEmcy => FaultCode::NoEmcy,
            FaultKind::SafeState => FaultCode::SafeState,
            FaultKind::SecondMaster => FaultCode::SecondMaster,
        }
    }

    /// The parameter as carried by the control frame (0 when there is none).
    fn parameter(&self) -> f64 {
        match *self {
            FaultKind::DropTpdo { fraction } => fraction,
            FaultKind::DelayTpdo { delay_s } => delay_s,
            FaultKind::OffsetSensor { offset, .. } => offset,
            FaultKind::DropoutSensor { probability, .. } => probability,
            FaultKind::StuckValve { opening } => opening,
            FaultKind::Emcy { code } => f64::from(code),
            _ => 0.0,
        }
    }

    /// A fault from its kind code, channel and parameter (the control frame's fields).
    fn from_code(code: FaultCode, channel: u8, parameter: f64) -> Result<FaultKind, String> {
        let channel = || {
            SensorChannel::ALL
                .get(usize::from(channel))
                .copied()
                .ok_or_else(|| format!("channel {channel} is not 0..=3"))
        };
        let probability = |p: f64| {
            if (0.0..=1.0).contains(&p) {
                Ok(p)
            } else {
                Err(format!("probability {p} is outside [0, 1]"))
            }
        };
        Ok(match code {
            FaultCode::DropTpdo => FaultKind::DropTpdo {
                fraction: probability(parameter)?,
            },
            FaultCode::DuplicateTpdo => FaultKind::DuplicateTpdo,
            FaultCode::DelayTpdo => {
                if !(parameter > 0.0 && parameter <= MAX_TPDO_DELAY_S) {
                    return Err(format!("delay {parameter} s is outside (0, 10] s"));
                }
                FaultKind::DelayTpdo { delay_s: parameter }
            }
            FaultCode::CorruptCrc => FaultKind::CorruptCrc,
            FaultCode::FreezeCounter => FaultKind::FreezeCounter,
            FaultCode::StuckSensor => FaultKind::StuckSensor {
                channel: channel()?,
            },
            FaultCode::OffsetSensor => {
                if !parameter.is_finite() {
                    return Err("offset is not finite".into());
                }
                FaultKind::OffsetSensor {
                    channel: channel()?,
                    offset: parameter,
                }
            }
            FaultCode::DropoutSensor => FaultKind::DropoutSensor {
                channel: channel()?,
                probability: probability(parameter)?,
            },
            FaultCode::Silent => FaultKind::Silent,
            FaultCode::NoHeartbeat => FaultKind::NoHeartbeat,
            FaultCode::StuckValve => {
                if !(-1.0..=1.0).contains(&parameter) {
                    return Err(format!("opening {parameter} is outside [-1, 1]"));
                }
                FaultKind::StuckValve { opening: parameter }
            }
            FaultCode::Emcy => {
                if !(0.0..=65535.0).contains(&parameter) || parameter.fract() != 0.0 {
                    return Err(format!("EMCY code {parameter} is not a 16-bit number"));
                }
                FaultKind::Emcy {
                    code: parameter as u16,
                }
            }
            FaultCode::IgnoreEnable => FaultKind::IgnoreEnable,
            FaultCode::NoEmcy => FaultKind::NoEmcy,
            FaultCode::SafeState => FaultKind::SafeState,
            FaultCode::SecondMaster => FaultKind::SecondMaster,
        })
    }
}

/// The COB-ID of the fault control frame of `node`.
pub fn fault_control_cob_id(node: NodeId) -> u32 {
    FAULT_CONTROL_BASE + u32::from(node.get())
}

fn control_frame(node: NodeId, bytes: [u8; 8]) -> CanFrame {
    CanFrame::new_standard(fault_control_cob_id(node), &bytes)
        .unwrap_or_else(|_| unreachable!("0x680 + 127 is an 11-bit id and 8 bytes fit"))
}

impl FaultControl {
    /// The control frame for `node`.
    pub fn encode(&self, node: NodeId) -> CanFrame {
        match *self {
            FaultControl::On(kind) => {
                let channel = kind.channel().map_or(0, channel_index);
                let [a, b, c, d] = (kind.parameter() as f32).to_le_bytes();
                control_frame(
                    node,
                    [FAULT_OP_ON, kind.code().byte(), channel, 0, a, b, c, d],
                )
            }
            FaultControl::Off { code, channel } => control_frame(
                node,
                [
                    FAULT_OP_OFF,
                    code.byte(),
                    channel.map_or(0, channel_index),
                    0,
                    0,
                    0,
                    0,
                    0,
                ],
            ),
            FaultControl::ClearAll => {
                control_frame(node, [FAULT_OP_CLEAR_ALL, 0, 0, 0, 0, 0, 0, 0])
            }
        }
    }

    /// Reads a control frame's payload (the COB-ID is checked by the caller).
    pub fn decode(data: &[u8]) -> Result<FaultControl, FaultControlError> {
        let bytes: [u8; 8] = data
            .try_into()
            .map_err(|_| FaultControlError(format!("expected 8 bytes, got {}", data.len())))?;
        let parameter = f64::from(f32::from_le_bytes([bytes[4], bytes[5], bytes[6], bytes[7]]));
        let code = || {
            FaultCode::from_byte(bytes[1])
                .ok_or_else(|| FaultControlError(format!("unknown fault kind code {}", bytes[1])))
        };
        match bytes[0] {
            FAULT_OP_ON => FaultKind::from_code(code()?, bytes[2], parameter)
                .map(FaultControl::On)
                .map_err(FaultControlError),
            FAULT_OP_OFF => {
                // validate the channel with a parameter every kind accepts
                let code = code()?;
                let kind = FaultKind::from_code(code, bytes[2], code.neutral_parameter())
                    .map_err(FaultControlError)?;
                Ok(FaultControl::Off {
                    code,
                    channel: kind.channel(),
                })
            }
            FAULT_OP_CLEAR_ALL => Ok(FaultControl::ClearAll),
            other => Err(FaultControlError(format!(
                "unknown operation 0x{other:02X} (0x01 on, 0x00 off, 0xFF clear all)"
            ))),
        }
    }
}

fn channel_index(channel: SensorChannel) -> u8 {
    SensorChannel::ALL
        .iter()
        .position(|c| *c == channel)
        .unwrap_or(0) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_codes_are_one_table_of_bytes_and_names() {
        for (i, code) in FaultCode::ALL.into_iter().enumerate() {
            assert_eq!(usize::from(code.byte()), i + 1);
            assert_eq!(FaultCode::from_byte(code.byte()), Some(code));
        }
        assert_eq!(FaultCode::from_byte(0), None);
        assert_eq!(FaultCode::from_byte(17), None);
        assert_eq!(FaultCode::StuckValve.name(), "stuck-valve");
    }

    #[test]
    fn control_frames_round_trip() {
        let node = NodeId::default();
        let kinds = [
            FaultKind::DropTpdo { fraction: 0.5 },
            FaultKind::DuplicateTpdo,
            FaultKind::DelayTpdo { delay_s: 0.25 },
            FaultKind::CorruptCrc,
            FaultKind::FreezeCounter,
            FaultKind::StuckSensor {
                channel: SensorChannel::P2,
            },
            FaultKind::OffsetSensor {
                channel: SensorChannel::P1,
                offset: 20000.0,
            },
            FaultKind::DropoutSensor {
                channel: SensorChannel::Supply,
                probability: 0.75,
            },
            FaultKind::Silent,
            FaultKind::NoHeartbeat,
            FaultKind::StuckValve { opening: -0.5 },
            FaultKind::Emcy { code: 0x7300 },
            FaultKind::IgnoreEnable,
            FaultKind::NoEmcy,
            FaultKind::SafeState,
            FaultKind::SecondMaster,
        ];
        for kind in kinds {
            let frame = FaultControl::On(kind).encode(node);
            assert_eq!(frame.id(), 0x690);
            assert_eq!(
                FaultControl::decode(frame.data()),
                Ok(FaultControl::On(kind))
            );
            let off = FaultControl::Off {
                code: kind.code(),
                channel: kind.channel(),
            };
            assert_eq!(FaultControl::decode(off.encode(node).data()), Ok(off));
        }
        let clear = FaultControl::ClearAll.encode(node);
        assert_eq!(
            FaultControl::decode(clear.data()),
            Ok(FaultControl::ClearAll)
        );
        assert!(FaultControl::decode(&[1, 99, 0, 0, 0, 0, 0, 0]).is_err());
        assert!(FaultControl::decode(&[7, 1, 0, 0, 0, 0, 0, 0]).is_err());
        assert!(FaultControl::decode(&[1, 1]).is_err());
    }
}
