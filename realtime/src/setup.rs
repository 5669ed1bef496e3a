//! Applying an [`RtConfig`] to the calling thread: mlockall, stack prefault, SCHED_FIFO
//! and CPU affinity, each step logged. Call [`apply`] from the real-time thread itself
//! (scheduling policy and affinity are per thread; memory locking is per process).

use std::hint::black_box;

use serde::Serialize;
use thread_priority::{
    RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
};

use crate::config::{RtConfig, RtConfigError};

/// What [`apply`] achieved. `realtime` is the one flag to show in diagnostics.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RtReport {
    /// True when every requested step succeeded (memory locked if asked, SCHED_FIFO set,
    /// affinity set if asked).
    pub realtime: bool,
    /// All pages locked in RAM (`mlockall(MCL_CURRENT | MCL_FUTURE)` succeeded).
    pub memory_locked: bool,
    /// Bytes of stack touched before the loop.
    pub stack_prefaulted_bytes: usize,
    /// The SCHED_FIFO priority now in force, or `None` when the OS refused it.
    pub sched_fifo_priority: Option<u8>,
    /// A 0 us request is held on `/dev/cpu_dma_latency` (until the process exits).
    pub cpu_dma_latency_held: bool,
    /// The CPUs the thread is pinned to, or `None` when not pinned (not asked, or refused).
    pub cpu_affinity: Option<Vec<usize>>,
    /// One line per refused step, saying what the OS said and what to change.
    pub warnings: Vec<String>,
}

/// Why [`apply`] failed.
#[derive(Debug, thiserror::Error)]
pub enum RtSetupError {
    /// The config itself is invalid.
    #[error("invalid real-time config: {0}")]
    InvalidConfig(#[from] RtConfigError),
    /// A step was refused and the config says `require_realtime = true`.
    #[error("real-time setup refused and require_realtime = true: {0}")]
    Refused(String),
}

/// Applies `config` to the calling thread, in this order: lock memory, prefault the stack,
/// SCHED_FIFO at `priority`, hold `/dev/cpu_dma_latency` at 0 us, CPU affinity. A refused step logs a loud warning and clears
/// `RtReport::realtime`, or returns [`RtSetupError::Refused`] when `require_realtime` is set.
pub fn apply(config: &RtConfig) -> Result<RtReport, RtSetupError> {
    config.validate()?;
    let mut report = RtReport {
        realtime: true,
        memory_locked: false,
        stack_prefaulted_bytes: 0,
        sched_fifo_priority: None,
        cpu_dma_latency_held: false,
        cpu_affinity: None,
        warnings: Vec::new(),
    };
    let refuse = |report: &mut RtReport, warning: String| -> Result<(), RtSetupError> {
        tracing::warn!("REAL-TIME SETUP REFUSED: {warning}");
        report.realtime = false;
        report.warnings.push(warning.clone());
        if config.require_realtime {
            Err(RtSetupError::Refused(warning))
        } else {
            Ok(())
        }
    };

    if config.lock_memory {
        match lock_all_memory() {
            Ok(()) => {
                report.memory_locked = true;
                tracing::info!("rt setup: mlockall(MCL_CURRENT | MCL_FUTURE) ok");
            }
            Err(error) => refuse(
                &mut report,
                format!(
                    "mlockall(MCL_CURRENT | MCL_FUTURE) failed: {error} \
                     (raise RLIMIT_MEMLOCK, e.g. LimitMEMLOCK=infinity, or run with CAP_IPC_LOCK)"
                ),
            )?,
        }
    } else {
        tracing::info!("rt setup: memory locking not requested (lock_memory = false)");
    }

    if config.prefault_stack_bytes > 0 {
        prefault_stack(config.prefault_stack_bytes);
        report.stack_prefaulted_bytes = config.prefault_stack_bytes;
        tracing::info!(
            "rt setup: prefaulted {} bytes of stack",
            config.prefault_stack_bytes
        );
    }

    match set_sched_fifo(config.priority) {
        Ok(()) => {
            report.sched_fifo_priority = Some(config.priority);
            tracing::info!("rt setup: SCHED_FIFO priority {} ok", config.priority);
        }
        Err(error) => refuse(
            &mut report,
            format!(
                "SCHED_FIFO priority {} refused: {error} (needs CAP_SYS_NICE or \
                 RLIMIT_RTPRIO >= {}, e.g. LimitRTPRIO={} in the systemd unit); \
                 running at normal priority",
                config.priority, config.priority, config.priority
            ),
        )?,
    }

    if config.hold_cpu_dma_latency {
        match hold_zero_cpu_dma_latency() {
            Ok(()) => {
                report.cpu_dma_latency_held = true;
                tracing::info!("rt setup: /dev/cpu_dma_latency held at 0 us");
            }
            Err(error) => tracing::warn!(
                "rt setup: cannot hold /dev/cpu_dma_latency at 0 us ({error}); idle CPUs may \
                 enter deep C-states and add their exit latency to wake-ups"
            ),
        }
    }

    if config.cpu_affinity.is_empty() {
        tracing::info!("rt setup: no CPU affinity requested (cpu_affinity = [])");
    } else {
        match set_cpu_affinity(&config.cpu_affinity) {
            Ok(()) => {
                report.cpu_affinity = Some(config.cpu_affinity.clone());
                tracing::info!("rt setup: pinned to CPUs {:?}", config.cpu_affinity);
            }
            Err(error) => refuse(
                &mut report,
                format!(
                    "CPU affinity {:?} refused: {error} (are these CPUs online and in this \
                     process's cpuset?)",
                    config.cpu_affinity
                ),
            )?,
        }
    }

    if report.realtime {
        tracing::info!("rt setup: complete, running real-time");
    } else {
        tracing::warn!(
            "RUNNING WITHOUT REAL-TIME GUARANTEES ({} step(s) refused); timing figures \
             from this run do not describe a real-time system",
            report.warnings.len()
        );
    }
    Ok(report)
}

/// The open `/dev/cpu_dma_latency`: the PM QoS request lasts as long as the file is open, so it
/// is kept here until the process exits.
static CPU_DMA_LATENCY: std::sync::OnceLock<std::fs::File> = std::sync::OnceLock::new();

/// Writes a 0 us request (a binary s32, as cyclictest writes it) to `/dev/cpu_dma_latency` and
/// keeps the file open. A second call finds the request already held.
fn hold_zero_cpu_dma_latency() -> std::io::Result<()> {
    use std::io::Write;
    if CPU_DMA_LATENCY.get().is_some() {
        return Ok(());
    }
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")?;
    file.write_all(&0i32.to_ne_bytes())?;
    // Another thread may have won the race; its request is as good as ours.
    let _ = CPU_DMA_LATENCY.set(file);
    Ok(())
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`; on glibc also stops `malloc` from giving memory
/// back to the OS or using fresh `mmap`s, so a freed and reused block never faults again, and
/// from creating more arenas: each per-thread arena reserves 64 MiB of address space, which
/// VmLck counts once memory is locked (arenas created before this call remain: binaries call
/// [`limit_malloc_arenas`] first thing in `main`, see docs/performance.md).
fn lock_all_memory() -> std::io::Result<()> {
    // SAFETY: plain syscall wrappers without pointers.
    let locked = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if locked != 0 {
        return Err(std::io::Error::last_os_error());
    }
    #[cfg(target_env = "gnu")]
    // SAFETY: mallopt only changes allocator tunables.
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, -1);
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_ARENA_MAX, 1);
    }
    Ok(())
}

/// One glibc malloc arena for the whole process: call first thing in `main`, before any
/// thread exists. Every thread that allocates otherwise gets its own arena with a 64 MiB
/// PROT_NONE reserve, which `mlockall` counts in VmLck (pneumad: 154.8 MiB VmLck with its
/// default config, 26.8 MiB with one arena; docs/performance.md). The same as
/// `MALLOC_ARENA_MAX=1` in the environment. The RT thread does not allocate after start-up,
/// so it never takes the arena's lock. No effect outside glibc.
pub fn limit_malloc_arenas() {
    #[cfg(target_env = "gnu")]
    // SAFETY: mallopt only changes allocator tunables.
    unsafe {
        libc::mallopt(libc::M_ARENA_MAX, 1);
    }
}

/// Size of one stack frame's buffer in [`prefault_stack`].
const PREFAULT_CHUNK_BYTES: usize = 16 * 1024;

/// Touches `bytes` of the calling thread's stack (rounded up to 16 KiB chunks), one write per
/// 4 KiB page, so those pages are mapped (and locked, after mlockall) before the loop.
pub fn prefault_stack(bytes: usize) {
    let chunks = bytes.div_ceil(PREFAULT_CHUNK_BYTES);
    touch_stack_chunks(chunks);
}

#[inline(never)]
fn touch_stack_chunks(remaining_chunks: usize) -> u8 {
    if remaining_chunks == 0 {
        return 0;
    }
    let mut buffer = [0u8; PREFAULT_CHUNK_BYTES];
    for page in (0..PREFAULT_CHUNK_BYTES).step_by(4096) {
        buffer[page] = remaining_chunks as u8;
    }
    // black_box keeps the buffer (and so the recursion's frames) from being optimized away.
    let below = touch_stack_chunks(black_box(remaining_chunks - 1));
    black_box(&buffer)[0].wrapping_add(below)
}

/// SCHED_FIFO at `priority` for the calling thread, through the `thread-priority` crate.
fn set_sched_fifo(priority: u8) -> Result<(), String> {
    let value = ThreadPriorityValue::try_from(priority).map_err(|reason| reason.to_string())?;
    thread_priority::set_thread_priority_and_policy(
        thread_priority::thread_native_id(),
        ThreadPriority::Crossplatform(value),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    )
    .map_err(|error| match error {
        thread_priority::Error::OS(code) => std::io::Error::from_raw_os_error(code).to_string(),
        other => format!("{other:?}"),
    })
}

/// Pins the calling thread to `cpus` with `sched_setaffinity`.
fn set_cpu_affinity(cpus: &[usize]) -> std::io::Result<()> {
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET only write inside it, and the indices
    // were validated against CPU_SETSIZE by RtConfig::validate.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_ZERO(&mut set);
        for &cpu in cpus {
            libc::CPU_SET(cpu, &mut set);
        }
        if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// The calling thread's scheduling policy and priority as the kernel reports them
/// (`(libc::SCHED_FIFO, 80)` after a successful [`apply`]).
pub fn current_sched_policy_and_priority() -> (i32, i32) {
    // SAFETY: sched_getscheduler/sched_getparam on the calling thread (pid 0) with a valid
    // out-pointer.
    unsafe {
        let policy = libc::sched_getscheduler(0);
        let mut param: libc::sched_param = std::mem::zeroed();
        libc::sched_getparam(0, &mut param);
        (policy, param.sched_priority)
    }
}

/// The CPUs the calling thread may run on, as the kernel reports them.
pub fn current_cpu_affinity() -> Vec<usize> {
    // SAFETY: sched_getaffinity writes into a zeroed cpu_set_t of the size passed.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..=crate::config::MAX_CPU_INDEX)
            .filter(|&cpu| libc::CPU_ISSET(cpu, &set))
            .collect()
    }
}
