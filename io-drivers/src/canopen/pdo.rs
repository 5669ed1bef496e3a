//! PDO mappings (CiA 301 7.4.7): up to 8 mapped objects of at most 64 bits in all, each a
//! 32-bit entry `index << 16 | sub << 8 | bits`; where one object sits in the PDO's bytes
//! ([`PdoField`], resolved once at start-up so the cyclic decode is a few shifts); and the
//! sequence of SDO writes that configures a PDO in PRE-OPERATIONAL.
//!
//! SKELETON: filled in by the io-drivers canopen work (issue 15).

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
    /// The mapping of `objects`, in order.
    pub fn new(objects: &[MappedObject]) -> Result<Self, PdoMappingError> {
        let _ = objects;
        todo!()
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
        todo!()
    }
    /// Where `index:sub` sits, if it is mapped.
    pub fn field(&self, index: u16, sub: u8) -> Option<PdoField> {
        let _ = (index, sub);
        todo!()
    }
    /// The SDO writes that configure PDO `number` (1-based) in PRE-OPERATIONAL, in CiA 301's
    /// order: COB-ID with bit 31 set (disable), mapping sub 0 = 0, each entry, sub 0 = count,
    /// transmission type (sub 2), COB-ID with bit 31 clear (enable).
    pub fn configure_writes(
        &self,
        direction: PdoDirection,
        number: u16,
        cob_id: u32,
        transmission_type: u8,
    ) -> Vec<SdoWrite> {
        let _ = (direction, number, cob_id, transmission_type);
        todo!()
    }
}

impl PdoField {
    /// The field's value in `data` as i16 (a 16-bit field), sign-extended for 8 bits,
    /// `None` when `data` is too short.
    pub fn read_i16(self, data: &[u8]) -> Option<i16> {
        let _ = data;
        todo!()
    }
    /// Writes `value` into the field (16 bits; truncated for 8).
    pub fn write_i16(self, data: &mut [u8], value: i16) {
        let _ = (data, value);
        todo!()
    }
}
