//! pneumad's wake-up latency side by side with cyclictest, and the in-cycle time from SYNC sent
//! to RPDO sent on each transport, in one run:
//!
//!     cargo bench -p pneuma-daemon --bench rt_latency
//!
//! For each transport (cannelloni UDP and cannelloni TCP on loopback; SocketCAN too when
//! `PNEUMA_VCAN_IFACE` names a vcan interface) it runs the real `pneumad run` loop
//! ([`pneuma_daemon::run::run`]: SCHED_FIFO, mlockall, armed, paper trajectory) against the
//! in-test sync-stepped DAQ of `tests/common` (SCHED_FIFO 70) for `BENCH_SECONDS` (default 10),
//! then `cyclictest -m -p P -i I -l L -q -h 10000` with the same priority P (80) and interval I
//! (1000 us), and prints both summaries and the ratios pneumad/cyclictest of p99 and max (each
//! floored at 1 us). Both histograms go through the same percentile code
//! (`pneuma_rt::parse_cyclictest_histogram`). Needs root (or CAP_SYS_NICE) for SCHED_FIFO.

#[path = "../tests/common/mod.rs"]
mod common;

use std::sync::Arc;
use std::time::Duration;

use common::{scenario_config, Behaviour, Responder};
use pneuma_daemon::run::{run, RunOptions};
use pneuma_daemon::service::SharedStatus;
use pneuma_rt::{parse_cyclictest_histogram, LatencySummary};

const PRIORITY: u8 = 80;
const PERIOD_US: u32 = 1000;

fn line(name: &str, s: &LatencySummary) {
    println!(
        "{name:<28} samples {:>6}  min {:>7.1}  avg {:>7.1}  p50 {:>5}  p99 {:>5}  p999 {:>5}  max {:>8.1} us  (overflows {})",
        s.samples, s.min_us, s.avg_us, s.p50_us, s.p99_us, s.p999_us, s.max_us, s.overflows
    );
}

fn main() {
    // `cargo bench` passes --bench; `cargo test --benches` would pass other flags: run only
    // when benchmarking.
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let seconds: f64 = std::env::var("BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    let mut transports: Vec<&str> = vec!["cannelloni", "cannelloni-tcp"];
    let vcan = std::env::var("PNEUMA_VCAN_IFACE")
        .ok()
        .filter(|s| !s.is_empty());
    if vcan.is_some() {
        transports.push("socketcan");
    }
    println!(
        "pneumad loop vs cyclictest: SCHED_FIFO {PRIORITY}, period {PERIOD_US} us, {seconds} s each"
    );
    let mut pneumad_wake = None;
    for transport in transports {
        let (mut config, plant) = scenario_config("paper-vsc-under50-estimated");
        config.loop_.period_us = PERIOD_US;
        config.realtime.priority = PRIORITY;
        config.realtime.lock_memory = true;
        config.realtime.hold_cpu_dma_latency = true;
        // the bench measures the loop's timing, not its faults: the most the config bounds
        // allow (0.25 s of samples, the DAQ's deadline stated to match; 1 s of overruns)
        config.bus.daq_rpdo_deadline_periods = 250;
        config.loop_.max_missed_samples = 250;
        config.loop_.max_consecutive_overruns = 1000;
        let period_s = config.loop_.period_s();
        let responder = match transport {
            "cannelloni" => Responder::start(plant, period_s, 1, Behaviour::default()),
            "cannelloni-tcp" => {
                let (port, _) = common::free_ports();
                let listen = format!("cannelloni-tcp-server:127.0.0.1:{port}");
                let bus = io_drivers::open_bus(&listen.parse().unwrap()).unwrap();
                Responder::start_on(
                    bus,
                    format!("cannelloni-tcp:127.0.0.1:{port}"),
                    plant,
                    period_s,
                    1,
                    Behaviour::default(),
                )
            }
            _ => {
                let address = format!("socketcan:{}", vcan.clone().unwrap_or_default());
                let bus = io_drivers::open_bus(&address.parse().unwrap()).unwrap();
                Responder::start_on(bus, address, plant, period_s, 1, Behaviour::default())
            }
        };
        std::thread::sleep(Duration::from_millis(50));
        config.bus.address = responder.daemon_address().parse().unwrap();
        let options = RunOptions {
            duration: Some(Duration::from_secs_f64(seconds)),
            arm: true,
            stall_after: None,
        };
        let outcome = match run(&config, &options, Arc::new(SharedStatus::default())) {
            Ok(outcome) => outcome,
            Err(error) => {
                println!("{transport}: run failed: {error}");
                continue;
            }
        };
        let report = responder.stop();
        println!(
            "[{transport}] realtime {} cycles {} missed {} overruns {} faults {:?} RPDOs applied {}",
            outcome.stats.realtime,
            outcome.stats.cycles,
            outcome.stats.missed_samples,
            outcome.stats.overruns,
            outcome.stats.faults.iter().map(|f| f.fault).collect::<Vec<_>>(),
            report.rpdo_applied
        );
        line(
            &format!("  {transport} wake-up"),
            &outcome.timing.wake_latency_us,
        );
        line(
            &format!("  {transport} SYNC->RPDO"),
            &outcome.timing.sync_to_command_us,
        );
        line(
            &format!("  {transport} execution"),
            &outcome.timing.exec_time_us,
        );
        if pneumad_wake.is_none() {
            pneumad_wake = Some(outcome.timing.wake_latency_us.clone());
        }
    }
    let loops = (seconds * 1e6 / f64::from(PERIOD_US)).round() as u64;
    let args =
        pneuma_rt::cyclictest::cyclictest_args(PRIORITY, u64::from(PERIOD_US), loops, 10_000, None);
    println!("running: cyclictest {}", args.join(" "));
    let output = match std::process::Command::new("cyclictest")
        .args(&args)
        .output()
    {
        Ok(output) => output,
        Err(error) => {
            println!("cyclictest not available ({error}): install rt-tests");
            return;
        }
    };
    let text = String::from_utf8_lossy(&output.stdout);
    let cyclictest = match parse_cyclictest_histogram(&text) {
        Ok(histogram) => histogram.summary(),
        Err(error) => {
            println!("cyclictest output not understood: {error}");
            return;
        }
    };
    line("cyclictest wake-up", &cyclictest);
    if let Some(ours) = pneumad_wake {
        let ratio = |a: f64, b: f64| a.max(1.0) / b.max(1.0);
        println!(
            "ratio pneumad/cyclictest (UDP run): p99 {:.2}, max {:.2}",
            ratio(ours.p99_us as f64, cyclictest.p99_us as f64),
            ratio(ours.max_us, cyclictest.max_us)
        );
    }
}
