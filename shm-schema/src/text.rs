//! [`FixedText`]: a short UTF-8 text of fixed capacity that can live in shared memory.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Capacity of a [`FixedText`] in bytes.
pub const TEXT_CAPACITY: usize = 96;

/// UTF-8 text of at most [`TEXT_CAPACITY`] bytes, NUL-padded. Longer input is cut at a character
/// boundary. Reading never fails: invalid bytes (from a foreign writer) end the text.
#[repr(C)]
#[derive(Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("pneuma.FixedText.v1")]
pub struct FixedText {
    bytes: [u8; TEXT_CAPACITY],
}

impl FixedText {
    /// The empty text.
    pub const EMPTY: Self = Self {
        bytes: [0; TEXT_CAPACITY],
    };

    /// `text`, cut to [`TEXT_CAPACITY`] bytes at a character boundary; NUL characters end it.
    pub fn new(text: &str) -> Self {
        let text = text.split('\0').next().unwrap_or("");
        let mut end = text.len().min(TEXT_CAPACITY);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0; TEXT_CAPACITY];
        bytes[..end].copy_from_slice(&text.as_bytes()[..end]);
        Self { bytes }
    }

    /// Builds a text from raw bytes as found in shared memory or a decoded buffer.
    pub fn from_raw(bytes: [u8; TEXT_CAPACITY]) -> Self {
        Self { bytes }
    }

    /// The raw bytes, NUL-padded.
    pub fn raw(&self) -> &[u8; TEXT_CAPACITY] {
        &self.bytes
    }

    /// The text up to the first NUL or the first invalid UTF-8 byte.
    pub fn as_str(&self) -> &str {
        let len = self
            .bytes
            .iter()
            .position(|b| *b == 0)
            .unwrap_or(TEXT_CAPACITY);
        match std::str::from_utf8(&self.bytes[..len]) {
            Ok(text) => text,
            Err(error) => {
                // Safe prefix: from_utf8 reports how far the bytes are valid.
                std::str::from_utf8(&self.bytes[..error.valid_up_to()]).unwrap_or("")
            }
        }
    }
}

impl Default for FixedText {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl std::fmt::Debug for FixedText {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl std::fmt::Display for FixedText {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for FixedText {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for FixedText {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        Ok(Self::new(&text))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_text_round_trips() {
        assert_eq!(
            FixedText::new("fault: sensor timeout").as_str(),
            "fault: sensor timeout"
        );
        assert_eq!(FixedText::EMPTY.as_str(), "");
    }

    #[test]
    fn long_text_is_cut_at_a_char_boundary() {
        let long = "ü".repeat(100); // 200 bytes, 2 bytes per char
        let text = FixedText::new(&long);
        assert_eq!(text.as_str().len(), TEXT_CAPACITY);
        assert!(long.starts_with(text.as_str()));
        let odd = format!("a{}", "ü".repeat(60)); // a boundary falls inside a char at 96
        assert_eq!(FixedText::new(&odd).as_str().len(), TEXT_CAPACITY - 1);
    }

    #[test]
    fn invalid_bytes_end_the_text() {
        let mut raw = [0u8; TEXT_CAPACITY];
        raw[..3].copy_from_slice(b"ok\xff");
        raw[3] = b'x';
        assert_eq!(FixedText::from_raw(raw).as_str(), "ok");
    }
}
