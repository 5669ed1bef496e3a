//! A host-stall watcher for the wall-clock tests: a thread that sleeps 1 ms at a time and
//! records how much later than asked it woke, plus the hypervisor's steal time from
//! `/proc/stat`. A stall of the whole machine (a VM descheduled by its host, CPU starvation)
//! delays it as it delays the processes under test, so a test that lost samples can tell a
//! host stall (the watcher saw one as long as the loss, or a host starved throughout) from a
//! real fault (it saw neither), and rerun only the former.
//!
//! Two kinds of host trouble are told apart:
//! - one long stall: [`HostLoad::longest_us`], the longest wake-up delay the watcher saw;
//! - a starved host: many short stalls that add up. [`HostLoad::starved`] is true when the
//!   hypervisor stole at least [`STARVED_STEAL_SHARE`] of the machine's CPU time (steal is
//!   time the guest wanted to run and could not: no code under test causes it), or the watcher
//!   spent at least [`STARVED_LATE_SHARE`] of the wall time waiting past a whole tick.
//!
//! ```
//! let watcher = testkit::stall::Watcher::start();
//! std::thread::sleep(std::time::Duration::from_millis(20));
//! let host = watcher.stop_load();
//! println!("{host}");
//! assert!(host.explains(f64::MAX) == host.starved());
//! ```

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The watcher's sleep: its resolution.
const TICK: Duration = Duration::from_millis(1);

/// Share of the machine's CPU time stolen by the hypervisor at which the host counts as
/// starved: at 2 %, a 2-vCPU guest loses on average 40 us of each 1 ms period, in practice a
/// few whole periods in every hundred.
pub const STARVED_STEAL_SHARE: f64 = 0.02;

/// Share of the wall time the watcher spent waiting past a whole tick (1 ms late or more) at
/// which the host counts as starved. An idle machine shows about 0.
pub const STARVED_LATE_SHARE: f64 = 0.05;

/// What the watcher saw over its run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HostLoad {
    /// The longest wake-up delay past the asked tick [us].
    pub longest_us: f64,
    /// Sum of the delays past one whole tick, i.e. the time the watcher could not run [us].
    pub late_us: f64,
    /// Wall time watched [us].
    pub wall_us: f64,
    /// Share of all CPUs' time the hypervisor stole meanwhile (`/proc/stat` steal), when the
    /// kernel reports it.
    pub steal_share: Option<f64>,
}

impl HostLoad {
    /// Share of the wall time the watcher could not run.
    pub fn late_share(&self) -> f64 {
        if self.wall_us > 0.0 {
            self.late_us / self.wall_us
        } else {
            0.0
        }
    }

    /// True when the host was starved over the run (see the module docs): a wall-clock verdict
    /// taken on it says more about the host than about the code.
    pub fn starved(&self) -> bool {
        self.steal_share.unwrap_or(0.0) >= STARVED_STEAL_SHARE
            || self.late_share() >= STARVED_LATE_SHARE
    }

    /// True when the host explains a loss that needs one stall of `stall_us`: the watcher saw
    /// one that long, or the host was starved throughout.
    pub fn explains(&self, stall_us: f64) -> bool {
        self.longest_us >= stall_us || self.starved()
    }
}

impl std::fmt::Display for HostLoad {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "longest host stall {:.0} us, watcher late {:.1} % of {:.1} s",
            self.longest_us,
            100.0 * self.late_share(),
            self.wall_us / 1e6
        )?;
        match self.steal_share {
            Some(share) => write!(f, ", hypervisor steal {:.1} %", 100.0 * share)?,
            None => write!(f, ", no steal figure")?,
        }
        if self.starved() {
            write!(f, " (host starved)")?;
        }
        Ok(())
    }
}

/// The `cpu` line of `/proc/stat`: (steal, all) jiffies, summed over the CPUs.
fn cpu_jiffies() -> Option<(u64, u64)> {
    let text = std::fs::read_to_string("/proc/stat").ok()?;
    parse_cpu_line(text.lines().next()?)
}

/// Parses `cpu  user nice system idle iowait irq softirq steal ...` into (steal, the sum of
/// the first eight fields); `guest` time is already counted in `user`.
fn parse_cpu_line(line: &str) -> Option<(u64, u64)> {
    let mut fields = line.split_whitespace();
    if fields.next()? != "cpu" {
        return None;
    }
    let values: Vec<u64> = fields
        .take(8)
        .map(|v| v.parse().ok())
        .collect::<Option<_>>()?;
    if values.len() < 8 {
        return None;
    }
    Some((values[7], values.iter().sum()))
}

/// The running watcher thread.
pub struct Watcher {
    stop: Arc<AtomicBool>,
    longest_ns: Arc<AtomicU64>,
    late_ns: Arc<AtomicU64>,
    started: Instant,
    jiffies_at_start: Option<(u64, u64)>,
    thread: Option<JoinHandle<()>>,
}

impl Watcher {
    /// Starts watching (a thread at normal priority: it sees a stall of the machine, and CPU
    /// starvation by other load, but not the real-time processes' own lateness).
    pub fn start() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let longest_ns = Arc::new(AtomicU64::new(0));
        let late_ns = Arc::new(AtomicU64::new(0));
        let thread = {
            let (stop, longest_ns, late_ns) = (
                Arc::clone(&stop),
                Arc::clone(&longest_ns),
                Arc::clone(&late_ns),
            );
            std::thread::Builder::new()
                .name("stall-watcher".into())
                .spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        let asked = Instant::now();
                        std::thread::sleep(TICK);
                        let late = asked.elapsed().saturating_sub(TICK);
                        longest_ns.fetch_max(late.as_nanos() as u64, Ordering::Relaxed);
                        let past_a_tick = late.saturating_sub(TICK).as_nanos() as u64;
                        late_ns.fetch_add(past_a_tick, Ordering::Relaxed);
                    }
                })
                .expect("start the stall watcher")
        };
        Self {
            stop,
            longest_ns,
            late_ns,
            started: Instant::now(),
            jiffies_at_start: cpu_jiffies(),
            thread: Some(thread),
        }
    }

    /// The longest stall so far, us.
    pub fn longest_us(&self) -> f64 {
        self.longest_ns.load(Ordering::Relaxed) as f64 / 1e3
    }

    /// Stops the thread; returns the longest stall it saw, us.
    pub fn stop(self) -> f64 {
        self.stop_load().longest_us
    }

    /// Stops the thread; returns all it saw.
    pub fn stop_load(mut self) -> HostLoad {
        self.halt();
        let steal_share = match (self.jiffies_at_start, cpu_jiffies()) {
            (Some((steal0, all0)), Some((steal1, all1))) if all1 > all0 => {
                Some(steal1.saturating_sub(steal0) as f64 / (all1 - all0) as f64)
            }
            _ => None,
        };
        HostLoad {
            longest_us: self.longest_us(),
            late_us: self.late_ns.load(Ordering::Relaxed) as f64 / 1e3,
            wall_us: self.started.elapsed().as_secs_f64() * 1e6,
            steal_share,
        }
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

/// The verdict of a wall-clock test's last attempt whose failure the host explains: the
/// failure is not taken as the code's (the test is noted as skipped, with the problem and
/// what the watcher saw, in the run's report) when the host was starved over that attempt,
/// which no code under test causes; otherwise it panics with both.
pub fn last_attempt_failed(test: &str, problem: &str, host: &HostLoad) {
    if host.starved() {
        crate::report::skip(
            test,
            &format!("no verdict: the host was starved over the last attempt (the earlier ones are noted as reruns): {problem}; {host}"),
        );
    } else {
        panic!("{problem} ({host})");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cpu_line_gives_steal_and_the_sum_of_the_first_eight_fields() {
        let line = "cpu  2919983 875892 605034 659507 31436 0 12773 55413 7 9";
        assert_eq!(
            parse_cpu_line(line),
            Some((
                55413,
                2919983 + 875892 + 605034 + 659507 + 31436 + 12773 + 55413
            ))
        );
        assert_eq!(parse_cpu_line("cpu0 1 2 3 4 5 6 7 8"), None);
        assert_eq!(parse_cpu_line("cpu 1 2 3"), None);
    }

    fn load(longest_us: f64, late_us: f64, steal_share: Option<f64>) -> HostLoad {
        HostLoad {
            longest_us,
            late_us,
            wall_us: 1e6,
            steal_share,
        }
    }

    #[test]
    fn a_host_is_starved_by_steal_or_by_the_watchers_lost_time_and_not_otherwise() {
        assert!(!load(900.0, 0.0, Some(0.0)).starved());
        assert!(!load(900.0, 49_000.0, Some(0.019)).starved());
        assert!(load(900.0, 0.0, Some(0.02)).starved());
        assert!(load(900.0, 50_000.0, None).starved());
        assert!(load(20_000.0, 0.0, None).explains(20_000.0));
        assert!(!load(19_999.0, 0.0, None).explains(20_000.0));
        assert!(load(1.0, 0.0, Some(0.3)).explains(20_000.0));
    }

    #[test]
    #[should_panic(expected = "regressed")]
    fn a_last_failure_on_a_quiet_host_stands() {
        last_attempt_failed("t", "regressed", &load(10.0, 0.0, Some(0.0)));
    }
}
