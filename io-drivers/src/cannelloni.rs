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
//! implementation rejects it ([`Malformed`]) and the transports count it
//! ([`MalformedCounters`]).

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

/// Counts of malformed input a transport rejected (never a panic), by [`Malformed`] kind, plus
/// what only a socket sees (`foreign_source`). Each field counts one rejected packet (UDP) or
/// one rejected stream/connection event (TCP); SocketCAN counts kernel frames it cannot
/// represent in `invalid_frame`. Part of [`crate::bus::BusCounters`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MalformedCounters {
    /// A packet or stream ended inside a header or a frame (UDP: shorter than the header, or than
    /// the frames its count announces).
    pub truncated: u64,
    /// A frame length over 8 (classic) or 64 (CAN FD), or not a CAN FD length.
    pub oversized: u64,
    /// A packet with a version byte other than 2.
    pub wrong_version: u64,
    /// A packet with an op code other than DATA (0).
    pub wrong_op_code: u64,
    /// A packet with bytes left over after the frames its count announces.
    pub count_mismatch: u64,
    /// A TCP peer that did not send `CANNELLONIv1` first.
    pub bad_handshake: u64,
    /// A TCP peer that disconnected in the middle of a frame.
    pub disconnected_mid_frame: u64,
    /// A UDP packet from an address other than the configured remote.
    pub foreign_source: u64,
    /// A frame that cannot exist on a bus (a standard identifier above 0x7FF, a remote CAN FD
    /// frame).
    pub invalid_frame: u64,
}

impl MalformedCounters {
    /// Sum of all rejections.
    pub fn total(&self) -> u64 {
        self.truncated
            + self.oversized
            + self.wrong_version
            + self.wrong_op_code
            + self.count_mismatch
            + self.bad_handshake
            + self.disconnected_mid_frame
            + self.foreign_source
            + self.invalid_frame
    }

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

/// The receiving half of a cannelloni TCP connection as plain state, no socket: the peer's
/// `CANNELLONIv1` handshake, then frames back to back. Bytes go in through
/// [`Self::unfilled`] + [`Self::filled`] (a socket `read`) or [`Self::push`]; frames come out of
/// [`Self::next_frame`]. The buffer is allocated once, in [`Self::new`]; nothing per frame.
///
/// A stream cannot resynchronise after garbage: once [`Self::next_frame`] returns an error the
/// connection must be dropped (the decoder keeps returning errors).
#[derive(Debug, Clone)]
pub struct TcpStreamDecoder {
    /// Bytes of the peer's handshake received and checked so far (12 = negotiated).
    handshake_received: usize,
    buffer: Box<[u8]>,
    /// Undecoded bytes are `buffer[start..end]`.
    start: usize,
    end: usize,
}

impl TcpStreamDecoder {
    /// The buffer size the TCP transport uses, bytes.
    pub const DEFAULT_CAPACITY: usize = 16 * 1024;

    /// A decoder for a new connection with a buffer of `capacity` bytes (at least
    /// [`MAX_FRAME_WIRE_LEN`]; a smaller value is raised to it).
    pub fn new(capacity: usize) -> Self {
        TcpStreamDecoder {
            handshake_received: 0,
            buffer: vec![0u8; capacity.max(MAX_FRAME_WIRE_LEN)].into_boxed_slice(),
            start: 0,
            end: 0,
        }
    }

    /// True once the whole handshake has arrived.
    pub fn is_negotiated(&self) -> bool {
        self.handshake_received == TCP_HANDSHAKE.len()
    }

    /// True if the stream stopped inside the handshake or a frame (bytes are buffered that do
    /// not make a whole frame yet): a peer closing now is [`Malformed::DisconnectedMidFrame`].
    pub fn is_mid_frame(&self) -> bool {
        self.end > self.start || (self.handshake_received > 0 && !self.is_negotiated())
    }

    /// Bytes buffered and not yet decoded.
    pub fn buffered_len(&self) -> usize {
        self.end - self.start
    }

    /// The free end of the buffer, to read into (then call [`Self::filled`]). Moves the
    /// undecoded bytes to the front first when the free end would be short of a whole frame.
    /// Empty only if the buffer is full of bytes nobody took with [`Self::next_frame`] (a
    /// decoder that is drained after each read always has room for at least one frame).
    pub fn unfilled(&mut self) -> &mut [u8] {
        if self.start == self.end {
            self.start = 0;
            self.end = 0;
        } else if self.buffer.len() - self.end < MAX_FRAME_WIRE_LEN && self.start > 0 {
            self.buffer.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        &mut self.buffer[self.end..]
    }

    /// Marks `count` bytes of [`Self::unfilled`] as written (clamped to its length).
    pub fn filled(&mut self, count: usize) {
        self.end = (self.end + count).min(self.buffer.len());
    }

    /// Copies as much of `bytes` as fits into the buffer; returns how many bytes were taken.
    pub fn push(&mut self, bytes: &[u8]) -> usize {
        let free = self.unfilled();
        let count = free.len().min(bytes.len());
        free[..count].copy_from_slice(&bytes[..count]);
        self.filled(count);
        count
    }

    /// Checks the handshake bytes buffered so far, taking none of the frames after it.
    /// `Err(BadHandshake)` on the first byte that differs from `CANNELLONIv1`.
    pub fn check_handshake(&mut self) -> Result<(), Malformed> {
        while !self.is_negotiated() && self.start < self.end {
            if self.buffer[self.start] != TCP_HANDSHAKE[self.handshake_received] {
                return Err(Malformed::BadHandshake);
            }
            self.handshake_received += 1;
            self.start += 1;
        }
        Ok(())
    }

    /// The next whole frame: `Ok(None)` if more bytes are needed (before the handshake is
    /// complete, or inside a frame), an error if the stream is malformed.
    pub fn next_frame(&mut self) -> Result<Option<CanFrame>, Malformed> {
        self.check_handshake()?;
        if !self.is_negotiated() {
            return Ok(None);
        }
        match decode_frame(&self.buffer[self.start..self.end]) {
            Ok((frame, used)) => {
                self.start += used;
                Ok(Some(frame))
            }
            Err(Malformed::Truncated) => Ok(None),
            Err(kind) => Err(kind),
        }
    }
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

    fn stream_of(frames: &[CanFrame]) -> Vec<u8> {
        let mut stream = TCP_HANDSHAKE.to_vec();
        for frame in frames {
            let mut wire = [0u8; MAX_FRAME_WIRE_LEN];
            let n = encode_frame(frame, &mut wire).unwrap();
            stream.extend_from_slice(&wire[..n]);
        }
        stream
    }

    /// Drains `decoder` after pushing each chunk of `stream`; the frames and the final error.
    fn decode_in_chunks(
        decoder: &mut TcpStreamDecoder,
        stream: &[u8],
        chunk: usize,
    ) -> (Vec<CanFrame>, Option<Malformed>) {
        let mut frames = Vec::new();
        for mut piece in stream.chunks(chunk) {
            while !piece.is_empty() {
                let taken = decoder.push(piece);
                assert!(taken > 0, "a drained decoder has room");
                piece = &piece[taken..];
                loop {
                    match decoder.next_frame() {
                        Ok(Some(frame)) => frames.push(frame),
                        Ok(None) => break,
                        Err(kind) => return (frames, Some(kind)),
                    }
                }
            }
        }
        (frames, None)
    }

    #[test]
    fn tcp_stream_decodes_the_same_in_any_chunking() {
        let frames = [
            CanFrame::new_standard(0x190, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap(),
            CanFrame::new_remote(0x7FF, false, 3).unwrap(),
            CanFrame::new_fd(0x10, true, &[0xAB; 64], crate::frame::CANFD_ESI).unwrap(),
            CanFrame::new_extended(0x1234_5678, &[]).unwrap(),
        ];
        let stream = stream_of(&frames);
        for chunk in [1, 2, 5, 11, 12, 13, 70, stream.len()] {
            // The smallest buffer forces a compaction on nearly every push.
            for capacity in [
                0,
                MAX_FRAME_WIRE_LEN + 1,
                TcpStreamDecoder::DEFAULT_CAPACITY,
            ] {
                let mut decoder = TcpStreamDecoder::new(capacity);
                let (got, error) = decode_in_chunks(&mut decoder, &stream, chunk);
                assert_eq!(error, None, "chunk {chunk}, capacity {capacity}");
                assert_eq!(got, frames.to_vec(), "chunk {chunk}, capacity {capacity}");
                assert!(decoder.is_negotiated());
                assert!(!decoder.is_mid_frame());
            }
        }
    }

    #[test]
    fn tcp_stream_reports_where_it_stopped() {
        let mut decoder = TcpStreamDecoder::new(0);
        assert!(!decoder.is_mid_frame());
        decoder.push(b"CANNEL");
        assert_eq!(decoder.next_frame(), Ok(None));
        assert!(decoder.is_mid_frame(), "half a handshake");
        decoder.push(b"LONIv1");
        assert_eq!(decoder.next_frame(), Ok(None));
        assert!(decoder.is_negotiated() && !decoder.is_mid_frame());
        decoder.push(&[0, 0, 0x01, 0x90, 2, 0xAA]);
        assert_eq!(decoder.next_frame(), Ok(None));
        assert!(decoder.is_mid_frame(), "half a frame");
        assert_eq!(decoder.buffered_len(), 6);
        decoder.push(&[0xBB]);
        let frame = CanFrame::new_standard(0x190, &[0xAA, 0xBB]).unwrap();
        assert_eq!(decoder.next_frame(), Ok(Some(frame)));
        assert!(!decoder.is_mid_frame());
    }

    #[test]
    fn tcp_stream_rejects_bad_handshakes_and_garbage() {
        let mut decoder = TcpStreamDecoder::new(0);
        decoder.push(b"CANNELLONIv2");
        assert_eq!(decoder.next_frame(), Err(Malformed::BadHandshake));
        let mut decoder = TcpStreamDecoder::new(0);
        decoder.push(b"CANNELLONIv1");
        decoder.push(&[0, 0, 0x01, 0x90, 9]);
        assert_eq!(decoder.next_frame(), Err(Malformed::Oversized));
        assert_eq!(
            decoder.next_frame(),
            Err(Malformed::Oversized),
            "stays broken"
        );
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
