//! The replay regression corpus (docs/replay.md): logs of reference runs checked into
//! tests/replay-corpus/ replay bit-identically on this build. A failure means the controller's
//! arithmetic, the loop's state layout or the state machine changed: when that is intended,
//! regenerate the logs with `scripts/replay-corpus` and say why in the commit.

use std::path::PathBuf;

use pneuma_daemon::replay::{replay, ReplayOptions, RunLog};

fn corpus() -> Vec<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/replay-corpus");
    let mut logs: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|entry| entry.ok().map(|e| e.path()))
        .filter(|path| path.extension().is_some_and(|ext| ext == "mcap"))
        .collect();
    logs.sort();
    logs
}

#[test]
fn every_log_of_the_corpus_replays_bit_identically() {
    let logs = corpus();
    assert!(logs.len() >= 3, "the corpus has {} logs", logs.len());
    let mut failures = Vec::new();
    for path in &logs {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let log = match RunLog::read(path) {
            Ok(log) => log,
            Err(e) => {
                failures.push(format!("{name}: {e}"));
                continue;
            }
        };
        let recorded = log.states.len() as u64;
        match replay(&log, &ReplayOptions::default()) {
            Ok(result) => {
                let s = result.summary;
                testkit::report::measured(
                    "replay_corpus",
                    &format!(
                        "{name}: {} of {recorded} cycles, bit_identical {}",
                        s.cycles, s.bit_identical
                    ),
                );
                if !s.bit_identical || s.cycles != recorded {
                    failures.push(format!(
                        "{name}: {} of {} cycles replayed, {} differ (first {:?}), {} command outcomes differ",
                        s.cycles, recorded, s.cycles_differing, s.first_difference, s.command_outcomes_differing
                    ));
                }
            }
            Err(e) => failures.push(format!("{name}: {e}")),
        }
    }
    assert!(
        failures.is_empty(),
        "the replay corpus does not replay bit-identically on this build: the controller's \
         arithmetic, its state layout or the state machine changed. If that is intended, run \
         scripts/replay-corpus and say why in the commit.\n{}",
        failures.join("\n")
    );
}
