//! [`ObjectDictionary`]: what an [`super::SdoServer`] serves.

use super::sdo::SdoAbortCode;

/// Longest object value a server transfers (a visible string like 0x1008, in bytes).
pub const MAX_OBJECT_LEN: usize = 64;

/// An object dictionary seen through SDO: values are little-endian bytes of their CiA 301
/// data type. Implemented by the emulator's CiA 401 node.
pub trait ObjectDictionary {
    /// The value of `index:sub` into `out`; its length. Abort codes: object does not exist
    /// ([`SdoAbortCode::OBJECT_DOES_NOT_EXIST`]), sub-index does not exist, write-only.
    fn read(
        &self,
        index: u16,
        sub: u8,
        out: &mut [u8; MAX_OBJECT_LEN],
    ) -> Result<usize, SdoAbortCode>;
    /// Writes `data` to `index:sub`. Abort codes: read-only, wrong length, value out of
    /// range, not writable in the current state (e.g. a mapping of an enabled PDO).
    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), SdoAbortCode>;
}
