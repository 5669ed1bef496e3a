//! The cannelloni wire format, byte-exact with the cannelloni project's `parser.cpp`
//! (`parseFrames`/`buildPacket`), `decoder.cpp` and `doc/udp_format.md`/`doc/tcp_protocol.md`.
//! Pure functions over byte slices; the sockets are in `cannelloni_udp` and `cannelloni_tcp`.
//!
//! One frame on the wire (UDP and TCP alike), everything big-endian:
//!
//! | bytes  | field  | meaning |
//! |--------|--------|---------|
//! | 4      | can_id | Linux `can_id` with `CAN_EFF_FLAG`/`CAN_RTR_FLAG`/`CAN_ERR_FLAG` |
//! | 1      | len    | payload length; `| 0x80` (`CANFD_FRAME`) marks a CAN FD frame |
//! | 1      | flags  | CAN FD only: `CANFD_BRS`/`CANFD_ESI` |
//! | 0..64  | data   | `len & 0x7F` bytes; none for a remote frame |
//!
//! A UDP packet (format version 2) is a 5-byte header — version (2), op code (DATA = 0), sequence
//! number (u8, incremented per packet), frame count (u16) — followed by `count` frames.
//! A TCP connection starts with each side sending `CANNELLONIv1` (12 bytes, no terminator); then
//! frames follow back to back with no header.
//!
//! Where cannelloni trusts its input (a classic `len` over 8 would overrun its buffer), this
//! implementation rejects it and counts it ([`Malformed`]).

use crate::bus::MalformedCounters;
use crate::frame::{
    is_valid_fd_len, CanFrame, CANFD_MAX_DLEN, CAN_EFF_FLAG, CAN_ERR_FLAG, CAN_MAX_DLEN,
    CAN_RTR_FLAG, CAN_SFF_MASK,
};

/// `CANNELLONI_FRAME_VERSION`: the UDP format version this implements.
pub const FORMAT_VERSION: u8 = 2;
/// `op_codes::DATA`.
pub const OP_DATA: u8 = 0;
/// `CANNELLONI_DATA_PACKET_BASE_SIZE`: bytes of the UDP packet header.
pub const UDP_HEADER_LEN: usize = 5;
/// `CANNELLONI_FRAME_BASE_SIZE`: can_id + len.
pub const FRAME_BASE_LEN: usize = 5;
/// `CANFD_FRAME`: the bit of `len` that marks a CAN FD frame.
pub const CANFD_FRAME: u8 = 0x80;
/// `CANNELLONI_CONNECT_V1_STRING`: what each TCP peer sends first.
pub const TCP_HANDSHAKE: &[u8; 12] = b"CANNELLONIv1";
/// The longest encoding of one frame: 4 + 1 + 1 + 64 bytes.
pub const MAX_FRAME_WIRE_LEN: usize = FRAME_BASE_LEN + 1 + CANFD_MAX_DLEN;
/// Largest UDP payload (IPv4), bytes: the receive buffer size.
pub const MAX_UDP_PACKET_LEN: usize = 65_507;

/// Why input was rejected. Each kind has a counter in [`MalformedCounters`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Malformed {
    #[error("truncated: the input ends inside a header or a frame")]
    Truncated,
    #[error("oversized: a frame length over 8 (classic) or not a CAN FD length")]
    Oversized,
    #[error("wrong version: not cannelloni format version 2")]
    WrongVersion,
    #[error("wrong op code: not DATA")]
    WrongOpCode,
    #[error("count mismatch: bytes left over after the announced frames")]
    CountMismatch,
    #[error("bad handshake: the peer did not send CANNELLONIv1")]
    BadHandshake,
    #[error("the peer disconnected in the middle of a frame")]
    DisconnectedMidFrame,
    #[error("invalid frame: standard identifier above 0x7FF or a remote CAN FD frame")]
    InvalidFrame,
}

impl MalformedCounters {
    /// Counts one rejection of this kind.
    pub fn record(&mut self, kind: Malformed) {
        match kind {
            Malformed::Truncated => self.truncated += 1,
            Malformed::Oversized => self.oversized += 1,
            Malformed::WrongVersion => self.wrong_version += 1,
            Malformed::WrongOpCode => self.wrong_op_code += 1,
            Malformed::CountMismatch => self.count_mismatch += 1,
            Malformed::BadHandshake => self.bad_handshake += 1,
            Malformed::DisconnectedMidFrame => self.disconnected_mid_frame += 1,
            Malformed::InvalidFrame => self.invalid_frame += 1,
        }
    }
}

/// The number of bytes `frame` takes on the wire.
pub fn encoded_frame_len(frame: &CanFrame) -> usize {
    FRAME_BASE_LEN + usize::from(frame.is_fd()) + frame.data().len()
}

/// Encodes one frame into the start of `out` and returns the bytes written, or `None` if `out`
/// is too short (a buffer of [`MAX_FRAME_WIRE_LEN`] always suffices).
pub fn encode_frame(frame: &CanFrame, out: &mut [u8]) -> Option<usize> {
    let total = encoded_frame_len(frame);
    if out.len() < total {
        return None;
    }
    out[..4].copy_from_slice(&frame.linux_can_id().to_be_bytes());
    let mut at = 4;
    if frame.is_fd() {
        out[at] = frame.len() as u8 | CANFD_FRAME;
        out[at + 1] = frame.fd_flags();
        at += 2;
    } else {
        out[at] = frame.len() as u8;
        at += 1;
    }
    let data = frame.data();
    out[at..at + data.len()].copy_from_slice(data);
    Some(total)
}

/// Decodes one frame from the start of `input`: the frame and the bytes it took.
/// `Err(Truncated)` means the input ends inside the frame (on a stream: wait for more bytes).
pub fn decode_frame(input: &[u8]) -> Result<(CanFrame, usize), Malformed> {
    if input.len() < FRAME_BASE_LEN {
        return Err(Malformed::Truncated);
    }
    let can_id = u32::from_be_bytes([input[0], input[1], input[2], input[3]]);
    let len_byte = input[4];
    let fd = len_byte & CANFD_FRAME != 0;
    let len = usize::from(len_byte & !CANFD_FRAME);
    let mut at = FRAME_BASE_LEN;
    let mut fd_flags = 0;
    if fd {
        if len > CANFD_MAX_DLEN || !is_valid_fd_len(len) {
            return Err(Malformed::Oversized);
        }
        if can_id & CAN_RTR_FLAG != 0 || can_id & CAN_ERR_FLAG != 0 {
            return Err(Malformed::InvalidFrame);
        }
        if input.len() < at + 1 {
            return Err(Malformed::Truncated);
        }
        fd_flags = input[at];
        at += 1;
    } else if len > CAN_MAX_DLEN {
        return Err(Malformed::Oversized);
    }
    if can_id & CAN_EFF_FLAG == 0
        && can_id & CAN_ERR_FLAG == 0
        && can_id & 0x1FFF_FFFF & !CAN_SFF_MASK != 0
    {
        return Err(Malformed::InvalidFrame);
    }
    // Remote frames carry a length but no data section (parser.cpp, decoder.cpp).
    let data_len = if !fd && can_id & CAN_RTR_FLAG != 0 {
        0
    } else {
        len
    };
    if input.len() < at + data_len {
        return Err(Malformed::Truncated);
    }
    let frame = CanFrame::from_linux(can_id, len, &input[at..at + data_len], fd, fd_flags)
        .map_err(|_| Malformed::InvalidFrame)?;
    Ok((frame, at + data_len))
}

/// The header of a validated UDP packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UdpPacketHeader {
    /// Sequence number (u8, incremented by the sender per packet).
    pub seq_no: u8,
    /// Number of frames.
    pub count: u16,
}

/// Checks a whole UDP packet (header, every frame, no trailing bytes) without copying anything.
/// A packet is accepted or rejected whole, so a control loop never sees half of a packet.
pub fn validate_udp_packet(packet: &[u8]) -> Result<UdpPacketHeader, Malformed> {
    if packet.len() < UDP_HEADER_LEN {
        return Err(Malformed::Truncated);
    }
    if packet[0] != FORMAT_VERSION {
        return Err(Malformed::WrongVersion);
    }
    if packet[1] != OP_DATA {
        return Err(Malformed::WrongOpCode);
    }
    let header = UdpPacketHeader {
        seq_no: packet[2],
        count: u16::from_be_bytes([packet[3], packet[4]]),
    };
    let mut at = UDP_HEADER_LEN;
    for _ in 0..header.count {
        let (_, used) = decode_frame(&packet[at..])?;
        at += used;
    }
    if at != packet.len() {
        return Err(Malformed::CountMismatch);
    }
    Ok(header)
}

/// Iterates over the frames of a packet that [`validate_udp_packet`] accepted.
#[derive(Debug, Clone)]
pub struct UdpFrames<'a> {
    rest: &'a [u8],
    remaining: u16,
}

impl<'a> UdpFrames<'a> {
    /// The frames of a validated packet (`header` from `validate_udp_packet(packet)`).
    pub fn new(packet: &'a [u8], header: UdpPacketHeader) -> Self {
        UdpFrames {
            rest: packet.get(UDP_HEADER_LEN..).unwrap_or(&[]),
            remaining: header.count,
        }
    }
}

impl Iterator for UdpFrames<'_> {
    type Item = CanFrame;
    fn next(&mut self) -> Option<CanFrame> {
        if self.remaining == 0 {
            return None;
        }
        match decode_frame(self.rest) {
            Ok((frame, used)) => {
                self.rest = &self.rest[used..];
                self.remaining -= 1;
                Some(frame)
            }
            Err(_) => {
                self.remaining = 0;
                None
            }
        }
    }
}

/// Encodes a UDP packet with `frames` into `out`; returns the packet length, or `None` if the
/// frames do not fit (the caller sends fewer per packet). Mirrors `buildPacket`.
pub fn encode_udp_packet(seq_no: u8, frames: &[CanFrame], out: &mut [u8]) -> Option<usize> {
    if out.len() < UDP_HEADER_LEN || frames.len() > usize::from(u16::MAX) {
        return None;
    }
    let mut at = UDP_HEADER_LEN;
    for frame in frames {
        at += encode_frame(frame, &mut out[at..])?;
    }
    out[0] = FORMAT_VERSION;
    out[1] = OP_DATA;
    out[2] = seq_no;
    out[3..5].copy_from_slice(&(frames.len() as u16).to_be_bytes());
    Some(at)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frames_of(packet: &[u8]) -> Result<Vec<CanFrame>, Malformed> {
        let header = validate_udp_packet(packet)?;
        Ok(UdpFrames::new(packet, header).collect())
    }

    /// Bytes written by hand from cannelloni's doc/udp_format.md and parser.cpp.
    #[test]
    fn packet_bytes_match_the_cannelloni_format() {
        let frames = [
            CanFrame::new_standard(0x123, &[0xDE, 0xAD]).unwrap(),
            CanFrame::new_extended(0x1234_5678, &[]).unwrap(),
            CanFrame::new_remote(0x7FF, false, 3).unwrap(),
            CanFrame::new_fd(
                0x10,
                false,
                &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12],
                crate::frame::CANFD_BRS,
            )
            .unwrap(),
        ];
        let mut out = [0u8; 128];
        let n = encode_udp_packet(0x2A, &frames, &mut out).unwrap();
        let expected: Vec<u8> = [
            &[2u8, 0, 0x2A, 0, 4][..],
            &[0, 0, 0x01, 0x23, 2, 0xDE, 0xAD],
            &[0x92, 0x34, 0x56, 0x78, 0],
            &[0x40, 0, 0x07, 0xFF, 3],
            &[
                0, 0, 0, 0x10, 0x8C, 0x01, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12,
            ],
        ]
        .concat();
        assert_eq!(&out[..n], expected.as_slice());
        assert_eq!(frames_of(&out[..n]).unwrap(), frames.to_vec());
    }

    #[test]
    fn empty_packet_is_valid() {
        assert_eq!(frames_of(&[2, 0, 7, 0, 0]).unwrap(), vec![]);
    }

    #[test]
    fn malformed_packets_are_rejected_by_kind() {
        let good = [2u8, 0, 1, 0, 1, 0, 0, 1, 0x23, 2, 0xAA, 0xBB];
        assert!(frames_of(&good).is_ok());
        assert_eq!(frames_of(&good[..4]), Err(Malformed::Truncated));
        assert_eq!(
            frames_of(&good[..good.len() - 1]),
            Err(Malformed::Truncated)
        );
        let mut wrong_version = good;
        wrong_version[0] = 1;
        assert_eq!(frames_of(&wrong_version), Err(Malformed::WrongVersion));
        let mut wrong_op = good;
        wrong_op[1] = 1; // ACK
        assert_eq!(frames_of(&wrong_op), Err(Malformed::WrongOpCode));
        let mut more_announced = good;
        more_announced[4] = 2;
        assert_eq!(frames_of(&more_announced), Err(Malformed::Truncated));
        let trailing = [&good[..], &[0u8]].concat();
        assert_eq!(frames_of(&trailing), Err(Malformed::CountMismatch));
        let mut oversized = good;
        oversized[9] = 9;
        assert_eq!(frames_of(&oversized), Err(Malformed::Oversized));
        let bad_fd_len = [2u8, 0, 1, 0, 1, 0, 0, 1, 0x23, 0x80 | 9, 0];
        assert_eq!(frames_of(&bad_fd_len), Err(Malformed::Oversized));
        let big_standard_id = [2u8, 0, 1, 0, 1, 0, 0, 0x08, 0x00, 0];
        assert_eq!(frames_of(&big_standard_id), Err(Malformed::InvalidFrame));
    }

    #[test]
    fn stream_decoding_waits_for_whole_frames() {
        let frame = CanFrame::new_standard(0x190, &[1, 2, 3]).unwrap();
        let mut buffer = [0u8; MAX_FRAME_WIRE_LEN];
        let n = encode_frame(&frame, &mut buffer).unwrap();
        for cut in 0..n {
            assert_eq!(
                decode_frame(&buffer[..cut]),
                Err(Malformed::Truncated),
                "cut at {cut}"
            );
        }
        assert_eq!(decode_frame(&buffer[..n]), Ok((frame, n)));
    }

    #[test]
    fn arbitrary_bytes_never_panic() {
        // A deterministic pseudo-random walk over packet shapes (xorshift).
        let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut packet = [0u8; 96];
        for _ in 0..20_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let len = (state % 96) as usize;
            for (index, byte) in packet.iter_mut().enumerate().take(len) {
                *byte = (state >> ((index % 8) * 8)) as u8 ^ index as u8;
            }
            packet[0] = 2;
            if len > 1 {
                packet[1] = 0;
            }
            let _ = frames_of(&packet[..len]);
            let _ = decode_frame(&packet[..len]);
        }
    }
}
