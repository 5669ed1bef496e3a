//! `RtConfig`: what real-time setup a thread asks for, as it appears in a config file
//! (a `[realtime]` table in TOML, for instance), with validation that names the key.

use serde::{Deserialize, Serialize};

/// Highest CPU index accepted in `cpu_affinity` (glibc's `CPU_SETSIZE` is 1024).
pub const MAX_CPU_INDEX: usize = 1023;

/// Largest stack prefault accepted, in bytes (64 MiB). The thread's stack must be at least
/// this big; the main thread's default stack is 8 MiB, a spawned thread's is what its builder sets.
pub const MAX_PREFAULT_STACK_BYTES: usize = 64 * 1024 * 1024;

/// The real-time setup a thread asks for. Every key has a default (see [`RtConfig::default`]),
/// so an empty table is valid.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RtConfig {
    /// SCHED_FIFO priority, 1 (lowest) ..= 99 (highest). Default 80: above the kernel's
    /// threaded IRQ handlers (50) on PREEMPT_RT, below the watchdog/migration threads (99).
    pub priority: u8,
    /// CPUs the thread may run on (indices as in /proc/cpuinfo). Empty: no pinning (default).
    pub cpu_affinity: Vec<usize>,
    /// Lock all current and future pages in RAM (`mlockall(MCL_CURRENT | MCL_FUTURE)`),
    /// so the loop never takes a page fault to disk. Default true.
    pub lock_memory: bool,
    /// Bytes of stack to touch once at setup (so those pages are resident before the loop).
    /// Default 256 KiB; 0 disables. At most [`MAX_PREFAULT_STACK_BYTES`].
    pub prefault_stack_bytes: usize,
    /// Hold a PM QoS request of 0 us on `/dev/cpu_dma_latency` for the life of the process, as
    /// cyclictest does, so idle CPUs stay out of deep C-states (their exit latency adds to every
    /// wake-up). Needs root (the device is mode 0600); refusal is a warning only. Default true.
    pub hold_cpu_dma_latency: bool,
    /// When true, any refused step (no CAP_SYS_NICE, RLIMIT_RTPRIO or RLIMIT_MEMLOCK too low)
    /// is an error; when false (default) the thread runs on with a loud warning and
    /// `RtReport::realtime == false`.
    pub require_realtime: bool,
}

impl Default for RtConfig {
    fn default() -> Self {
        RtConfig {
            priority: 80,
            cpu_affinity: Vec::new(),
            lock_memory: true,
            prefault_stack_bytes: 256 * 1024,
            hold_cpu_dma_latency: true,
            require_realtime: false,
        }
    }
}

/// One problem in an [`RtConfig`], naming the key it is about.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct RtConfigError {
    /// The key, as written in the config table (`priority`, `cpu_affinity`, ...).
    pub key: &'static str,
    /// What is wrong with its value.
    pub reason: String,
}

impl RtConfig {
    /// Every problem of this config, one per offending key (empty when valid).
    pub fn problems(&self) -> Vec<RtConfigError> {
        let mut problems = Vec::new();
        if !(1..=99).contains(&self.priority) {
            problems.push(RtConfigError {
                key: "priority",
                reason: format!("{} is outside the SCHED_FIFO range 1..=99", self.priority),
            });
        }
        for (position, &cpu) in self.cpu_affinity.iter().enumerate() {
            if cpu > MAX_CPU_INDEX {
                problems.push(RtConfigError {
                    key: "cpu_affinity",
                    reason: format!("CPU {cpu} is above the largest CPU index {MAX_CPU_INDEX}"),
                });
            }
            if self.cpu_affinity[..position].contains(&cpu) {
                problems.push(RtConfigError {
                    key: "cpu_affinity",
                    reason: format!("CPU {cpu} is listed twice"),
                });
            }
        }
        if self.prefault_stack_bytes > MAX_PREFAULT_STACK_BYTES {
            problems.push(RtConfigError {
                key: "prefault_stack_bytes",
                reason: format!(
                    "{} bytes is above the limit of {MAX_PREFAULT_STACK_BYTES} bytes",
                    self.prefault_stack_bytes
                ),
            });
        }
        problems
    }

    /// `Ok` when valid, otherwise the first problem (see [`RtConfig::problems`] for all).
    pub fn validate(&self) -> Result<(), RtConfigError> {
        match self.problems().into_iter().next() {
            Some(problem) => Err(problem),
            None => Ok(()),
        }
    }
}
