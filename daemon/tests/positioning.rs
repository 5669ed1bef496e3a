//! The positioning figures of point-to-point runs (issue 19, item 4) on the two examples:
//! `daemon/examples/move.toml` (0.2 <-> 0.6 m in 1 s) and `daemon/examples/stick-slip.toml`
//! (0.50 <-> 0.52 m in 6 s), run through `pneuma_daemon::sim::run` with the default controller
//! (no friction compensation), then with friction adaptation and both of its regressors, on
//! the reference plant's LuGre friction; and `positioning.png`, which `write_outputs` draws for
//! point-to-point runs only.
//!
//! The bounds come from the physics, not from a run's output: at rest the mechanical law's
//! restoring force is K_D lambda e (the rate terms vanish), and static friction holds the axis
//! against up to F_s, so a stuck axis is at most F_s / (K_D lambda) = 15 N / 5000 N/m = 3 mm from
//! its target; and nothing in the loop integrates the error, so once stuck it stays.

use pneuma_daemon::config::SimulationFile;
use pneuma_daemon::positioning::stick_slip::{V_SLIP_MPS, V_STICK_MPS};
use pneuma_daemon::positioning::{PositioningSummary, SETTLING_BAND_M};
use pneuma_daemon::sim;

const MOVE: &str = include_str!("../examples/move.toml");
const STICK_SLIP: &str = include_str!("../examples/stick-slip.toml");

fn parse(text: &str) -> SimulationFile {
    SimulationFile::from_toml_str(text).expect("the example parses")
}

fn positioning(file: &SimulationFile, name: &str) -> PositioningSummary {
    let result = sim::run(file, name).expect("the example runs");
    assert_eq!(result.summary.final_state, "running", "{name}");
    result
        .summary
        .positioning
        .unwrap_or_else(|| panic!("{name}: no positioning figures"))
}

/// The moves whose dwell ends within the run: back and forth every move + dwell from start_s.
fn whole_moves(file: &SimulationFile) -> usize {
    let t = &file.daemon.trajectory;
    let leg = t.move_duration_s + t.dwell_s;
    ((file.simulation.duration_s - t.start_s + 1e-9) / leg).floor() as usize
}

/// F_s / (K_D lambda): the farthest from its target static friction can hold the axis, mm.
fn holding_mm(file: &SimulationFile) -> f64 {
    let c = &file.daemon.controller;
    file.plant.friction.static_n / (c.k_d_n_s_per_m * c.lambda_per_s) * 1e3
}

/// The figures every point-to-point run of the default controller shares: one per whole move
/// in order, targets alternating, each stuck short of its target by more than the band and at
/// most what static friction can hold, for most of its dwell.
fn check_stuck_short(p: &PositioningSummary, file: &SimulationFile, name: &str) {
    let t = &file.daemon.trajectory;
    let holding = holding_mm(file);
    let band_mm = SETTLING_BAND_M * 1e3;
    assert_eq!(p.moves, whole_moves(file), "{name}");
    assert_eq!(p.each.len(), p.moves, "{name}");
    for (k, m) in p.each.iter().enumerate() {
        let leg = t.move_duration_s + t.dwell_s;
        assert!(
            (m.start_s - (t.start_s + k as f64 * leg)).abs() < 1e-9,
            "{name} {m:?}"
        );
        assert!((m.arrival_s - (m.start_s + t.move_duration_s)).abs() < 1e-9);
        assert!((m.dwell_end_s - (m.start_s + leg)).abs() < 1e-9);
        let target = if k % 2 == 0 { t.to_m } else { t.from_m };
        assert_eq!(m.target_m, target, "{name} {m:?}");
        assert!(m.steady_state_error_mm.is_finite(), "{name} {m:?}");
        assert!(
            m.steady_state_error_mm > band_mm && m.steady_state_error_mm <= holding * 1.05,
            "{name}: stuck short of the target by more than the band, at most F_s/(K_D lambda) \
             = {holding:.2} mm: {m:?}"
        );
        // well damped (K_D + M lambda + sigma2 against M and K_D lambda) with friction against the
        // motion: it comes to rest before the target, not past it
        assert!(
            m.overshoot_mm.is_finite() && (0.0..band_mm).contains(&m.overshoot_mm),
            "{name} {m:?}"
        );
        assert_eq!(m.settling_ms, None, "{name}: never within ±1 mm: {m:?}");
        // at rest within a few time constants 1/lambda = 20 ms of the arrival, for good
        let s = &m.stick_slip;
        assert!(s.stuck_short_fraction > 0.8, "{name} {m:?}");
        assert_eq!(
            (s.dwell_slips, s.dwell_reversals),
            (0, 0),
            "{name}: nothing builds the force up once stuck: {m:?}"
        );
        assert!(s.dwell_excursion_mm.is_finite() && s.dwell_excursion_mm < 0.1);
    }
    assert!((p.max_steady_state_error_mm - worst(p, |m| m.steady_state_error_mm)).abs() < 1e-12);
    assert_eq!(p.max_settling_ms, None, "{name}");
    let s = &p.stick_slip;
    assert_eq!((s.v_stick_mps, s.v_slip_mps), (V_STICK_MPS, V_SLIP_MPS));
    let events: Vec<u32> = p.each.iter().map(|m| m.stick_slip.events).collect();
    assert_eq!(s.events, events.iter().sum::<u32>(), "{name}");
    assert_eq!(s.max_events_per_move, *events.iter().max().unwrap());
    assert!((s.mean_events_per_move - f64::from(s.events) / p.moves as f64).abs() < 1e-12);
    assert!(s.mean_stuck_short_fraction <= s.max_stuck_short_fraction);
    assert!(s.max_stuck_short_fraction <= 1.0 && s.mean_stuck_short_fraction > 0.8);
}

fn worst(
    p: &PositioningSummary,
    f: impl Fn(&pneuma_daemon::positioning::MoveFigures) -> f64,
) -> f64 {
    p.each.iter().map(f).fold(0.0, f64::max)
}

#[test]
fn the_move_example_stops_short_of_each_target_without_stick_slip() {
    let file = parse(MOVE);
    let p = positioning(&file, "move");
    // 0.5 s + 4 x (1 s + 1 s) of a 10 s run: the fifth move's dwell would end at 10.5 s
    assert_eq!(whole_moves(&file), 4);
    check_stuck_short(&p, &file, "move");
    // 0.4 m at up to 0.9 m/s: through the Stribeck range (|v| < 10 mm/s) in milliseconds at
    // each end, from rest (the breakaway) and to rest: no stick-slip
    assert_eq!(p.stick_slip.events, 0, "{p:?}");
}

#[test]
fn the_stick_slip_example_stick_slips_on_every_move() {
    let file = parse(STICK_SLIP);
    let p = positioning(&file, "stick-slip");
    assert_eq!(whole_moves(&file), 4);
    check_stuck_short(&p, &file, "stick-slip");
    // The reference creeps at up to 7.3 mm/s, where the Stribeck curve falls faster with speed
    // (up to 430 N s/m) than the loop damps (K_D + M lambda + sigma2 = 203 N s/m): stick-slip. A cycle
    // sticks while K_D lambda (y_d - y) builds back the newtons the slip shed (a few, of
    // F_s - F_c = 5 N) as the reference creeps on: at 5000 N/m x 3-7 mm/s, 15-35 N/s, a
    // fraction of a second; the middle half of the move (3 s) has the reference above 3 mm/s:
    // several cycles a move, at least 3 with margin.
    for m in &p.each {
        assert!(m.stick_slip.events >= 3, "{m:?}");
    }
    assert!(p.stick_slip.events >= 12, "{:?}", p.stick_slip);
}

#[test]
fn friction_adaptation_settles_the_moves_and_the_reference_regressor_cuts_the_stick_slip() {
    // move.toml: the compensation learnt while moving carries each move into the +-1 mm band
    let mut file = parse(MOVE);
    file.daemon.adaptation.friction.enabled = true;
    let p = positioning(&file, "move-friction");
    for m in &p.each {
        assert!(m.settling_ms.is_some(), "{m:?}");
        assert!(m.steady_state_error_mm < 1.0, "{m:?}");
    }
    // stick-slip.toml with exact states: the desired-velocity regressor (the default) leaves
    // the creep's stick-slip (the Stribeck slope is not in the model) ...
    let mut file = parse(STICK_SLIP);
    let paper = positioning(&file, "stick-slip");
    file.daemon.adaptation.friction.enabled = true;
    let desired = positioning(&file, "stick-slip-desired");
    assert!(desired.stick_slip.events >= 12, "{:?}", desired.stick_slip);
    // ... the reference regressor's push through the stiction band (theta_c tanh(y_r'/v_eps),
    // y_r' = -lambda y~ at a standstill) cuts it to a quarter or less and settles every move
    file.daemon.adaptation.friction.regressor = pneumatics::FrictionRegressor::Reference;
    file.daemon.adaptation.friction.velocity_scale_mps = 0.1;
    let reference = positioning(&file, "stick-slip-reference");
    assert!(
        reference.stick_slip.events * 4 <= paper.stick_slip.events,
        "{:?} vs {:?}",
        reference.stick_slip,
        paper.stick_slip
    );
    for m in &reference.each {
        assert!(m.settling_ms.is_some(), "{m:?}");
    }
}

#[test]
fn write_outputs_draws_positioning_png_for_point_to_point_runs_only() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut file = parse(MOVE);
    file.simulation.duration_s = 2.5; // one whole move
    let result = sim::run(&file, "move").expect("runs");
    let out = dir.path().join("move");
    let written = sim::write_outputs(&result, &file, &out).expect("writes");
    let png = out.join("positioning.png");
    assert!(written.contains(&png), "{written:?}");
    let bytes = std::fs::read(&png).expect("positioning.png");
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 10_000);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let positioning = &summary["positioning"];
    assert_eq!(positioning["moves"], 1);
    assert!(positioning["stick_slip"]["mean_stuck_short_fraction"].is_f64());
    assert!(positioning["each"][0]["stick_slip"]["events"].is_u64());

    let mut sine = sim::scenario("paper-prop-under50").expect("a built-in scenario");
    sine.simulation.duration_s = 0.5;
    let result = sim::run(&sine, "sine").expect("runs");
    assert!(result.summary.positioning.is_none());
    let out = dir.path().join("sine");
    let written = sim::write_outputs(&result, &sine, &out).expect("writes");
    assert!(!out.join("positioning.png").exists(), "{written:?}");
}
