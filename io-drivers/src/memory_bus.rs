//! [`MemoryBus`]: two connected in-process [`Bus`] ends, for tests and start-up checks
//! without a network. A frame sent on one end arrives at the other, in order;
//! [`Bus::recv_deadline`] waits on a condition variable until a frame comes or the deadline
//! passes. Receive filters apply as on the cannelloni transports (in user space).
//!
//! Each direction is a queue with room for [`MemoryBus::QUEUE_CAPACITY`] frames allocated
//! when the pair is made, so sending does not allocate until that many frames wait unread.
//! Frames sent after the other end was dropped are counted as sent and lost, like frames on
//! a bus without a listener.

use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Instant;

use crate::bus::{passes_filters, Bus, BusCounters, BusError, BusState, CanFilter};
use crate::frame::CanFrame;

/// The frames travelling one way.
#[derive(Default)]
struct Queue {
    frames: Mutex<VecDeque<CanFrame>>,
    arrived: Condvar,
}

impl Queue {
    fn lock(&self) -> MutexGuard<'_, VecDeque<CanFrame>> {
        // A test thread that panicked while holding the lock left a consistent queue
        // (push and pop do not panic midway): keep using it.
        self.frames
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

/// One end of an in-memory bus.
pub struct MemoryBus {
    outgoing: Arc<Queue>,
    incoming: Arc<Queue>,
    filters: Vec<CanFilter>,
    counters: BusCounters,
    name: String,
}

impl MemoryBus {
    /// Frames a direction holds without allocating.
    pub const QUEUE_CAPACITY: usize = 1024;

    /// Two ends of one bus: what one sends, the other receives.
    pub fn pair() -> (MemoryBus, MemoryBus) {
        let queue = || {
            Arc::new(Queue {
                frames: Mutex::new(VecDeque::with_capacity(Self::QUEUE_CAPACITY)),
                arrived: Condvar::new(),
            })
        };
        let (a_to_b, b_to_a) = (queue(), queue());
        let end = |outgoing: &Arc<Queue>, incoming: &Arc<Queue>, name: &str| MemoryBus {
            outgoing: Arc::clone(outgoing),
            incoming: Arc::clone(incoming),
            filters: Vec::new(),
            counters: BusCounters::default(),
            name: name.to_string(),
        };
        (
            end(&a_to_b, &b_to_a, "memory-a"),
            end(&b_to_a, &a_to_b, "memory-b"),
        )
    }

    /// Frames sent to this end and not yet received.
    pub fn pending(&self) -> usize {
        self.incoming.lock().len()
    }
}

impl Bus for MemoryBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        self.outgoing.lock().push_back(*frame);
        self.outgoing.arrived.notify_all();
        self.counters.tx_frames += 1;
        Ok(())
    }

    fn recv_deadline(&mut self, deadline: Instant) -> Result<Option<CanFrame>, BusError> {
        let mut frames = self.incoming.lock();
        loop {
            while let Some(frame) = frames.pop_front() {
                if passes_filters(&self.filters, &frame) {
                    self.counters.rx_frames += 1;
                    if frame.is_error() {
                        self.counters.rx_error_frames += 1;
                    }
                    return Ok(Some(frame));
                }
                self.counters.rx_filtered += 1;
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            frames = match self.incoming.arrived.wait_timeout(frames, deadline - now) {
                Ok((frames, _)) => frames,
                Err(poisoned) => poisoned.into_inner().0,
            };
        }
    }

    fn set_filters(&mut self, filters: &[CanFilter]) -> Result<(), BusError> {
        self.filters = filters.to_vec();
        Ok(())
    }

    fn bus_state(&self) -> BusState {
        BusState::Active
    }

    fn counters(&self) -> BusCounters {
        self.counters
    }

    fn name(&self) -> &str {
        &self.name
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;

    fn frame(id: u32) -> CanFrame {
        CanFrame::new_standard(id, &[id as u8]).unwrap()
    }

    #[test]
    fn frames_cross_in_order_and_only_to_the_other_end() {
        let (mut a, mut b) = MemoryBus::pair();
        a.send(&frame(1)).unwrap();
        a.send(&frame(2)).unwrap();
        b.send(&frame(3)).unwrap();
        assert_eq!(b.pending(), 2);
        assert_eq!(b.recv_deadline(Instant::now()).unwrap(), Some(frame(1)));
        assert_eq!(b.recv_deadline(Instant::now()).unwrap(), Some(frame(2)));
        assert_eq!(b.recv_deadline(Instant::now()).unwrap(), None);
        assert_eq!(a.recv_deadline(Instant::now()).unwrap(), Some(frame(3)));
        assert_eq!(a.counters().tx_frames, 2);
        assert_eq!(b.counters().rx_frames, 2);
    }

    #[test]
    fn recv_waits_for_a_frame_until_the_deadline() {
        let (mut a, mut b) = MemoryBus::pair();
        let start = Instant::now();
        assert_eq!(b.recv_timeout(Duration::from_millis(30)).unwrap(), None);
        assert!(start.elapsed() >= Duration::from_millis(30));
        let sender = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(20));
            a.send(&frame(7)).unwrap();
            a
        });
        let start = Instant::now();
        assert_eq!(
            b.recv_timeout(Duration::from_secs(5)).unwrap(),
            Some(frame(7))
        );
        assert!(
            start.elapsed() < Duration::from_secs(4),
            "woken by the send, not the deadline"
        );
        sender.join().unwrap();
    }

    #[test]
    fn filters_drop_frames_and_count_them() {
        let (mut a, mut b) = MemoryBus::pair();
        b.set_filters(&[CanFilter::standard(0x585)]).unwrap();
        a.send(&frame(0x181)).unwrap();
        a.send(&frame(0x585)).unwrap();
        assert_eq!(b.recv_deadline(Instant::now()).unwrap(), Some(frame(0x585)));
        assert_eq!(b.counters().rx_filtered, 1);
    }
}
