//! pneuma-logger-bench: the shm and MCAP figures of docs/performance.md, measured on this machine.
//!
//! - `latency`: state publish -> receive latency over iceoryx2 (publisher thread at --rate-hz
//!   with its own node, a spinning subscriber with another node), p50/p99/max.
//! - `sink`: the logger's write path alone (JSON + MCAP + zstd), samples per second.
//! - `max-rate`: the real recorder (`record`, in a thread with its own node) against a publisher
//!   sending bursts once per millisecond at increasing rates; the highest rate recorded without
//!   a gap is the logger's maximum sustained rate.
//! - `shm-anchor`: pneuma's state path and iceoryx2's plain publish-subscribe round trip side
//!   by side ([`shm_anchor`]).

mod shm_anchor;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::{Parser, Subcommand};
use pneuma_logger::mcap_sink::{ChannelKind, ChunkCompression, McapSink, SinkOptions};
use pneuma_logger::record::{record, LatencyHistogram, RecordOptions};
use shm_schema::monotonic_now_ns;
use shm_schema::{AxisName, ClientNode, ShmNode, ShmNodeOptions, StateSample};

#[derive(Debug, Parser)]
#[command(
    name = "pneuma-logger-bench",
    version,
    about = "Benchmarks of the shm transport and the logger"
)]
struct Args {
    #[command(subcommand)]
    bench: Bench,
}

#[derive(Debug, Subcommand)]
enum Bench {
    /// Publish -> receive latency of state samples.
    Latency {
        /// Samples to measure.
        #[arg(long, default_value_t = 5000)]
        samples: u64,
        /// Publishing rate [Hz].
        #[arg(long, default_value_t = 1000.0)]
        rate_hz: f64,
    },
    /// Throughput of the MCAP write path.
    Sink {
        /// Samples to write.
        #[arg(long, default_value_t = 200_000)]
        samples: u64,
        /// Chunk compression.
        #[arg(long, value_enum, default_value = "zstd")]
        compression: ChunkCompression,
    },
    /// Highest publishing rate the recorder keeps up with (no gaps).
    MaxRate {
        /// Rates to try [Hz].
        #[arg(
            long,
            value_delimiter = ',',
            default_value = "1000,10000,50000,100000,200000"
        )]
        rates: Vec<f64>,
        /// Seconds per rate.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
    },
    /// pneuma's state path against iceoryx2's plain publish-subscribe, side by side.
    ShmAnchor {
        /// Round trips timed per path and repeat.
        #[arg(long, default_value_t = 20_000)]
        round_trips: usize,
        /// Round trips before the timed ones.
        #[arg(long, default_value_t = 1000)]
        warm_up: usize,
        /// Runs of the three paths, in turn (iceoryx2 ipc, ipc_threadsafe, pneuma, ipc, ...).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// How the receiving sides wait: spin (iceoryx2's benchmark) or poll.
        #[arg(long, value_enum, default_value = "spin")]
        wait: shm_anchor::Wait,
        /// Sleep between receives when polling [us].
        #[arg(long, default_value_t = 1000)]
        poll_us: u64,
    },
}

fn axis(tag: &str) -> anyhow::Result<AxisName> {
    AxisName::new(&format!("bench{}-{tag}", std::process::id())).context("axis name")
}

fn latency(samples: u64, rate_hz: f64) -> anyhow::Result<()> {
    let axis = axis("lat")?;
    let mut daemon = ShmNode::create(&axis, &ShmNodeOptions::default())?;
    let client = ClientNode::new(&axis, "bench")?;
    let subscriber = client.open_state(4096)?;
    let done = Arc::new(AtomicBool::new(false));
    let receiver_done = done.clone();
    let receiver = std::thread::spawn(move || {
        let mut histogram = LatencyHistogram::default();
        let mut received = 0u64;
        while !receiver_done.load(Ordering::Relaxed) {
            while let Ok(Some(sample)) = subscriber.receive() {
                histogram.record(monotonic_now_ns().saturating_sub(sample.monotonic_ns));
                received += 1;
            }
            std::hint::spin_loop();
        }
        (histogram, received)
    });
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let start = Instant::now();
    for cycle in 0..samples {
        let deadline = start + period * cycle as u32;
        if let Some(wait) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        daemon.publish_state(&StateSample {
            cycle,
            monotonic_ns: monotonic_now_ns(),
            ..StateSample::default()
        });
    }
    std::thread::sleep(Duration::from_millis(50));
    done.store(true, Ordering::Relaxed);
    let (histogram, received) = receiver
        .join()
        .map_err(|_| anyhow::anyhow!("receiver panicked"))?;
    println!(
        "latency publish->receive (spinning subscriber, {samples} samples at {rate_hz} Hz): received {received}, \
         p50 {} us, p99 {} us, max {} us, discarded {}",
        histogram.quantile_us(0.5).unwrap_or(0),
        histogram.quantile_us(0.99).unwrap_or(0),
        histogram.quantile_us(1.0).unwrap_or(0),
        daemon.stats().state_discarded
    );
    Ok(())
}

fn sink(samples: u64, compression: ChunkCompression) -> anyhow::Result<()> {
    let dir = std::env::temp_dir().join(format!("pneuma-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let path = dir.join("sink.mcap");
    let mut sink = McapSink::create(
        &path,
        "bench",
        SinkOptions {
            compression,
            ..SinkOptions::default()
        },
    )?;
    let start = Instant::now();
    for cycle in 0..samples {
        let t = cycle as f64 * 1e-3;
        let sample = StateSample {
            cycle,
            t_s: t,
            y: 0.5 + 0.45 * (2.0 * t).sin(),
            p1: 4e5 + t,
            ..StateSample::default()
        };
        sink.write(ChannelKind::State, cycle as u32, cycle, cycle, &sample)?;
    }
    let files = sink.finish()?;
    let elapsed = start.elapsed().as_secs_f64();
    let bytes: u64 = files.iter().map(|f| f.bytes).sum();
    println!(
        "sink ({compression:?}): {samples} samples in {elapsed:.3} s = {:.0} samples/s, {:.1} bytes/sample",
        samples as f64 / elapsed,
        bytes as f64 / samples as f64
    );
    std::fs::remove_dir_all(&dir).ok();
    Ok(())
}

/// Publishes `rate_hz` samples per second for `seconds`, in bursts once per millisecond (so
/// that rates far above the sleep resolution are reached); returns (published, discarded).
fn publish_bursts(daemon: &mut ShmNode, rate_hz: f64, seconds: f64) -> (u64, u64) {
    let total = (rate_hz * seconds) as u64;
    let start = Instant::now();
    let mut cycle = 0u64;
    while cycle < total {
        // Samples due by now at the target rate.
        let due = ((start.elapsed().as_secs_f64() * rate_hz) as u64).min(total);
        while cycle < due {
            let t_s = cycle as f64 / rate_hz;
            let sample = StateSample {
                cycle,
                t_s,
                y: 0.5 + 0.45 * (2.0 * t_s).sin(),
                monotonic_ns: monotonic_now_ns(),
                ..StateSample::default()
            };
            daemon.publish_state(&sample);
            cycle += 1;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    (cycle, daemon.stats().state_discarded)
}

fn max_rate(rates: &[f64], seconds: f64) -> anyhow::Result<()> {
    let dir = std::env::temp_dir().join(format!("pneuma-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    for (index, rate_hz) in rates.iter().enumerate() {
        let axis = axis(&format!("rate{index}"))?;
        let mut daemon = ShmNode::create(&axis, &ShmNodeOptions::default())?;
        let stop = Arc::new(AtomicBool::new(false));
        let record_options = RecordOptions {
            axis: axis.clone(),
            out: dir.join(format!("rate{index}.mcap")),
            duration: None,
            sink: SinkOptions::default(),
            state_buffer: 4096,
            poll_interval: Duration::from_millis(1),
            wait_for_daemon: Some(Duration::from_secs(10)),
        };
        let recorder_stop = stop.clone();
        let recorder = std::thread::spawn(move || record(&record_options, &recorder_stop));
        while daemon.state_subscriber_count() == 0 {
            std::thread::sleep(Duration::from_millis(5));
        }
        let started = Instant::now();
        let (published, discarded) = publish_bursts(&mut daemon, *rate_hz, seconds);
        let achieved = published as f64 / started.elapsed().as_secs_f64();
        std::thread::sleep(Duration::from_millis(300));
        stop.store(true, Ordering::Relaxed);
        let summary = recorder
            .join()
            .map_err(|_| anyhow::anyhow!("recorder panicked"))??;
        println!(
            "max-rate: target {rate_hz:.0} Hz, published {published} ({achieved:.0}/s), recorded {}, gaps {} \
             ({} missing), discarded {discarded}, max backlog {} samples, {:.1} bytes/sample",
            summary.samples,
            summary.gaps.gaps,
            summary.gaps.missing_cycles,
            summary.max_backlog,
            summary.bytes as f64 / summary.samples.max(1) as f64,
        );
    }
    std::fs::remove_dir_all(&dir).ok();
    Ok(())
}

fn main() -> anyhow::Result<()> {
    pneuma_cli::init_logging("warn");
    match Args::parse().bench {
        Bench::Latency { samples, rate_hz } => latency(samples, rate_hz),
        Bench::Sink {
            samples,
            compression,
        } => sink(samples, compression),
        Bench::MaxRate { rates, seconds } => max_rate(&rates, seconds),
        Bench::ShmAnchor {
            round_trips,
            warm_up,
            repeats,
            wait,
            poll_us,
        } => shm_anchor::shm_anchor(
            &shm_anchor::AnchorOptions {
                round_trips,
                warm_up,
                wait,
                poll: Duration::from_micros(poll_us),
            },
            repeats,
        ),
    }
}
