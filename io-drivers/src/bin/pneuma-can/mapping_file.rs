//! `pneuma-can dump --profile cia401 --mapping FILE`: the PDO mappings of a file, for the dump.
//!
//! - A pneumad config (TOML, `bus.profile = "cia401"`): the TPDO and RPDO the daemon maps at
//!   start-up, as it maps them: TPDO `cia401.tpdo` with 0x6401 sub `cia401.inputs.position`,
//!   `p1`, `p2`, `supply` (16 bits each, in that order), RPDO `cia401.rpdo` with 0x6411 sub
//!   `cia401.valve_output`; COB-IDs of CiA 301's predefined connection set for
//!   `bus.node_id` (PDOs 1..=4 only: above 4 the module keeps its own, give `--tpdo`).
//!   Absent keys take the daemon's defaults (PDO 1, inputs 1..=4, output 1, node 0x10).
//! - An EDS or DCF file (`.eds` / `.dcf`, CiA 306): each PDO whose mapping object
//!   (0x1600.., 0x1A00..) maps at least one object, with its COB-ID (sub 1 of 0x1400..,
//!   0x1800..; `$NODEID` is `--node`); `ParameterValue` before `DefaultValue`.

use std::collections::HashMap;
use std::path::Path;

use io_drivers::canopen::objects::{ANALOG_INPUT_16, ANALOG_OUTPUT_16};
use io_drivers::canopen::{MappedObject, PdoDirection, PdoMapping};
use io_drivers::NodeId;

use crate::cia401::PdoSpec;

/// The mappings of `path` (EDS/DCF by extension, else a pneumad config).
pub fn load(path: &Path, node: NodeId) -> Result<Vec<PdoSpec>, String> {
    let text =
        std::fs::read_to_string(path).map_err(|e| format!("reading {}: {e}", path.display()))?;
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let specs = match extension.as_deref() {
        Some("eds" | "dcf") => from_eds(&text, node),
        _ => from_config(&text),
    };
    specs.map_err(|e| format!("{}: {e}", path.display()))
}

/// The predefined COB-ID of PDO `number` (1..=4) of `node`.
fn predefined_cob_id(direction: PdoDirection, number: i64, node: u8) -> Result<u32, String> {
    let base = match direction {
        PdoDirection::Tpdo => 0x180,
        PdoDirection::Rpdo => 0x200,
    };
    match number {
        1..=4 => Ok(base + 0x100 * (number as u32 - 1) + u32::from(node)),
        _ => Err(format!(
            "PDO {number} has no predefined COB-ID (1..=4): give --tpdo/--rpdo"
        )),
    }
}

/// The TPDO and RPDO of a pneumad config's `[cia401]` table.
pub fn from_config(text: &str) -> Result<Vec<PdoSpec>, String> {
    let config: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| e.message().to_string())?;
    let table = |name: &str| config.get(name).and_then(toml::Value::as_table);
    let integer = |table: Option<&toml::Table>, key: &str, default: i64| -> Result<i64, String> {
        match table.and_then(|t| t.get(key)) {
            None => Ok(default),
            Some(value) => value
                .as_integer()
                .ok_or_else(|| format!("{key} is not an integer")),
        }
    };
    let bus = table("bus");
    let profile = bus
        .and_then(|b| b.get("profile"))
        .and_then(toml::Value::as_str)
        .unwrap_or("daq");
    if profile != "cia401" {
        return Err(format!(
            "bus.profile is {profile:?}, not \"cia401\": no PDO mapping in it"
        ));
    }
    let node = integer(bus, "node_id", i64::from(NodeId::default().get()))?;
    let node = u8::try_from(node).ok().filter(|n| (1..=127).contains(n));
    let node = node.ok_or("bus.node_id is not 1..=127")?;
    let cia401 = table("cia401");
    let inputs = cia401
        .and_then(|c| c.get("inputs"))
        .and_then(toml::Value::as_table);
    let sub = |table, key: &str, default| -> Result<u8, String> {
        u8::try_from(integer(table, key, default)?).map_err(|_| format!("{key} is not a sub-index"))
    };
    let mut tpdo = Vec::new();
    for (key, default) in [("position", 1), ("p1", 2), ("p2", 3), ("supply", 4)] {
        tpdo.push(MappedObject {
            index: ANALOG_INPUT_16,
            sub: sub(inputs, key, default)?,
            bits: 16,
        });
    }
    let rpdo = [MappedObject {
        index: ANALOG_OUTPUT_16,
        sub: sub(cia401, "valve_output", 1)?,
        bits: 16,
    }];
    let spec = |direction, number, objects: &[MappedObject]| -> Result<PdoSpec, String> {
        Ok(PdoSpec {
            cob_id: predefined_cob_id(direction, number, node)?,
            direction,
            mapping: PdoMapping::new(objects).map_err(|e| e.to_string())?,
        })
    };
    Ok(vec![
        spec(PdoDirection::Tpdo, integer(cia401, "tpdo", 1)?, &tpdo)?,
        spec(PdoDirection::Rpdo, integer(cia401, "rpdo", 1)?, &rpdo)?,
    ])
}

/// A CiA 306 number: `0x` hex, a leading `0` octal, else decimal; terms joined by `+`, of
/// which `$NODEID` is `node`.
fn eds_number(text: &str, node: NodeId) -> Result<u32, String> {
    text.split('+').try_fold(0u32, |sum, term| {
        let term = term.trim();
        let value = if term.eq_ignore_ascii_case("$NODEID") {
            Ok(u32::from(node.get()))
        } else if let Some(hex) = term.strip_prefix("0x").or_else(|| term.strip_prefix("0X")) {
            u32::from_str_radix(hex, 16)
        } else if term.len() > 1 && term.starts_with('0') {
            u32::from_str_radix(&term[1..], 8)
        } else {
            term.parse()
        };
        value
            .map(|v| sum.wrapping_add(v))
            .map_err(|_| format!("{text:?} is not a number"))
    })
}

/// Each PDO of an EDS/DCF whose mapping maps at least one object.
pub fn from_eds(text: &str, node: NodeId) -> Result<Vec<PdoSpec>, String> {
    let mut sections: HashMap<String, HashMap<String, String>> = HashMap::new();
    let mut current: Option<String> = None;
    for line in text.lines().map(str::trim) {
        if line.is_empty() || line.starts_with(';') {
            continue;
        }
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            current = Some(name.trim().to_ascii_lowercase());
        } else if let (Some(section), Some((key, value))) = (&current, line.split_once('=')) {
            let entries = sections.entry(section.clone()).or_default();
            entries.insert(key.trim().to_ascii_lowercase(), value.trim().to_string());
        }
    }
    let value = |index: u16, sub: u8| -> Result<Option<u32>, String> {
        let Some(entries) = sections.get(&format!("{index:04x}sub{sub:x}")) else {
            return Ok(None);
        };
        match entries
            .get("parametervalue")
            .or_else(|| entries.get("defaultvalue"))
        {
            Some(text) if !text.is_empty() => eds_number(text, node).map(Some),
            _ => Ok(None),
        }
    };
    let mut specs = Vec::new();
    for (direction, mapping_base, communication_base) in [
        (PdoDirection::Rpdo, 0x1600u16, 0x1400u16),
        (PdoDirection::Tpdo, 0x1A00, 0x1800),
    ] {
        for n in 0..0x200u16 {
            let count = value(mapping_base + n, 0)?.unwrap_or(0);
            if count == 0 {
                continue;
            }
            let entries = (1..=count.min(8) as u8)
                .map(|sub| value(mapping_base + n, sub).map(Option::unwrap_or_default))
                .collect::<Result<Vec<u32>, String>>()?;
            let mapping = PdoMapping::from_entries(&entries)
                .map_err(|e| format!("0x{:04X}: {e}", mapping_base + n))?;
            let cob_id = value(communication_base + n, 1)?.ok_or_else(|| {
                format!(
                    "0x{:04X} sub 1 (COB-ID) has no value",
                    communication_base + n
                )
            })?;
            // bits 31 (not valid) and 30 (no RTR) are flags, not the identifier
            specs.push(PdoSpec {
                cob_id: cob_id & 0x7FF,
                direction,
                mapping,
            });
        }
    }
    Ok(specs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn objects(spec: &PdoSpec) -> Vec<u32> {
        spec.mapping.objects().map(MappedObject::to_entry).collect()
    }

    #[test]
    fn a_pneumad_config_gives_the_daemons_pdos() {
        let text = "[bus]\nprofile = \"cia401\"\nnode_id = 0x21\n\
                    [cia401]\ntpdo = 2\nrpdo = 1\nvalve_output = 3\n[cia401.inputs]\np1 = 7\n";
        let specs = from_config(text).unwrap();
        assert_eq!(specs.len(), 2);
        assert_eq!(
            (specs[0].cob_id, specs[0].direction),
            (0x2A1, PdoDirection::Tpdo)
        );
        assert_eq!(
            objects(&specs[0]),
            [0x6401_0110, 0x6401_0710, 0x6401_0310, 0x6401_0410]
        );
        assert_eq!(
            (specs[1].cob_id, specs[1].direction),
            (0x221, PdoDirection::Rpdo)
        );
        assert_eq!(objects(&specs[1]), [0x6411_0310]);
        // defaults: node 0x10, PDO 1
        let specs = from_config("[bus]\nprofile = \"cia401\"\n").unwrap();
        assert_eq!((specs[0].cob_id, specs[1].cob_id), (0x190, 0x210));
        assert!(from_config("[bus]\nprofile = \"daq\"\n")
            .unwrap_err()
            .contains("not \"cia401\""));
        assert!(
            from_config("[bus]\nprofile = \"cia401\"\n[cia401]\ntpdo = 5\n")
                .unwrap_err()
                .contains("predefined")
        );
        assert!(from_config("[bus\n").is_err());
    }

    #[test]
    fn an_eds_gives_its_mapped_pdos() {
        let text = "\
[1800sub1]\nDefaultValue=$NODEID+0x40000180\n\
[1A00sub0]\nDefaultValue=2\n[1A00sub1]\nDefaultValue=0x64010110\n[1A00Sub2]\nDefaultValue=0x64010210\n\
[1801sub1]\nDefaultValue=$NODEID+0x80000280\n[1A01sub0]\nDefaultValue=0\n\
[1400sub1]\nParameterValue=0x205\nDefaultValue=$NODEID+0x200\n\
[1600sub0]\nDefaultValue=01\n[1600sub1]\nDefaultValue=0x64110110\n";
        let specs = from_eds(text, NodeId::new(5).unwrap()).unwrap();
        assert_eq!(specs.len(), 2, "{specs:?}");
        assert_eq!(
            (specs[0].cob_id, specs[0].direction),
            (0x205, PdoDirection::Rpdo)
        );
        assert_eq!(objects(&specs[0]), [0x6411_0110]);
        assert_eq!(
            (specs[1].cob_id, specs[1].direction),
            (0x185, PdoDirection::Tpdo)
        );
        assert_eq!(objects(&specs[1]), [0x6401_0110, 0x6401_0210]);
        assert_eq!(eds_number("010", NodeId::new(5).unwrap()), Ok(8));
        assert!(from_eds(
            "[1A00sub0]\nDefaultValue=1\n[1A00sub1]\nDefaultValue=0x64010111\n",
            NodeId::default()
        )
        .is_err());
    }
}
