//! PDO mappings: CiA 301's limits, where each object sits, the field codec, and the SDO
//! writes that configure a PDO in CiA 301's order.

use io_drivers::canopen::objects::{ANALOG_INPUT_16, ANALOG_OUTPUT_16};
use io_drivers::canopen::pdo::PdoMappingError;
use io_drivers::canopen::{MappedObject, PdoDirection, PdoField, PdoMapping, SdoWrite};
use proptest::prelude::*;

fn object(index: u16, sub: u8, bits: u8) -> MappedObject {
    MappedObject { index, sub, bits }
}

#[test]
fn entries_are_index_sub_bits() {
    assert_eq!(object(0x6401, 1, 16).to_entry(), 0x6401_0110);
    assert_eq!(MappedObject::from_entry(0x6411_0220), object(0x6411, 2, 32));
}

#[test]
fn mappings_cia301_does_not_allow_are_refused() {
    let nine = [object(0x6000, 1, 8); 9];
    assert_eq!(
        PdoMapping::new(&nine),
        Err(PdoMappingError::TooManyObjects(9))
    );
    let long = [
        object(0x6401, 1, 32),
        object(0x6401, 2, 32),
        object(0x6000, 1, 8),
    ];
    assert_eq!(PdoMapping::new(&long), Err(PdoMappingError::TooLong(72)));
    for bits in [0, 1, 7, 24, 64] {
        assert_eq!(
            PdoMapping::new(&[object(0x6401, 3, bits)]),
            Err(PdoMappingError::Width {
                index: 0x6401,
                sub: 3,
                bits
            })
        );
    }
    let full = [object(0x6000, 1, 8); 8];
    assert_eq!(PdoMapping::new(&full).unwrap().byte_len(), 8);
    assert_eq!(PdoMapping::new(&[]).unwrap().byte_len(), 0);
    assert_eq!(
        PdoMapping::from_entries(&[0x6401_0110; 9]),
        Err(PdoMappingError::TooManyObjects(9))
    );
}

#[test]
fn fields_sit_in_mapping_order() {
    let mapping =
        PdoMapping::from_entries(&[0x6401_0110, 0x6000_0108, 0x6444_0120, 0x6000_0208]).unwrap();
    assert_eq!(mapping.byte_len(), 8);
    assert_eq!(mapping.objects().count(), 4);
    assert_eq!(
        mapping.field(ANALOG_INPUT_16, 1),
        Some(PdoField {
            byte_offset: 0,
            bits: 16
        })
    );
    assert_eq!(
        mapping.field(0x6000, 1),
        Some(PdoField {
            byte_offset: 2,
            bits: 8
        })
    );
    assert_eq!(
        mapping.field(0x6444, 1),
        Some(PdoField {
            byte_offset: 3,
            bits: 32
        })
    );
    assert_eq!(
        mapping.field(0x6000, 2),
        Some(PdoField {
            byte_offset: 7,
            bits: 8
        })
    );
    assert_eq!(mapping.field(ANALOG_INPUT_16, 2), None);
    let pdo = [0x18, 0xFC, 0xF0, 0x78, 0x56, 0x34, 0x92, 0x7F];
    assert_eq!(
        mapping.field(ANALOG_INPUT_16, 1).unwrap().read_i16(&pdo),
        Some(-1000)
    );
    assert_eq!(
        mapping.field(ANALOG_INPUT_16, 1).unwrap().read_u16(&pdo),
        Some(0xFC18)
    );
    assert_eq!(mapping.field(0x6000, 1).unwrap().read_i16(&pdo), Some(-16));
    assert_eq!(mapping.field(0x6000, 1).unwrap().read_u16(&pdo), Some(0xF0));
    assert_eq!(
        mapping.field(0x6444, 1).unwrap().read_i32(&pdo),
        Some(0x9234_5678u32 as i32)
    );
    assert_eq!(
        mapping.field(0x6444, 1).unwrap().read_u32(&pdo),
        Some(0x9234_5678)
    );
    assert_eq!(
        mapping.field(0x6444, 1).unwrap().read_i16(&pdo),
        None,
        "32 bits do not fit an i16"
    );
    // a PDO shorter than its mapping: the last field is not there
    assert_eq!(mapping.field(0x6000, 2).unwrap().read_i16(&pdo[..7]), None);
    assert_eq!(mapping.field(0x6000, 2).unwrap().read_i16(&pdo), Some(0x7F));
}

#[test]
fn writes_fill_only_their_field() {
    let mut data = [0xAA; 8];
    PdoField {
        byte_offset: 2,
        bits: 16,
    }
    .write_i16(&mut data, -2);
    assert_eq!(data, [0xAA, 0xAA, 0xFE, 0xFF, 0xAA, 0xAA, 0xAA, 0xAA]);
    PdoField {
        byte_offset: 0,
        bits: 8,
    }
    .write_i16(&mut data, 0x1234);
    assert_eq!(data[..2], [0x34, 0xAA]);
    PdoField {
        byte_offset: 4,
        bits: 32,
    }
    .write_i16(&mut data, -1);
    assert_eq!(data[4..], [0xFF; 4]);
    PdoField {
        byte_offset: 4,
        bits: 32,
    }
    .write_i32(&mut data, 0x0102_0304);
    assert_eq!(data[4..], [4, 3, 2, 1]);
    // too short: nothing written, no panic
    let mut short = [0u8; 3];
    PdoField {
        byte_offset: 2,
        bits: 16,
    }
    .write_i16(&mut short, -1);
    assert_eq!(short, [0; 3]);
}

#[test]
fn a_tpdo_is_configured_in_cia301_order() {
    let mapping = PdoMapping::new(&[
        object(ANALOG_INPUT_16, 1, 16),
        object(ANALOG_INPUT_16, 2, 16),
    ])
    .unwrap();
    let write = |index, sub, value, len| SdoWrite {
        index,
        sub,
        value,
        len,
    };
    assert_eq!(
        mapping.configure_writes(PdoDirection::Tpdo, 2, 0x285, 1),
        [
            write(0x1801, 1, 0x8000_0285, 4),
            write(0x1A01, 0, 0, 1),
            write(0x1A01, 1, 0x6401_0110, 4),
            write(0x1A01, 2, 0x6401_0210, 4),
            write(0x1A01, 0, 2, 1),
            write(0x1801, 2, 1, 1),
            write(0x1801, 1, 0x285, 4),
        ]
    );
    let mapping = PdoMapping::new(&[object(ANALOG_OUTPUT_16, 1, 16)]).unwrap();
    assert_eq!(
        mapping.configure_writes(PdoDirection::Rpdo, 1, 0x205, 0xFF),
        [
            write(0x1400, 1, 0x8000_0205, 4),
            write(0x1600, 0, 0, 1),
            write(0x1600, 1, 0x6411_0110, 4),
            write(0x1600, 0, 1, 1),
            write(0x1400, 2, 0xFF, 1),
            write(0x1400, 1, 0x205, 4),
        ]
    );
}

proptest! {
    /// Whatever is written into a field reads back (truncated to the field's width), and the
    /// other bytes stay as they were.
    #[test]
    fn fields_round_trip(widths in proptest::collection::vec(prop_oneof![Just(8u8), Just(16), Just(32)], 1..=8),
                         pick in any::<prop::sample::Index>(), value in any::<i32>()) {
        let objects: Vec<MappedObject> = widths.iter().enumerate().map(|(i, bits)| object(0x6401, i as u8 + 1, *bits)).collect();
        let bits: u32 = widths.iter().map(|b| u32::from(*b)).sum();
        let Ok(mapping) = PdoMapping::new(&objects) else {
            prop_assert!(bits > 64);
            return Ok(());
        };
        let chosen = objects[pick.index(objects.len())];
        let field = mapping.field(chosen.index, chosen.sub).unwrap();
        let mut data = [0x5Au8; 8];
        field.write_i32(&mut data, value);
        let expected = match chosen.bits { 8 => i32::from(value as i8), 16 => i32::from(value as i16), _ => value };
        prop_assert_eq!(field.read_i32(&data), Some(expected));
        let (start, end) = (usize::from(field.byte_offset), usize::from(field.byte_offset + field.bits / 8));
        prop_assert!(data.iter().enumerate().all(|(i, b)| (start..end).contains(&i) || *b == 0x5A));
        prop_assert!(end <= mapping.byte_len());
    }
}
