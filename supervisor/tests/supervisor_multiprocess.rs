//! Multi-process tests of `pneuma-supervisor` against the synthetic daemon
//! `pneuma-testpub`: commands round trip (accepted ones change the published state,
//! invalid ones are rejected with a reason and change nothing), no-daemon exit codes, and the
//! TUI in tmux (axis, state, moving values, keys, SIGKILL and re-attach).

use std::process::{Child, Command, Output, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use serde_json::Value;

const SUPERVISOR: &str = env!("CARGO_BIN_EXE_pneuma-supervisor");
/// The synthetic daemon (crate pneuma-testpub; `cargo test --workspace` and
/// `cargo build --bins` build it).
fn testpub() -> std::path::PathBuf {
    testkit::binaries::workspace_binary("pneuma-testpub")
        .expect("pneuma-testpub not built: run `cargo build --workspace --bins` first")
}

fn unique_axis(tag: &str) -> String {
    format!("sv{}-{tag}", std::process::id())
}

fn spawn_daemon(axis: &str, extra: &[&str]) -> Child {
    Command::new(testpub())
        .args(["--axis", axis, "--duration", "60"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the synthetic daemon")
}

/// SIGTERM, then the daemon's JSON summary.
fn stop_daemon(child: Child) -> Value {
    // SAFETY: kill(2) on our own, not yet reaped child.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let output = child.wait_with_output().unwrap();
    assert!(
        output.status.success(),
        "daemon failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    serde_json::from_str(stdout.lines().last().unwrap_or_default()).unwrap()
}

/// `pneuma-supervisor` processes run so far by [`supervisor`] (each a short-lived subscriber).
static SUPERVISOR_RUNS: AtomicU64 = AtomicU64::new(0);

fn supervisor(axis: &str, args: &[&str]) -> Output {
    SUPERVISOR_RUNS.fetch_add(1, Ordering::Relaxed);
    Command::new(SUPERVISOR)
        .args(["--axis", axis])
        .args(args)
        .output()
        .unwrap()
}

fn stdout(output: &Output) -> String {
    String::from_utf8_lossy(&output.stdout).into_owned()
}

/// `status --json`, retried until the daemon answers.
fn status(axis: &str) -> Value {
    let deadline = Instant::now() + Duration::from_secs(15);
    loop {
        let output = supervisor(axis, &["status", "--json"]);
        if output.status.success() {
            return serde_json::from_slice(&output.stdout).unwrap();
        }
        assert!(
            Instant::now() < deadline,
            "no status: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Runs a command and checks its exit code; returns its output line(s).
fn command(axis: &str, args: &[&str], expected_code: i32) -> String {
    let output = supervisor(axis, args);
    assert_eq!(
        output.status.code(),
        Some(expected_code),
        "{args:?}: stdout {} stderr {}",
        stdout(&output),
        String::from_utf8_lossy(&output.stderr)
    );
    stdout(&output)
}

#[test]
fn commands_change_the_published_state_and_invalid_ones_change_nothing() {
    let axis = unique_axis("cmd");
    let runs_before = SUPERVISOR_RUNS.load(Ordering::Relaxed);
    let daemon = spawn_daemon(&axis, &[]);
    let initial = status(&axis);
    assert_eq!(initial["state"], "Ready");
    assert_eq!(initial["law"], "prop");

    // Invalid: rejected with a reason, nothing changes.
    let answer = command(&axis, &["gains", "kp=-1"], 1);
    assert!(answer.contains("rejected [non_positive_gain]"), "{answer}");
    // one atomic set: a good kp with a bad phi applies nothing
    let answer = command(&axis, &["gains", "kp=50", "phi=-1"], 1);
    assert!(answer.contains("rejected [non_positive_gain]"), "{answer}");
    assert!(answer.contains("nothing applied"), "{answer}");
    let answer = command(&axis, &["gains", "kp=1e9"], 1);
    assert!(answer.contains("rejected [gain_out_of_range]"), "{answer}");
    let answer = command(
        &axis,
        &["trajectory", "sine", "--amplitude", "0.45", "--omega", "50"],
        1,
    );
    assert!(
        answer.contains("peak speed 22.5 m/s exceeds limits.max_speed_mps = 2 m/s"),
        "{answer}"
    );
    let answer = command(
        &axis,
        &["trajectory", "sine", "--amplitude", "0.6", "--omega", "2"],
        1,
    );
    assert!(answer.contains("trajectory_outside_stroke"), "{answer}");
    let answer = command(&axis, &["trajectory", "move", "--to", "1.5"], 1);
    assert!(answer.contains("trajectory_outside_stroke"), "{answer}");
    let answer = command(&axis, &["reset"], 1);
    assert!(answer.contains("not_faulted"), "{answer}");
    let after_rejects = status(&axis);
    assert_eq!(after_rejects["state"], "Ready");
    assert_eq!(after_rejects["law"], "prop");
    assert!(
        after_rejects["y_d"].as_f64().unwrap() <= 0.95 + 1e-9,
        "the rejected move did not happen"
    );
    // An unknown law never leaves the command line.
    let output = supervisor(&axis, &["law", "pid"]);
    assert_eq!(output.status.code(), Some(2));

    // Accepted: each shows in the published state.
    assert!(command(&axis, &["law", "vsc"], 0).contains("accepted"));
    assert_eq!(status(&axis)["law"], "vsc");
    assert!(command(&axis, &["arm"], 0).contains("state Running"));
    assert_eq!(status(&axis)["state"], "Running");
    command(&axis, &["gains", "kp=120", "lambda=25"], 0);
    command(
        &axis,
        &["trajectory", "move", "--to", "0.3", "--time", "0.2"],
        0,
    );
    std::thread::sleep(Duration::from_millis(600));
    let moved = status(&axis);
    assert!(
        (moved["y_d"].as_f64().unwrap() - 0.3).abs() < 1e-9,
        "{moved}"
    );
    assert_eq!(moved["adaptation_on"], true);
    command(&axis, &["adaptation", "off"], 0);
    assert_eq!(status(&axis)["adaptation_on"], false);
    command(&axis, &["arm"], 1); // already running
    command(&axis, &["disarm"], 0);
    assert_eq!(status(&axis)["state"], "Ready");

    let text = command(&axis, &["status"], 0);
    assert!(text.contains(&format!("axis {axis}: Ready")), "{text}");
    let summary = stop_daemon(daemon);
    // 14: `gains kp=120 lambda=25` is one atomic set, one request
    assert_eq!(summary["commands_answered"], 14, "{summary}");
    // Each `pneuma-supervisor` run is a subscriber that attaches and leaves; a sample sent
    // while one is leaving counts it as not delivered (a CI run: 1). A subscriber whose buffer
    // filled would miss every sample from then on: thousands.
    let clients = SUPERVISOR_RUNS.load(Ordering::Relaxed) - runs_before;
    let discarded = summary["state_discarded"].as_u64().unwrap();
    assert!(
        discarded <= clients,
        "{discarded} discarded, {clients} clients: {summary}"
    );
}

#[test]
fn arm_while_faulted_is_rejected_until_reset() {
    let axis = unique_axis("flt");
    let daemon = spawn_daemon(&axis, &["--fault-at-cycle", "100"]);
    let deadline = Instant::now() + Duration::from_secs(15);
    while status(&axis)["state"] != "Fault" {
        assert!(Instant::now() < deadline, "no fault");
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(status(&axis)["faults"][0], "following_error");
    let answer = command(&axis, &["arm"], 1);
    assert!(answer.contains("rejected [arm_while_faulted]"), "{answer}");
    assert_eq!(status(&axis)["state"], "Fault");
    command(&axis, &["reset"], 0);
    let after_reset = status(&axis);
    assert_eq!(after_reset["state"], "Ready");
    assert_eq!(after_reset["faults"].as_array().unwrap().len(), 0);
    command(&axis, &["arm"], 0);
    assert_eq!(status(&axis)["state"], "Running");
    let events = status(&axis)["recent_events"].clone();
    assert!(events.to_string().contains("Ready -> Running"), "{events}");
    stop_daemon(daemon);
}

#[test]
fn without_a_daemon_commands_exit_3() {
    let axis = unique_axis("none");
    for args in [&["status"][..], &["arm"][..], &["gains", "kd=3"][..]] {
        let output = supervisor(&axis, args);
        assert_eq!(output.status.code(), Some(3), "{args:?}");
        assert!(
            String::from_utf8_lossy(&output.stderr).contains("daemon not running"),
            "{args:?}"
        );
    }
}

fn tmux(args: &[&str]) -> Output {
    Command::new("tmux")
        .args(args)
        .output()
        .expect("tmux is needed (scripts/deps/apt.txt)")
}

fn capture(session: &str) -> String {
    stdout(&tmux(&["capture-pane", "-p", "-t", session]))
}

fn wait_for_screen(session: &str, needle: &str) -> String {
    wait_for_screen_all(session, &[needle])
}

/// Waits until one capture shows every needle (a capture can fall between two partial redraws).
fn wait_for_screen_all(session: &str, needles: &[&str]) -> String {
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let screen = capture(session);
        if needles.iter().all(|needle| screen.contains(needle)) {
            return screen;
        }
        assert!(
            Instant::now() < deadline,
            "screen never showed {needles:?}:\n{screen}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Kills the tmux session when the test ends, also when it fails.
struct SessionGuard(String);

impl Drop for SessionGuard {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["kill-session", "-t", &self.0])
            .output();
    }
}

fn start_watch(session: &str, axis: &str) {
    let command = format!("exec {SUPERVISOR} --axis {axis} watch");
    let output = tmux(&[
        "new-session",
        "-d",
        "-s",
        session,
        "-x",
        "160",
        "-y",
        "50",
        &command,
    ]);
    assert!(
        output.status.success(),
        "tmux: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// Whether `pid` exists and is not a zombie.
fn process_alive(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat
            .rsplit(')')
            .next()
            .is_some_and(|rest| !rest.trim_start().starts_with('Z')),
        Err(_) => false,
    }
}

fn cycle_on_screen(screen: &str) -> Option<u64> {
    let rest = &screen[screen.find(" cycle ")? + 7..];
    rest.split_whitespace().next()?.parse().ok()
}

#[test]
fn tui_in_tmux_shows_axis_state_and_moving_values_survives_sigkill_and_reattaches() {
    let axis = unique_axis("tui");
    let session = format!("pneuma-test-{axis}");
    let _cleanup = SessionGuard(session.clone());
    start_watch(&session, &axis);
    wait_for_screen(&session, &format!("daemon not running on axis {axis}"));

    let daemon = spawn_daemon(&axis, &["--armed"]);
    let first = wait_for_screen_all(
        &session,
        &["state Running", "y, y_d [m]", "Q_hat", "events"],
    );
    assert!(first.contains(&format!("axis {axis}")), "{first}");
    assert!(
        first.contains("y, y_d [m]") && first.contains("Q_hat"),
        "{first}"
    );
    std::thread::sleep(Duration::from_millis(700));
    let second = capture(&session);
    let (a, b) = (cycle_on_screen(&first), cycle_on_screen(&second));
    assert!(a.is_some() && b > a, "values do not move: {a:?} -> {b:?}");

    // Keys: d disarms (the daemon's state changes), a arms again.
    tmux(&["send-keys", "-t", &session, "d"]);
    wait_for_screen(&session, "state Ready");
    tmux(&["send-keys", "-t", &session, "a"]);
    wait_for_screen(&session, "state Running");

    // SIGKILL the UI: the daemon keeps running and a new UI attaches.
    let pane_pid = stdout(&tmux(&["list-panes", "-t", &session, "-F", "#{pane_pid}"]));
    let pid: i32 = pane_pid.trim().parse().unwrap();
    // SAFETY: kill(2) on the supervisor process that tmux runs for this test.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
    std::thread::sleep(Duration::from_millis(1500));
    tmux(&["kill-session", "-t", &session]);
    assert_eq!(status(&axis)["state"], "Running", "daemon unaffected");
    start_watch(&session, &axis);
    let again = wait_for_screen(&session, "state Running");
    assert!(again.contains(&format!("axis {axis}")));
    // Closing the terminal (tmux session killed) ends the UI instead of leaving it spinning.
    let pid: i32 = stdout(&tmux(&["list-panes", "-t", &session, "-F", "#{pane_pid}"]))
        .trim()
        .parse()
        .unwrap();
    tmux(&["kill-session", "-t", &session]);
    let deadline = Instant::now() + Duration::from_secs(10);
    while process_alive(pid) {
        assert!(
            Instant::now() < deadline,
            "supervisor {pid} still runs after its terminal closed"
        );
        std::thread::sleep(Duration::from_millis(50));
    }

    let summary = stop_daemon(daemon);
    // The killed UI's subscription was cleaned up before its buffer could fill.
    assert_eq!(summary["state_discarded"], 0, "{summary}");
    assert!(summary["commands_answered"].as_u64().unwrap() >= 2);
}

#[test]
fn only_the_daemons_user_may_attach() {
    let axis = unique_axis("perm");
    let daemon = spawn_daemon(&axis, &[]);
    status(&axis); // the daemon is up
                   // iceoryx2's shared-memory segments are owner-only: the model of README.md.
    let mut segments = 0;
    for entry in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with("iox2_") && name.ends_with(".data") {
            use std::os::unix::fs::PermissionsExt;
            let mode = entry.metadata().unwrap().permissions().mode() & 0o777;
            assert_eq!(mode & 0o077, 0, "{name} has mode {mode:o}");
            segments += 1;
        }
    }
    assert!(segments >= 1, "no iceoryx2 data segment found");
    // Another user is refused with a message that says what to do (needs root to switch user).
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        let output = Command::new("setpriv")
            .args([
                "--reuid=65534",
                "--regid=65534",
                "--clear-groups",
                SUPERVISOR,
                "--axis",
                &axis,
                "arm",
            ])
            .output()
            .expect("setpriv (util-linux)");
        assert_eq!(output.status.code(), Some(3));
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(
            stderr.contains("permission denied") && stderr.contains("sudo -u pneuma"),
            "{stderr}"
        );
        assert_eq!(
            status(&axis)["state"],
            "Ready",
            "the refused arm changed nothing"
        );
    }
    stop_daemon(daemon);
}
