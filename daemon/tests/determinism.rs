//! The same scenario twice gives a byte-identical trace (noise seeded, no clocks involved).

use std::process::Command;

fn trace(name: &str, dir: &std::path::Path) -> Vec<u8> {
    let status = Command::new(env!("CARGO_BIN_EXE_pneumad"))
        .args(["simulate", "--scenario", name, "--duration", "3", "--out"])
        .arg(dir)
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .status()
        .expect("pneumad runs");
    assert!(status.success());
    std::fs::read(dir.join("trace.csv")).expect("trace.csv")
}

#[test]
fn same_scenario_same_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    // the estimated mode includes the seeded sensor noise
    let name = "paper-vsc-under50-estimated";
    let a = trace(name, &tmp.path().join("a"));
    let b = trace(name, &tmp.path().join("b"));
    assert!(a.len() > 100_000, "trace too short: {} bytes", a.len());
    assert!(a == b, "traces differ");
    // and a different seed does change it (the comparison is not vacuous)
    let mut file = pneuma_daemon::sim::scenario(name).unwrap();
    file.simulation.duration_s = 3.0;
    file.simulation.seed = 2;
    let other = pneuma_daemon::sim::run(&file, name).unwrap();
    assert!(pneuma_daemon::sim::trace_csv(&other.rows).as_bytes() != a.as_slice());
}
