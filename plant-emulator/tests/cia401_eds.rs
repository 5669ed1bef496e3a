//! The EDS of `pneuma-plant serve --profile cia401` (plant-emulator/pneuma-plant-cia401.eds,
//! CiA 306) against the emulator's object dictionary, read through `ObjectDictionary`: every
//! EDS object exists with its data type's length, its default value and its access right, its
//! PDOMapping flag is the emulator's, and every object of the dictionary is in the EDS and
//! in its object lists. The INI parsing is by hand (sections, `key=value`, `;` comments).

use std::collections::BTreeMap;

use io_drivers::canopen::od::MAX_OBJECT_LEN;
use io_drivers::canopen::{ObjectDictionary, PdoDirection, SdoAbortCode};
use io_drivers::NodeId;
use plant_emulator::cia401::od::all_entries;
use plant_emulator::cia401::pdo::mappable_bits;
use plant_emulator::cia401::Cia401Od;

const EDS: &str = include_str!("../pneuma-plant-cia401.eds");
const NODE: u8 = 0x10;

type Section = BTreeMap<String, String>;

/// Sections by name (upper case), keys by name (as written).
fn parse_ini(text: &str) -> BTreeMap<String, Section> {
    let mut sections = BTreeMap::new();
    let mut current: Option<String> = None;
    for line in text.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with(';') {
            continue;
        }
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            let name = name.trim().to_ascii_uppercase();
            assert!(
                sections.insert(name.clone(), Section::new()).is_none(),
                "section [{name}] twice"
            );
            current = Some(name);
            continue;
        }
        let (key, value) = line
            .split_once('=')
            .unwrap_or_else(|| panic!("not key=value: {line}"));
        let name = current.as_ref().expect("a key before any section");
        sections
            .get_mut(name)
            .unwrap()
            .insert(key.trim().to_string(), value.trim().to_string());
    }
    sections
}

fn number(text: &str) -> i64 {
    let t = text.trim();
    if let Some(rest) = t.strip_prefix("$NODEID+") {
        return i64::from(NODE) + number(rest);
    }
    match t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        Some(hex) => i64::from_str_radix(hex, 16).unwrap(),
        None => t.parse().unwrap_or_else(|_| panic!("not a number: {t}")),
    }
}

/// The (index, sub) of a section name `1018` or `1018SUB2`.
fn object_of(name: &str) -> Option<(u16, Option<u8>)> {
    let (index, sub) = match name.split_once("SUB") {
        Some((i, s)) => (i, Some(u8::from_str_radix(s, 16).ok()?)),
        None => (name, None),
    };
    if index.len() != 4 {
        return None;
    }
    Some((u16::from_str_radix(index, 16).ok()?, sub))
}

/// Bytes of a CiA 301 data type (None: visible string).
fn type_len(data_type: i64) -> Option<usize> {
    match data_type {
        0x0001 | 0x0002 | 0x0005 => Some(1),
        0x0003 | 0x0006 => Some(2),
        0x0004 | 0x0007 => Some(4),
        0x0009 => None,
        other => panic!("data type {other:#06x} not used by the emulator"),
    }
}

fn signed(data_type: i64) -> bool {
    matches!(data_type, 0x0002..=0x0004)
}

#[test]
fn every_eds_object_matches_the_emulator_and_every_object_is_in_the_eds() {
    let sections = parse_ini(EDS);
    let od = Cia401Od::new(NodeId::new(NODE).unwrap());
    for required in [
        "FILEINFO",
        "DEVICEINFO",
        "MANDATORYOBJECTS",
        "OPTIONALOBJECTS",
        "MANUFACTUREROBJECTS",
    ] {
        assert!(sections.contains_key(required), "[{required}] missing");
    }
    // the object lists
    let mut listed = Vec::new();
    for list in ["MANDATORYOBJECTS", "OPTIONALOBJECTS", "MANUFACTUREROBJECTS"] {
        let s = &sections[list];
        let count = number(&s["SupportedObjects"]);
        for k in 1..=count {
            listed.push(number(&s[&k.to_string()]) as u16);
        }
        assert_eq!(s.len() as i64, count + 1, "[{list}] has extra keys");
    }
    let mandatory: Vec<u16> = (1..=3)
        .map(|k| number(&sections["MANDATORYOBJECTS"][&k.to_string()]) as u16)
        .collect();
    assert_eq!(mandatory, vec![0x1000, 0x1001, 0x1018]);
    // every VAR of the EDS against the dictionary
    let mut vars = Vec::new();
    for (name, s) in &sections {
        let Some((index, sub)) = object_of(name) else {
            continue;
        };
        assert!(
            listed.contains(&index),
            "{index:#06x} is not in an object list"
        );
        let object_type = number(&s["ObjectType"]);
        if sub.is_none() && object_type != 0x7 {
            // ARRAY / RECORD: SubNumber = its subs in the EDS
            assert!(matches!(object_type, 0x8 | 0x9), "{name}: ObjectType");
            let subs = sections
                .keys()
                .filter(|k| k.starts_with(&format!("{name}SUB")))
                .count() as i64;
            assert_eq!(number(&s["SubNumber"]), subs, "{name}: SubNumber");
            continue;
        }
        assert_eq!(object_type, 0x7, "{name}");
        let sub = sub.unwrap_or(0);
        vars.push((index, sub));
        let data_type = number(&s["DataType"]);
        let mut out = [0u8; MAX_OBJECT_LEN];
        let len = od
            .read(index, sub, &mut out)
            .unwrap_or_else(|e| panic!("{name}: the emulator aborts a read: {e:?}"));
        if let Some(expected) = type_len(data_type) {
            assert_eq!(len, expected, "{name}: length of its data type");
        }
        match s.get("DefaultValue") {
            Some(default) => match type_len(data_type) {
                None => assert_eq!(&out[..len], default.as_bytes(), "{name}: DefaultValue"),
                Some(n) => {
                    let mut bytes = [0u8; 8];
                    bytes[..n].copy_from_slice(&out[..n]);
                    let raw = u64::from_le_bytes(bytes);
                    let value = if signed(data_type) {
                        let shift = 64 - 8 * n as u32;
                        ((raw << shift) as i64) >> shift
                    } else {
                        raw as i64
                    };
                    assert_eq!(value, number(default), "{name}: DefaultValue");
                }
            },
            None => assert!(
                index == 0x6401 && sub >= 1,
                "{name}: no DefaultValue (only the analog inputs have none)"
            ),
        }
        let access = s["AccessType"].as_str();
        let mut probe = od.clone();
        let write = probe.write(index, sub, &out[..len]);
        match access {
            "ro" | "const" => assert_eq!(write, Err(SdoAbortCode::READ_ONLY), "{name}: {access}"),
            // rewriting its value in pre-operational; a mapping of an enabled PDO or a
            // mapping entry under a non-zero sub 0 is locked (CiA 301), not read-only
            "rw" => assert!(
                write.is_ok()
                    || ((0x1600..0x1C00).contains(&index)
                        && write == Err(SdoAbortCode::UNSUPPORTED_ACCESS)),
                "{name}: rewriting its value: {write:?}"
            ),
            other => panic!("{name}: AccessType {other}"),
        }
        let mappable = [PdoDirection::Tpdo, PdoDirection::Rpdo]
            .iter()
            .any(|d| mappable_bits(*d, index, sub).is_ok());
        assert_eq!(s["PDOMapping"] == "1", mappable, "{name}: PDOMapping");
        assert!(!s["ParameterName"].is_empty());
    }
    let entries: Vec<(u16, u8)> = all_entries().collect();
    for entry in &entries {
        assert!(
            vars.contains(entry),
            "{entry:04x?} of the dictionary is not in the EDS"
        );
    }
    assert_eq!(
        vars.len(),
        entries.len(),
        "the EDS has objects the dictionary lacks"
    );
    let info = &sections["DEVICEINFO"];
    assert_eq!(number(&info["VendorNumber"]), 0);
    assert_eq!(number(&info["ProductNumber"]), 0x401);
    assert_eq!(number(&info["RevisionNumber"]), 0x0001_0000);
    assert_eq!(number(&info["NrOfRXPDO"]), 2);
    assert_eq!(number(&info["NrOfTXPDO"]), 4);
}
