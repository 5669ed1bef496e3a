//! The object dictionary of the CiA 401 node ([`Cia401Od`]): its values, their defaults,
//! and SDO access through [`ObjectDictionary`] (data types, access rights, the PDO rules of
//! [`super::pdo`]). Plain data with fixed arrays; no allocation.
//!
//! | index:sub | object | type | access | default |
//! |---|---|---|---|---|
//! | 0x1000 | device type | u32 | ro | 0x000C0191 (CiA 401, analog in + analog out) |
//! | 0x1001 | error register | u8 | ro | 0 (bit 0 generic, bit 4 communication) |
//! | 0x1005 | COB-ID SYNC | u32 | ro | 0x80 |
//! | 0x1008 | device name | visible string | const | "pneuma-plant CiA 401 emulator" |
//! | 0x1009 | hardware version | visible string | const | "emulated" |
//! | 0x100A | software version | visible string | const | "1.0" |
//! | 0x1014 | COB-ID EMCY | u32 | ro | 0x80 + node id |
//! | 0x1016:1 | consumer heartbeat time | u32 | rw | 0 (off; node << 16 \| ms) |
//! | 0x1017 | producer heartbeat time | u16 | rw | 100 ms |
//! | 0x1018:1..4 | vendor id, product code, revision, serial | u32 | ro | 0 (not assigned), 0x00000401, 0x00010000, 1 |
//! | 0x1029:1 | error behaviour | u8 | rw | 0 (to pre-operational) |
//! | 0x1400..0x1401 / 0x1600..0x1601 | RPDO comm / mapping | | rw | [`PdoParams::default_rpdo`] |
//! | 0x1800..0x1803 / 0x1A00..0x1A03 | TPDO comm / mapping | | rw | [`PdoParams::default_tpdo`] |
//! | 0x6401:1..4 | analog inputs: position, p1, p2, supply | i16 | ro | the sampled plant |
//! | 0x6411:1 | analog output: valve | i16 | rw | 16384 (closed centre) |
//! | 0x6443:1 | analog output error mode | u8 | rw | 1 (go to the error value) |
//! | 0x6444:1 | analog output error value | i32 | rw | 16384 |
//!
//! Sub 0 of every record or array is its highest sub-index (u8, ro). Communication objects
//! (0x1000..=0x1FFF) are writable in PRE-OPERATIONAL and OPERATIONAL, except the PDO
//! parameters: only in PRE-OPERATIONAL (`CANNOT_STORE_DEVICE_STATE` otherwise). Writes need
//! the exact length of the data type (`LENGTH_TOO_HIGH` / `LENGTH_TOO_LOW`).

use io_drivers::canopen::objects::{
    ANALOG_INPUT_16, ANALOG_OUTPUT_16, ANALOG_OUTPUT_ERROR_MODE, ANALOG_OUTPUT_ERROR_VALUE,
    CONSUMER_HEARTBEAT_TIME, DEVICE_NAME, DEVICE_TYPE, DEVICE_TYPE_ANALOG_INPUT,
    DEVICE_TYPE_ANALOG_OUTPUT, ERROR_BEHAVIOUR, ERROR_REGISTER, IDENTITY, PRODUCER_HEARTBEAT_TIME,
    PROFILE_CIA401, RPDO_COMMUNICATION_BASE, RPDO_MAPPING_BASE, TPDO_COMMUNICATION_BASE,
    TPDO_MAPPING_BASE,
};
use io_drivers::canopen::od::MAX_OBJECT_LEN;
use io_drivers::canopen::{ObjectDictionary, SdoAbortCode};
use io_drivers::NodeId;

use super::pdo::{u32_of, PdoParams};

/// 0x1000: CiA 401 with analog inputs and analog outputs.
pub const DEVICE_TYPE_VALUE: u32 =
    PROFILE_CIA401 as u32 | DEVICE_TYPE_ANALOG_INPUT | DEVICE_TYPE_ANALOG_OUTPUT;
/// 0x1005 COB-ID SYNC.
pub const COB_ID_SYNC: u16 = 0x1005;
/// 0x1009 manufacturer hardware version.
pub const HARDWARE_VERSION: u16 = 0x1009;
/// 0x100A manufacturer software version.
pub const SOFTWARE_VERSION: u16 = 0x100A;
/// 0x1014 COB-ID EMCY.
pub const COB_ID_EMCY: u16 = 0x1014;
/// 0x1008's value.
pub const DEVICE_NAME_VALUE: &str = "pneuma-plant CiA 401 emulator";
/// 0x1009's value.
pub const HARDWARE_VERSION_VALUE: &str = "emulated";
/// 0x100A's value.
pub const SOFTWARE_VERSION_VALUE: &str = "1.0";
/// 0x1018 sub 1..=4: vendor id (0 = not assigned by CiA), product code, revision, serial.
pub const IDENTITY_VALUES: [u32; 4] = [0, 0x0000_0401, 0x0001_0000, 1];
/// 0x1017's default, ms.
pub const DEFAULT_PRODUCER_HEARTBEAT_MS: u16 = 100;
/// 0x6411:1's default and 0x6444:1's default: the valve's closed centre.
pub const DEFAULT_OUTPUT_RAW: i16 = 16384;
/// 0x6443:1's default: go to the error value on a communication error.
pub const DEFAULT_ERROR_MODE: u8 = 1;
/// Number of RPDOs.
pub const RPDO_COUNT: usize = 2;
/// Number of TPDOs.
pub const TPDO_COUNT: usize = 4;
/// Number of analog inputs (0x6401 sub 1..).
pub const INPUT_COUNT: usize = 4;

/// The object dictionary's values. See the module docs for the objects.
#[derive(Debug, Clone, PartialEq)]
pub struct Cia401Od {
    node: NodeId,
    /// PDO parameters may be written (the node is in PRE-OPERATIONAL).
    pub(super) pdo_config_allowed: bool,
    /// 0x1001.
    pub error_register: u8,
    /// 0x1016:1.
    pub consumer_heartbeat: u32,
    /// 0x1017, ms.
    pub producer_heartbeat_ms: u16,
    /// 0x1029:1.
    pub error_behaviour: u8,
    /// 0x1400.. / 0x1600..
    pub rpdo: [PdoParams; RPDO_COUNT],
    /// 0x1800.. / 0x1A00..
    pub tpdo: [PdoParams; TPDO_COUNT],
    /// 0x6401:1..=4 (position, p1, p2, supply), the last sample.
    pub inputs: [i16; INPUT_COUNT],
    /// 0x6411:1.
    pub output: i16,
    /// 0x6443:1.
    pub error_mode: u8,
    /// 0x6444:1.
    pub error_value: i32,
}

impl Cia401Od {
    /// The dictionary of node `node` with every default (inputs 0 until the first sample).
    pub fn new(node: NodeId) -> Self {
        Cia401Od {
            node,
            pdo_config_allowed: true,
            error_register: 0,
            consumer_heartbeat: 0,
            producer_heartbeat_ms: DEFAULT_PRODUCER_HEARTBEAT_MS,
            error_behaviour: 0,
            rpdo: std::array::from_fn(|n| PdoParams::default_rpdo(n, node)),
            tpdo: std::array::from_fn(|n| PdoParams::default_tpdo(n, node)),
            inputs: [0; INPUT_COUNT],
            output: DEFAULT_OUTPUT_RAW,
            error_mode: DEFAULT_ERROR_MODE,
            error_value: i32::from(DEFAULT_OUTPUT_RAW),
        }
    }

    /// NMT reset communication: the communication objects (0x1000..=0x1FFF) back to their
    /// defaults; the application objects (0x6000..) keep their values.
    pub fn reset_communication(&mut self) {
        let fresh = Cia401Od::new(self.node);
        *self = Cia401Od {
            inputs: self.inputs,
            output: self.output,
            error_mode: self.error_mode,
            error_value: self.error_value,
            pdo_config_allowed: self.pdo_config_allowed,
            ..fresh
        };
    }

    /// NMT reset node: every object back to its default (the inputs keep the last sample:
    /// they are the plant's, not configuration).
    pub fn reset_node(&mut self) {
        let inputs = self.inputs;
        *self = Cia401Od {
            inputs,
            pdo_config_allowed: self.pdo_config_allowed,
            ..Cia401Od::new(self.node)
        };
    }

    /// The consumed node and its time of 0x1016:1, when monitoring is on.
    pub fn consumer(&self) -> Option<(u8, u16)> {
        let node = ((self.consumer_heartbeat >> 16) & 0xFF) as u8;
        let ms = self.consumer_heartbeat as u16;
        (node != 0 && node <= 127 && ms != 0).then_some((node, ms))
    }

    /// The error value clamped to the output's i16 range.
    pub fn error_value_raw(&self) -> i16 {
        self.error_value
            .clamp(i32::from(i16::MIN), i32::from(i16::MAX)) as i16
    }

    /// A value of a mappable object as the PDO carries it (little-endian u32 of its bits).
    pub fn pdo_value(&self, index: u16, sub: u8) -> u32 {
        match (index, sub) {
            (ANALOG_INPUT_16, 1..=4) => u32::from(self.inputs[usize::from(sub - 1)] as u16),
            (ANALOG_OUTPUT_16, 1) => u32::from(self.output as u16),
            (ERROR_REGISTER, 0) => u32::from(self.error_register),
            _ => 0,
        }
    }

    fn check_pdo_config(&self) -> Result<(), SdoAbortCode> {
        if self.pdo_config_allowed {
            Ok(())
        } else {
            Err(SdoAbortCode::CANNOT_STORE_DEVICE_STATE)
        }
    }
}

/// Copies `bytes` into `out`; their length.
fn put(out: &mut [u8; MAX_OBJECT_LEN], bytes: &[u8]) -> usize {
    let len = bytes.len().min(MAX_OBJECT_LEN);
    out[..len].copy_from_slice(&bytes[..len]);
    len
}

/// `value` in `len` bytes.
fn put_u32(out: &mut [u8; MAX_OBJECT_LEN], value: u32, len: usize) -> usize {
    put(out, &value.to_le_bytes()[..len])
}

/// A single-value object (sub 0 only).
fn var(sub: u8) -> Result<(), SdoAbortCode> {
    if sub == 0 {
        Ok(())
    } else {
        Err(SdoAbortCode::SUB_INDEX_DOES_NOT_EXIST)
    }
}

/// The value of one record/array sub: sub 0 = `highest` (u8), subs 1..=highest from `value`.
fn sub_of(
    sub: u8,
    highest: u8,
    value: impl FnOnce(u8) -> (u32, usize),
) -> Result<(u32, usize), SdoAbortCode> {
    match sub {
        0 => Ok((u32::from(highest), 1)),
        s if s <= highest => Ok(value(s)),
        _ => Err(SdoAbortCode::SUB_INDEX_DOES_NOT_EXIST),
    }
}

/// A write to a sub that only exists to be read.
fn read_only_sub(sub: u8, highest: u8) -> SdoAbortCode {
    if sub <= highest {
        SdoAbortCode::READ_ONLY
    } else {
        SdoAbortCode::SUB_INDEX_DOES_NOT_EXIST
    }
}

impl ObjectDictionary for Cia401Od {
    fn read(
        &self,
        index: u16,
        sub: u8,
        out: &mut [u8; MAX_OBJECT_LEN],
    ) -> Result<usize, SdoAbortCode> {
        let node = u32::from(self.node.get());
        let (value, len) = match index {
            DEVICE_TYPE => var(sub).map(|_| (DEVICE_TYPE_VALUE, 4))?,
            ERROR_REGISTER => var(sub).map(|_| (u32::from(self.error_register), 1))?,
            COB_ID_SYNC => var(sub).map(|_| (0x80, 4))?,
            DEVICE_NAME => return var(sub).map(|_| put(out, DEVICE_NAME_VALUE.as_bytes())),
            HARDWARE_VERSION => {
                return var(sub).map(|_| put(out, HARDWARE_VERSION_VALUE.as_bytes()))
            }
            SOFTWARE_VERSION => {
                return var(sub).map(|_| put(out, SOFTWARE_VERSION_VALUE.as_bytes()))
            }
            COB_ID_EMCY => var(sub).map(|_| (0x80 + node, 4))?,
            CONSUMER_HEARTBEAT_TIME => sub_of(sub, 1, |_| (self.consumer_heartbeat, 4))?,
            PRODUCER_HEARTBEAT_TIME => {
                var(sub).map(|_| (u32::from(self.producer_heartbeat_ms), 2))?
            }
            IDENTITY => sub_of(sub, 4, |s| (IDENTITY_VALUES[usize::from(s - 1)], 4))?,
            ERROR_BEHAVIOUR => sub_of(sub, 1, |_| (u32::from(self.error_behaviour), 1))?,
            i if pdo_slot(i, RPDO_COMMUNICATION_BASE, RPDO_COUNT).is_some() => {
                self.rpdo[usize::from(i - RPDO_COMMUNICATION_BASE)].read_comm(sub)?
            }
            i if pdo_slot(i, RPDO_MAPPING_BASE, RPDO_COUNT).is_some() => {
                self.rpdo[usize::from(i - RPDO_MAPPING_BASE)].read_mapping(sub)?
            }
            i if pdo_slot(i, TPDO_COMMUNICATION_BASE, TPDO_COUNT).is_some() => {
                self.tpdo[usize::from(i - TPDO_COMMUNICATION_BASE)].read_comm(sub)?
            }
            i if pdo_slot(i, TPDO_MAPPING_BASE, TPDO_COUNT).is_some() => {
                self.tpdo[usize::from(i - TPDO_MAPPING_BASE)].read_mapping(sub)?
            }
            ANALOG_INPUT_16 => sub_of(sub, INPUT_COUNT as u8, |s| {
                (self.pdo_value(ANALOG_INPUT_16, s), 2)
            })?,
            ANALOG_OUTPUT_16 => sub_of(sub, 1, |_| (self.pdo_value(ANALOG_OUTPUT_16, 1), 2))?,
            ANALOG_OUTPUT_ERROR_MODE => sub_of(sub, 1, |_| (u32::from(self.error_mode), 1))?,
            ANALOG_OUTPUT_ERROR_VALUE => sub_of(sub, 1, |_| (self.error_value as u32, 4))?,
            _ => return Err(SdoAbortCode::OBJECT_DOES_NOT_EXIST),
        };
        Ok(put_u32(out, value, len))
    }

    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), SdoAbortCode> {
        match index {
            DEVICE_TYPE | ERROR_REGISTER | COB_ID_SYNC | DEVICE_NAME | HARDWARE_VERSION
            | SOFTWARE_VERSION | COB_ID_EMCY => {
                var(sub)?;
                Err(SdoAbortCode::READ_ONLY)
            }
            IDENTITY => Err(read_only_sub(sub, 4)),
            CONSUMER_HEARTBEAT_TIME => match sub {
                1 => {
                    self.consumer_heartbeat = u32_of(data, 4)?;
                    Ok(())
                }
                s => Err(read_only_sub(s, 1)),
            },
            PRODUCER_HEARTBEAT_TIME => {
                var(sub)?;
                self.producer_heartbeat_ms = u32_of(data, 2)? as u16;
                Ok(())
            }
            ERROR_BEHAVIOUR => match sub {
                1 => {
                    let value = u32_of(data, 1)? as u8;
                    if value > 2 {
                        return Err(SdoAbortCode::VALUE_RANGE);
                    }
                    self.error_behaviour = value;
                    Ok(())
                }
                s => Err(read_only_sub(s, 1)),
            },
            i if pdo_slot(i, RPDO_COMMUNICATION_BASE, RPDO_COUNT).is_some() => {
                self.check_pdo_config()?;
                self.rpdo[usize::from(i - RPDO_COMMUNICATION_BASE)].write_comm(sub, data)
            }
            i if pdo_slot(i, RPDO_MAPPING_BASE, RPDO_COUNT).is_some() => {
                self.check_pdo_config()?;
                self.rpdo[usize::from(i - RPDO_MAPPING_BASE)].write_mapping(sub, data)
            }
            i if pdo_slot(i, TPDO_COMMUNICATION_BASE, TPDO_COUNT).is_some() => {
                self.check_pdo_config()?;
                self.tpdo[usize::from(i - TPDO_COMMUNICATION_BASE)].write_comm(sub, data)
            }
            i if pdo_slot(i, TPDO_MAPPING_BASE, TPDO_COUNT).is_some() => {
                self.check_pdo_config()?;
                self.tpdo[usize::from(i - TPDO_MAPPING_BASE)].write_mapping(sub, data)
            }
            ANALOG_INPUT_16 => Err(read_only_sub(sub, INPUT_COUNT as u8)),
            ANALOG_OUTPUT_16 => match sub {
                1 => {
                    self.output = u32_of(data, 2)? as u16 as i16;
                    Ok(())
                }
                s => Err(read_only_sub(s, 1)),
            },
            ANALOG_OUTPUT_ERROR_MODE => match sub {
                1 => {
                    let value = u32_of(data, 1)? as u8;
                    if value > 1 {
                        return Err(SdoAbortCode::VALUE_RANGE);
                    }
                    self.error_mode = value;
                    Ok(())
                }
                s => Err(read_only_sub(s, 1)),
            },
            ANALOG_OUTPUT_ERROR_VALUE => match sub {
                1 => {
                    self.error_value = u32_of(data, 4)? as i32;
                    Ok(())
                }
                s => Err(read_only_sub(s, 1)),
            },
            _ => Err(SdoAbortCode::OBJECT_DOES_NOT_EXIST),
        }
    }
}

/// The PDO number (0-based) of `index` in the block at `base` with `count` PDOs.
fn pdo_slot(index: u16, base: u16, count: usize) -> Option<usize> {
    let n = usize::from(index.checked_sub(base)?);
    (n < count).then_some(n)
}

/// Every (index, sub) of the dictionary, in index order: what the EDS must list.
pub fn all_entries() -> impl Iterator<Item = (u16, u8)> {
    let singles = [
        DEVICE_TYPE,
        ERROR_REGISTER,
        COB_ID_SYNC,
        DEVICE_NAME,
        HARDWARE_VERSION,
        SOFTWARE_VERSION,
        COB_ID_EMCY,
    ]
    .into_iter()
    .map(|i| (i, 0u8));
    let subs = |index: u16, highest: u8| (0..=highest).map(move |s| (index, s));
    let pdos = (0..RPDO_COUNT as u16)
        .flat_map(move |n| subs(RPDO_COMMUNICATION_BASE + n, 2))
        .chain((0..RPDO_COUNT as u16).flat_map(move |n| subs(RPDO_MAPPING_BASE + n, 8)))
        .chain((0..TPDO_COUNT as u16).flat_map(move |n| {
            [0u8, 1, 2, 3, 5]
                .into_iter()
                .map(move |s| (TPDO_COMMUNICATION_BASE + n, s))
        }))
        .chain((0..TPDO_COUNT as u16).flat_map(move |n| subs(TPDO_MAPPING_BASE + n, 8)));
    singles
        .chain(subs(CONSUMER_HEARTBEAT_TIME, 1))
        .chain(std::iter::once((PRODUCER_HEARTBEAT_TIME, 0)))
        .chain(subs(IDENTITY, 4))
        .chain(subs(ERROR_BEHAVIOUR, 1))
        .chain(pdos)
        .chain(subs(ANALOG_INPUT_16, INPUT_COUNT as u8))
        .chain(subs(ANALOG_OUTPUT_16, 1))
        .chain(subs(ANALOG_OUTPUT_ERROR_MODE, 1))
        .chain(subs(ANALOG_OUTPUT_ERROR_VALUE, 1))
}
