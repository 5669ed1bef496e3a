//! pneuma-testpub's command line: `--help`, bad input exits 2 naming the option, and a short
//! run prints its summary as JSON. (Also makes `cargo test --workspace` build the binary that
//! the logger's and the supervisor's multi-process tests start.)

use std::process::Command;

const TESTPUB: &str = env!("CARGO_BIN_EXE_pneuma-testpub");

#[test]
fn help_names_the_options() {
    let output = Command::new(TESTPUB).arg("--help").output().unwrap();
    assert!(output.status.success());
    let text = String::from_utf8_lossy(&output.stdout);
    for option in ["--axis", "--rate-hz", "--duration", "--armed"] {
        assert!(
            text.contains(option),
            "{option} missing from --help: {text}"
        );
    }
}

#[test]
fn a_bad_rate_exits_2_naming_it() {
    let output = Command::new(TESTPUB)
        .args(["--rate-hz=0", "--duration", "0.1"])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("--rate-hz"));
}

#[test]
fn a_short_run_prints_its_summary_as_json() {
    let axis = format!("tp{}", std::process::id());
    let output = Command::new(TESTPUB)
        .args(["--axis", &axis, "--rate-hz", "200", "--duration", "0.3"])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert!(summary["cycles"].as_u64().unwrap() > 0, "{summary}");
}
