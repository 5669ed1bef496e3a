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

#[test]
fn check_config_accepts_the_example_and_lists_every_problem_by_key() {
    let out = pneumad(&["check-config", EXAMPLE]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = String::from_utf8(out.stdout).unwrap();
    assert!(summary.contains("valid"), "{summary}");
    assert!(
        summary.contains("cannelloni:127.0.0.1:20001:127.0.0.1:20000"),
        "{summary}"
    );

    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.toml");
    std::fs::write(
        &bad,
        "[loop]\nmax_consecutive_overruns = 0\n\
         [bus]\ntpdo_deadline_fraction = 1.5\nheartbeat_timeout_ms = 10\n\
         [realtime]\npriority = 120\n\
         [scaling.p1]\nraw = [5, 5]\nphysical = [0.0, 1.0]\n\
         [shm]\naxis = \"has space\"\n\
         [limits]\nmin_pressure_pa = -1.0\n",
    )
    .unwrap();
    let out = pneumad(&["check-config", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8(out.stderr).unwrap();
    for key in [
        "loop.max_consecutive_overruns",
        "bus.tpdo_deadline_fraction",
        "bus.heartbeat_timeout_ms",
        "realtime.priority",
        "scaling.p1",
        "shm.axis",
        "limits.min_pressure_pa",
    ] {
        let lines = stderr.lines().filter(|l| l.contains(key)).count();
        assert_eq!(lines, 1, "{key} should be named on one line:\n{stderr}");
    }
    // every value that would switch a protection off: exit 2 naming the key
    for (text, key) in [
        (
            "[loop]\nmax_missed_samples = 4294967295\n",
            "loop.max_missed_samples",
        ),
        (
            "[loop]\nmax_missed_samples = 4\n",
            "loop.max_missed_samples",
        ),
        (
            "[loop]\nmax_consecutive_overruns = 4294967295\n",
            "loop.max_consecutive_overruns",
        ),
        (
            "[limits]\nmax_following_error_m = 1e9\n",
            "limits.max_following_error_m",
        ),
        (
            "[limits]\nfollowing_error_grace_s = 1e9\n",
            "limits.following_error_grace_s",
        ),
        (
            "[limits]\nmin_pressure_pa = 0.0\n",
            "limits.min_pressure_pa",
        ),
        ("[limits]\nmax_speed_mps = 1e9\n", "limits.max_speed_mps"),
        ("[limits.gains]\nkp = [0.0, 1e12]\n", "limits.gains.kp"),
        // beyond the paper: a friction compensation the cylinder cannot deliver (A (p_s -
        // p_atm) = 251 N), an observer above Nyquist, an unknown regressor
        (
            "[adaptation.friction]\nenabled = true\nmax_coulomb_n = 400.0\n",
            "adaptation.friction.max_coulomb_n",
        ),
        (
            "[estimator]\npressure_observer_bandwidth_rad_s = 5000.0\n",
            "estimator.pressure_observer_bandwidth_rad_s",
        ),
        (
            "[adaptation.friction]\nregressor = \"measured\"\n",
            "regressor",
        ),
        // a mass estimate that could never reach the configured load (1.5 kg)
        (
            "[adaptation.mass]\nenabled = true\nmax_kg = 1.0\n",
            "adaptation.mass.max_kg",
        ),
    ] {
        std::fs::write(&bad, text).unwrap();
        let out = pneumad(&["check-config", bad.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{text}: {stderr}");
        assert!(stderr.contains(key), "{text}: {stderr}");
    }
    // a protection switched off on purpose: valid, said loudly
    std::fs::write(
        &bad,
        "[limits]\nmin_pressure_pa = 0.0\nallow_disabled = [\"min_pressure\"]\n",
    )
    .unwrap();
    let out = pneumad(&["check-config", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stdout).contains("PROTECTION DISABLED: min_pressure"));
    // syntax and unknown keys: exit 2 naming the key
    std::fs::write(&bad, "[bus]\nadress = \"socketcan:can0\"\n").unwrap();
    let out = pneumad(&["check-config", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("adress"));
    std::fs::write(&bad, "[bus]\naddress = \"vcan0\"\n").unwrap();
    let out = pneumad(&["check-config", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("prefix"));
    // run refuses the same way before touching the bus
    let out = pneumad(&["run", "--config", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let out = pneumad(&["run", "--config", EXAMPLE, "--duration", "-1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--duration"));
    assert!(pneumad(&["run", "--help"]).status.success());
}

/// The RT setup refused (run as `nobody` through setpriv: no CAP_SYS_NICE, RLIMIT_RTPRIO 0):
/// with `require_realtime = false` the loop runs on with a loud warning and `realtime: false`;
/// with `require_realtime = true` pneumad refuses to start. Needs root to drop to nobody.
#[test]
fn refused_realtime_setup_warns_or_refuses_as_configured() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 || !std::path::Path::new("/usr/bin/setpriv").exists() {
        eprintln!("SKIPPED: needs root and setpriv to run as nobody");
        return;
    }
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::tempdir().unwrap();
    std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(0o777)).unwrap();
    let port = testkit::ports::free_udp_port();
    let run_as_nobody = |require: bool| {
        let mut config = pneuma_daemon::DaemonConfig::default();
        config.shm.enabled = false;
        config.bus.address = format!("cannelloni:127.0.0.1:{port}:127.0.0.1:9")
            .parse()
            .unwrap();
        config.realtime.require_realtime = require;
        let path = tmp.path().join(format!("rt-{require}.toml"));
        std::fs::write(&path, toml::to_string(&config).unwrap()).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        let stats = tmp.path().join(format!("stats-{require}.json"));
        let out = Command::new("/usr/bin/setpriv")
            .args([
                "--reuid",
                "nobody",
                "--regid",
                "nogroup",
                "--clear-groups",
                "--",
            ])
            .arg(env!("CARGO_BIN_EXE_pneumad"))
            .args(["run", "--duration", "0.3", "--config"])
            .arg(&path)
            .arg("--stats-json")
            .arg(&stats)
            .output()
            .unwrap();
        (out, std::fs::read_to_string(&stats).ok())
    };
    let (out, stats) = run_as_nobody(false);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("REAL-TIME SETUP REFUSED"), "{stderr}");
    let stats: serde_json::Value = serde_json::from_str(&stats.expect("stats written")).unwrap();
    assert_eq!(stats["realtime"], false);
    assert!(stats["cycles"].as_u64().unwrap() > 0, "{stats}");

    let (out, stats) = run_as_nobody(true);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("require_realtime"), "{stderr}");
    assert!(stats.is_none(), "no run, no stats");
}

/// The SYNC-counted clock is `sync-stepped` on both sides; the daemon's old spelling
/// `sync-count` still parses to the same clock, and check-config warns that it is deprecated.
#[test]
fn the_old_sample_time_spelling_is_accepted_with_a_deprecation_warning() {
    let tmp = tempfile::tempdir().unwrap();
    for (spelling, deprecated) in [("sync-stepped", false), ("sync-count", true)] {
        let path = tmp.path().join(format!("{spelling}.toml"));
        std::fs::write(&path, format!("[bus]\nsample_time = \"{spelling}\"\n")).unwrap();
        let out = pneumad(&["check-config", path.to_str().unwrap()]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{spelling}: {stdout}");
        assert_eq!(
            stdout.contains("warning: bus.sample_time = \"sync-count\" is deprecated"),
            deprecated,
            "{spelling}: {stdout}"
        );
        let text = std::fs::read_to_string(&path).unwrap();
        let config = pneuma_daemon::DaemonConfig::from_toml_str(&text).unwrap();
        assert_eq!(
            config.bus.sample_time,
            pneuma_daemon::config::SampleTime::SyncStepped
        );
    }
}

const CIA401_EXAMPLE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/pneumad.cia401.example.toml");

#[test]
fn check_config_accepts_the_cia401_example_and_names_each_bad_cia401_key() {
    let out = pneumad(&["check-config", CIA401_EXAMPLE]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("Cia401 profile"), "{stdout}");
    assert!(
        stdout.contains("consumer 100 ms -> error value 16384"),
        "{stdout}"
    );

    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join("bad.toml");
    let example = std::fs::read_to_string(CIA401_EXAMPLE).unwrap();
    let text = example
        .replace("master_node_id = 1", "master_node_id = 16")
        .replace(
            "module_consumer_heartbeat_ms = 100",
            "module_consumer_heartbeat_ms = 5000",
        )
        .replace("error_behaviour = 0", "error_behaviour = 1")
        .replace(
            "rpdo_transmission_type = 255",
            "rpdo_transmission_type = 250",
        )
        .replace("# valve_error_value = 16384", "valve_error_value = 0")
        .replace("half_range = 16383", "half_range = 0")
        .replace("[bus]\n", "[bus]\nframe_format = \"fd\"\n");
    std::fs::write(&bad, text).unwrap();
    let out = pneumad(&["check-config", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8(out.stderr).unwrap();
    for key in [
        "cia401.master_node_id",
        "cia401.module_consumer_heartbeat_ms",
        "cia401.error_behaviour",
        "cia401.rpdo_transmission_type",
        "cia401.valve_error_value",
        "scaling.valve.half_range",
        "bus.frame_format",
    ] {
        let lines = stderr.lines().filter(|l| l.contains(key)).count();
        assert_eq!(lines, 1, "{key} should be named on one line:\n{stderr}");
    }
}
