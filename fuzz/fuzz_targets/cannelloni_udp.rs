//! Fuzz target `cannelloni_udp`: the cannelloni UDP datagram parser (io-drivers `cannelloni`).
//!
//! Input: one UDP payload (seeds: packets of real protocol frames, single and batched, as
//! cannelloni and `pneuma-can send` put them on the wire).
//!
//! Checked, besides "never panics":
//! - a packet that `validate_udp_packet` accepts yields exactly `count` frames from `UdpFrames`;
//! - those frames re-encoded (`encode_udp_packet`) give the same bytes, except that error frames
//!   come back in their canonical form (8 data bytes, no extra flag bits), and the re-encoded
//!   packet validates and yields the same frames;
//! - no strict prefix of an accepted packet with frames in it is accepted (a cut datagram is
//!   never half delivered).
#![no_main]

use io_drivers::cannelloni::{
    encode_udp_packet, validate_udp_packet, UdpFrames, MAX_UDP_PACKET_LEN, UDP_HEADER_LEN,
};
use io_drivers::CanFrame;
use libfuzzer_sys::fuzz_target;

/// Prefixes are checked for packets up to this long (the check is quadratic).
const PREFIX_CHECK_MAX_LEN: usize = 1024;

fuzz_target!(|packet: &[u8]| {
    let Ok(header) = validate_udp_packet(packet) else {
        return;
    };
    let frames: Vec<CanFrame> = UdpFrames::new(packet, header).collect();
    assert_eq!(frames.len(), usize::from(header.count));

    let mut again = vec![0u8; MAX_UDP_PACKET_LEN.max(packet.len() * 2)];
    let len = encode_udp_packet(header.seq_no, &frames, &mut again)
        .expect("the frames of a packet fit in a buffer twice its size");
    let again = &again[..len];
    if !frames.iter().any(CanFrame::is_error) {
        assert_eq!(again, packet, "re-encoding is byte-identical");
    }
    let header_again = validate_udp_packet(again).expect("a re-encoded packet is valid");
    assert_eq!(header_again, header);
    assert_eq!(
        UdpFrames::new(again, header_again).collect::<Vec<_>>(),
        frames
    );

    if header.count > 0 && packet.len() <= PREFIX_CHECK_MAX_LEN {
        for cut in 0..packet.len() {
            assert!(
                validate_udp_packet(&packet[..cut]).is_err(),
                "prefix of {cut} bytes accepted (header {UDP_HEADER_LEN} bytes)"
            );
        }
    }
});
