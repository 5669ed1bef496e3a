//! `pneuma-can sdo read|write`: one SDO transfer with a node's server, the value printed or
//! parsed the way a person types it.
//!
//! Exit codes (pneuma-cli's convention): 0 done; 1 the node aborted the transfer or answered
//! out of protocol; 2 bad arguments; 3 the bus cannot be opened or the node did not answer
//! within `--timeout-ms`.

use std::time::Duration;

use anyhow::anyhow;
use clap::Subcommand;
use io_drivers::canopen::{SdoClient, SdoError};
use io_drivers::{open_bus, Bus, BusAddress, NodeId};
use pneuma_cli::Failure;

/// An object's address, `INDEX:SUB`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ObjectAddress {
    pub index: u16,
    pub sub: u8,
}

impl std::fmt::Display for ObjectAddress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "0x{:04X}:{}", self.index, self.sub)
    }
}

/// INDEX in hex (0x optional), SUB in decimal or 0x hex: `0x1018:1`, `1A00:0x02`.
pub fn parse_object(text: &str) -> Result<ObjectAddress, String> {
    let (index, sub) = text
        .split_once(':')
        .ok_or_else(|| format!("{text:?} is not INDEX:SUB"))?;
    let index = index
        .strip_prefix("0x")
        .or_else(|| index.strip_prefix("0X"))
        .unwrap_or(index);
    let index = u16::from_str_radix(index, 16)
        .map_err(|_| format!("index {index:?} is not a 16-bit hex number"))?;
    let sub = parse_integer(sub)
        .ok()
        .and_then(|sub| u8::try_from(sub).ok());
    let sub = sub.ok_or_else(|| format!("sub-index in {text:?} is not 0..=255"))?;
    Ok(ObjectAddress { index, sub })
}

/// 1, 2 or 4.
fn parse_size(text: &str) -> Result<u8, String> {
    match text {
        "1" | "2" | "4" => Ok(text.parse().unwrap_or(4)),
        _ => Err(format!("{text:?} is not 1, 2 or 4")),
    }
}

/// A decimal (possibly negative) or 0x hex integer.
pub fn parse_integer(text: &str) -> Result<i64, String> {
    let parsed = match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
        Some(hex) => i64::from_str_radix(hex, 16),
        None => text.parse(),
    };
    parsed.map_err(|_| format!("{text:?} is not a number"))
}

#[derive(Subcommand, Debug)]
pub enum SdoCommand {
    /// Read INDEX:SUB from the node's SDO server (--node) and print it: hex bytes, u32 and
    /// i32 when it has at most 4 bytes, text when it is printable.
    Read {
        /// Bus address, as for dump.
        #[arg(long)]
        bus: BusAddress,
        /// The object: INDEX in hex, SUB decimal or 0x hex (e.g. 0x1018:1).
        #[arg(value_parser = parse_object)]
        object: ObjectAddress,
        /// How long to wait for each answer of the server, ms.
        #[arg(long, default_value_t = 500)]
        timeout_ms: u64,
    },
    /// Write VALUE (or --string TEXT) to INDEX:SUB on the node's SDO server (--node).
    Write {
        /// Bus address, as for dump.
        #[arg(long)]
        bus: BusAddress,
        /// The object: INDEX in hex, SUB decimal or 0x hex (e.g. 0x1017:0).
        #[arg(value_parser = parse_object)]
        object: ObjectAddress,
        /// An integer, decimal (may be negative) or 0x hex, written little endian in --size
        /// bytes.
        #[arg(value_parser = parse_integer, required_unless_present = "string", conflicts_with = "string", allow_negative_numbers = true)]
        value: Option<i64>,
        /// Bytes of VALUE: 1, 2 or 4. Without it, the object's present length (read first).
        #[arg(long, value_parser = parse_size)]
        size: Option<u8>,
        /// Write these bytes (a visible string) instead of a VALUE.
        #[arg(long)]
        string: Option<String>,
        /// How long to wait for each answer of the server, ms.
        #[arg(long, default_value_t = 500)]
        timeout_ms: u64,
    },
}

/// Runs an `sdo` subcommand against `node`.
pub fn run(command: &SdoCommand, node: NodeId) -> Result<(), Failure> {
    match command {
        SdoCommand::Read {
            bus,
            object,
            timeout_ms,
        } => {
            let mut can = open(bus)?;
            let mut client = SdoClient::new(&mut *can, node, Duration::from_millis(*timeout_ms));
            let value = client.upload(object.index, object.sub).map_err(failure)?;
            println!("{object} {}", describe_value(&value));
            Ok(())
        }
        SdoCommand::Write {
            bus,
            object,
            value,
            size,
            string,
            timeout_ms,
        } => {
            let mut can = open(bus)?;
            let mut client = SdoClient::new(&mut *can, node, Duration::from_millis(*timeout_ms));
            let bytes = match (value, string) {
                (_, Some(text)) => text.as_bytes().to_vec(),
                (Some(value), None) => {
                    let size = match size {
                        Some(size) => *size,
                        None => present_size(&mut client, *object)?,
                    };
                    integer_bytes(*value, size)
                        .map_err(|e| Failure::bad_input(anyhow!("VALUE: {e}")))?
                }
                (None, None) => {
                    return Err(Failure::bad_input(anyhow!("give a VALUE or --string")))
                }
            };
            client
                .download(object.index, object.sub, &bytes)
                .map_err(failure)?;
            println!("{object} written: {}", describe_value(&bytes));
            Ok(())
        }
    }
}

fn open(bus: &BusAddress) -> Result<Box<dyn Bus>, Failure> {
    open_bus(bus).map_err(|e| Failure::unavailable(anyhow!("opening {bus}: {e}")))
}

/// The object's present length, as the size of an integer to write.
fn present_size(client: &mut SdoClient<'_>, object: ObjectAddress) -> Result<u8, Failure> {
    let present = client.upload(object.index, object.sub).map_err(|e| {
        let kind = failure(e);
        Failure::new(
            kind.kind,
            kind.error.context(format!(
                "reading {object}'s size (give --size to skip this)"
            )),
        )
    })?;
    match present.len() {
        len @ (1 | 2 | 4) => Ok(len as u8),
        len => Err(Failure::bad_input(anyhow!(
            "{object} has {len} bytes, not 1, 2 or 4: give --size or --string"
        ))),
    }
}

/// A failed transfer as an exit: no answer is "unavailable" (3), anything else a failure (1).
fn failure(error: SdoError) -> Failure {
    match error {
        SdoError::Timeout { .. } => Failure::unavailable(error),
        _ => Failure::runtime(error),
    }
}

/// `value` little endian in `size` bytes, if it fits as a signed or an unsigned integer.
pub fn integer_bytes(value: i64, size: u8) -> Result<Vec<u8>, String> {
    let bits = u32::from(size) * 8;
    let (min, max) = (-(1i64 << (bits - 1)), (1i64 << bits) - 1);
    if !(min..=max).contains(&value) {
        return Err(format!(
            "{value} does not fit in {size} bytes ({min}..={max})"
        ));
    }
    Ok(value.to_le_bytes()[..usize::from(size)].to_vec())
}

/// `N bytes: 91 01 0C 00 u32=786833 i32=786833 text="..."`.
pub fn describe_value(value: &[u8]) -> String {
    let hex: Vec<String> = value.iter().map(|b| format!("{b:02X}")).collect();
    let mut text = format!("{} bytes", value.len());
    if !value.is_empty() {
        text.push_str(": ");
        text.push_str(&hex.join(" "));
    }
    let numbers = match *value {
        [a] => Some((u32::from(a), i32::from(a as i8))),
        [a, b] => Some((
            u32::from(u16::from_le_bytes([a, b])),
            i32::from(i16::from_le_bytes([a, b])),
        )),
        [a, b, c] => {
            let unsigned = u32::from_le_bytes([a, b, c, 0]);
            Some((unsigned, ((unsigned << 8) as i32) >> 8))
        }
        [a, b, c, d] => Some((
            u32::from_le_bytes([a, b, c, d]),
            i32::from_le_bytes([a, b, c, d]),
        )),
        _ => None,
    };
    if let Some((unsigned, signed)) = numbers {
        text.push_str(&format!(" u32={unsigned} i32={signed}"));
    }
    if !value.is_empty() && value.iter().all(|b| b.is_ascii_graphic() || *b == b' ') {
        text.push_str(&format!(" text={:?}", String::from_utf8_lossy(value)));
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objects_and_values_parse() {
        assert_eq!(
            parse_object("0x1018:1"),
            Ok(ObjectAddress {
                index: 0x1018,
                sub: 1
            })
        );
        assert_eq!(
            parse_object("1A00:0x02"),
            Ok(ObjectAddress {
                index: 0x1A00,
                sub: 2
            })
        );
        assert!(parse_object("0x1018").is_err());
        assert!(parse_object("0x10180:1").is_err());
        assert!(parse_object("0x1018:256").is_err());
        assert_eq!(integer_bytes(-1000, 2), Ok(vec![0x18, 0xFC]));
        assert_eq!(integer_bytes(0xFFFF_FFFF, 4), Ok(vec![0xFF; 4]));
        assert!(integer_bytes(256, 1).is_err());
        assert!(integer_bytes(-129, 1).is_err());
    }

    #[test]
    fn values_print_as_bytes_numbers_and_text() {
        assert_eq!(
            describe_value(&[0x18, 0xFC]),
            "2 bytes: 18 FC u32=64536 i32=-1000"
        );
        assert_eq!(
            describe_value(b"abcd"),
            "4 bytes: 61 62 63 64 u32=1684234849 i32=1684234849 text=\"abcd\""
        );
        assert_eq!(
            describe_value(b"node 7"),
            "6 bytes: 6E 6F 64 65 20 37 text=\"node 7\""
        );
        assert_eq!(describe_value(&[]), "0 bytes");
    }
}
