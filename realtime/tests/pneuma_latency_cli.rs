//! The `pneuma-latency` binary: arguments, output formats, the refusal path and the
//! comparison with cyclictest (figures are printed, never asserted).

use std::process::{Command, Output};

const BINARY: &str = env!("CARGO_BIN_EXE_pneuma-latency");

fn run(args: &[&str]) -> Output {
    Command::new(BINARY)
        .args(args)
        .output()
        .expect("pneuma-latency runs")
}

fn stdout_json(output: &Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&output.stdout);
    let start = text
        .find("\n{")
        .map(|i| i + 1)
        .or_else(|| text.starts_with('{').then_some(0));
    let json = &text[start.unwrap_or_else(|| panic!("no JSON in stdout: {text}"))..];
    serde_json::from_str(json).unwrap_or_else(|error| panic!("{error}: {json}"))
}

fn is_root() -> bool {
    // SAFETY: geteuid has no preconditions.
    unsafe { libc::geteuid() == 0 }
}

#[test]
fn bad_arguments_exit_2_naming_the_flag() {
    for (args, flag) in [
        (&["-p", "0"][..], "--priority"),
        (&["-i", "0"][..], "--interval"),
        (&["-l", "0"][..], "--loops"),
        (&["-h", "0"][..], "--histogram"),
    ] {
        let output = run(args);
        assert_eq!(output.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(stderr.contains(flag), "{args:?}: {stderr}");
    }
    let help = run(&["--help"]);
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--compare-cyclictest"));
}

#[test]
fn a_short_run_prints_the_histogram_and_the_summary() {
    let output = run(&[
        "-p",
        "5",
        "-i",
        "200",
        "-l",
        "300",
        "-h",
        "2000",
        "--print-histogram",
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(text.starts_with("# Histogram\n000000 "), "{text}");
    assert_eq!(
        text.lines()
            .filter(|line| line.len() == 13 && line.starts_with(|c: char| c.is_ascii_digit()))
            .count(),
        2000
    );
    let histogram = pneuma_rt::parse_cyclictest_histogram(&text).unwrap();
    assert_eq!(histogram.sample_count(), 300);

    let json = stdout_json(&output);
    assert_eq!(json["pneuma"]["counts"]["cycles"], 300);
    assert_eq!(json["pneuma"]["latency_us"]["samples"], 300);
    assert_eq!(json["settings"]["interval_us"], 200);
    let latency = &json["pneuma"]["latency_us"];
    let (min, p50, p99, max) = (
        latency["min_us"].as_f64().unwrap(),
        latency["p50_us"].as_f64().unwrap(),
        latency["p99_us"].as_f64().unwrap(),
        latency["max_us"].as_f64().unwrap(),
    );
    assert!(
        min.floor() <= p50 && p50 <= p99 && p99 <= max.floor(),
        "{latency}"
    );
    eprintln!("pneuma-latency -p 5 -i 200 -l 300: {latency}");
}

#[test]
fn refused_realtime_warns_loudly_or_fails_when_required() {
    let have = |tool: &str| Command::new(tool).arg("--version").output().is_ok();
    if !is_root() || !have("setpriv") || !have("prlimit") {
        eprintln!("SKIPPED (needs root, setpriv and prlimit to drop privileges): refused_realtime_warns_loudly_or_fails_when_required");
        return;
    }
    // A copy nobody can execute (the work tree may sit under a 0700 home directory).
    use std::os::unix::fs::PermissionsExt;
    let dir = std::env::temp_dir().join(format!("pneuma-latency-refusal-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o755)).unwrap();
    let binary = dir.join("pneuma-latency");
    std::fs::copy(BINARY, &binary).unwrap();
    std::fs::set_permissions(&binary, std::fs::Permissions::from_mode(0o755)).unwrap();
    // As nobody without capabilities and with RLIMIT_RTPRIO 0: SCHED_FIFO is refused.
    let as_nobody = |extra: &[&str]| {
        Command::new("prlimit")
            .args(["--rtprio=0:0", "setpriv"])
            .args([
                "--reuid=65534",
                "--regid=65534",
                "--clear-groups",
                "--inh-caps=-all",
                "--bounding-set=-all",
            ])
            .arg(&binary)
            .args(["-p", "50", "-i", "200", "-l", "20"])
            .args(extra)
            .output()
            .unwrap()
    };
    let output = as_nobody(&[]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert!(stderr.contains("REAL-TIME SETUP REFUSED"), "{stderr}");
    let json = stdout_json(&output);
    assert_eq!(json["pneuma"]["realtime"], false);
    assert_eq!(
        json["pneuma"]["rt_report"]["sched_fifo_priority"],
        serde_json::Value::Null
    );
    assert_eq!(
        json["pneuma"]["counts"]["cycles"], 20,
        "runs on at normal priority"
    );

    let required = as_nobody(&["--require-realtime"]);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(required.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&required.stderr).contains("require_realtime"));
}

#[test]
fn compare_mode_runs_both_tools_with_the_same_settings() {
    if !is_root() || Command::new("cyclictest").arg("--help").output().is_err() {
        eprintln!("SKIPPED (needs root and cyclictest of rt-tests): compare_mode_runs_both_tools_with_the_same_settings");
        return;
    }
    let output = run(&[
        "-m",
        "-p",
        "80",
        "-i",
        "500",
        "-l",
        "400",
        "-h",
        "2000",
        "--compare-cyclictest",
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let json = stdout_json(&output);
    assert_eq!(json["pneuma"]["latency_us"]["samples"], 400);
    assert_eq!(json["cyclictest"]["latency_us"]["samples"], 400);
    assert_eq!(
        json["cyclictest"]["command"],
        "cyclictest -m -p 80 -i 500 -l 400 -q -h 2000"
    );
    assert!(json["ratios"]["p99"].as_f64().unwrap() > 0.0);
    assert!(json["ratios"]["max"].as_f64().unwrap() > 0.0);
    eprintln!("compare (figures only): {}", json["ratios"]);
}
