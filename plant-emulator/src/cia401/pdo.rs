//! The PDO objects of the CiA 401 node: one PDO's communication and mapping parameters
//! ([`PdoParams`], fixed arrays, `Copy`), the predefined connection set defaults, the CiA 301
//! rules for SDO access to 0x1400.., 0x1600.., 0x1800.., 0x1A00.., and packing / unpacking a
//! PDO's bytes. No allocation.
//!
//! # SDO rules (CiA 301 7.4.8; aborts as CANopenNode answers them)
//! - every PDO parameter is writable only in PRE-OPERATIONAL (checked by the OD:
//!   `CANNOT_STORE_DEVICE_STATE` elsewhere);
//! - COB-ID (sub 1, u32): bit 31 set = PDO disabled; bits 0..=10 the CAN id, which may only
//!   change while the PDO is disabled (or together with disabling it); bit 29 (29-bit ids) is
//!   refused (`VALUE_RANGE`); bit 30 (RTR) is stored and ignored;
//! - transmission type (sub 2, u8): 0..=240, 254, 255; 241..=251 (reserved) and 252/253 (RTR
//!   only, not emulated) abort with `VALUE_RANGE`;
//! - TPDO inhibit time (sub 3, u16, 100 us): stored, not emulated; TPDO event timer (sub 5,
//!   u16 ms); sub 4 does not exist (reserved);
//! - mapping entries (subs 1..=8, u32 `index << 16 | sub << 8 | bits`) may only change while
//!   the PDO is disabled and mapping sub 0 = 0, else `UNSUPPORTED_ACCESS`; an entry naming an
//!   object that does not exist aborts `OBJECT_DOES_NOT_EXIST`, one not mappable in this
//!   direction `CANNOT_MAP`, one with a length other than the object's
//!   `GENERAL_INCOMPATIBILITY`; entry 0 clears the sub;
//! - mapping sub 0 (u8, the number of entries) only while the PDO is disabled
//!   (`UNSUPPORTED_ACCESS`); above 8, or entries of more than 64 bits in all, abort
//!   `PDO_LENGTH_EXCEEDED`; an empty or invalid entry among the first n `CANNOT_MAP`.
//!
//! Mappable objects: into TPDOs 0x6401:1..=4 (i16), 0x6411:1 (i16), 0x1001 (u8); into RPDOs
//! 0x6411:1 (i16). No dummy mapping.

use io_drivers::canopen::objects::{
    ANALOG_INPUT_16, ANALOG_OUTPUT_16, ERROR_REGISTER, PDO_COB_ID_INVALID,
};
use io_drivers::canopen::{MappedObject, PdoDirection, SdoAbortCode};
use io_drivers::NodeId;

/// Most objects one PDO maps.
pub const MAX_MAPPED: usize = 8;
/// Bit 29 of a PDO COB-ID: 29-bit CAN id (refused).
const COB_ID_EXTENDED: u32 = 1 << 29;
/// The CAN id bits of a PDO COB-ID.
const COB_ID_CAN_ID: u32 = 0x7FF;

/// One PDO's communication and mapping parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PdoParams {
    /// TPDO or RPDO.
    pub direction: PdoDirection,
    /// Sub 1: COB-ID (bit 31 = disabled).
    pub cob_id: u32,
    /// Sub 2: transmission type.
    pub transmission_type: u8,
    /// Sub 3 (TPDO): inhibit time, 100 us (stored, not emulated).
    pub inhibit_time: u16,
    /// Sub 5 (TPDO): event timer, ms (0 = off).
    pub event_timer_ms: u16,
    /// Mapping subs 1..=8.
    pub entries: [u32; MAX_MAPPED],
    /// Mapping sub 0: how many entries are in force.
    pub mapped: u8,
}

impl PdoParams {
    fn new(direction: PdoDirection, cob_id: u32, transmission_type: u8) -> Self {
        PdoParams {
            direction,
            cob_id,
            transmission_type,
            inhibit_time: 0,
            event_timer_ms: 0,
            entries: [0; MAX_MAPPED],
            mapped: 0,
        }
    }

    /// TPDO `n` (0-based, 0..4) of the CiA 401 predefined connection set for this module:
    /// TPDO1 (0x180 + id; CiA 401 maps digital inputs there, which this module has none of)
    /// disabled and empty; TPDO2 (0x280 + id) = 0x6401:1..=4, type 255, event timer 10 ms;
    /// TPDO3 (0x380 + id) and TPDO4 (0x480 + id) disabled and empty. All type 255.
    pub fn default_tpdo(n: usize, node: NodeId) -> Self {
        let base = 0x180 + 0x100 * n as u32 + u32::from(node.get());
        match n {
            1 => {
                let mut p = PdoParams::new(PdoDirection::Tpdo, base, 255);
                p.event_timer_ms = 10;
                for sub in 1..=4u8 {
                    p.entries[usize::from(sub - 1)] = MappedObject {
                        index: ANALOG_INPUT_16,
                        sub,
                        bits: 16,
                    }
                    .to_entry();
                }
                p.mapped = 4;
                p
            }
            _ => PdoParams::new(PdoDirection::Tpdo, base | PDO_COB_ID_INVALID, 255),
        }
    }

    /// RPDO `n` (0-based, 0..2): RPDO1 (0x200 + id) disabled and empty; RPDO2 (0x300 + id) =
    /// 0x6411:1, type 255.
    pub fn default_rpdo(n: usize, node: NodeId) -> Self {
        let base = 0x200 + 0x100 * n as u32 + u32::from(node.get());
        match n {
            1 => {
                let mut p = PdoParams::new(PdoDirection::Rpdo, base, 255);
                p.entries[0] = MappedObject {
                    index: ANALOG_OUTPUT_16,
                    sub: 1,
                    bits: 16,
                }
                .to_entry();
                p.mapped = 1;
                p
            }
            _ => PdoParams::new(PdoDirection::Rpdo, base | PDO_COB_ID_INVALID, 255),
        }
    }

    /// The PDO is valid (COB-ID bit 31 clear).
    pub fn enabled(&self) -> bool {
        self.cob_id & PDO_COB_ID_INVALID == 0
    }

    /// The CAN id of its frames.
    pub fn can_id(&self) -> u32 {
        self.cob_id & COB_ID_CAN_ID
    }

    /// The mapped objects in force, in order.
    pub fn objects(&self) -> impl Iterator<Item = MappedObject> + '_ {
        self.entries[..usize::from(self.mapped).min(MAX_MAPPED)]
            .iter()
            .map(|e| MappedObject::from_entry(*e))
    }

    /// The PDO's length in bytes (every mappable object is byte aligned).
    pub fn byte_len(&self) -> usize {
        self.objects().map(|o| usize::from(o.bits) / 8).sum()
    }

    /// Sub 0 of the communication parameter: the highest sub-index (2 for an RPDO, 5 for a TPDO).
    pub fn comm_highest_sub(&self) -> u8 {
        match self.direction {
            PdoDirection::Rpdo => 2,
            PdoDirection::Tpdo => 5,
        }
    }

    /// SDO read of the communication parameter: (value, length in bytes).
    pub fn read_comm(&self, sub: u8) -> Result<(u32, usize), SdoAbortCode> {
        match (sub, self.direction) {
            (0, _) => Ok((u32::from(self.comm_highest_sub()), 1)),
            (1, _) => Ok((self.cob_id, 4)),
            (2, _) => Ok((u32::from(self.transmission_type), 1)),
            (3, PdoDirection::Tpdo) => Ok((u32::from(self.inhibit_time), 2)),
            (5, PdoDirection::Tpdo) => Ok((u32::from(self.event_timer_ms), 2)),
            _ => Err(SdoAbortCode::SUB_INDEX_DOES_NOT_EXIST),
        }
    }

    /// SDO write of the communication parameter (the state check is the caller's).
    pub fn write_comm(&mut self, sub: u8, data: &[u8]) -> Result<(), SdoAbortCode> {
        match (sub, self.direction) {
            (0, _) => Err(SdoAbortCode::READ_ONLY),
            (1, _) => {
                let value = u32_of(data, 4)?;
                if value & COB_ID_EXTENDED != 0 {
                    return Err(SdoAbortCode::VALUE_RANGE);
                }
                let new_enabled = value & PDO_COB_ID_INVALID == 0;
                let id_changes = value & COB_ID_CAN_ID != self.can_id();
                if (value & COB_ID_CAN_ID) == 0 || (self.enabled() && new_enabled && id_changes) {
                    return Err(SdoAbortCode::VALUE_RANGE);
                }
                self.cob_id = value;
                Ok(())
            }
            (2, _) => {
                let value = u32_of(data, 1)? as u8;
                match value {
                    0..=240 | 254 | 255 => {
                        self.transmission_type = value;
                        Ok(())
                    }
                    _ => Err(SdoAbortCode::VALUE_RANGE),
                }
            }
            (3, PdoDirection::Tpdo) => {
                self.inhibit_time = u32_of(data, 2)? as u16;
                Ok(())
            }
            (5, PdoDirection::Tpdo) => {
                self.event_timer_ms = u32_of(data, 2)? as u16;
                Ok(())
            }
            _ => Err(SdoAbortCode::SUB_INDEX_DOES_NOT_EXIST),
        }
    }

    /// SDO read of the mapping parameter: (value, length in bytes).
    pub fn read_mapping(&self, sub: u8) -> Result<(u32, usize), SdoAbortCode> {
        match sub {
            0 => Ok((u32::from(self.mapped), 1)),
            1..=8 => Ok((self.entries[usize::from(sub - 1)], 4)),
            _ => Err(SdoAbortCode::SUB_INDEX_DOES_NOT_EXIST),
        }
    }

    /// SDO write of the mapping parameter under the rules of the module docs (the state
    /// check is the caller's).
    pub fn write_mapping(&mut self, sub: u8, data: &[u8]) -> Result<(), SdoAbortCode> {
        match sub {
            0 => {
                let count = u32_of(data, 1)? as u8;
                if self.enabled() {
                    return Err(SdoAbortCode::UNSUPPORTED_ACCESS);
                }
                if usize::from(count) > MAX_MAPPED {
                    return Err(SdoAbortCode::PDO_LENGTH_EXCEEDED);
                }
                let mut bits = 0u32;
                for entry in &self.entries[..usize::from(count)] {
                    if *entry == 0 {
                        return Err(SdoAbortCode::CANNOT_MAP);
                    }
                    bits += u32::from(check_entry(self.direction, *entry)?);
                }
                if bits > 64 {
                    return Err(SdoAbortCode::PDO_LENGTH_EXCEEDED);
                }
                self.mapped = count;
                Ok(())
            }
            1..=8 => {
                let entry = u32_of(data, 4)?;
                if self.enabled() || self.mapped != 0 {
                    return Err(SdoAbortCode::UNSUPPORTED_ACCESS);
                }
                if entry != 0 {
                    check_entry(self.direction, entry)?;
                }
                self.entries[usize::from(sub - 1)] = entry;
                Ok(())
            }
            _ => Err(SdoAbortCode::SUB_INDEX_DOES_NOT_EXIST),
        }
    }

    /// Packs the mapped objects (values from `value_of`, little endian) into `out`; the length.
    pub fn pack(&self, value_of: impl Fn(MappedObject) -> u32, out: &mut [u8; 8]) -> usize {
        let mut at = 0;
        for object in self.objects() {
            let len = usize::from(object.bits) / 8;
            if at + len > out.len() {
                break;
            }
            out[at..at + len].copy_from_slice(&value_of(object).to_le_bytes()[..len]);
            at += len;
        }
        at
    }

    /// Unpacks `data` into the mapped objects (`store` gets each object and its raw bytes as a
    /// little-endian u32). `Err(needed)` when `data` is shorter than the mapping (nothing is
    /// stored then); longer data is accepted and the excess ignored.
    pub fn unpack(
        &self,
        data: &[u8],
        mut store: impl FnMut(MappedObject, u32),
    ) -> Result<(), usize> {
        let needed = self.byte_len();
        if data.len() < needed {
            return Err(needed);
        }
        let mut at = 0;
        for object in self.objects() {
            let len = usize::from(object.bits) / 8;
            let mut bytes = [0u8; 4];
            bytes[..len].copy_from_slice(&data[at..at + len]);
            store(object, u32::from_le_bytes(bytes));
            at += len;
        }
        Ok(())
    }
}

/// The width of a mappable object, or why `entry` cannot be mapped in `direction`.
pub fn check_entry(direction: PdoDirection, entry: u32) -> Result<u8, SdoAbortCode> {
    let object = MappedObject::from_entry(entry);
    let bits = mappable_bits(direction, object.index, object.sub)?;
    if object.bits != bits {
        return Err(SdoAbortCode::GENERAL_INCOMPATIBILITY);
    }
    Ok(bits)
}

/// The width in bits of `index:sub` if it is mappable in `direction` (see the module docs).
pub fn mappable_bits(direction: PdoDirection, index: u16, sub: u8) -> Result<u8, SdoAbortCode> {
    match (direction, index, sub) {
        (PdoDirection::Tpdo, ANALOG_INPUT_16, 1..=4) => Ok(16),
        (_, ANALOG_OUTPUT_16, 1) => Ok(16),
        (PdoDirection::Tpdo, ERROR_REGISTER, 0) => Ok(8),
        (_, ANALOG_INPUT_16, 0..=4) | (_, ANALOG_OUTPUT_16, 0..=1) | (_, ERROR_REGISTER, 0) => {
            Err(SdoAbortCode::CANNOT_MAP)
        }
        (_, ANALOG_INPUT_16 | ANALOG_OUTPUT_16, _) => Err(SdoAbortCode::SUB_INDEX_DOES_NOT_EXIST),
        (_, 0x1000..=0x1FFF | 0x6443 | 0x6444, _) => Err(SdoAbortCode::CANNOT_MAP),
        _ => Err(SdoAbortCode::OBJECT_DOES_NOT_EXIST),
    }
}

/// A u8/u16/u32 value of exactly `len` bytes.
pub fn u32_of(data: &[u8], len: usize) -> Result<u32, SdoAbortCode> {
    if data.len() > len {
        return Err(SdoAbortCode::LENGTH_TOO_HIGH);
    }
    if data.len() < len {
        return Err(SdoAbortCode::LENGTH_TOO_LOW);
    }
    let mut bytes = [0u8; 4];
    bytes[..len].copy_from_slice(data);
    Ok(u32::from_le_bytes(bytes))
}
