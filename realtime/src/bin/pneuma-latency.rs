//! `pneuma-latency`: a cyclictest-like wake-up latency measurement on pneuma-rt's timer, and a
//! side-by-side comparison with cyclictest itself (same priority, interval, loops, bound).
//!
//! One run prints one JSON object on stdout (the figures in us); `--print-histogram` first
//! prints the histogram in cyclictest's `-h` format. Logs go to stderr.

use std::io::Write;
use std::process::{Command, ExitCode};
use std::time::Duration;

use anyhow::{bail, Context};
use clap::{ArgAction, Parser};
use pneuma_rt::{
    cyclictest::cyclictest_args, measure_wake_latency, parse_cyclictest_histogram,
    LatencyHistogram, LatencyLoopCounts, LatencySummary, OverrunPolicy, PeriodicTimer, RtConfig,
    RtReport,
};
use serde::Serialize;

/// Overflow cycle numbers kept (cyclictest keeps as many as it has buckets; 64 is plenty to
/// find a pattern).
const OVERFLOW_CYCLES_KEPT: usize = 64;

/// Wake-up latency of an absolute-deadline periodic thread, measured as cyclictest measures it.
#[derive(Debug, Parser)]
#[command(version, disable_help_flag = true)]
struct Args {
    /// SCHED_FIFO priority of the measuring thread (1..=99), as cyclictest -p.
    #[arg(short = 'p', long, default_value_t = 80)]
    priority: u8,
    /// Period in microseconds, as cyclictest -i.
    #[arg(short = 'i', long = "interval", default_value_t = 1000)]
    interval_us: u64,
    /// Number of wakes to measure, as cyclictest -l.
    #[arg(short = 'l', long, default_value_t = 10_000)]
    loops: u64,
    /// Lock all memory (mlockall MCL_CURRENT|MCL_FUTURE), as cyclictest -m.
    #[arg(short = 'm', long)]
    mlockall: bool,
    /// Histogram bound in microseconds (1 us buckets; at or above counts as overflow), as
    /// cyclictest -h.
    #[arg(short = 'h', long = "histogram", default_value_t = 1000)]
    histogram_max_us: usize,
    /// Pin the measuring thread to this CPU, as cyclictest -a CPU.
    #[arg(short = 'a', long)]
    affinity: Option<usize>,
    /// What to do after a wake that came later than the next deadline.
    #[arg(long, value_enum, default_value = "skip-missed")]
    policy: PolicyArg,
    /// Exit with an error when SCHED_FIFO or mlockall is refused (instead of a warning).
    #[arg(long)]
    require_realtime: bool,
    /// Print the histogram in cyclictest's -h format before the JSON summary.
    #[arg(long)]
    print_histogram: bool,
    /// Also run `cyclictest -m -p P -i I -l L -q -h H [-a CPU]` after pneuma's run with the
    /// same settings, and print both summaries with the p99 and max ratios (pneuma/cyclictest).
    #[arg(long)]
    compare_cyclictest: bool,
    /// The cyclictest executable (package rt-tests).
    #[arg(long, default_value = "cyclictest")]
    cyclictest: String,
    /// Print help.
    #[arg(long, action = ArgAction::Help)]
    help: Option<bool>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum PolicyArg {
    SkipMissed,
    CatchUp,
}

/// The settings both tools ran with.
#[derive(Debug, Serialize)]
struct Settings {
    priority: u8,
    interval_us: u64,
    loops: u64,
    mlockall: bool,
    histogram_max_us: usize,
    affinity: Option<usize>,
    policy: OverrunPolicy,
}

/// pneuma-rt's run.
#[derive(Debug, Serialize)]
struct PneumaRun {
    /// Every requested RT step succeeded.
    realtime: bool,
    rt_report: RtReport,
    counts: LatencyLoopCounts,
    latency_us: LatencySummary,
}

/// cyclictest's run.
#[derive(Debug, Serialize)]
struct CyclictestRun {
    command: String,
    latency_us: LatencySummary,
}

/// pneuma / cyclictest; each value floored at 1 us so sub-microsecond figures do not divide
/// by zero.
#[derive(Debug, Serialize)]
struct Ratios {
    p99: f64,
    max: f64,
}

#[derive(Debug, Serialize)]
struct Comparison {
    settings: Settings,
    pneuma: PneumaRun,
    cyclictest: CyclictestRun,
    ratios: Ratios,
}

#[derive(Debug, Serialize)]
struct SingleRun {
    settings: Settings,
    pneuma: PneumaRun,
}

/// A bad argument: exit code 2 with a message naming it.
#[derive(Debug)]
struct UsageError(String);

fn main() -> ExitCode {
    pneuma_cli::init_logging("info");
    let args = Args::parse();
    let result = run(&args).map_err(|error| {
        if let Some(UsageError(message)) = error.downcast_ref::<UsageError>() {
            pneuma_cli::Failure::bad_input(anyhow::anyhow!("invalid argument: {message}"))
        } else {
            pneuma_cli::Failure::runtime(error)
        }
    });
    pneuma_cli::exit("pneuma-latency", result)
}

impl std::fmt::Display for UsageError {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.write_str(&self.0)
    }
}
impl std::error::Error for UsageError {}

fn usage(message: String) -> anyhow::Error {
    anyhow::Error::new(UsageError(message))
}

fn run(args: &Args) -> anyhow::Result<()> {
    let rt_config = RtConfig {
        priority: args.priority,
        cpu_affinity: args.affinity.into_iter().collect(),
        lock_memory: args.mlockall,
        require_realtime: args.require_realtime,
        ..RtConfig::default()
    };
    if let Err(problem) = rt_config.validate() {
        let flag = match problem.key {
            "priority" => "--priority",
            "cpu_affinity" => "--affinity",
            other => other,
        };
        return Err(usage(format!("{flag}: {}", problem.reason)));
    }
    if args.interval_us == 0 || args.interval_us > 1_000_000 {
        return Err(usage(format!(
            "--interval: {} us must be between 1 and 1000000",
            args.interval_us
        )));
    }
    if args.loops == 0 {
        return Err(usage("--loops: must be at least 1".to_string()));
    }
    let mut histogram = LatencyHistogram::new(args.histogram_max_us, OVERFLOW_CYCLES_KEPT)
        .map_err(|error| usage(format!("--histogram: {error}")))?;
    let policy = match args.policy {
        PolicyArg::SkipMissed => OverrunPolicy::SkipMissed,
        PolicyArg::CatchUp => OverrunPolicy::CatchUp,
    };
    let settings = Settings {
        priority: args.priority,
        interval_us: args.interval_us,
        loops: args.loops,
        mlockall: args.mlockall,
        histogram_max_us: args.histogram_max_us,
        affinity: args.affinity,
        policy,
    };

    let pneuma = measure_pneuma(&rt_config, &settings, &mut histogram)?;
    if args.print_histogram {
        print!("{}", histogram.to_cyclictest_string());
    }
    let json = if args.compare_cyclictest {
        let cyclictest = measure_cyclictest(&args.cyclictest, &settings)?;
        let floor = |value: f64| value.max(1.0);
        let ratios = Ratios {
            p99: floor(pneuma.latency_us.p99_us as f64)
                / floor(cyclictest.latency_us.p99_us as f64),
            max: floor(pneuma.latency_us.max_us) / floor(cyclictest.latency_us.max_us),
        };
        tracing::info!(
            "pneuma p99 {} us max {:.1} us | cyclictest p99 {} us max {:.1} us | ratios p99 {:.2} max {:.2}",
            pneuma.latency_us.p99_us,
            pneuma.latency_us.max_us,
            cyclictest.latency_us.p99_us,
            cyclictest.latency_us.max_us,
            ratios.p99,
            ratios.max
        );
        serde_json::to_string_pretty(&Comparison {
            settings,
            pneuma,
            cyclictest,
            ratios,
        })?
    } else {
        serde_json::to_string_pretty(&SingleRun { settings, pneuma })?
    };
    let mut stdout = std::io::stdout().lock();
    writeln!(stdout, "{json}").context("writing the summary to stdout")?;
    Ok(())
}

/// Runs the measuring loop on a thread of its own (as cyclictest does), RT setup first.
fn measure_pneuma(
    rt_config: &RtConfig,
    settings: &Settings,
    histogram: &mut LatencyHistogram,
) -> anyhow::Result<PneumaRun> {
    let period = Duration::from_micros(settings.interval_us);
    let loops = settings.loops;
    let policy = settings.policy;
    tracing::info!(
        "pneuma-rt: {} wakes at {} us, priority {}",
        loops,
        settings.interval_us,
        rt_config.priority
    );
    let (rt_report, counts) = std::thread::scope(|scope| {
        std::thread::Builder::new()
            .name("pneuma-latency".to_string())
            .stack_size(rt_config.prefault_stack_bytes + 1024 * 1024)
            .spawn_scoped(
                scope,
                || -> anyhow::Result<(RtReport, LatencyLoopCounts)> {
                    let rt_report =
                        pneuma_rt::apply(rt_config).context("applying the real-time setup")?;
                    let mut timer = PeriodicTimer::new(period, policy)?;
                    let counts = measure_wake_latency(&mut timer, histogram, loops)?;
                    Ok((rt_report, counts))
                },
            )
            .context("spawning the measuring thread")?
            .join()
            .map_err(|_| anyhow::anyhow!("the measuring thread panicked"))?
    })?;
    Ok(PneumaRun {
        realtime: rt_report.realtime,
        rt_report,
        counts,
        latency_us: histogram.summary(),
    })
}

/// Runs cyclictest with the same settings and reads its histogram.
fn measure_cyclictest(executable: &str, settings: &Settings) -> anyhow::Result<CyclictestRun> {
    let args = cyclictest_args(
        settings.priority,
        settings.interval_us,
        settings.loops,
        settings.histogram_max_us,
        settings.affinity,
    );
    let command = format!("{executable} {}", args.join(" "));
    tracing::info!("reference: {command}");
    let output = Command::new(executable)
        .args(&args)
        .output()
        .with_context(|| format!("running {command} (is rt-tests installed?)"))?;
    if !output.status.success() {
        bail!(
            "{command} failed with {}: {}",
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        );
    }
    let text = String::from_utf8_lossy(&output.stdout);
    let histogram = parse_cyclictest_histogram(&text)
        .with_context(|| format!("reading the histogram printed by {command}"))?;
    Ok(CyclictestRun {
        command,
        latency_us: histogram.summary(),
    })
}
