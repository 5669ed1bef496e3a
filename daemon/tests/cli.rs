//! `pneumad` as a user meets it: --list, bad arguments and configs (exit code 2 naming the
//! key), --config with the example file, and the example file listing every key.

use std::process::{Command, Output};

fn pneumad(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pneumad"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("pneumad runs")
}

const EXAMPLE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/pneumad.example.toml");

#[test]
fn list_prints_the_scenarios_one_a_line() {
    let out = pneumad(&["simulate", "--list"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let names: Vec<&str> = text.lines().collect();
    assert_eq!(names, pneuma_daemon::sim::SCENARIOS.to_vec());
}

#[test]
fn bad_input_exits_2_naming_the_problem() {
    let tmp = tempfile::tempdir().unwrap();
    let out_dir = tmp.path().join("out");
    let out_dir = out_dir.to_str().unwrap();
    let out = pneumad(&["simulate", "--scenario", "nope", "--out", out_dir]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nope"));

    let cfg = tmp.path().join("bad.toml");
    std::fs::write(&cfg, "[adaptation]\ninitial_information_s = -1.0\n").unwrap();
    let out = pneumad(&[
        "simulate",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out_dir,
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("adaptation.initial_information_s"), "{err}");

    std::fs::write(&cfg, "[controller]\nlaw = \"bang_bang\"\n").unwrap();
    let out = pneumad(&[
        "simulate",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        out_dir,
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("law"));

    let out = pneumad(&[
        "simulate",
        "--scenario",
        "paper-prop-under50",
        "--duration",
        "-2",
        "--out",
        out_dir,
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--duration"));

    let out = pneumad(&["simulate", "--scenario", "paper-prop-under50"]);
    assert_eq!(out.status.code(), Some(2), "--out is required");
    assert!(pneumad(&["simulate", "--help"]).status.success());
}

#[test]
fn example_config_runs_and_lists_every_key_with_its_default() {
    let text = std::fs::read_to_string(EXAMPLE).unwrap();
    let parsed = pneuma_daemon::SimulationFile::from_toml_str(&text).unwrap();
    assert_eq!(
        parsed,
        pneuma_daemon::SimulationFile::default(),
        "example values are the defaults"
    );
    // same key set as the full serialization of the defaults
    fn keys(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
        if let toml::Value::Table(t) = v {
            for (k, v) in t {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                keys(&path, v, out);
            }
        } else {
            out.push(prefix.to_string());
        }
    }
    let mut example_keys = Vec::new();
    keys(
        "",
        &toml::from_str::<toml::Value>(&text).unwrap(),
        &mut example_keys,
    );
    let mut default_keys = Vec::new();
    let default_text = pneuma_daemon::SimulationFile::default().to_toml_string();
    keys(
        "",
        &toml::from_str::<toml::Value>(&default_text).unwrap(),
        &mut default_keys,
    );
    example_keys.sort();
    default_keys.sort();
    assert_eq!(example_keys, default_keys);

    let tmp = tempfile::tempdir().unwrap();
    let out = pneumad(&[
        "simulate",
        "--config",
        EXAMPLE,
        "--duration",
        "0.5",
        "--out",
        tmp.path().to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["cycles"].as_u64(), Some(501));
    assert_eq!(summary["scenario"], "pneumad.example");
}
