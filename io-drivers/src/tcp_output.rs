//! Writing cannelloni TCP frames without waiting (the caller may be a real-time loop): a frame
//! the socket takes only part of keeps its unsent end in a fixed buffer ([`PendingOutput`]),
//! which goes out first on the next write, so the byte stream stays whole and no call waits
//! for the peer. While an end is still pending, a new frame is dropped (and counted by the
//! caller) rather than queued: the stream never grows a backlog the loop would have to wait on.

use std::io::{ErrorKind, Write};

use crate::cannelloni::MAX_FRAME_WIRE_LEN;

/// The unsent end of one frame.
#[derive(Debug, Clone)]
pub struct PendingOutput {
    bytes: [u8; MAX_FRAME_WIRE_LEN],
    start: usize,
    end: usize,
}

impl Default for PendingOutput {
    fn default() -> Self {
        Self {
            bytes: [0; MAX_FRAME_WIRE_LEN],
            start: 0,
            end: 0,
        }
    }
}

/// What became of a frame given to [`PendingOutput::write_frame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Written {
    /// All of it went out, or its end is pending and goes out before anything else.
    Sent,
    /// Not a byte of it went out (a previous frame's end still pending, or the socket full):
    /// dropped, the stream whole.
    Dropped,
}

impl PendingOutput {
    /// Nothing pending.
    pub fn is_empty(&self) -> bool {
        self.start == self.end
    }

    /// Writes the pending end as far as `stream` takes it now; `Ok(true)` when nothing is left.
    /// An error means the stream is broken.
    pub fn flush(&mut self, stream: &mut impl Write) -> std::io::Result<bool> {
        while self.start < self.end {
            match stream.write(&self.bytes[self.start..self.end]) {
                // kind-only errors: nothing allocated on the caller's thread
                Ok(0) => return Err(std::io::Error::from(ErrorKind::WriteZero)),
                Ok(n) => self.start += n,
                Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(false),
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        self.start = 0;
        self.end = 0;
        Ok(true)
    }

    /// Writes one frame's wire bytes (at most [`MAX_FRAME_WIRE_LEN`]) to a non-blocking
    /// `stream` without waiting: the pending end of the last frame first, then this frame, whose
    /// unsent end is kept if the socket takes only part of it.
    pub fn write_frame(
        &mut self,
        stream: &mut impl Write,
        frame: &[u8],
    ) -> std::io::Result<Written> {
        debug_assert!(frame.len() <= MAX_FRAME_WIRE_LEN);
        if !self.flush(stream)? {
            return Ok(Written::Dropped);
        }
        let mut written = 0;
        while written < frame.len() {
            match stream.write(&frame[written..]) {
                Ok(0) => return Err(std::io::Error::from(ErrorKind::WriteZero)),
                Ok(n) => written += n,
                Err(e) if e.kind() == ErrorKind::WouldBlock => {
                    if written == 0 {
                        return Ok(Written::Dropped);
                    }
                    let rest = &frame[written..];
                    self.bytes[..rest.len()].copy_from_slice(rest);
                    self.start = 0;
                    self.end = rest.len();
                    return Ok(Written::Sent);
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(Written::Sent)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A socket that takes `room` more bytes, then would block.
    struct Socket {
        taken: Vec<u8>,
        room: usize,
    }

    impl Write for Socket {
        fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
            if self.room == 0 {
                return Err(ErrorKind::WouldBlock.into());
            }
            let n = bytes.len().min(self.room);
            self.taken.extend_from_slice(&bytes[..n]);
            self.room -= n;
            Ok(n)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_frame_taken_in_part_is_finished_before_the_next_and_nothing_waits() {
        let mut socket = Socket {
            taken: Vec::new(),
            room: 3,
        };
        let mut pending = PendingOutput::default();
        let first = [1u8, 2, 3, 4, 5];
        let second = [6u8, 7];
        assert_eq!(
            pending.write_frame(&mut socket, &first).unwrap(),
            Written::Sent
        );
        assert!(!pending.is_empty());
        // the socket is still full: the second frame is dropped, the first's end kept
        assert_eq!(
            pending.write_frame(&mut socket, &second).unwrap(),
            Written::Dropped
        );
        socket.room = 10;
        assert_eq!(
            pending.write_frame(&mut socket, &second).unwrap(),
            Written::Sent
        );
        assert!(pending.is_empty());
        // the stream is whole: the first frame complete, then the second, nothing else
        assert_eq!(socket.taken, [1, 2, 3, 4, 5, 6, 7]);
    }

    #[test]
    fn a_full_socket_drops_the_frame_whole() {
        let mut socket = Socket {
            taken: Vec::new(),
            room: 0,
        };
        let mut pending = PendingOutput::default();
        assert_eq!(
            pending.write_frame(&mut socket, &[9, 9]).unwrap(),
            Written::Dropped
        );
        assert!(pending.is_empty());
        assert!(socket.taken.is_empty());
    }
}
