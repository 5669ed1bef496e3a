//! Multi-process tests of `pneuma-logger` against the synthetic daemon `pneuma-testpub`:
//! every cycle recorded, python's `mcap` reader reads it back, SIGKILL leaves the daemon
//! unaffected and a new logger re-attaches, SIGINT/SIGTERM close the files cleanly.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use pneuma_logger::export::read_state_samples;
use serde_json::Value;

const LOGGER: &str = env!("CARGO_BIN_EXE_pneuma-logger");
/// The synthetic daemon (crate pneuma-testpub; `cargo test --workspace` and
/// `cargo build --bins` build it).
fn testpub() -> std::path::PathBuf {
    testkit::binaries::workspace_binary("pneuma-testpub")
        .expect("pneuma-testpub not built: run `cargo build --workspace --bins` first")
}

fn unique_axis(tag: &str) -> String {
    format!("lg{}-{tag}", std::process::id())
}

use testkit::process::{finish, signal, spawn};

/// `pneuma-logger record --axis AXIS --out OUT --wait 30 EXTRA...` (it waits for the daemon).
fn record(axis: &str, out: &str, extra: &[&str]) -> std::process::Child {
    let mut args = vec!["record", "--axis", axis, "--out", out, "--wait", "30"];
    args.extend_from_slice(extra);
    spawn(LOGGER, &args)
}

fn json_of(output: &Output) -> Value {
    let stdout = String::from_utf8_lossy(&output.stdout);
    let line = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(line).unwrap_or_else(|error| {
        panic!(
            "not JSON ({error}): {stdout}\nstderr: {}",
            String::from_utf8_lossy(&output.stderr)
        )
    })
}

use libc::{SIGINT, SIGKILL, SIGTERM};

/// `pneuma-logger record`'s default state buffer (samples), `--state-buffer` unset.
const LOGGER_STATE_BUFFER: u64 = 4096;

/// The cycle of the axis's latest diagnostics record, waiting up to 10 s for one.
fn latest_diagnostics_cycle(axis: &str) -> u64 {
    let axis = shm_schema::AxisName::new(axis).unwrap();
    let client = shm_schema::ClientNode::new(&axis, "test-probe").unwrap();
    let diagnostics = client.open_diagnostics().unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(record) = diagnostics.receive().unwrap() {
            return record.cycle;
        }
        assert!(Instant::now() < deadline, "no diagnostics record on {axis}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn read_summary(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn state_cycles(path: &Path) -> Vec<u64> {
    let bytes = std::fs::read(path).unwrap();
    let (_topic, samples) = read_state_samples(&bytes).unwrap();
    samples.iter().map(|s| s.cycle).collect()
}

fn assert_consecutive(cycles: &[u64]) {
    assert!(!cycles.is_empty());
    for pair in cycles.windows(2) {
        assert_eq!(
            pair[1],
            pair[0] + 1,
            "gap between cycles {} and {}",
            pair[0],
            pair[1]
        );
    }
}

#[test]
fn ten_seconds_at_1khz_every_cycle_recorded_and_python_reads_it_back() {
    let axis = unique_axis("full");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run.mcap");
    let summary_path = dir.path().join("summary.json");
    // The logger waits for the daemon; the daemon waits for the logger before cycle 0.
    let logger = record(
        &axis,
        out.to_str().unwrap(),
        &[
            "--duration",
            "11.5",
            "--summary-json",
            summary_path.to_str().unwrap(),
        ],
    );
    let daemon = spawn(
        testpub(),
        &[
            "--axis",
            &axis,
            "--duration",
            "10",
            "--armed",
            "--wait-for-subscribers",
            "1",
        ],
    );
    let daemon_output = finish(daemon, Duration::from_secs(60));
    assert!(
        daemon_output.status.success(),
        "{}",
        String::from_utf8_lossy(&daemon_output.stderr)
    );
    let logger_output = finish(logger, Duration::from_secs(60));
    assert!(
        logger_output.status.success(),
        "{}",
        String::from_utf8_lossy(&logger_output.stderr)
    );

    let published = json_of(&daemon_output);
    let cycles = published["cycles"].as_u64().unwrap();
    assert!(
        cycles > 5000,
        "the synthetic daemon ran only {cycles} cycles"
    );
    assert_eq!(published["state_discarded"], 0);
    let summary = read_summary(&summary_path);
    assert_eq!(summary["samples"].as_u64(), Some(cycles), "{summary}");
    assert_eq!(summary["gaps"]["gaps"], 0);
    assert_eq!(summary["gaps"]["missing_cycles"], 0);
    assert_eq!(summary["gaps"]["first_cycle"], 0);
    assert_eq!(summary["gaps"]["last_cycle"].as_u64(), Some(cycles - 1));
    assert!(summary["diagnostics"].as_u64().unwrap() >= 5, "{summary}");
    assert!(summary["events"].as_u64().unwrap() >= 1, "{summary}");
    let stdout = String::from_utf8_lossy(&logger_output.stdout);
    assert!(
        stdout.contains(&format!("{cycles} samples, 0 gaps")),
        "{stdout}"
    );

    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/read_mcap.py");
    let python = Command::new("python3")
        .arg(&script)
        .arg(&out)
        .arg(&axis)
        .output()
        .expect("python3 is needed (scripts/install-deps)");
    assert!(
        python.status.success(),
        "python mcap reader failed: {}",
        String::from_utf8_lossy(&python.stderr)
    );
    let read: Value = serde_json::from_slice(&python.stdout).unwrap();
    let state_topic = format!("/pneuma/{axis}/state");
    assert_eq!(read["has_summary"], true);
    assert_eq!(read["counts"][&state_topic].as_u64(), Some(cycles));
    assert_eq!(read["encodings"][&state_topic][0], "jsonschema");
    assert_eq!(read["encodings"][&state_topic][1], "json");
    assert_eq!(read["state_first_cycle"], 0);
    assert_eq!(read["state_last_cycle"].as_u64(), Some(cycles - 1));
    assert_eq!(read["state_gaps"], 0);
    // The fields read by python equal what the Rust reader decodes.
    let bytes = std::fs::read(&out).unwrap();
    let (_topic, samples) = read_state_samples(&bytes).unwrap();
    let last = samples.last().unwrap();
    assert_eq!(read["last"]["y"].as_f64(), Some(last.y));
    assert_eq!(read["last"]["p1"].as_f64(), Some(last.p1));
    assert_eq!(read["last"]["q_hat"][3].as_f64(), Some(last.q_hat[3]));
    assert_eq!(
        read["last"]["machine_state"], 3,
        "the synthetic daemon was armed"
    );
    assert!(samples.iter().any(|s| s.y != samples[0].y), "values move");
}

#[test]
fn sigkill_of_the_logger_leaves_the_daemon_unaffected_and_a_new_logger_reattaches() {
    let axis = unique_axis("kill");
    let dir = tempfile::tempdir().unwrap();
    let daemon = spawn(testpub(), &["--axis", &axis, "--duration", "7", "--armed"]);
    let first = record(&axis, dir.path().join("a.mcap").to_str().unwrap(), &[]);
    std::thread::sleep(Duration::from_millis(1500));
    // The daemon's cycle just before the kill, from its latest diagnostics record (kept for late
    // subscribers): the lower end of the window in which the dead logger can cost discards.
    let cycle_before_kill = latest_diagnostics_cycle(&axis);
    signal(&first, SIGKILL);
    let killed = finish(first, Duration::from_secs(10));
    assert!(!killed.status.success());

    let second_out = dir.path().join("b.mcap");
    let summary_path = dir.path().join("b.json");
    let second = record(
        &axis,
        second_out.to_str().unwrap(),
        &[
            "--duration",
            "2",
            "--summary-json",
            summary_path.to_str().unwrap(),
        ],
    );
    let second = finish(second, Duration::from_secs(30));
    assert!(
        second.status.success(),
        "{}",
        String::from_utf8_lossy(&second.stderr)
    );
    let daemon_output = finish(daemon, Duration::from_secs(60));
    assert!(
        daemon_output.status.success(),
        "daemon died: {}",
        String::from_utf8_lossy(&daemon_output.stderr)
    );
    let published = json_of(&daemon_output);
    let summary = read_summary(&summary_path);
    assert_eq!(summary["gaps"]["gaps"], 0, "{summary}");
    assert!(summary["samples"].as_u64().unwrap() > 500, "{summary}");
    let recorded = state_cycles(&second_out);
    // Every cycle after the new logger attached is recorded.
    assert_consecutive(&recorded);
    // What the killed logger may cost (PublishStats::state_discarded): the samples in its buffer
    // are lost with it, uncounted (they were delivered); a send while its port is being removed
    // counts it once as not delivered; and only if its LOGGER_STATE_BUFFER-deep buffer filled
    // before the new logger's start cleaned it up do the sends after that count, one each. The
    // new logger attached at or before its first recorded cycle, so the window is bounded by it.
    let discarded = published["state_discarded"].as_u64().unwrap();
    let window = recorded[0].saturating_sub(cycle_before_kill);
    let bound = 1 + window.saturating_sub(LOGGER_STATE_BUFFER);
    assert!(
        discarded <= bound,
        "{discarded} discarded, bound {bound} (cycles {cycle_before_kill}..{} between the kill \
         and the new logger): {published}",
        recorded[0]
    );
}

#[test]
fn sigint_and_sigterm_close_rotated_files_cleanly() {
    for (tag, signal_number) in [("int", SIGINT), ("term", SIGTERM)] {
        let axis = unique_axis(tag);
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("rot.mcap");
        let daemon = spawn(testpub(), &["--axis", &axis, "--duration", "8", "--armed"]);
        let logger = record(
            &axis,
            out.to_str().unwrap(),
            &["--rotate-time", "1", "--compression", "lz4"],
        );
        // Wait until the second file exists (recording runs), then half a second more.
        let deadline = Instant::now() + Duration::from_secs(20);
        while !dir.path().join("rot.1.mcap").exists() {
            assert!(Instant::now() < deadline, "no rotation happened");
            std::thread::sleep(Duration::from_millis(50));
        }
        std::thread::sleep(Duration::from_millis(500));
        signal(&logger, signal_number);
        let output = finish(logger, Duration::from_secs(20));
        assert!(
            output.status.success(),
            "{tag}: {}",
            String::from_utf8_lossy(&output.stderr)
        );
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(stdout.contains("recorded axis"), "{stdout}");
        let mut cycles = Vec::new();
        for file in ["rot.mcap", "rot.1.mcap"] {
            // Each file has its summary and index (Summary::read fails on a truncated file).
            let bytes = std::fs::read(dir.path().join(file)).unwrap();
            assert!(
                mcap::Summary::read(&bytes).unwrap().is_some(),
                "{file} has no summary"
            );
            cycles.extend(state_cycles(&dir.path().join(file)));
        }
        if dir.path().join("rot.2.mcap").exists() {
            cycles.extend(state_cycles(&dir.path().join("rot.2.mcap")));
        }
        assert_consecutive(&cycles);
        signal(&daemon, SIGTERM);
        assert!(finish(daemon, Duration::from_secs(20)).status.success());
    }
}

#[test]
fn bad_arguments_exit_with_code_2_naming_the_field() {
    let output = Command::new(LOGGER)
        .args(["record", "--axis", "no/slash", "--out", "x.mcap"])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("--axis"));
    let output = Command::new(LOGGER)
        .args(["record", "--out", "x.mcap", "--duration", "0"])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("--duration"));
}

#[test]
fn export_and_plot_a_recording() {
    let axis = unique_axis("exp");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("e.mcap");
    let logger = record(&axis, out.to_str().unwrap(), &["--duration", "1.5"]);
    let daemon = spawn(
        testpub(),
        &[
            "--axis",
            &axis,
            "--duration",
            "1.5",
            "--armed",
            "--wait-for-subscribers",
            "1",
        ],
    );
    assert!(finish(daemon, Duration::from_secs(30)).status.success());
    assert!(finish(logger, Duration::from_secs(30)).status.success());

    let csv = dir.path().join("e.csv");
    let export = Command::new(LOGGER)
        .args([
            "export",
            out.to_str().unwrap(),
            "--csv",
            csv.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        export.status.success(),
        "{}",
        String::from_utf8_lossy(&export.stderr)
    );
    let text = std::fs::read_to_string(&csv).unwrap();
    let cycles = state_cycles(&out);
    assert_eq!(text.lines().count(), cycles.len() + 1);
    assert!(text.lines().next().unwrap().starts_with("cycle,"));

    let png = dir.path().join("e.png");
    let plot = Command::new(LOGGER)
        .args([
            "plot",
            out.to_str().unwrap(),
            "--out",
            png.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        plot.status.success(),
        "{}",
        String::from_utf8_lossy(&plot.stderr)
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    assert!(
        bytes.len() > 20_000,
        "a plot with five panels is more than {} bytes",
        bytes.len()
    );
}

#[test]
fn a_daemon_restart_is_counted_and_recording_continues() {
    let axis = unique_axis("restart");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.mcap");
    let summary_path = dir.path().join("r.json");
    let logger = record(
        &axis,
        out.to_str().unwrap(),
        &[
            "--duration",
            "5",
            "--summary-json",
            summary_path.to_str().unwrap(),
        ],
    );
    let first = spawn(
        testpub(),
        &[
            "--axis",
            &axis,
            "--duration",
            "1.5",
            "--armed",
            "--wait-for-subscribers",
            "1",
        ],
    );
    let first = finish(first, Duration::from_secs(30));
    assert!(first.status.success());
    // The second run opens the services the logger keeps alive and starts again at cycle 0.
    let second = spawn(
        testpub(),
        &[
            "--axis",
            &axis,
            "--duration",
            "1.5",
            "--armed",
            "--wait-for-subscribers",
            "1",
        ],
    );
    let second = finish(second, Duration::from_secs(30));
    assert!(
        second.status.success(),
        "{}",
        String::from_utf8_lossy(&second.stderr)
    );
    assert!(finish(logger, Duration::from_secs(30)).status.success());

    let cycles_first = json_of(&first)["cycles"].as_u64().unwrap();
    let cycles_second = json_of(&second)["cycles"].as_u64().unwrap();
    let summary = read_summary(&summary_path);
    assert_eq!(summary["gaps"]["restarts"], 1, "{summary}");
    assert_eq!(summary["gaps"]["gaps"], 0, "{summary}");
    assert_eq!(
        summary["samples"].as_u64(),
        Some(cycles_first + cycles_second),
        "{summary}"
    );
}
