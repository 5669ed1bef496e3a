//! The one launcher of the multi-process tests: an axis's processes (`pneuma-plant serve`,
//! `pneumad run`, `pneuma-logger record`) started from the built binaries on one bus, each
//! writing its log and summary into the stack's temp dir.
//!
//! ```no_run
//! use testkit::stack::{Stack, EmulatorClock};
//! let stack = Stack::udp("example-axis");
//! let config = stack.daemon_config_from_example(&[("loop", "max_missed_samples", 10.into())]);
//! let emulator = stack.emulator(EmulatorClock::SyncStepped).spawn();
//! let run = stack.daemon(&config).duration_s(2.0).run();
//! testkit::stack::stop(emulator, libc::SIGTERM);
//! assert!(run.success, "{}", run.stderr);
//! ```
//!
//! The bus is cannelloni UDP on loopback with fresh ports ([`Stack::udp`]), the same with both
//! sides sending to a tap port in between ([`Stack::udp_tapped`]), or any pair of bus addresses
//! ([`Stack::on_bus`], e.g. vcan). `PNEUMA_KEEP_TEST_DIRS=1` keeps the dirs (their paths are
//! printed). `scripts/lib/stack.sh` is the same launcher for the scripts.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::binaries::workspace_binary;
use crate::ports::free_udp_port;

/// How long [`stop`] waits after the signal before SIGKILL.
const STOP_GRACE: Duration = Duration::from_secs(10);

/// A built binary of the workspace; panics with the command that builds it.
pub fn binary(name: &str) -> PathBuf {
    workspace_binary(name)
        .unwrap_or_else(|| panic!("{name} not built: run `cargo build --release --bins` first"))
}

/// The cannelloni UDP ports of a loopback stack.
#[derive(Debug, Clone, Copy)]
pub struct UdpPorts {
    pub daemon: u16,
    pub emulator: u16,
    /// The port both sides send to (a tap in between), when tapped.
    pub tap: Option<u16>,
}

/// The emulator's clock (`pneuma-plant serve --clock`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EmulatorClock {
    /// One plant period per SYNC: cycle counts are exact, timing does not matter.
    SyncStepped,
    /// The wall clock.
    Realtime,
}

impl EmulatorClock {
    pub fn as_arg(self) -> &'static str {
        match self {
            EmulatorClock::SyncStepped => "sync-stepped",
            EmulatorClock::Realtime => "realtime",
        }
    }
}

/// One axis's processes and files.
pub struct Stack {
    dir: tempfile::TempDir,
    axis: String,
    daemon_bus: String,
    emulator_bus: String,
    ports: Option<UdpPorts>,
}

impl Stack {
    /// Cannelloni UDP on loopback, fresh ports.
    pub fn udp(axis: &str) -> Self {
        Self::udp_with(axis, false)
    }

    /// Cannelloni UDP on loopback where both sides send to a third port (a tap the test runs).
    pub fn udp_tapped(axis: &str) -> Self {
        Self::udp_with(axis, true)
    }

    fn udp_with(axis: &str, tapped: bool) -> Self {
        let ports = UdpPorts {
            daemon: free_udp_port(),
            emulator: free_udp_port(),
            tap: tapped.then(free_udp_port),
        };
        let daemon_remote = ports.tap.unwrap_or(ports.emulator);
        let emulator_remote = ports.tap.unwrap_or(ports.daemon);
        let mut stack = Self::on_bus(
            axis,
            &format!(
                "cannelloni:127.0.0.1:{}:127.0.0.1:{daemon_remote}",
                ports.daemon
            ),
            &format!(
                "cannelloni:127.0.0.1:{}:127.0.0.1:{emulator_remote}",
                ports.emulator
            ),
        );
        stack.ports = Some(ports);
        stack
    }

    /// Any two bus addresses: the daemon's and the emulator's (the same one for vcan).
    pub fn on_bus(axis: &str, daemon_bus: &str, emulator_bus: &str) -> Self {
        let keep = std::env::var_os("PNEUMA_KEEP_TEST_DIRS").is_some();
        let dir = tempfile::Builder::new()
            .prefix(&format!("{axis}-"))
            .disable_cleanup(keep)
            .tempdir()
            .expect("a temp dir");
        if keep {
            eprintln!("stack {axis}: files kept in {}", dir.path().display());
        }
        Self {
            dir,
            axis: axis.to_owned(),
            daemon_bus: daemon_bus.to_owned(),
            emulator_bus: emulator_bus.to_owned(),
            ports: None,
        }
    }

    /// The shm axis name of the stack.
    pub fn axis(&self) -> &str {
        &self.axis
    }

    pub fn daemon_bus(&self) -> &str {
        &self.daemon_bus
    }

    pub fn emulator_bus(&self) -> &str {
        &self.emulator_bus
    }

    /// The UDP ports, for a loopback stack.
    pub fn ports(&self) -> Option<UdpPorts> {
        self.ports
    }

    /// A file in the stack's dir.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// Writes `text` to the stack's file `name`; returns its path.
    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let path = self.path(name);
        std::fs::write(&path, text).unwrap_or_else(|e| panic!("write {}: {e}", path.display()));
        path
    }

    /// A file's text, empty when it is missing (a process that never wrote its log).
    pub fn read(&self, name: &str) -> String {
        std::fs::read_to_string(self.path(name)).unwrap_or_default()
    }

    /// A JSON file of the stack (a summary or stats), `Null` when missing or unreadable.
    pub fn read_json(&self, name: &str) -> serde_json::Value {
        serde_json::from_str(&self.read(name)).unwrap_or(serde_json::Value::Null)
    }

    /// `pneumad.toml`: `daemon/pneumad.example.toml` (every default) with this stack's bus and
    /// axis, no mlockall or CPU latency hold of the test machine, and `edits` as
    /// (section, key, value).
    pub fn daemon_config_from_example(&self, edits: &[(&str, &str, toml::Value)]) -> PathBuf {
        self.daemon_config_from("pneumad.example.toml", edits)
    }

    /// `pneumad.toml` for a CiA 401 module (`bus.profile = "cia401"`, against `pneuma-plant
    /// serve --profile cia401`): `daemon/pneumad.cia401.example.toml` (its `[bus]`, `[cia401]`
    /// and i16 `[scaling]`, every other default) with this stack's bus and axis, no mlockall
    /// or CPU latency hold, and `edits` as (section, key, value).
    pub fn daemon_config_from_cia401_example(
        &self,
        edits: &[(&str, &str, toml::Value)],
    ) -> PathBuf {
        self.daemon_config_from("pneumad.cia401.example.toml", edits)
    }

    /// `daemon/EXAMPLE` with the stack's bus and axis and `edits`, written as `pneumad.toml`.
    fn daemon_config_from(&self, example: &str, edits: &[(&str, &str, toml::Value)]) -> PathBuf {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../daemon")
            .join(example);
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut config: toml::Table = text.parse().expect("the example config parses");
        let mut set = |section: &str, key: &str, value: toml::Value| {
            let table = config
                .entry(section)
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if let toml::Value::Table(table) = table {
                table.insert(key.to_owned(), value);
            }
        };
        set("bus", "address", self.daemon_bus.clone().into());
        set("shm", "axis", self.axis.clone().into());
        set("realtime", "lock_memory", false.into());
        set("realtime", "hold_cpu_dma_latency", false.into());
        for (section, key, value) in edits {
            set(section, key, value.clone());
        }
        self.write(
            "pneumad.toml",
            &toml::to_string(&config).expect("config encodes"),
        )
    }

    /// `pneuma-plant serve` on the stack's bus (seed 7, summary `plant.json`, log
    /// `plant.stderr.log`).
    pub fn emulator(&self, clock: EmulatorClock) -> EmulatorCommand<'_> {
        EmulatorCommand {
            stack: self,
            clock,
            config: None,
            args: Vec::new(),
        }
    }

    /// `pneumad run --arm` with `config` (stats `stats.json`, log `pneumad.stderr.log`).
    pub fn daemon(&self, config: &Path) -> DaemonCommand<'_> {
        DaemonCommand {
            stack: self,
            config: config.to_owned(),
            duration_s: 2.0,
            arm: true,
            env: Vec::new(),
        }
    }

    /// `pneuma-logger record` of the stack's axis into `NAME.mcap` (summary `NAME.json`, log
    /// `NAME.stderr.log`).
    pub fn spawn_logger(&self, name: &str) -> Child {
        Command::new(binary("pneuma-logger"))
            .args(["record", "--axis", &self.axis, "--wait", "30", "--out"])
            .arg(self.path(&format!("{name}.mcap")))
            .arg("--summary-json")
            .arg(self.path(&format!("{name}.json")))
            .stdout(Stdio::null())
            .stderr(self.log_file(&format!("{name}.stderr.log")))
            .spawn()
            .expect("start pneuma-logger")
    }

    /// `pneumad replay NAME.mcap --out NAME-replay ARGS...`: its summary (stdout, JSON), `Null`
    /// when it fails (its stderr then in `NAME-replay.stderr.log`).
    pub fn replay(&self, name: &str, args: &[&str]) -> serde_json::Value {
        let out = Command::new(binary("pneumad"))
            .arg("replay")
            .arg(self.path(&format!("{name}.mcap")))
            .arg("--out")
            .arg(self.path(&format!("{name}-replay")))
            .args(args)
            .env("NO_COLOR", "1")
            .stderr(self.log_file(&format!("{name}-replay.stderr.log")))
            .output();
        out.ok()
            .filter(|out| out.status.success())
            .and_then(|out| serde_json::from_slice(&out.stdout).ok())
            .unwrap_or(serde_json::Value::Null)
    }

    /// `NAME.mcap` exported as CSV text (`pneuma-logger export --csv`), `None` when it fails.
    pub fn recording_csv(&self, name: &str) -> Option<String> {
        let csv = self.path(&format!("{name}.csv"));
        let exported = Command::new(binary("pneuma-logger"))
            .args(["export", "--csv"])
            .arg(&csv)
            .arg(self.path(&format!("{name}.mcap")))
            .output()
            .is_ok_and(|out| out.status.success());
        exported
            .then(|| std::fs::read_to_string(&csv).ok())
            .flatten()
    }

    /// The daemon's log (stderr) so far.
    pub fn daemon_log(&self) -> String {
        self.read("pneumad.stderr.log")
    }

    fn log_file(&self, name: &str) -> std::fs::File {
        std::fs::File::create(self.path(name)).expect("create a log file in the stack's dir")
    }
}

/// The emulator's command line, built up; [`EmulatorCommand::spawn`] starts it.
pub struct EmulatorCommand<'a> {
    stack: &'a Stack,
    clock: EmulatorClock,
    config: Option<PathBuf>,
    args: Vec<OsString>,
}

impl EmulatorCommand<'_> {
    /// The emulator's config file (default: a `[daq]` table without mlockall).
    pub fn config(mut self, path: &Path) -> Self {
        self.config = Some(path.to_owned());
        self
    }

    /// A `--fault SPEC`.
    pub fn fault(self, spec: &str) -> Self {
        self.args(["--fault", spec])
    }

    /// The emulator's trace of every SYNC into `trace.csv`.
    pub fn trace(self) -> Self {
        let path = self.stack.path("trace.csv");
        self.args([OsString::from("--trace-csv"), path.into_os_string()])
    }

    /// Further arguments (e.g. `["--rpdo-deadline-periods", "20"]`).
    pub fn args<I, S>(mut self, args: I) -> Self
    where
        I: IntoIterator<Item = S>,
        S: Into<OsString>,
    {
        self.args.extend(args.into_iter().map(Into::into));
        self
    }

    pub fn spawn(self) -> Child {
        let stack = self.stack;
        let config = self.config.unwrap_or_else(|| {
            stack.write("plant.toml", "[daq]\n[daq.realtime]\nlock_memory = false\n")
        });
        Command::new(binary("pneuma-plant"))
            .args(["serve", "--seed", "7", "--bus", stack.emulator_bus()])
            .args(["--clock", self.clock.as_arg()])
            .arg("--config")
            .arg(config)
            .arg("--summary-json")
            .arg(stack.path("plant.json"))
            .args(self.args)
            .stdout(Stdio::null())
            .stderr(stack.log_file("plant.stderr.log"))
            .spawn()
            .expect("start pneuma-plant")
    }
}

/// The daemon's command line, built up.
pub struct DaemonCommand<'a> {
    stack: &'a Stack,
    config: PathBuf,
    duration_s: f64,
    arm: bool,
    env: Vec<(String, String)>,
}

/// What a daemon run left behind.
pub struct DaemonRun {
    /// `--stats-json` (`Null` when it was not written).
    pub stats: serde_json::Value,
    /// Its log (stderr).
    pub stderr: String,
    /// It exited 0 within its duration plus 30 s.
    pub success: bool,
}

impl DaemonCommand<'_> {
    /// `--duration` (default 2 s).
    pub fn duration_s(mut self, seconds: f64) -> Self {
        self.duration_s = seconds;
        self
    }

    /// Without `--arm`.
    pub fn unarmed(mut self) -> Self {
        self.arm = false;
        self
    }

    /// An environment variable of the daemon (e.g. `NOTIFY_SOCKET`).
    pub fn env(mut self, key: &str, value: &str) -> Self {
        self.env.push((key.to_owned(), value.to_owned()));
        self
    }

    pub fn spawn(self) -> Child {
        let stack = self.stack;
        let _ = std::fs::remove_file(stack.path("stats.json"));
        let mut command = Command::new(binary("pneumad"));
        command.arg("run");
        if self.arm {
            command.arg("--arm");
        }
        command
            .args(["--duration", &self.duration_s.to_string(), "--config"])
            .arg(&self.config)
            .arg("--stats-json")
            .arg(stack.path("stats.json"))
            .env("NO_COLOR", "1")
            .env("RUST_LOG", "info,iceoryx2_bb_loggers=error")
            .env_remove("NOTIFY_SOCKET")
            .envs(self.env.iter().map(|(key, value)| (key, value)))
            .stdout(Stdio::null())
            .stderr(stack.log_file("pneumad.stderr.log"))
            .spawn()
            .expect("start pneumad")
    }

    /// Runs the daemon to its end (killed past its duration + 30 s).
    pub fn run(self) -> DaemonRun {
        let stack = self.stack;
        let duration_s = self.duration_s;
        let daemon = self.spawn();
        stack.wait_daemon(daemon, duration_s)
    }
}

impl Stack {
    /// Waits for a daemon started by [`DaemonCommand::spawn`] (SIGTERM past its duration +
    /// 30 s) and collects its run.
    pub fn wait_daemon(&self, mut daemon: Child, duration_s: f64) -> DaemonRun {
        let deadline = Instant::now() + Duration::from_secs_f64(duration_s + 30.0);
        let success = loop {
            match daemon.try_wait() {
                Ok(Some(status)) => break status.success(),
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                _ => {
                    stop(daemon, libc::SIGTERM);
                    break false;
                }
            }
        };
        DaemonRun {
            stats: self.read_json("stats.json"),
            stderr: self.daemon_log(),
            success,
        }
    }
}

/// Stops `child` with `signal` (SIGTERM, SIGINT, ...), SIGKILL after 10 s; reaps it.
pub fn stop(mut child: Child, signal: i32) {
    if matches!(child.try_wait(), Ok(None)) {
        crate::process::signal(&child, signal);
        let deadline = Instant::now() + STOP_GRACE;
        while matches!(child.try_wait(), Ok(None)) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        if matches!(child.try_wait(), Ok(None)) {
            let _ = child.kill();
        }
    }
    let _ = child.wait();
}

/// The faults of a daemon's stats JSON as (name, cycle), in the order they latched.
pub fn faults(stats: &serde_json::Value) -> Vec<(String, u64)> {
    stats["faults"]
        .as_array()
        .map(|faults| {
            faults
                .iter()
                .filter_map(|f| Some((f["fault"].as_str()?.to_owned(), f["cycle"].as_u64()?)))
                .collect()
        })
        .unwrap_or_default()
}

/// The names of [`faults`].
pub fn fault_names(stats: &serde_json::Value) -> Vec<String> {
    faults(stats).into_iter().map(|(name, _)| name).collect()
}
