//! Open-loop runs of the plant from a command profile, written as a CSV trace: the core of
//! `pneuma-plant offline` (the binary adds the clock and the files).
//!
//! The command is evaluated at the start of every integrator step and held over it. Rows are
//! written at t = 0, then every `sample_every_steps` steps, and at the end (if not already on
//! a sample). Columns, SI, pressures absolute: [`CSV_HEADER`].

use crate::command::CommandProfile;
use crate::plant::{Plant, PlantState};
use serde::Serialize;
use std::io::{self, Write};

/// The CSV header: time s, command, position m, velocity m/s, p1 Pa, p2 Pa, bristle
/// deflection m, friction N, mass flows into chambers 1 and 2 kg/s.
pub const CSV_HEADER: &str = "t,u,y,v,p1,p2,z,friction,q1,q2";

/// What an offline run did (the binary adds wall-clock figures).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OfflineSummary {
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Integrator step, s.
    pub step_s: f64,
    /// Interval between CSV rows, s.
    pub sample_interval_s: f64,
    /// Integrator steps taken.
    pub steps: u64,
    /// CSV rows written (without the header).
    pub rows: u64,
    /// Lowest and highest position reached, m.
    pub position_min_m: f64,
    /// Highest position reached, m.
    pub position_max_m: f64,
    /// Highest speed reached, m/s.
    pub speed_max_mps: f64,
    /// The state at the end.
    pub final_state: PlantState,
}

/// Writes one CSV row for `state` under `command`.
fn write_row<W: Write>(
    out: &mut W,
    plant: &Plant,
    state: &PlantState,
    command: f64,
) -> io::Result<()> {
    let s = plant.signals(state, command);
    writeln!(
        out,
        "{:.9},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e},{:e}",
        state.time_s,
        command,
        state.position_m,
        state.velocity_mps,
        state.p1_pa,
        state.p2_pa,
        state.bristle_z_m,
        s.friction_n,
        s.q1_kgps,
        s.q2_kgps
    )
}

/// Runs `plant` from its initial state for `duration_s` (> 0) under `profile`, writing the CSV
/// (header included) to `csv`. `sample_every_steps` >= 1.
pub fn run_offline<W: Write>(
    plant: &Plant,
    profile: &CommandProfile,
    duration_s: f64,
    sample_every_steps: u64,
    csv: &mut W,
) -> io::Result<OfflineSummary> {
    let h = plant.step_s();
    let sample_every_steps = sample_every_steps.max(1);
    let steps = if duration_s > 0.0 {
        ((duration_s / h - 1e-6).ceil() as u64).max(1)
    } else {
        0
    };
    let mut state = plant.initial_state();
    let mut summary = OfflineSummary {
        duration_s,
        step_s: h,
        sample_interval_s: h * sample_every_steps as f64,
        steps,
        rows: 0,
        position_min_m: state.position_m,
        position_max_m: state.position_m,
        speed_max_mps: state.velocity_mps.abs(),
        final_state: state,
    };
    writeln!(csv, "{CSV_HEADER}")?;
    write_row(csv, plant, &state, profile.value_at(0.0))?;
    summary.rows += 1;
    let mut commands = profile.sampler(h);
    for k in 1..=steps {
        let t0 = (k - 1) as f64 * h;
        let step = if k == steps { duration_s - t0 } else { h };
        // the command at t0 = (k - 1) h, held over the step
        plant.step_by(&mut state, commands.next_value(), step);
        // time from the step count, not from summing steps (no drift in long runs)
        state.time_s = if k == steps { duration_s } else { k as f64 * h };
        summary.position_min_m = summary.position_min_m.min(state.position_m);
        summary.position_max_m = summary.position_max_m.max(state.position_m);
        summary.speed_max_mps = summary.speed_max_mps.max(state.velocity_mps.abs());
        if k % sample_every_steps == 0 || k == steps {
            write_row(csv, plant, &state, profile.value_at(state.time_s))?;
            summary.rows += 1;
        }
    }
    summary.final_state = state;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PlantConfig;

    #[test]
    fn csv_has_the_header_a_row_per_sample_and_the_end() {
        let plant = Plant::new(PlantConfig::default()).unwrap();
        let profile = CommandProfile::parse("step:0.5@0.01").unwrap();
        let mut out = Vec::new();
        let summary = run_offline(&plant, &profile, 0.0505, 100, &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], CSV_HEADER);
        // t = 0, 0.001 .. 0.050 (50 rows), 0.0505
        assert_eq!(lines.len(), 1 + 1 + 50 + 1);
        assert_eq!(summary.rows, 52);
        assert_eq!(summary.steps, 5050);
        let last: Vec<f64> = lines[52].split(',').map(|f| f.parse().unwrap()).collect();
        assert_eq!(last.len(), 10);
        assert!((last[0] - 0.0505).abs() < 1e-12);
        assert_eq!(last[1], 0.5);
        assert_eq!(last[2], summary.final_state.position_m);
        // the command fills chamber 1 and the piston moves towards L
        assert!(last[8] > 0.0 && last[9] < 0.0);
        assert!(summary.final_state.position_m > 0.5);
        let first: Vec<f64> = lines[1].split(',').map(|f| f.parse().unwrap()).collect();
        assert_eq!(first[..3], [0.0, 0.0, 0.5]);
    }
}
