//! A host-stall watcher for the wall-clock tests: a thread that sleeps 1 ms at a time and
//! records how much later than asked it woke. A stall of the whole machine (a VM descheduled by
//! its host, CPU starvation) delays it as it delays the processes under test, so a test that
//! lost samples can tell a host stall (the watcher saw one as long as the loss) from a real
//! fault (it saw none), and rerun only the former.
//!
//! ```
//! let watcher = testkit::stall::Watcher::start();
//! std::thread::sleep(std::time::Duration::from_millis(20));
//! let longest_us = watcher.stop();
//! println!("longest host stall: {longest_us:.0} us");
//! ```

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The watcher's sleep: its resolution.
const TICK: Duration = Duration::from_millis(1);

/// The running watcher thread.
pub struct Watcher {
    stop: Arc<AtomicBool>,
    longest_ns: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
}

impl Watcher {
    /// Starts watching (a thread at normal priority: it sees a stall of the machine, and CPU
    /// starvation by other load, but not the real-time processes' own lateness).
    pub fn start() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let longest_ns = Arc::new(AtomicU64::new(0));
        let thread = {
            let (stop, longest_ns) = (Arc::clone(&stop), Arc::clone(&longest_ns));
            std::thread::Builder::new()
                .name("stall-watcher".into())
                .spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        let asked = Instant::now();
                        std::thread::sleep(TICK);
                        let late = asked.elapsed().saturating_sub(TICK).as_nanos() as u64;
                        longest_ns.fetch_max(late, Ordering::Relaxed);
                    }
                })
                .expect("start the stall watcher")
        };
        Self {
            stop,
            longest_ns,
            thread: Some(thread),
        }
    }

    /// The longest stall so far, us.
    pub fn longest_us(&self) -> f64 {
        self.longest_ns.load(Ordering::Relaxed) as f64 / 1e3
    }

    /// Stops the thread; returns the longest stall it saw, us.
    pub fn stop(mut self) -> f64 {
        self.halt();
        self.longest_us()
    }

    fn halt(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl Drop for Watcher {
    fn drop(&mut self) {
        self.halt();
    }
}
