//! `pneuma-plant offline` as a user runs it: the CSV trace, the JSON summary, and exit code 2
//! with a message naming the problem on bad input.

use std::path::Path;
use std::process::{Command, Output};

fn pneuma_plant(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pneuma-plant"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("the binary runs")
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn offline(dir: &Path, extra: &[&str]) -> Output {
    let csv = dir.join("out.csv");
    let mut args = vec!["offline", "--csv", csv.to_str().unwrap()];
    args.extend_from_slice(extra);
    pneuma_plant(&args)
}

#[test]
fn offline_writes_the_csv_trace_and_ends_stdout_with_a_json_summary() {
    let dir = tempfile::tempdir().unwrap();
    let output = offline(
        dir.path(),
        &[
            "--command",
            "sine:0.3,1.0",
            "--duration",
            "0.5",
            "--integrator",
            "rk4",
        ],
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8(output.stdout).unwrap();
    let last = stdout.lines().last().expect("a summary line");
    let summary: serde_json::Value = serde_json::from_str(last).expect("the last line is JSON");
    assert!(summary["realtime_factor"].as_f64().unwrap() > 0.0);
    assert_eq!(summary["steps"], 50_000);
    assert_eq!(summary["integrator"], "rk4");
    assert_eq!(summary["rows"], 501);
    assert_eq!(summary["sample_interval_s"], 0.001);

    let csv = std::fs::read_to_string(dir.path().join("out.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t,u,y,v,p1,p2,z,friction,q1,q2"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|f| f.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 501);
    assert!(rows.iter().all(|r| r.len() == 10));
    // t every 1 ms, u the sine, the piston moving, pressures absolute and in range
    assert!((rows[250][0] - 0.25).abs() < 1e-12);
    assert!((rows[250][1] - 0.3).abs() < 1e-9);
    let final_y = summary["final_state"]["position_m"].as_f64().unwrap();
    assert_eq!(rows[500][2], final_y);
    assert!(rows.iter().any(|r| r[3].abs() > 0.1));
    assert!(rows
        .iter()
        .all(|r| r[4] > 1e5 && r[4] < 7.0e5 && r[5] > 1e5));
}

#[test]
fn offline_takes_a_config_a_step_and_a_profile_file() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("plant.toml");
    std::fs::write(
        &config,
        "[valve]\nkind = \"iso6358\"\n[initial]\nposition_m = 0.2\n",
    )
    .unwrap();
    let profile = dir.path().join("u.csv");
    std::fs::write(&profile, "t,u\n0,0\n0.1,0.5\n0.2,0.5\n").unwrap();
    let spec = format!("file:{}", profile.display());
    let output = offline(
        dir.path(),
        &[
            "--command",
            &spec,
            "--duration",
            "0.2",
            "--config",
            config.to_str().unwrap(),
            "--step-us",
            "20",
            "--sample-us",
            "10000",
            "--integrator",
            "rk4",
        ],
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8(output.stdout).unwrap();
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(summary["steps"], 10_000);
    assert_eq!(summary["rows"], 21);
    assert!(summary["final_state"]["position_m"].as_f64().unwrap() > 0.2);
    let csv = std::fs::read_to_string(dir.path().join("out.csv")).unwrap();
    let row: Vec<f64> = csv
        .lines()
        .nth(6)
        .unwrap()
        .split(',')
        .map(|f| f.parse().unwrap())
        .collect();
    assert!(
        (row[0] - 0.05).abs() < 1e-12 && (row[1] - 0.25).abs() < 1e-9,
        "{row:?}"
    );
}

#[test]
fn reference_runs_rk4_beside_dopri5_and_reports_both() {
    let dir = tempfile::tempdir().unwrap();
    let output = offline(
        dir.path(),
        &[
            "--command",
            "sine:0.1,1.0",
            "--duration",
            "0.5",
            "--reference",
        ],
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let stdout = String::from_utf8(output.stdout).unwrap();
    let summary: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(summary["integrator"], "dopri5");
    assert_eq!(summary["period_s"], 0.001);
    // Dopri5: about one step per 1 ms period; RK4: 100 per period
    assert!(summary["steps"].as_u64().unwrap() < 1500, "{summary}");
    let reference = &summary["reference"];
    assert_eq!(reference["integrator"], "rk4");
    assert_eq!(reference["steps"], 50_000);
    assert!(reference["realtime_factor"].as_f64().unwrap() > 0.0);
    assert!(reference["speedup"].as_f64().unwrap() > 0.0);
    assert!(reference["max_position_error_of_stroke"].as_f64().unwrap() <= 1e-4);
    assert!(reference["max_pressure_error_of_range"].as_f64().unwrap() <= 1e-4);
}

#[test]
fn bad_input_exits_2_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let bad_config = dir.path().join("bad.toml");
    std::fs::write(&bad_config, "[cylinder]\nmass_kg = -1.5\n").unwrap();
    let unknown_key = dir.path().join("unknown.toml");
    std::fs::write(&unknown_key, "[friction]\nsigma9 = 1.0\n").unwrap();
    let bad_profile = dir.path().join("u.csv");
    std::fs::write(&bad_profile, "0,0\n1,0.5\n0.5,0.2\n").unwrap();
    let bad_profile_spec = format!("file:{}", bad_profile.display());
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["--command", "const:1.5", "--duration", "1"],
            "outside [-1, 1]",
        ),
        (
            vec!["--command", "ramp:1", "--duration", "1"],
            "unknown kind 'ramp'",
        ),
        (
            vec!["--command", "sine:0.3", "--duration", "1"],
            "sine:AMPLITUDE,FREQ_HZ",
        ),
        (
            vec!["--command", "file:/nonexistent.csv", "--duration", "1"],
            "cannot read",
        ),
        (
            vec!["--command", &bad_profile_spec, "--duration", "1"],
            "line 3",
        ),
        (
            vec!["--command", "const:0.1", "--duration", "0"],
            "--duration",
        ),
        (
            vec![
                "--command",
                "const:0.1",
                "--duration",
                "1",
                "--step-us",
                "0",
            ],
            "integrator.step_s",
        ),
        (
            vec![
                "--command",
                "const:0.1",
                "--duration",
                "1",
                "--sample-us",
                "1",
            ],
            "--sample-us",
        ),
        (
            vec![
                "--command",
                "const:0.1",
                "--duration",
                "1",
                "--config",
                bad_config.to_str().unwrap(),
            ],
            "cylinder.mass_kg",
        ),
        (
            vec![
                "--command",
                "const:0.1",
                "--duration",
                "1",
                "--config",
                unknown_key.to_str().unwrap(),
            ],
            "sigma9",
        ),
        (
            vec![
                "--command",
                "const:0.1",
                "--duration",
                "1",
                "--config",
                "/nonexistent.toml",
            ],
            "--config",
        ),
        (
            vec![
                "--command",
                "const:0.1",
                "--duration",
                "1",
                "--integrator",
                "euler",
            ],
            "unknown integrator 'euler'",
        ),
        (
            vec![
                "--command",
                "const:0.1",
                "--duration",
                "1",
                "--period-us",
                "0",
            ],
            "--period-us",
        ),
        (vec!["--command", "const:0.1"], "--duration"),
        (
            vec!["--command", "const:0.1", "--duration", "abc"],
            "--duration",
        ),
    ];
    for (args, needle) in cases {
        let output = offline(dir.path(), &args);
        assert_eq!(
            output.status.code(),
            Some(2),
            "{args:?}: {}",
            stderr(&output)
        );
        let message = stderr(&output);
        assert!(
            message.contains(needle),
            "{args:?}: expected '{needle}' in: {message}"
        );
    }
}

#[test]
fn help_describes_the_subcommands() {
    let output = pneuma_plant(&["--help"]);
    assert!(output.status.success());
    assert!(String::from_utf8_lossy(&output.stdout).contains("offline"));
    let output = pneuma_plant(&["offline", "--help"]);
    let text = String::from_utf8_lossy(&output.stdout);
    for option in [
        "--command",
        "--duration",
        "--config",
        "--step-us",
        "--sample-us",
        "--period-us",
        "--integrator",
        "--reference",
        "--csv",
    ] {
        assert!(text.contains(option), "{option} missing from: {text}");
    }
}
