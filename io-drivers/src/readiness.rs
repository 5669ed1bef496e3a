//! Waiting for a socket to become ready until an exact deadline: the one wait every transport's
//! `recv_deadline` (and the cannelloni TCP send) uses.
//!
//! The wait is `ppoll(2)` with a timeout computed from the [`Instant`] deadline to the
//! nanosecond (`poll(2)` takes milliseconds, so a 300 us in-cycle deadline would become 1 ms).
//! `Instant` is `CLOCK_MONOTONIC`, the clock `ppoll` measures its timeout on. A wait interrupted
//! by a signal (`EINTR`) recomputes the remaining time and waits again; a deadline in the past
//! polls once without waiting. The wait never returns "not ready" before the deadline; how late
//! it returns after it is the kernel's wake-up latency plus the thread's timer slack (50 us by
//! default for `SCHED_OTHER` threads, none for real-time ones; see `PR_SET_TIMERSLACK`).
//! No allocation.

use std::io;
use std::os::fd::{AsFd, AsRawFd};
use std::time::{Duration, Instant};

/// What to wait for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interest {
    /// Data to read (or a peer to accept, or a hang-up/error to collect by reading).
    Readable,
    /// Room to write (or an error to collect by writing).
    Writable,
}

impl Interest {
    fn events(self) -> libc::c_short {
        match self {
            Interest::Readable => libc::POLLIN,
            Interest::Writable => libc::POLLOUT,
        }
    }
}

/// The `timespec` of a remaining wait (saturating at `time_t::MAX` seconds).
fn timespec_of(remaining: Duration) -> libc::timespec {
    libc::timespec {
        tv_sec: libc::time_t::try_from(remaining.as_secs()).unwrap_or(libc::time_t::MAX),
        // Below 10^9, fits every `c_long`.
        tv_nsec: remaining.subsec_nanos() as libc::c_long,
    }
}

/// Waits until `fd` is ready for `interest` or `deadline` passes; `Ok(true)` if it is ready
/// (including a hang-up or an error condition, which the next read or write reports),
/// `Ok(false)` once the deadline has passed. A deadline in the past polls once.
pub fn wait(fd: impl AsFd, interest: Interest, deadline: Instant) -> io::Result<bool> {
    let raw_fd = fd.as_fd().as_raw_fd();
    loop {
        let remaining = deadline.saturating_duration_since(Instant::now());
        let timeout = timespec_of(remaining);
        let mut poll_fd = libc::pollfd {
            fd: raw_fd,
            events: interest.events(),
            revents: 0,
        };
        // SAFETY: one valid pollfd, count 1, a valid timespec, no signal mask (as poll(2)).
        let ready = unsafe { libc::ppoll(&mut poll_fd, 1, &timeout, std::ptr::null()) };
        if ready < 0 {
            let error = io::Error::last_os_error();
            if error.kind() == io::ErrorKind::Interrupted {
                continue;
            }
            return Err(error);
        }
        if ready > 0 {
            return Ok(true);
        }
        // The kernel does not wake a timed wait early, but a deadline is only "passed" when the
        // clock says so: wait again for whatever remains.
        if Instant::now() >= deadline {
            return Ok(false);
        }
    }
}

/// [`wait`] for [`Interest::Readable`].
pub fn wait_readable(fd: impl AsFd, deadline: Instant) -> io::Result<bool> {
    wait(fd, Interest::Readable, deadline)
}

/// [`wait`] for [`Interest::Writable`].
pub fn wait_writable(fd: impl AsFd, deadline: Instant) -> io::Result<bool> {
    wait(fd, Interest::Writable, deadline)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::UdpSocket;

    fn socket_pair() -> (UdpSocket, UdpSocket) {
        let a = UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = UdpSocket::bind("127.0.0.1:0").unwrap();
        a.connect(b.local_addr().unwrap()).unwrap();
        (a, b)
    }

    #[test]
    fn timespec_keeps_nanoseconds_and_saturates() {
        let ts = timespec_of(Duration::new(3, 300_001));
        assert_eq!((ts.tv_sec, ts.tv_nsec), (3, 300_001));
        let ts = timespec_of(Duration::MAX);
        assert_eq!(ts.tv_sec, libc::time_t::MAX);
    }

    #[test]
    fn nothing_to_read_returns_false_not_before_the_deadline() {
        let (_a, b) = socket_pair();
        for wait_us in [0u64, 50, 300, 1500] {
            let deadline = Instant::now() + Duration::from_micros(wait_us);
            assert!(!wait_readable(&b, deadline).unwrap());
            let now = Instant::now();
            assert!(now >= deadline, "returned before the {wait_us} us deadline");
            println!(
                "{wait_us} us wait: {:.1} us late",
                (now - deadline).as_secs_f64() * 1e6
            );
        }
    }

    #[test]
    fn a_past_deadline_polls_once() {
        let (a, b) = socket_pair();
        let past = Instant::now() - Duration::from_millis(5);
        assert!(!wait_readable(&b, past).unwrap());
        a.send(&[1]).unwrap();
        // Loopback delivers synchronously: the datagram is queued when send returns.
        assert!(wait_readable(&b, past).unwrap());
        assert!(wait_writable(&a, past).unwrap());
    }
}
