//! Fuzz target `cannelloni_tcp_stream`: the cannelloni TCP stream parser (io-drivers
//! `cannelloni::TcpStreamDecoder`, the receiving half of the TCP transport).
//!
//! Input: byte 0 sets the decoder's buffer size (`MAX_FRAME_WIRE_LEN + 4 * byte`, so small
//! buffers that compact often are tried), byte 1 seeds the chunk sizes in which the stream is
//! fed (as `read` would return it); the rest is the stream as the peer sent it (seeds:
//! `CANNELLONIv1` then protocol frames).
//!
//! Checked, besides "never panics": fed in chunks, the decoder returns exactly the frames, and
//! stops with exactly the error, of a reference that decodes the whole stream at once with
//! `decode_frame`; a drained decoder always has room for more bytes; at the end
//! `is_mid_frame()` says whether undecoded bytes or half a handshake remain.
#![no_main]

use io_drivers::cannelloni::{
    decode_frame, Malformed, TcpStreamDecoder, MAX_FRAME_WIRE_LEN, TCP_HANDSHAKE,
};
use io_drivers::CanFrame;
use libfuzzer_sys::fuzz_target;

/// How the whole stream decodes: frames, then an error, or the bytes left waiting for more.
#[derive(Debug, PartialEq)]
struct Outcome {
    frames: Vec<CanFrame>,
    error: Option<Malformed>,
    mid_frame: bool,
}

fn reference(stream: &[u8]) -> Outcome {
    let handshake_len = stream.len().min(TCP_HANDSHAKE.len());
    if stream[..handshake_len] != TCP_HANDSHAKE[..handshake_len] {
        return Outcome {
            frames: Vec::new(),
            error: Some(Malformed::BadHandshake),
            mid_frame: false,
        };
    }
    let mut rest = &stream[handshake_len..];
    let mut frames = Vec::new();
    loop {
        match decode_frame(rest) {
            Ok((frame, used)) => {
                frames.push(frame);
                rest = &rest[used..];
            }
            Err(Malformed::Truncated) => {
                let half_handshake = handshake_len > 0 && handshake_len < TCP_HANDSHAKE.len();
                return Outcome {
                    frames,
                    error: None,
                    mid_frame: !rest.is_empty() || half_handshake,
                };
            }
            Err(kind) => {
                return Outcome {
                    frames,
                    error: Some(kind),
                    mid_frame: false,
                }
            }
        }
    }
}

fuzz_target!(|input: &[u8]| {
    let [capacity_byte, chunk_seed, stream @ ..] = input else {
        return;
    };
    let capacity = MAX_FRAME_WIRE_LEN + 4 * usize::from(*capacity_byte);
    let mut decoder = TcpStreamDecoder::new(capacity);
    let mut chunk_state = u32::from(*chunk_seed) | 1;
    let mut fed = stream;
    let mut got = Outcome {
        frames: Vec::new(),
        error: None,
        mid_frame: false,
    };
    'feed: while !fed.is_empty() {
        // xorshift: chunk sizes 1..=97 bytes, reproducible from the seed byte.
        chunk_state ^= chunk_state << 13;
        chunk_state ^= chunk_state >> 17;
        chunk_state ^= chunk_state << 5;
        let chunk = (1 + chunk_state % 97) as usize;
        let free = decoder.unfilled();
        assert!(!free.is_empty(), "a drained decoder has room");
        let count = free.len().min(chunk).min(fed.len());
        free[..count].copy_from_slice(&fed[..count]);
        decoder.filled(count);
        fed = &fed[count..];
        loop {
            match decoder.next_frame() {
                Ok(Some(frame)) => got.frames.push(frame),
                Ok(None) => break,
                Err(kind) => {
                    got.error = Some(kind);
                    break 'feed;
                }
            }
        }
    }
    if got.error.is_none() {
        got.mid_frame = decoder.is_mid_frame();
        assert!(decoder.buffered_len() < MAX_FRAME_WIRE_LEN);
    }
    assert_eq!(got, reference(stream));
});
