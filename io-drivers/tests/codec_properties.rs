//! Properties of the codecs over generated inputs: typed messages round trip, every single-bit
//! error of an E2E frame is caught, and no byte sequence makes the cannelloni parsers panic.

use io_drivers::cannelloni::{decode_frame, encode_udp_packet, validate_udp_packet, UdpFrames};
use io_drivers::protocol::{CheckError, DaqMessage, NodeId, Rpdo1, Tpdo1, Tpdo2};
use io_drivers::CanFrame;
use proptest::prelude::*;

fn node() -> impl Strategy<Value = NodeId> {
    (1u8..=127).prop_map(|id| NodeId::new(id).unwrap())
}

fn e2e_message() -> impl Strategy<Value = DaqMessage> {
    prop_oneof![
        (any::<u16>(), any::<u16>(), any::<u16>(), 1u8..=240).prop_map(
            |(position_raw, p1_raw, p2_raw, counter)| {
                DaqMessage::Tpdo1(Tpdo1 {
                    position_raw,
                    p1_raw,
                    p2_raw,
                    counter,
                })
            }
        ),
        (any::<u16>(), any::<i16>(), any::<u8>(), 1u8..=240).prop_map(
            |(supply_raw, temperature_raw, status, counter)| {
                DaqMessage::Tpdo2(Tpdo2 {
                    supply_raw,
                    temperature_raw,
                    status,
                    counter,
                })
            }
        ),
        (any::<i16>(), any::<bool>(), 1u8..=240).prop_map(|(valve_raw, enable, counter)| {
            DaqMessage::Rpdo1(Rpdo1 {
                valve_raw,
                enable,
                counter,
            })
        }),
    ]
}

fn any_frame() -> impl Strategy<Value = CanFrame> {
    prop_oneof![
        (0u32..0x800, prop::collection::vec(any::<u8>(), 0..=8))
            .prop_map(|(id, data)| CanFrame::new_standard(id, &data).unwrap()),
        (0u32..0x2000_0000, prop::collection::vec(any::<u8>(), 0..=8))
            .prop_map(|(id, data)| CanFrame::new_extended(id, &data).unwrap()),
        (0u32..0x800, 0usize..=8)
            .prop_map(|(id, len)| CanFrame::new_remote(id, false, len).unwrap()),
        (
            0u32..0x800,
            prop::sample::select(vec![0usize, 5, 8, 12, 16, 20, 24, 32, 48, 64]),
            any::<u8>(),
            0u8..4
        )
            .prop_map(|(id, len, fill, flags)| CanFrame::new_fd(
                id,
                false,
                &vec![fill; len],
                flags
            )
            .unwrap()),
    ]
}

proptest! {
    #[test]
    fn typed_messages_round_trip(message in e2e_message(), node in node()) {
        let frame = message.encode(node);
        prop_assert_eq!(DaqMessage::decode(&frame, node), Ok(message));
    }

    #[test]
    fn every_single_bit_error_is_caught_by_the_crc(message in e2e_message(), node in node(), bit in 0usize..64) {
        let frame = message.encode(node);
        let mut data = frame.data().to_vec();
        let bit = bit % (data.len() * 8);
        data[bit / 8] ^= 1 << (bit % 8);
        let corrupted = CanFrame::new_standard(frame.id(), &data).unwrap();
        let result = DaqMessage::decode(&corrupted, node);
        prop_assert!(matches!(result, Err(CheckError::WrongCrc { .. })), "{corrupted}: {result:?}");
    }

    #[test]
    fn cannelloni_packets_round_trip(frames in prop::collection::vec(any_frame(), 0..20), seq_no in any::<u8>()) {
        let mut packet = vec![0u8; 2048];
        let len = encode_udp_packet(seq_no, &frames, &mut packet).unwrap();
        let header = validate_udp_packet(&packet[..len]).unwrap();
        prop_assert_eq!(header.seq_no, seq_no);
        let back: Vec<CanFrame> = UdpFrames::new(&packet[..len], header).collect();
        prop_assert_eq!(back, frames);
    }

    #[test]
    fn arbitrary_bytes_never_panic_the_parsers(bytes in prop::collection::vec(any::<u8>(), 0..300), valid_header in any::<bool>()) {
        let mut bytes = bytes;
        if valid_header && bytes.len() >= 2 {
            bytes[0] = 2;
            bytes[1] = 0;
        }
        if let Ok(header) = validate_udp_packet(&bytes) {
            prop_assert_eq!(UdpFrames::new(&bytes, header).count(), usize::from(header.count));
        }
        let mut rest = &bytes[..];
        while let Ok((_, used)) = decode_frame(rest) {
            prop_assert!(used > 0 && used <= rest.len());
            rest = &rest[used..];
        }
    }
}
