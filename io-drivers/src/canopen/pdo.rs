//! PDO mappings (CiA 301 7.4.7): up to 8 mapped objects of at most 64 bits in all, each a
//! 32-bit entry `index << 16 | sub << 8 | bits`; where one object sits in the PDO's bytes
//! ([`PdoField`], resolved once at start-up so the cyclic decode is a few shifts); and the
//! sequence of SDO writes that configures a PDO in PRE-OPERATIONAL.
//!
//! The cyclic part is [`PdoField`]'s reads and writes: plain shifts on a borrowed slice, no
//! allocation, no panic on a short PDO (a read is `None`, a write does nothing). A mapping
//! and its fields are built once at start-up ([`PdoMapping::new`], [`PdoMapping::field`]);
//! only [`PdoMapping::configure_writes`] allocates (a start-up path).

/// A PDO's direction: a TPDO is sent by the node, an RPDO received by it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PdoDirection {
    Tpdo,
    Rpdo,
}

/// One mapped object: `index:sub`, `bits` wide (8, 16 or 32 here).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MappedObject {
    pub index: u16,
    pub sub: u8,
    pub bits: u8,
}

impl MappedObject {
    /// The 32-bit mapping entry (e.g. 0x6401_0110 for 0x6401 sub 1, 16 bits).
    pub fn to_entry(self) -> u32 {
        (u32::from(self.index) << 16) | (u32::from(self.sub) << 8) | u32::from(self.bits)
    }
    /// The object of a 32-bit mapping entry.
    pub fn from_entry(entry: u32) -> Self {
        MappedObject {
            index: (entry >> 16) as u16,
            sub: (entry >> 8) as u8,
            bits: entry as u8,
        }
    }
}

/// Where one mapped object sits in a PDO's bytes (little endian, byte aligned).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PdoField {
    pub byte_offset: u8,
    pub bits: u8,
}

/// A PDO's mapping: at most 8 objects, at most 64 bits. `Copy`, no heap.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PdoMapping {
    entries: [Option<MappedObject>; 8],
    count: u8,
}

/// A mapping CiA 301 does not allow.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PdoMappingError {
    #[error("a PDO maps at most 8 objects, not {0}")]
    TooManyObjects(usize),
    #[error("the mapped objects have {0} bits, more than a PDO's 64")]
    TooLong(u32),
    #[error("object {index:#06x}:{sub} is {bits} bits wide; pneuma maps 8, 16 or 32")]
    Width { index: u16, sub: u8, bits: u8 },
}

/// One SDO write of a PDO's configuration: `value` in `len` bytes to `index:sub`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SdoWrite {
    pub index: u16,
    pub sub: u8,
    pub value: u32,
    pub len: u8,
}

impl PdoMapping {
    /// Most objects a PDO maps (CiA 301: sub-indices 1..=8 of a classic CAN PDO's mapping).
    pub const MAX_OBJECTS: usize = 8;
    /// Most bits a classic CAN PDO carries.
    pub const MAX_BITS: u32 = 64;

    /// The mapping of `objects`, in order.
    pub fn new(objects: &[MappedObject]) -> Result<Self, PdoMappingError> {
        if objects.len() > Self::MAX_OBJECTS {
            return Err(PdoMappingError::TooManyObjects(objects.len()));
        }
        if let Some(bad) = objects.iter().find(|o| !matches!(o.bits, 8 | 16 | 32)) {
            return Err(PdoMappingError::Width {
                index: bad.index,
                sub: bad.sub,
                bits: bad.bits,
            });
        }
        let bits: u32 = objects.iter().map(|o| u32::from(o.bits)).sum();
        if bits > Self::MAX_BITS {
            return Err(PdoMappingError::TooLong(bits));
        }
        let mut mapping = PdoMapping::default();
        for (slot, object) in mapping.entries.iter_mut().zip(objects) {
            *slot = Some(*object);
        }
        mapping.count = objects.len() as u8;
        Ok(mapping)
    }
    /// The mapping of 32-bit mapping entries (as in a mapping object's sub 1..), in order.
    pub fn from_entries(entries: &[u32]) -> Result<Self, PdoMappingError> {
        let mut objects = [MappedObject {
            index: 0,
            sub: 0,
            bits: 0,
        }; Self::MAX_OBJECTS];
        if entries.len() > Self::MAX_OBJECTS {
            return Err(PdoMappingError::TooManyObjects(entries.len()));
        }
        for (object, entry) in objects.iter_mut().zip(entries) {
            *object = MappedObject::from_entry(*entry);
        }
        Self::new(&objects[..entries.len()])
    }
    /// The mapped objects, in order.
    pub fn objects(&self) -> impl Iterator<Item = MappedObject> + '_ {
        self.entries[..usize::from(self.count)]
            .iter()
            .flatten()
            .copied()
    }
    /// The PDO's length in bytes.
    pub fn byte_len(&self) -> usize {
        self.objects().map(|o| usize::from(o.bits / 8)).sum()
    }
    /// Where `index:sub` sits, if it is mapped (its first place if it is mapped twice).
    pub fn field(&self, index: u16, sub: u8) -> Option<PdoField> {
        self.fields()
            .find(|(o, _)| o.index == index && o.sub == sub)
            .map(|(_, field)| field)
    }
    /// Each mapped object with its place, in mapping order (byte offsets add up).
    pub fn fields(&self) -> impl Iterator<Item = (MappedObject, PdoField)> + '_ {
        self.objects().scan(0u8, |offset, object| {
            let field = PdoField {
                byte_offset: *offset,
                bits: object.bits,
            };
            *offset += object.bits / 8;
            Some((object, field))
        })
    }
    /// The SDO writes that configure PDO `number` (1-based) in PRE-OPERATIONAL, in CiA 301's
    /// order: COB-ID with bit 31 set (disable), mapping sub 0 = 0, each entry, sub 0 = count,
    /// transmission type (sub 2), COB-ID with bit 31 clear (enable).
    ///
    /// `number` 0 is taken as 1 (the parameters of PDO n are at base + n - 1).
    pub fn configure_writes(
        &self,
        direction: PdoDirection,
        number: u16,
        cob_id: u32,
        transmission_type: u8,
    ) -> Vec<SdoWrite> {
        use super::objects::{
            PDO_COB_ID_INVALID, RPDO_COMMUNICATION_BASE, RPDO_MAPPING_BASE,
            TPDO_COMMUNICATION_BASE, TPDO_MAPPING_BASE,
        };
        let (communication, mapping) = match direction {
            PdoDirection::Tpdo => (TPDO_COMMUNICATION_BASE, TPDO_MAPPING_BASE),
            PdoDirection::Rpdo => (RPDO_COMMUNICATION_BASE, RPDO_MAPPING_BASE),
        };
        let offset = number.saturating_sub(1);
        let (communication, mapping) = (communication + offset, mapping + offset);
        let write = |index, sub, value, len| SdoWrite {
            index,
            sub,
            value,
            len,
        };
        let mut writes = Vec::with_capacity(usize::from(self.count) + 5);
        writes.push(write(communication, 1, cob_id | PDO_COB_ID_INVALID, 4));
        writes.push(write(mapping, 0, 0, 1));
        for (sub, object) in (1u8..).zip(self.objects()) {
            writes.push(write(mapping, sub, object.to_entry(), 4));
        }
        writes.push(write(mapping, 0, u32::from(self.count), 1));
        writes.push(write(communication, 2, u32::from(transmission_type), 1));
        writes.push(write(communication, 1, cob_id & !PDO_COB_ID_INVALID, 4));
        writes
    }
}

impl PdoField {
    /// The field's bytes in `data`, `None` when `data` is too short.
    fn bytes(self, data: &[u8]) -> Option<&[u8]> {
        let start = usize::from(self.byte_offset);
        data.get(start..start + usize::from(self.bits / 8))
    }
    /// The field's value in `data` as i16 (a 16-bit field), sign-extended for 8 bits,
    /// `None` when `data` is too short or the field is 32 bits wide (use [`Self::read_i32`]).
    pub fn read_i16(self, data: &[u8]) -> Option<i16> {
        match self.bytes(data)? {
            [byte] => Some(i16::from(*byte as i8)),
            [lo, hi] => Some(i16::from_le_bytes([*lo, *hi])),
            _ => None,
        }
    }
    /// The field's value as u16 (zero-extended for 8 bits), `None` when `data` is too short
    /// or the field is 32 bits wide.
    pub fn read_u16(self, data: &[u8]) -> Option<u16> {
        match self.bytes(data)? {
            [byte] => Some(u16::from(*byte)),
            [lo, hi] => Some(u16::from_le_bytes([*lo, *hi])),
            _ => None,
        }
    }
    /// The field's value as i32, sign-extended for 8 and 16 bits; `None` when `data` is too
    /// short.
    pub fn read_i32(self, data: &[u8]) -> Option<i32> {
        match self.bytes(data)? {
            [byte] => Some(i32::from(*byte as i8)),
            [lo, hi] => Some(i32::from(i16::from_le_bytes([*lo, *hi]))),
            [a, b, c, d] => Some(i32::from_le_bytes([*a, *b, *c, *d])),
            _ => None,
        }
    }
    /// The field's value as u32, zero-extended for 8 and 16 bits; `None` when `data` is too
    /// short.
    pub fn read_u32(self, data: &[u8]) -> Option<u32> {
        match self.bytes(data)? {
            [byte] => Some(u32::from(*byte)),
            [lo, hi] => Some(u32::from(u16::from_le_bytes([*lo, *hi]))),
            [a, b, c, d] => Some(u32::from_le_bytes([*a, *b, *c, *d])),
            _ => None,
        }
    }
    /// Writes `value` into the field (16 bits; truncated for 8, sign-extended for 32).
    /// Does nothing when `data` is too short for the field.
    pub fn write_i16(self, data: &mut [u8], value: i16) {
        self.write_i32(data, i32::from(value));
    }
    /// Writes `value` into the field (32 bits; truncated to the low bytes for 8 and 16).
    /// Does nothing when `data` is too short for the field.
    pub fn write_i32(self, data: &mut [u8], value: i32) {
        let start = usize::from(self.byte_offset);
        let len = usize::from(self.bits / 8);
        let value = value.to_le_bytes();
        if let (Some(bytes), Some(low)) = (data.get_mut(start..start + len), value.get(..len)) {
            bytes.copy_from_slice(low);
        }
    }
}
