//! `pneuma-daq.dbc` is the source of truth: parse it with `can-dbc` and check that the codec
//! (message ids, lengths, every signal's bits, scaling, range and unit, and the default sensor
//! scaling) is exactly this file.

use can_dbc::{ByteOrder, Dbc, MessageId, NumericValue, ValueType};
use io_drivers::protocol::{MessageKind, NodeId};
use io_drivers::scaling::SensorScaling;
use io_drivers::signals::{message_spec, MESSAGES};
use io_drivers::DAQ_DBC;

fn number(value: &NumericValue) -> f64 {
    match value {
        NumericValue::Uint(v) => *v as f64,
        NumericValue::Int(v) => *v as f64,
        NumericValue::Double(v) => *v,
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

fn dbc() -> Dbc {
    Dbc::try_from(DAQ_DBC).expect("pneuma-daq.dbc parses")
}

#[test]
fn every_dbc_message_and_signal_is_in_the_codec_and_back() {
    let dbc = dbc();
    let node = NodeId::default();
    assert_eq!(dbc.messages.len(), MESSAGES.len());
    for message in &dbc.messages {
        let kind = MessageKind::from_name(&message.name)
            .unwrap_or_else(|| panic!("codec lacks {}", message.name));
        assert_eq!(
            message.id,
            MessageId::Standard(kind.cob_id(node) as u16),
            "{} id",
            message.name
        );
        assert_eq!(
            message.size as usize,
            kind.length(),
            "{} length",
            message.name
        );
        let spec = message_spec(kind);
        assert_eq!(
            message.signals.len(),
            spec.signals.len(),
            "{} signal count",
            message.name
        );
        for signal in &message.signals {
            let ours = spec
                .signal(&signal.name)
                .unwrap_or_else(|| panic!("codec lacks {}.{}", message.name, signal.name));
            let what = format!("{}.{}", message.name, signal.name);
            assert_eq!(signal.byte_order, ByteOrder::LittleEndian, "{what}");
            assert_eq!(
                signal.start_bit,
                u64::from(ours.start_bit),
                "{what} start bit"
            );
            assert_eq!(signal.size, u64::from(ours.bits), "{what} size");
            assert_eq!(
                signal.value_type == ValueType::Signed,
                ours.signed,
                "{what} signedness"
            );
            assert!(
                close(signal.factor, ours.factor),
                "{what} factor {} vs {}",
                signal.factor,
                ours.factor
            );
            assert!(close(signal.offset, ours.offset), "{what} offset");
            assert!(close(number(&signal.min), ours.min), "{what} min");
            assert!(close(number(&signal.max), ours.max), "{what} max");
            assert_eq!(signal.unit, ours.unit, "{what} unit");
        }
    }
}

#[test]
fn e2e_messages_end_with_counter_then_crc() {
    for kind in MessageKind::ALL
        .into_iter()
        .filter(|k| k.is_e2e_protected())
    {
        let spec = message_spec(kind);
        let crc = spec.signal("crc").unwrap();
        let counter = spec.signal("counter").unwrap();
        let last_bit = 8 * kind.length() as u16 - 8;
        assert_eq!(
            (crc.start_bit, crc.bits),
            (last_bit, 8),
            "{kind} crc is the last byte"
        );
        assert_eq!(
            (counter.start_bit, counter.bits),
            (last_bit - 8, 8),
            "{kind} counter precedes the crc"
        );
    }
}

#[test]
fn default_sensor_scaling_is_the_dbc_scaling() {
    let dbc = dbc();
    let scaling = SensorScaling::default();
    let find = |message: &str, signal: &str| {
        let m = dbc.messages.iter().find(|m| m.name == message).unwrap();
        m.signals.iter().find(|s| s.name == signal).unwrap().clone()
    };
    for (message, signal, scale) in [
        ("TPDO1", "position", scaling.position),
        ("TPDO1", "p1", scaling.p1),
        ("TPDO1", "p2", scaling.p2),
        ("TPDO2", "supply", scaling.supply),
        ("TPDO2", "temperature", scaling.temperature),
    ] {
        let dbc_signal = find(message, signal);
        assert!(
            close(scale.factor(), dbc_signal.factor),
            "{message}.{signal} factor"
        );
        assert!(
            close(scale.value_at_raw_zero(), dbc_signal.offset),
            "{message}.{signal} offset"
        );
    }
}
