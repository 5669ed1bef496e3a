//! `pneuma-plant serve`: the imperative shell around [`plant_emulator::DaqNode`]: the bus,
//! the clocks, signals, the trace file and the exit summary.
//!
//! One I/O thread (`pneuma-plant-io`, RT setup from `[daq.realtime]`) owns the bus and the
//! node; the main thread waits for it. The thread stops on SIGINT/SIGTERM or after
//! `--duration`, then the summary (frames in/out, faults injected, safe-state events, ...) is
//! logged, printed as one JSON line on stdout and written to `--summary-json FILE`.
//!
//! - sync-stepped: the thread blocks on the bus until a frame arrives or the node's next timed
//!   work (heartbeat, a delayed TPDO) is due; when that is under 2 ms away it polls with 20 us
//!   sleeps (the transports' waits have millisecond resolution).
//! - realtime: the plant follows the wall clock in whole ticks of `realtime_tick_s`
//!   (CLOCK_MONOTONIC): whenever the thread wakes (a frame arrived, or timed work is due:
//!   heartbeat, a delayed TPDO, the tick at which the RPDO deadline expires) it first
//!   advances the plant to the last whole tick of now, then handles the frame, so a SYNC
//!   samples the plant as of its arrival (within one tick). Between events the thread
//!   sleeps (no busy ticking); short waits use absolute sleeps (`sleep_until_ns`).

use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use io_drivers::{open_bus, Bus, BusAddress, CanFrame, NodeId};
use plant_emulator::daq_faults::FaultControl;
use plant_emulator::{
    Actions, ClockMode, DaqNode, FaultSpec, NodeSummary, Plant, ServeConfig, CSV_HEADER,
};
use pneuma_rt::monotonic_now_ns;
use pneuma_rt::timer::sleep_until_ns;
use serde::Serialize;

use crate::BadInput;

const FAULT_HELP: &str = "\
Fault SPEC: KIND[:ARGS][@START]; START = node time at which it switches on (default 0; node
time = j*T at the j-th SYNC in sync-stepped mode, wall time since start in realtime mode).
DURATION: a number with us, ms or s (bare number = s). Kinds:
  drop-tpdo:FRACTION          drop each TPDO frame with this probability (seeded)
  duplicate-tpdo              send each TPDO twice
  delay-tpdo:DURATION         send TPDOs DURATION (wall time) after the SYNC
  corrupt-crc                 invert the TPDO CRC bytes
  freeze-counter              keep the TPDO counter at its value when switched on
  stuck-sensor:CHANNEL        freeze a channel (position, p1, p2, supply)
  offset-sensor:CHANNEL:VALUE add VALUE (m or Pa) to a channel
  dropout-sensor:CHANNEL[:P]  channel reads 0 counts with probability P (default 1)
  silent-after:DURATION       send nothing from node time DURATION on (same as silent@DURATION)
  silent                      send nothing (still listens)
  no-heartbeat                stop the heartbeat
  stuck-valve:OPENING         the valve stays at OPENING (-1..1) whatever is commanded
  emcy:CODE                   send one EMCY with CODE (e.g. 0x7300)
Examples: drop-tpdo:0.1  delay-tpdo:300us  offset-sensor:p1:20000  corrupt-crc@1.5s
At run time faults are switched by the fault control frame on 0x680+node id (0x690):
`pneuma-plant fault-frame SPEC` prints it for `pneuma-can send`.";

/// Arguments of `pneuma-plant serve`.
#[derive(Debug, clap::Args)]
pub struct ServeArgs {
    /// Bus address: socketcan:IFACE | cannelloni:LOCAL_IP:LOCAL_PORT:REMOTE_IP:REMOTE_PORT |
    /// cannelloni-tcp-server:LISTEN_IP:PORT | cannelloni-tcp:SERVER_IP:PORT (or daq.bus in
    /// the config).
    #[arg(long, value_name = "BUS")]
    bus: Option<String>,
    /// CANopen node id, 1..=127, decimal or 0x hex (default 0x10).
    #[arg(long, value_name = "ID", value_parser = parse_node_id)]
    node_id: Option<NodeId>,
    /// Serve config (TOML): a [daq] table and the plant sections; see
    /// plant-emulator/serve.example.toml. Default: MODEL.md's plant, node defaults.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Clock: sync-stepped (each SYNC advances the plant by one period) or realtime.
    #[arg(long, value_name = "MODE", value_parser = parse_clock)]
    clock: Option<ClockMode>,
    /// Inject a fault (repeatable); see the SPEC grammar below.
    #[arg(long = "fault", value_name = "SPEC", long_help = FAULT_HELP)]
    faults: Vec<String>,
    /// Seed of the sensor noise and of random fault effects.
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// Nominal SYNC period, us (overrides daq.period_s).
    #[arg(long, value_name = "N")]
    period_us: Option<f64>,
    /// RPDO cycles that may be missing before the safe state (overrides daq.rpdo_deadline_periods).
    #[arg(long, value_name = "N")]
    rpdo_deadline_periods: Option<u32>,
    /// Go operational after boot without waiting for NMT start.
    #[arg(long)]
    start_operational: bool,
    /// Realtime clock tick, us (overrides daq.realtime_tick_s).
    #[arg(long, value_name = "N")]
    tick_us: Option<f64>,
    /// Stop after this many seconds of wall time (default: until SIGINT/SIGTERM).
    #[arg(long, value_name = "SECONDS")]
    duration: Option<f64>,
    /// Write the exit summary as JSON to FILE (it is also printed as one line on stdout).
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,
    /// Write the plant trace at each SYNC (columns t,u,y,v,p1,p2,z,friction,q1,q2 as
    /// `pneuma-plant offline`; u = the opening applied after the sample).
    #[arg(long, value_name = "OUT.csv")]
    trace_csv: Option<PathBuf>,
}

/// Arguments of `pneuma-plant fault-frame`.
#[derive(Debug, clap::Args)]
pub struct FaultFrameArgs {
    /// The fault to switch on (or off with --off); see `pneuma-plant serve --help`.
    #[arg(value_name = "SPEC", required_unless_present = "clear_all")]
    spec: Option<String>,
    /// Node id of the target, 1..=127 (default 0x10).
    #[arg(long, value_name = "ID", value_parser = parse_node_id, default_value = "0x10")]
    node_id: NodeId,
    /// Switch the fault of SPEC's kind (and channel) off instead.
    #[arg(long)]
    off: bool,
    /// Switch every fault off.
    #[arg(long, conflicts_with_all = ["spec", "off"])]
    clear_all: bool,
}

fn parse_node_id(text: &str) -> Result<NodeId, String> {
    let t = text.trim();
    let number = match t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        Some(hex) => u8::from_str_radix(hex, 16),
        None => t.parse::<u8>(),
    }
    .map_err(|_| format!("'{t}' is not a node id (1..=127, decimal or 0x hex)"))?;
    NodeId::new(number).map_err(|e| e.to_string())
}

fn parse_clock(text: &str) -> Result<ClockMode, String> {
    match text {
        "sync-stepped" => Ok(ClockMode::SyncStepped),
        "realtime" => Ok(ClockMode::Realtime),
        other => Err(format!(
            "'{other}' is not a clock (expected sync-stepped or realtime)"
        )),
    }
}

/// `pneuma-plant fault-frame`: prints the control frame as `ID#HEX`.
pub fn fault_frame(args: &FaultFrameArgs) -> anyhow::Result<()> {
    let control = if args.clear_all {
        FaultControl::ClearAll
    } else {
        let text = args.spec.as_deref().unwrap_or_default();
        let spec = FaultSpec::parse(text).map_err(|e| BadInput(e.to_string()))?;
        if spec.start_s > 0.0 {
            return Err(BadInput(format!(
                "{text}: a control frame acts at once; drop the @START"
            ))
            .into());
        }
        if args.off {
            FaultControl::Off {
                code: spec.kind.code(),
                channel: spec.kind.channel(),
            }
        } else {
            FaultControl::On(spec.kind)
        }
    };
    println!("{}", control.encode(args.node_id));
    Ok(())
}

/// The exit summary: the node's counters plus the shell's.
#[derive(Debug, Serialize)]
struct ServeSummary {
    bus: String,
    #[serde(flatten)]
    node: NodeSummary,
    /// Frames sent successfully by the transport.
    frames_out: u64,
    send_errors: u64,
    receive_errors: u64,
    trace_rows: u64,
    wall_s: f64,
    /// (frames in + frames out) per wall second.
    frames_per_s: f64,
    /// The RT setup achieved SCHED_FIFO (and memory locking, when asked).
    realtime_thread: bool,
    /// Realtime clock: plant ticks integrated (wall time / tick), and the largest distance
    /// between a frame's arrival and the tick it was sampled at, us.
    ticks: u64,
    max_tick_lateness_us: f64,
    /// Realtime clock: wake-ups at or past the RPDO deadline that found frames queued (this
    /// process stalled, not the master) and handled them before the deadline check.
    stall_catch_ups: u64,
}

/// What the I/O thread counted.
#[derive(Debug, Default)]
struct IoCounts {
    frames_out: u64,
    send_errors: u64,
    receive_errors: u64,
    trace_rows: u64,
    ticks: u64,
    max_tick_lateness_ns: u64,
    stall_catch_ups: u64,
    realtime_thread: bool,
}

/// Builds the config from the file and the options; errors are `BadInput`.
fn settle_config(args: &ServeArgs) -> anyhow::Result<(ServeConfig, Vec<FaultSpec>, BusAddress)> {
    let mut config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| BadInput(format!("--config {}: cannot read: {e}", path.display())))?;
            ServeConfig::from_toml_str(&text)
                .map_err(|e| BadInput(format!("--config {}: {e}", path.display())))?
        }
        None => ServeConfig::default(),
    };
    let daq = &mut config.daq;
    if let Some(node_id) = args.node_id {
        daq.node_id = node_id;
    }
    if let Some(clock) = args.clock {
        daq.clock = clock;
    }
    if let Some(seed) = args.seed {
        daq.seed = seed;
    }
    if let Some(period_us) = args.period_us {
        daq.period_s = period_us * 1e-6;
    }
    if let Some(periods) = args.rpdo_deadline_periods {
        daq.rpdo_deadline_periods = periods;
    }
    if args.start_operational {
        daq.start_operational = true;
    }
    if let Some(tick_us) = args.tick_us {
        daq.realtime_tick_s = tick_us * 1e-6;
    }
    if let Some(problem) = daq.problems().into_iter().next() {
        // name the option when it came from one
        let option = match problem.key.as_str() {
            "daq.period_s" if args.period_us.is_some() => "--period-us",
            "daq.rpdo_deadline_periods" if args.rpdo_deadline_periods.is_some() => {
                "--rpdo-deadline-periods"
            }
            "daq.realtime_tick_s" if args.tick_us.is_some() => "--tick-us",
            _ => "config",
        };
        return Err(BadInput(format!("{option}: {problem}")).into());
    }
    let mut faults = Vec::new();
    for text in daq.faults.iter().chain(&args.faults) {
        faults.push(FaultSpec::parse(text).map_err(|e| BadInput(format!("--fault {e}")))?);
    }
    let bus_text = match (&args.bus, &daq.bus) {
        (Some(text), _) => text.clone(),
        (None, Some(address)) => address.to_string(),
        (None, None) => {
            return Err(BadInput("--bus BUS is required (or daq.bus in --config)".into()).into())
        }
    };
    let bus: BusAddress = bus_text
        .parse()
        .map_err(|e| BadInput(format!("--bus: {e}")))?;
    if let Some(duration) = args.duration {
        if !(duration.is_finite() && duration > 0.0) {
            return Err(BadInput(format!(
                "--duration must be a finite number > 0, got {duration}"
            ))
            .into());
        }
    }
    Ok((config, faults, bus))
}

/// Runs the subcommand.
pub fn run(args: &ServeArgs) -> anyhow::Result<()> {
    let (config, faults, address) = settle_config(args)?;
    let plant = Plant::new(config.plant).map_err(|e| BadInput(e.to_string()))?;
    let settings = config.daq.node_settings();
    let mut trace = match &args.trace_csv {
        Some(path) => {
            let file = std::fs::File::create(path)
                .with_context(|| format!("creating {}", path.display()))?;
            let mut writer = BufWriter::with_capacity(1 << 16, file);
            writeln!(writer, "{CSV_HEADER}")
                .with_context(|| format!("writing {}", path.display()))?;
            Some(writer)
        }
        None => None,
    };
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .context("installing the SIGTERM/SIGINT handler")?;
    }
    let bus = open_bus(&address).with_context(|| format!("opening the bus {address}"))?;
    tracing::info!(
        bus = %address,
        node_id = format!("0x{:02X}", settings.node_id.get()),
        clock = settings.clock.name(),
        period_s = settings.period_s,
        rpdo_deadline_periods = settings.rpdo_deadline_periods,
        faults = faults.len(),
        "DAQ node starting"
    );
    let node = DaqNode::new(plant, settings, &faults);
    let rt_config = config.daq.realtime.clone();
    let tick_ns = (config.daq.realtime_tick_s * 1e9).round().max(1.0) as u64;
    let duration = args.duration.map(Duration::from_secs_f64);
    let thread_stop = Arc::clone(&stop);
    let started = Instant::now();
    let io = std::thread::Builder::new()
        .name("pneuma-plant-io".into())
        .spawn(
            move || -> anyhow::Result<(DaqNode, IoCounts, Option<BufWriter<std::fs::File>>)> {
                let mut io = IoLoop {
                    bus,
                    node,
                    trace,
                    counts: IoCounts::default(),
                    stop: thread_stop,
                    started: Instant::now(),
                    duration,
                };
                match pneuma_rt::apply(&rt_config) {
                    Ok(report) => io.counts.realtime_thread = report.realtime,
                    Err(error) => return Err(anyhow::Error::new(error).context("RT setup")),
                }
                match io.node.settings().clock {
                    ClockMode::SyncStepped => io.run_sync_stepped()?,
                    ClockMode::Realtime => io.run_realtime(tick_ns)?,
                }
                Ok((io.node, io.counts, io.trace))
            },
        )
        .context("starting the I/O thread")?;
    let (mut node, mut counts, trace_back) = io
        .join()
        .map_err(|_| anyhow::anyhow!("the I/O thread panicked"))??;
    trace = trace_back;
    let wall_s = started.elapsed().as_secs_f64();
    if let (Some(row), Some(writer)) = (node.finish(), trace.as_mut()) {
        writeln!(writer, "{}", row.csv_line()).context("writing the trace")?;
        counts.trace_rows += 1;
    }
    if let Some(mut writer) = trace {
        writer.flush().context("writing the trace")?;
    }
    let node_summary = node.summary();
    let summary = ServeSummary {
        bus: address.to_string(),
        frames_out: counts.frames_out,
        send_errors: counts.send_errors,
        receive_errors: counts.receive_errors,
        trace_rows: counts.trace_rows,
        wall_s,
        frames_per_s: if wall_s > 0.0 {
            (node_summary.frames_in + counts.frames_out) as f64 / wall_s
        } else {
            0.0
        },
        realtime_thread: counts.realtime_thread,
        ticks: counts.ticks,
        max_tick_lateness_us: counts.max_tick_lateness_ns as f64 / 1e3,
        stall_catch_ups: counts.stall_catch_ups,
        node: node_summary,
    };
    let n = &summary.node;
    tracing::info!(
        frames_in = n.frames_in,
        frames_out = summary.frames_out,
        send_errors = summary.send_errors,
        syncs = n.syncs,
        tpdo_sent = n.tpdo_sent,
        rpdo_valid = n.rpdo_valid,
        rpdo_rejected = n.rpdo_rejected.total(),
        faults_injected = n.faults_injected,
        safe_state_events = n.safe_state_events,
        emcy_sent = n.emcy_sent,
        node_time_s = n.node_time_s,
        wall_s,
        "DAQ node stopped"
    );
    let json = serde_json::to_string(&summary).context("serializing the summary")?;
    println!("{json}");
    if let Some(path) = &args.summary_json {
        std::fs::write(path, format!("{json}\n"))
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// The I/O thread's state.
struct IoLoop {
    bus: Box<dyn Bus>,
    node: DaqNode,
    trace: Option<BufWriter<std::fs::File>>,
    counts: IoCounts,
    stop: Arc<AtomicBool>,
    started: Instant,
    duration: Option<Duration>,
}

/// Below this time to the node's next timed work the sync-stepped loop polls.
const POLL_BELOW: Duration = Duration::from_millis(2);
/// Sleep between polls.
const POLL_SLEEP: Duration = Duration::from_micros(20);
/// Longest blocking receive (the stop flag is checked at least this often).
const LONGEST_WAIT: Duration = Duration::from_millis(50);
/// Most frames handled in one stall catch-up (see `catch_up_before_rpdo_deadline`).
const MAX_CATCH_UP_FRAMES: usize = 256;

impl IoLoop {
    fn now_ns(&self) -> u64 {
        self.started.elapsed().as_nanos() as u64
    }

    fn should_stop(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
            || self.duration.is_some_and(|d| self.started.elapsed() >= d)
    }

    /// Sends the frames and writes the trace row of `actions`.
    fn carry_out(&mut self, actions: &Actions) -> anyhow::Result<()> {
        for frame in actions.frames() {
            self.send(frame);
        }
        if let (Some(row), Some(writer)) = (actions.trace_row, self.trace.as_mut()) {
            writeln!(writer, "{}", row.csv_line()).context("writing the trace")?;
            self.counts.trace_rows += 1;
        }
        Ok(())
    }

    fn send(&mut self, frame: &CanFrame) {
        match self.bus.send(frame) {
            Ok(()) => self.counts.frames_out += 1,
            Err(error) => {
                self.counts.send_errors += 1;
                // a TCP server without a peer refuses every frame: say it now and then
                if self.counts.send_errors.is_power_of_two() {
                    tracing::warn!(%error, failed = self.counts.send_errors, "send failed");
                }
            }
        }
    }

    fn receive_error(&mut self, error: &io_drivers::BusError) {
        self.counts.receive_errors += 1;
        if self.counts.receive_errors.is_power_of_two() {
            tracing::warn!(%error, failed = self.counts.receive_errors, "receive failed");
        }
    }

    fn handle_frame(&mut self, frame: &CanFrame, now_ns: u64) -> anyhow::Result<()> {
        let actions = self.node.on_frame(frame, now_ns);
        self.carry_out(&actions)
    }

    fn tick(&mut self) -> anyhow::Result<()> {
        loop {
            let now = self.now_ns();
            let actions = self.node.on_tick(now);
            let more = actions.frame_count() > 0 && self.node.next_wakeup_ns() <= now;
            self.carry_out(&actions)?;
            if !more {
                return Ok(());
            }
        }
    }

    fn run_sync_stepped(&mut self) -> anyhow::Result<()> {
        let boot = self.node.boot(self.now_ns());
        self.carry_out(&boot)?;
        while !self.should_stop() {
            let now = self.now_ns();
            let until_wake = Duration::from_nanos(self.node.next_wakeup_ns().saturating_sub(now));
            let received = if until_wake > POLL_BELOW {
                self.bus
                    .recv_deadline(Instant::now() + until_wake.min(LONGEST_WAIT))
            } else {
                match self.bus.recv_deadline(Instant::now()) {
                    Ok(None) => {
                        std::thread::sleep(until_wake.min(POLL_SLEEP));
                        Ok(None)
                    }
                    other => other,
                }
            };
            match received {
                Ok(Some(frame)) => {
                    let now = self.now_ns();
                    self.handle_frame(&frame, now)?;
                }
                Ok(None) => {}
                Err(error) => {
                    self.receive_error(&error);
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
            self.tick()?;
        }
        Ok(())
    }

    /// This process woke at or past the RPDO deadline (it was descheduled: a loaded or
    /// virtualised host stalls a process for milliseconds now and then): the plant advances
    /// to now, the frames that queued during the stall are handled (at now: their arrival
    /// times are unknown), and only then is the deadline checked, so a master whose RPDOs
    /// kept coming is not put to the safe state for the emulator's own stall. A master that
    /// went quiet queued nothing, and the deadline expires as before. Wake-ups that found
    /// frames are counted as `stall_catch_ups` in the summary. Returns whether it ran.
    /// `first` is a frame already received (the wake-up's), handled before the queued ones.
    fn catch_up_before_rpdo_deadline(
        &mut self,
        ticks_now: u64,
        first: Option<&CanFrame>,
    ) -> anyhow::Result<bool> {
        let Some(expiry) = self.node.rpdo_deadline_node_ns() else {
            return Ok(false);
        };
        if ticks_now < expiry {
            return Ok(false);
        }
        let advanced = self.node.advance_wall_clock_deferring_deadline(ticks_now);
        self.carry_out(&advanced)?;
        let mut handled = 0;
        if let Some(frame) = first {
            self.handle_frame(frame, self.now_ns())?;
            handled += 1;
        }
        // bounded: a 1 kHz master queues a few frames per period of stall
        while handled < MAX_CATCH_UP_FRAMES {
            match self.bus.recv_deadline(Instant::now()) {
                Ok(Some(frame)) => {
                    self.handle_frame(&frame, self.now_ns())?;
                    handled += 1;
                }
                Ok(None) => break,
                Err(error) => {
                    self.receive_error(&error);
                    break;
                }
            }
        }
        if handled > 0 {
            self.counts.stall_catch_ups += 1;
        }
        let checked = self.node.check_rpdo_deadline_now();
        self.carry_out(&checked)?;
        Ok(true)
    }

    fn run_realtime(&mut self, tick_ns: u64) -> anyhow::Result<()> {
        let origin_ns = monotonic_now_ns();
        self.started = Instant::now();
        let boot = self.node.boot(0);
        self.carry_out(&boot)?;
        let node_now = |tick_ns: u64| {
            let now = monotonic_now_ns().saturating_sub(origin_ns);
            (now, now / tick_ns * tick_ns)
        };
        while !self.should_stop() {
            // the plant follows the wall clock in whole ticks, up to now
            let (now, ticks_now) = node_now(tick_ns);
            self.counts.ticks = ticks_now / tick_ns;
            self.catch_up_before_rpdo_deadline(ticks_now, None)?;
            let advanced = self.node.advance_wall_clock(ticks_now);
            self.carry_out(&advanced)?;
            self.tick()?;
            // sleep until a frame arrives or the next timed work: heartbeat, a delayed frame,
            // the tick at which the RPDO deadline expires
            let deadline_wake = self
                .node
                .rpdo_deadline_node_ns()
                .map_or(u64::MAX, |t| t.div_ceil(tick_ns) * tick_ns);
            let wake = self.node.next_wakeup_ns().min(deadline_wake);
            let until_wake = Duration::from_nanos(wake.saturating_sub(now));
            let received = if until_wake > POLL_BELOW {
                self.bus
                    .recv_deadline(Instant::now() + until_wake.min(LONGEST_WAIT))
            } else {
                match self.bus.recv_deadline(Instant::now()) {
                    Ok(None) => {
                        let sleep_to = origin_ns + wake.min(now + POLL_SLEEP.as_nanos() as u64);
                        sleep_until_ns(sleep_to)
                            .map_err(|e| anyhow::anyhow!("realtime wait: {e}"))?;
                        Ok(None)
                    }
                    other => other,
                }
            };
            match received {
                Ok(Some(frame)) => {
                    // sample at the frame's arrival: advance to its tick first
                    let (now, ticks_now) = node_now(tick_ns);
                    let lateness = now - ticks_now;
                    self.counts.max_tick_lateness_ns =
                        self.counts.max_tick_lateness_ns.max(lateness);
                    if self.catch_up_before_rpdo_deadline(ticks_now, Some(&frame))? {
                        // handled with the queue, before the deadline; the loop's top
                        // advances the plant to now
                        continue;
                    }
                    let advanced = self.node.advance_wall_clock(ticks_now);
                    self.carry_out(&advanced)?;
                    self.handle_frame(&frame, self.now_ns())?;
                }
                Ok(None) => {}
                Err(error) => {
                    self.receive_error(&error);
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
        }
        Ok(())
    }
}
