//! `pneumad`: the pneumatic servo controller daemon. Subcommands: `run` (the real-time loop on
//! the CAN bus, with shm and systemd notify), `check-config` (validate a config file),
//! `simulate` (the same loop in simulated time against the plant library) and `replay` (a
//! run's log fed back through the loop, docs/replay.md).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand};
use pneuma_daemon::run::{RunError, RunOptions};
use pneuma_daemon::service::SharedStatus;
use pneuma_daemon::sim;
use pneuma_daemon::{DaemonConfig, SimulationFile};

/// The pneumatic servo controller daemon (cascade nonlinear control with flow adaptation).
#[derive(Debug, Parser)]
#[command(name = "pneumad", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the control loop in real time against the DAQ on the CAN bus of [bus] (bus.profile
    /// "pneuma": the pneuma DAQ; "cia401": a CiA 401 I/O module, set up over SDO from
    /// [cia401] first, daemon/pneumad.cia401.example.toml), publishing over shared memory and serving commands; stops on SIGTERM/SIGINT/SIGHUP/SIGQUIT/SIGABRT or after --duration,
    /// with the valve at the safe command.
    Run(RunArgs),
    /// Check a config file: exit 0 and a summary when valid, exit 2 and one line per problem
    /// (naming the key) when not.
    CheckConfig(CheckConfigArgs),
    /// Run the control loop in simulated time against the plant library, writing
    /// trace.csv, summary.json, config.toml and PNG plots into --out. With --sweep FILE: a
    /// grid of runs over the plant's parameters and controller variants (the operating
    /// envelope, docs/envelope.md), writing sweep.csv, sweep.md, heat-map PNGs and sweep.toml.
    Simulate(SimulateArgs),
    /// Replay a run's MCAP log (pneuma-logger record): the loop rebuilt from the log's keyframe
    /// (config and state), the recorded inputs fed through it cycle by cycle; writes
    /// replay.csv, summary.json (bit_identical, max_abs_u_diff) and PNG plots into --out.
    /// With --set, what the changed controller would have commanded on the recorded motion.
    Replay(ReplayArgs),
}

#[derive(Debug, Args)]
struct ReplayArgs {
    /// The run's MCAP file (one file; a rotated segment replays from its first keyframe).
    log: PathBuf,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// First cycle written out (the state sample's `cycle`); the replay starts at the last
    /// keyframe at or before it.
    #[arg(long)]
    from_cycle: Option<u64>,
    /// Last cycle replayed.
    #[arg(long)]
    to_cycle: Option<u64>,
    /// A config override, KEY=VALUE (dotted key, TOML value), e.g.
    /// --set controller.k_p_per_s=60 --set controller.law=variable_structure; repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
    /// Exit 1 unless the replay is bit-identical (for regression checks).
    #[arg(long, conflicts_with = "closed_loop")]
    require_identical: bool,
    /// The what-if with a plant: the recorded keyframe, commands and DAQ health drive the loop,
    /// the plant library answers its commands (a simulation, not the rig).
    #[arg(long)]
    closed_loop: bool,
    /// With --closed-loop: a TOML file whose [plant] is the plant (a pneumad simulate file,
    /// e.g. daemon/pneumad.example.toml); default the reference plant.
    #[arg(long, requires = "closed_loop")]
    plant: Option<PathBuf>,
    /// With --closed-loop: seed of the plant's sensor noise.
    #[arg(long, default_value_t = 1, requires = "closed_loop")]
    seed: u64,
}

#[derive(Debug, Args)]
struct RunArgs {
    /// The config file (see daemon/pneumad.example.toml; [plant] and [simulation] are ignored).
    #[arg(long)]
    config: PathBuf,
    /// Stop after this many seconds of loop time (default: until a stop signal: SIGTERM, SIGINT, SIGHUP, SIGQUIT, SIGABRT).
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// Arm as soon as the axis is Ready (else wait for an `arm` command).
    #[arg(long)]
    arm: bool,
    /// Write the run's statistics as JSON to this file at exit.
    #[arg(long)]
    stats_json: Option<PathBuf>,
    /// Write the full timing figures (latency summaries, SYNC -> RPDO time) as JSON at exit.
    #[arg(long)]
    timing_json: Option<PathBuf>,
    /// For testing the systemd watchdog only: the RT loop stops cycling after this many
    /// seconds (as a hung loop would) until SIGTERM.
    #[arg(long, hide = true, allow_negative_numbers = true)]
    debug_stall_after: Option<f64>,
}

#[derive(Debug, Args)]
struct CheckConfigArgs {
    /// The config file to check.
    file: PathBuf,
}

#[derive(Debug, Args)]
struct SimulateArgs {
    /// Print the built-in scenario names, one a line, and exit.
    #[arg(long)]
    list: bool,
    /// A built-in scenario (see --list).
    #[arg(long, conflicts_with_all = ["config", "list"])]
    scenario: Option<String>,
    /// A sweep file (TOML): a base (a built-in scenario or a simulation config), optional
    /// [[variant]]s (dotted-key overrides, e.g. set = { "controller.law" = "proportional" }),
    /// [grid] axes (lists of mass_kg, friction_scale, supply_pressure_pa, valve_flow_scale,
    /// sensor_noise_scale, period_us), [works] max_error_mm and [[heatmap]] x/y pairs. Runs
    /// every grid point under every variant in parallel (--jobs) and writes sweep.csv,
    /// sweep.md, heatmap-<metric>-<x>-<y>[-<variant>].png and sweep.toml (the resolved file)
    /// into --out. Format: daemon/src/sweep/mod.rs; example: docs/envelope/default.toml
    /// (docs/envelope.md).
    #[arg(long, value_name = "FILE", conflicts_with_all = ["scenario", "config", "list", "mcap"])]
    sweep: Option<PathBuf>,
    /// With --sweep: simulations run in parallel (default: the available cores). The outputs
    /// do not depend on it.
    #[arg(long, value_name = "N", requires = "sweep")]
    jobs: Option<usize>,
    /// A TOML file: the daemon's config schema plus [plant] and [simulation]
    /// (see daemon/pneumad.example.toml).
    #[arg(long, conflicts_with = "list")]
    config: Option<PathBuf>,
    /// Output directory (created if missing).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Simulated duration, s (overrides [simulation] duration_s; with --sweep, the sweep
    /// file's duration_s).
    #[arg(long, allow_negative_numbers = true)]
    duration: Option<f64>,
    /// Also write run.mcap: the log `pneuma-logger record` would have written of this run
    /// (state, inputs, keyframes), which `pneumad replay` replays. Needs
    /// [simulation] measurement = "estimated" (the -estimated scenarios).
    #[arg(long)]
    mcap: bool,
}

/// The exit-code convention of every pneuma binary: 2 for bad arguments or config, 1 for a
/// runtime failure (pneuma_cli).
use pneuma_cli::Failure;

fn usage(error: anyhow::Error) -> Failure {
    Failure::bad_input(error)
}

/// `simulate --sweep`: bad file or arguments exit 2, a failure writing the outputs 1.
fn sweep(path: &std::path::Path, args: &SimulateArgs) -> Result<(), Failure> {
    use pneuma_daemon::sweep;
    let out = args
        .out
        .as_ref()
        .ok_or_else(|| usage(anyhow::anyhow!("--out DIR is required to run a sweep")))?;
    let jobs = match args.jobs {
        Some(0) => return Err(usage(anyhow::anyhow!("--jobs: must be at least 1"))),
        Some(n) => n,
        None => sweep::exec::default_jobs(),
    };
    let spec = sweep::load(path, args.duration)
        .map_err(|e| usage(anyhow::anyhow!("{}: {e}", path.display())))?;
    let result = sweep::run(&spec, jobs);
    let written = sweep::write_outputs(&spec, &result, out).map_err(Failure::runtime)?;
    for path in written {
        println!("{}", path.display());
    }
    Ok(())
}

fn simulate(args: SimulateArgs) -> Result<(), Failure> {
    if let Some(path) = &args.sweep {
        return sweep(path, &args);
    }
    if args.list {
        for name in sim::SCENARIOS {
            println!("{name}");
        }
        return Ok(());
    }
    let (mut file, name) = match (&args.scenario, &args.config) {
        (Some(name), None) => {
            let file = sim::scenario(name).ok_or_else(|| {
                usage(anyhow::anyhow!(
                    "--scenario: unknown scenario `{name}` (known: {})",
                    sim::SCENARIOS.join(", ")
                ))
            })?;
            (file, name.clone())
        }
        (None, Some(path)) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("--config: reading {}", path.display()))
                .map_err(usage)?;
            let file = SimulationFile::from_toml_str(&text)
                .with_context(|| format!("--config: {}", path.display()))
                .map_err(usage)?;
            let name = path.file_stem().map_or_else(
                || "config".to_string(),
                |s| s.to_string_lossy().into_owned(),
            );
            (file, name)
        }
        _ => {
            return Err(usage(anyhow::anyhow!(
                "give exactly one of --scenario NAME or --config FILE (or --list)"
            )))
        }
    };
    let out = args
        .out
        .ok_or_else(|| usage(anyhow::anyhow!("--out DIR is required to run a simulation")))?;
    if let Some(d) = args.duration {
        file.simulation.duration_s = d;
    }
    file.validate().map_err(|e| {
        usage(anyhow::anyhow!(if args.duration.is_some()
            && e.field() == Some("simulation.duration_s")
        {
            format!("--duration: {e}")
        } else {
            e.to_string()
        }))
    })?;
    tracing::info!(scenario = %name, duration_s = file.simulation.duration_s, measurement = file.simulation.measurement.name(), "simulating");
    let started = std::time::Instant::now();
    let (result, log) = if args.mcap {
        use pneuma_daemon::replay::capture::{record_simulation, CaptureError};
        let (result, log) = record_simulation(&file, &name).map_err(|e| match e {
            CaptureError::Config(_) | CaptureError::ExactMeasurement => usage(e.into()),
            other => Failure::runtime(other),
        })?;
        (result, Some(log))
    } else {
        (sim::run(&file, &name).map_err(|e| usage(e.into()))?, None)
    };
    let wall_s = started.elapsed().as_secs_f64();
    let mut written = sim::write_outputs(&result, &file, &out).map_err(Failure::runtime)?;
    if let Some(log) = log {
        let path = out.join("run.mcap");
        let period_ns = u64::from(file.daemon.loop_.period_us) * 1000;
        pneuma_daemon::replay::capture::write_mcap(&log, &path, period_ns)
            .map_err(Failure::runtime)?;
        written.push(path);
    }
    let s = &result.summary;
    // simulated seconds per wall-clock second of the loop and the plant (outputs excluded)
    let realtime_factor = if wall_s > 0.0 {
        file.simulation.duration_s / wall_s
    } else {
        f64::INFINITY
    };
    tracing::info!(
        wall_s,
        realtime_factor,
        integrator = file.plant.integrator.method.name(),
        max_abs_err_mm_after_2s = s.max_abs_err_mm_after_2s,
        rms_err_mm_after_2s = s.rms_err_mm_after_2s,
        u_total_variation = s.u_total_variation,
        q_converge_ms = ?s.q_converge_ms,
        "done"
    );
    for path in written {
        println!("{}", path.display());
    }
    Ok(())
}

fn seconds(flag: &str, value: Option<f64>) -> Result<Option<std::time::Duration>, Failure> {
    match value {
        None => Ok(None),
        Some(s) if s.is_finite() && s > 0.0 && s <= 1.0e7 => {
            Ok(Some(std::time::Duration::from_secs_f64(s)))
        }
        Some(s) => Err(usage(anyhow::anyhow!(
            "{flag}: must be a number of seconds in (0, 1e7], got {s}"
        ))),
    }
}

/// Reads and checks a run config; a problem is a usage failure listing one line per problem.
fn load_run_config(path: &std::path::Path) -> Result<DaemonConfig, Failure> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading {}", path.display()))
        .map_err(usage)?;
    for warning in pneuma_daemon::config::deprecations(&text) {
        tracing::warn!("{}: {warning}", path.display());
    }
    let parsed = DaemonConfig::parse_run_file(&text);
    if let Ok((config, _)) = &parsed {
        for warning in config.disabled_protections() {
            tracing::warn!("{}: {warning}", path.display());
        }
    }
    let (config, problems) =
        parsed.map_err(|e| usage(anyhow::anyhow!("{}: {e}", path.display())))?;
    if !problems.is_empty() {
        let lines: Vec<String> = problems
            .iter()
            .map(|p| format!("{}: {p}", path.display()))
            .collect();
        return Err(usage(anyhow::anyhow!("{}", lines.join("\n"))));
    }
    Ok(config)
}

fn check_config(args: CheckConfigArgs) -> Result<(), Failure> {
    let config = load_run_config(&args.file)?;
    println!("{}: valid", args.file.display());
    if let Ok(text) = std::fs::read_to_string(&args.file) {
        for warning in pneuma_daemon::config::deprecations(&text) {
            println!("  warning: {warning}");
        }
    }
    for warning in config.disabled_protections() {
        println!("  warning: {warning}");
    }
    println!(
        "  loop: {} us ({} Hz), {} missed samples tolerated, overruns {:?} (fault after {})",
        config.loop_.period_us,
        1_000_000 / config.loop_.period_us,
        config.loop_.max_missed_samples,
        config.loop_.overrun_policy,
        config.loop_.max_consecutive_overruns
    );
    println!(
        "  bus: {:?} profile, {} frames, {} node 0x{:02X}, TPDO deadline {} T, heartbeat \
         timeout {} ms",
        config.bus.profile,
        config.bus.frame_format.name(),
        config.bus.address,
        config.bus.node_id.get(),
        config.bus.tpdo_deadline_fraction,
        config.bus.heartbeat_timeout_ms
    );
    if config.bus.profile == pneuma_daemon::config::BusProfile::Cia401 {
        let c = &config.cia401;
        println!(
            "  cia401: master node 0x{:02X} heartbeat {} ms; module heartbeat {} ms (lost after \
             {} ms), consumer {} ms -> error value {}; TPDO{} type {}, RPDO{} type {}, SYNC {}",
            c.master_node_id.get(),
            c.master_heartbeat_ms,
            c.module_heartbeat_ms,
            c.heartbeat_timeout_ms(),
            c.module_consumer_heartbeat_ms,
            config.cia401_valve_error_value(),
            c.tpdo,
            c.tpdo_transmission_type,
            c.rpdo,
            c.rpdo_transmission_type,
            if c.sync_counter {
                "with counter"
            } else {
                "DLC 0"
            }
        );
    }
    println!(
        "  realtime: SCHED_FIFO {} cpus {:?} lock_memory {} require_realtime {}",
        config.realtime.priority,
        config.realtime.cpu_affinity,
        config.realtime.lock_memory,
        config.realtime.require_realtime
    );
    println!(
        "  controller: law {} adaptation {} trajectory {:?}",
        config.controller.law.short_name(),
        if config.adaptation.enabled {
            "on"
        } else {
            "off"
        },
        config.trajectory.kind
    );
    println!(
        "  shm: {} axis {}",
        if config.shm.enabled { "on" } else { "off" },
        config.shm.axis
    );
    Ok(())
}

fn write_json<T: serde::Serialize>(path: &std::path::Path, value: &T) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(value).map_err(Failure::runtime)?;
    std::fs::write(path, format!("{text}\n"))
        .with_context(|| format!("writing {}", path.display()))
        .map_err(Failure::runtime)
}

fn run(args: RunArgs) -> Result<(), Failure> {
    let config = load_run_config(&args.config)?;
    let options = RunOptions {
        duration: seconds("--duration", args.duration)?,
        arm: args.arm,
        stall_after: seconds("--debug-stall-after", args.debug_stall_after)?,
    };
    let status = std::sync::Arc::new(SharedStatus::default());
    pneuma_daemon::stop::install_stop_signals(&status.stop)
        .context("installing the SIGTERM/SIGINT/SIGHUP/SIGQUIT/SIGABRT handlers")
        .map_err(Failure::runtime)?;
    pneuma_daemon::stop::stop_on_any_panic(std::sync::Arc::clone(&status.stop));
    tracing::info!(config = %args.config.display(), duration_s = ?args.duration, arm = args.arm, "pneumad run");
    let outcome = pneuma_daemon::run::run(&config, &options, status).map_err(|e| match e {
        RunError::RealtimeRefused(text) => Failure::runtime(anyhow::anyhow!("{text}")),
        other => Failure::runtime(other),
    })?;
    let s = &outcome.stats;
    let faults: Vec<&str> = s.faults.iter().map(|f| f.fault).collect();
    tracing::info!(
        cycles = s.cycles,
        overruns = s.overruns,
        missed_samples = s.missed_samples,
        e2e_errors = s.e2e_errors,
        faults = ?faults,
        wake_latency_p99_us = s.wake_latency_us.p99,
        wake_latency_max_us = s.wake_latency_us.max,
        exec_time_p99_us = s.exec_time_us.p99,
        sync_to_rpdo_p50_us = outcome.timing.sync_to_command_us.p50_us,
        sync_to_rpdo_p99_us = outcome.timing.sync_to_command_us.p99_us,
        tracking_rms_mm = s.tracking_error_mm.rms,
        tracking_max_after_2s_mm = s.tracking_error_mm.max_after_2s,
        realtime = s.realtime,
        samples_dropped = outcome.samples_dropped,
        final_state = outcome.timing.final_state,
        "run summary"
    );
    println!(
        "{}",
        serde_json::to_string(&outcome.stats).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
    );
    if let Some(path) = &args.stats_json {
        write_json(path, &outcome.stats)?;
    }
    if let Some(path) = &args.timing_json {
        write_json(path, &outcome.timing)?;
    }
    Ok(())
}

fn closed_loop_replay(
    args: ReplayArgs,
    log: &pneuma_daemon::replay::RunLog,
) -> Result<(), Failure> {
    use pneuma_daemon::replay::closed_loop::{closed_loop, ClosedLoopOptions};
    use pneuma_daemon::replay::{output, ReplayError};
    let plant = match &args.plant {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("--plant: reading {}", path.display()))
                .map_err(usage)?;
            SimulationFile::from_toml_str(&text)
                .with_context(|| format!("--plant: {}", path.display()))
                .map_err(usage)?
                .plant
        }
        None => SimulationFile::default().plant,
    };
    let options = ClosedLoopOptions {
        plant,
        seed: args.seed,
        to_cycle: args.to_cycle,
        overrides: args.overrides,
    };
    let what_if = closed_loop(log, &options).map_err(|e| match e {
        ReplayError::Override { .. } | ReplayError::Config(_) => usage(e.into()),
        other => Failure::runtime(anyhow::Error::from(other)),
    })?;
    output::write_closed_loop(&args.out, &what_if)
        .map_err(|e| Failure::runtime(anyhow::Error::from(e)))?;
    let s = &what_if.summary;
    tracing::info!(
        cycles = s.cycles,
        max_abs_y_diff_mm = s.max_abs_y_diff_m * 1e3,
        out = %args.out.display(),
        "closed-loop what-if (a simulation, not the rig)"
    );
    println!("{}", serde_json::to_string(s).unwrap_or_default());
    Ok(())
}

fn replay(args: ReplayArgs) -> Result<(), Failure> {
    use pneuma_daemon::replay::{self, ReplayError, ReplayOptions, RunLog};
    let log = RunLog::read(&args.log).map_err(|e| usage(e.into()))?;
    if args.closed_loop {
        return closed_loop_replay(args, &log);
    }
    let options = ReplayOptions {
        from_cycle: args.from_cycle,
        to_cycle: args.to_cycle,
        overrides: args.overrides,
    };
    let result = replay::replay(&log, &options).map_err(|e| match e {
        ReplayError::Override { .. } | ReplayError::Config(_) => usage(e.into()),
        other => Failure::runtime(
            anyhow::Error::from(other).context(format!("replaying {}", args.log.display())),
        ),
    })?;
    let files = replay::output::write_replay(&args.out, &result)
        .map_err(|e| Failure::runtime(anyhow::Error::from(e)))?;
    let s = &result.summary;
    tracing::info!(
        cycles = s.cycles,
        bit_identical = s.bit_identical,
        max_abs_u_diff = s.max_abs_u_diff,
        replay_wall_s = s.replay_wall_s,
        files = files.len(),
        out = %args.out.display(),
        "replay summary"
    );
    println!(
        "{}",
        serde_json::to_string(s).unwrap_or_else(|e| format!("{{\"error\":\"{e}\"}}"))
    );
    if args.require_identical && !s.bit_identical {
        return Err(Failure::runtime(anyhow::anyhow!(
            "the replay is not bit-identical: {} of {} cycles differ (first: {:?}), {} command outcomes differ, {} cycles without a recorded state",
            s.cycles_differing,
            s.cycles,
            s.first_difference,
            s.command_outcomes_differing,
            s.cycles_without_recorded_state
        )));
    }
    Ok(())
}

fn main() -> ExitCode {
    // before any thread: one malloc arena, so VmLck holds no per-thread 64 MiB reserves
    pneuma_rt::setup::limit_malloc_arenas();
    pneuma_cli::init_logging("info");
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run(args),
        Command::CheckConfig(args) => check_config(args),
        Command::Simulate(args) => simulate(args),
        Command::Replay(args) => replay(args),
    };
    pneuma_cli::exit("pneumad", result)
}
