//! Real-time setup and timing: mlockall, stack prefault, SCHED_FIFO, CPU affinity, absolute-deadline sleep, latency histograms.
