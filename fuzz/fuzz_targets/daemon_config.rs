//! Fuzz target `daemon_config`: the daemon's TOML configuration (pneuma-daemon `config`):
//! `DaemonConfig::from_toml_str`, `DaemonConfig::parse_run_file` (`pneumad run`) and
//! `SimulationFile::from_toml_str` (`pneumad simulate`), then `sim::build_loop`.
//!
//! Input: TOML text (seeds: daemon/pneumad.example.toml, the built-in scenarios' files, small
//! hand-written files; dictionary fuzz/dict/config.dict with the keys).
//!
//! Checked, besides "never panics":
//! - a valid daemon config is also a `pneumad run` file with no problems, the same config, and a
//!   valid simulation file (default `[plant]` and `[simulation]`);
//! - a valid simulation file written back with `to_toml_string` parses to a file that writes
//!   the same text (nothing lost or changed by a round trip);
//! - a valid simulation file builds its loop (`build_loop` accepts what validation accepts), and
//!   a few cycles of it give a finite valve command in [-1, 1].
#![no_main]

use libfuzzer_sys::fuzz_target;
use pneuma_daemon::sim::build_loop;
use pneuma_daemon::{DaemonConfig, SimulationFile};

/// Cycles run of a valid simulation file.
const CYCLES: usize = 3;
/// Plant integrator steps per control period above which the cycles are skipped (a valid file
/// may ask for a 100 ms period at a 1 ns step: slow, not wrong).
const MAX_STEPS_PER_CYCLE: f64 = 20_000.0;

fuzz_target!(|input: &[u8]| {
    let Ok(text) = std::str::from_utf8(input) else {
        return;
    };
    let daemon = DaemonConfig::from_toml_str(text);
    let run_file = DaemonConfig::parse_run_file(text);
    let simulation = SimulationFile::from_toml_str(text);
    if let Ok(config) = &daemon {
        assert!(config.problems().is_empty());
        let (run_config, problems) = run_file.expect("a valid config is a valid run file");
        assert!(
            problems.is_empty(),
            "run-file problems of a valid config: {problems:?}"
        );
        assert_eq!(&run_config, config);
        let file = simulation
            .as_ref()
            .expect("a valid daemon config is a valid simulation file");
        assert_eq!(&file.daemon, config);
    }
    let Ok(file) = simulation else {
        return;
    };
    let written = file.to_toml_string();
    let reread = SimulationFile::from_toml_str(&written)
        .unwrap_or_else(|e| panic!("the TOML of a valid file does not parse: {e}\n{written}"));
    assert_eq!(
        reread.to_toml_string(),
        written,
        "round trip changed the file"
    );

    let mut control_loop = build_loop(&file).expect("a valid file builds its loop");
    let steps_per_cycle = file.daemon.loop_.period_s() / file.plant.integrator.step_s;
    if steps_per_cycle <= MAX_STEPS_PER_CYCLE {
        for _ in 0..CYCLES {
            let sample = control_loop.run_cycle();
            let command = sample.command.command;
            assert!(
                command.is_finite() && (-1.0..=1.0).contains(&command),
                "valve command {command} in cycle {}",
                sample.cycle
            );
        }
    }
});
