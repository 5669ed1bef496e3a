//! Open-loop runs of the plant from a command profile, written as a CSV trace: the core of
//! `pneuma-plant offline` (the binary adds the clock and the files).
//!
//! The command is evaluated at the start of every period (`period_s`: the control period, 1 ms
//! by default in `pneuma-plant offline`, as the DAQ and `pneumad simulate` hold it) and held
//! over it while [`Plant::advance`] integrates the period with the plant's method. Rows are
//! written at t = 0, then every `sample_every_periods` periods, and at the end (if not already
//! on a sample). Columns, SI, pressures absolute: [`CSV_HEADER`].

use crate::command::CommandProfile;
use crate::config::IntegratorMethod;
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
    /// Integration method (`rk4` or `dopri5`).
    pub integrator: &'static str,
    /// RK4 step, s (the step of `rk4`; `dopri5` chooses its own).
    pub step_s: f64,
    /// Command hold period, s (the plant is advanced period by period).
    pub period_s: f64,
    /// Interval between CSV rows, s.
    pub sample_interval_s: f64,
    /// Integrator steps taken (RK4 steps, or Dopri5's accepted steps).
    pub steps: u64,
    /// Dopri5 steps rejected and redone shorter (0 for RK4).
    pub rejected_steps: u64,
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

/// Writes one CSV row for `state` under `command`: time with 9 decimals, the other columns
/// as shortest round-trip decimals (ryu: several times faster than `{:e}`, which made the
/// trace cost more than the integration).
fn write_row<W: Write>(
    out: &mut W,
    plant: &Plant,
    state: &PlantState,
    command: f64,
) -> io::Result<()> {
    let s = plant.signals(state, command);
    let mut line = [0u8; 256];
    let mut len = 0;
    let mut push = |bytes: &[u8]| {
        line[len..len + bytes.len()].copy_from_slice(bytes);
        len += bytes.len();
    };
    let mut number = ryu::Buffer::new();
    // "{:.9}" of the time (>= 0) in integer arithmetic: whole nanoseconds
    let nanoseconds = (state.time_s.max(0.0) * 1e9).round() as u64;
    let mut digits = itoa_u64(nanoseconds / 1_000_000_000);
    push(digits.as_slice());
    push(b".");
    digits = itoa_u64(1_000_000_000 + nanoseconds % 1_000_000_000);
    push(&digits.as_slice()[1..]);
    for value in [
        command,
        state.position_m,
        state.velocity_mps,
        state.p1_pa,
        state.p2_pa,
        state.bristle_z_m,
        s.friction_n,
        s.q1_kgps,
        s.q2_kgps,
    ] {
        push(b",");
        push(number.format(value).as_bytes());
    }
    push(b"\n");
    out.write_all(&line[..len])
}

/// The decimal digits of `n`.
fn itoa_u64(mut n: u64) -> Digits {
    let mut out = Digits {
        bytes: [0; 20],
        start: 20,
    };
    loop {
        out.start -= 1;
        out.bytes[out.start] = b'0' + (n % 10) as u8;
        n /= 10;
        if n == 0 {
            return out;
        }
    }
}

/// Decimal digits in a fixed buffer (`bytes[start..]`).
struct Digits {
    bytes: [u8; 20],
    start: usize,
}

impl Digits {
    fn as_slice(&self) -> &[u8] {
        &self.bytes[self.start..]
    }
}

/// Runs `plant` from its initial state for `duration_s` (> 0) under `profile`, the command
/// held over each `period_s` (> 0; the last period shortened to land on the duration),
/// writing the CSV (header included) to `csv`. `sample_every_periods` >= 1.
pub fn run_offline<W: Write>(
    plant: &Plant,
    profile: &CommandProfile,
    duration_s: f64,
    period_s: f64,
    sample_every_periods: u64,
    csv: &mut W,
) -> io::Result<OfflineSummary> {
    let sample_every_periods = sample_every_periods.max(1);
    let periods = if duration_s > 0.0 && period_s > 0.0 {
        ((duration_s / period_s - 1e-6).ceil() as u64).max(1)
    } else {
        0
    };
    let mut state = plant.initial_state();
    let method: IntegratorMethod = plant.integrator_method();
    let mut summary = OfflineSummary {
        duration_s,
        integrator: method.name(),
        step_s: plant.step_s(),
        period_s,
        sample_interval_s: period_s * sample_every_periods as f64,
        steps: 0,
        rejected_steps: 0,
        rows: 0,
        position_min_m: state.position_m,
        position_max_m: state.position_m,
        speed_max_mps: state.velocity_mps.abs(),
        final_state: state,
    };
    writeln!(csv, "{CSV_HEADER}")?;
    write_row(csv, plant, &state, profile.value_at(0.0))?;
    summary.rows += 1;
    let mut commands = profile.sampler(period_s);
    for k in 1..=periods {
        let t0 = (k - 1) as f64 * period_s;
        let period = if k == periods {
            duration_s - t0
        } else {
            period_s
        };
        // the command at t0 = (k - 1) T, held over the period
        let counts = plant.advance(&mut state, commands.next_value(), period);
        summary.steps += counts.accepted;
        summary.rejected_steps += counts.rejected;
        // time from the period count, not from summing steps (no drift in long runs)
        state.time_s = if k == periods {
            duration_s
        } else {
            k as f64 * period_s
        };
        summary.position_min_m = summary.position_min_m.min(state.position_m);
        summary.position_max_m = summary.position_max_m.max(state.position_m);
        summary.speed_max_mps = summary.speed_max_mps.max(state.velocity_mps.abs());
        if k % sample_every_periods == 0 || k == periods {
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
        let mut config = PlantConfig::default();
        config.integrator.method = IntegratorMethod::Rk4;
        let plant = Plant::new(config).unwrap();
        let profile = CommandProfile::parse("step:0.5@0.01").unwrap();
        let mut out = Vec::new();
        let summary = run_offline(&plant, &profile, 0.0505, 1e-4, 10, &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], CSV_HEADER);
        // t = 0, 0.001 .. 0.050 (50 rows), 0.0505
        assert_eq!(lines.len(), 1 + 1 + 50 + 1);
        assert_eq!(summary.rows, 52);
        assert_eq!(summary.steps, 5050);
        assert_eq!(summary.integrator, "rk4");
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
