//! The fault matrix (docs/reliability.md): the pure parts of `tests/fault_matrix.rs`.
//!
//! A case runs `pneumad run` against `pneuma-plant serve` over cannelloni UDP loopback with
//! `pneuma-logger record` attached, injects one fault, and is judged from what the processes
//! leave behind:
//! - the daemon's `--stats-json` (fault flags and the cycles they were raised in) and its
//!   stderr (the `fault: NAME` log line);
//! - the emulator's `--trace-csv` (sync-stepped: row j is SYNC j at node time j T, `u` the
//!   valve opening the DAQ applied after it), which gives the cycles from the injection to the
//!   first safe valve (opening 0) as the DAQ saw it;
//! - the MCAP, exported to CSV ([`StateRow`]): every cycle before the fault present, the fault
//!   cycle flagged, and the cycle at which the daemon commanded the safe valve.
//!
//! This module holds the parsing, the measurements and the table ([`MatrixRow`],
//! [`render_table`]); process handling lives in the test.

use std::fmt::Write as _;

/// The daemon's `MachineState::Fault` code in the state samples.
pub const MACHINE_STATE_FAULT: u32 = 4;

/// One row of `pneuma-plant serve --trace-csv`: node time (s) and the valve opening applied
/// after that SYNC's sample (normalized, -1..1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    pub t_s: f64,
    pub u: f64,
}

/// Parse the emulator's trace CSV (columns `t,u,y,...`; a header line). Rows that do not parse
/// are an error naming the line.
pub fn parse_plant_trace(text: &str) -> Result<Vec<TraceRow>, String> {
    let mut rows = Vec::new();
    for (index, line) in text.lines().enumerate() {
        if index == 0 || line.trim().is_empty() {
            continue;
        }
        let mut fields = line.split(',');
        let parse = |field: Option<&str>| field.and_then(|f| f.trim().parse::<f64>().ok());
        match (parse(fields.next()), parse(fields.next())) {
            (Some(t_s), Some(u)) => rows.push(TraceRow { t_s, u }),
            _ => {
                return Err(format!(
                    "trace line {}: cannot read t,u from {line:?}",
                    index + 1
                ))
            }
        }
    }
    Ok(rows)
}

/// Periods from the injection at node time `inject_s` to the first SYNC after which the DAQ's
/// valve opening was 0 (the safe command applied), or `None` when it never was.
pub fn periods_to_safe_valve(trace: &[TraceRow], inject_s: f64, period_s: f64) -> Option<u64> {
    let inject_index = (inject_s / period_s).round();
    trace
        .iter()
        .find(|row| row.t_s >= inject_s - period_s / 2.0 && row.u == 0.0)
        .map(|row| ((row.t_s / period_s).round() - inject_index).max(0.0) as u64)
}

/// The fields of one exported MCAP state row that the matrix reads.
#[derive(Debug, Clone, PartialEq)]
pub struct StateRow {
    pub cycle: u64,
    pub machine_state: u32,
    pub fault_flags: u32,
    /// Desired and measured position, m, and the desired speed, m/s.
    pub y_d: f64,
    pub y: f64,
    pub y_d_dot: f64,
    /// Commanded valve opening (normalized).
    pub u: f64,
    /// Cumulative cycles without a valid sample.
    pub missed_samples: u64,
}

/// Parse `pneuma-logger export --csv` output (`shm_schema::StateSample::CSV_COLUMNS`, with a
/// header naming the columns).
pub fn parse_state_csv(text: &str) -> Result<Vec<StateRow>, String> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().ok_or("empty CSV")?.split(',').collect();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| format!("CSV has no column {name}"))
    };
    let (c_cycle, c_state, c_flags) = (
        column("cycle")?,
        column("machine_state")?,
        column("fault_flags")?,
    );
    let (c_y_d, c_y, c_u, c_missed, c_y_d_dot) = (
        column("y_d")?,
        column("y")?,
        column("u")?,
        column("missed_samples")?,
        column("y_d_dot")?,
    );
    let mut rows = Vec::new();
    for (index, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').collect();
        let bad = || format!("CSV line {}: cannot read {line:?}", index + 2);
        let get = |c: usize| fields.get(c).copied().ok_or_else(bad);
        rows.push(StateRow {
            cycle: get(c_cycle)?.parse().map_err(|_| bad())?,
            machine_state: get(c_state)?.parse().map_err(|_| bad())?,
            fault_flags: get(c_flags)?.parse().map_err(|_| bad())?,
            y_d: get(c_y_d)?.parse().map_err(|_| bad())?,
            y: get(c_y)?.parse().map_err(|_| bad())?,
            y_d_dot: get(c_y_d_dot)?.parse().map_err(|_| bad())?,
            u: get(c_u)?.parse().map_err(|_| bad())?,
            missed_samples: get(c_missed)?.parse().map_err(|_| bad())?,
        });
    }
    Ok(rows)
}

/// What the MCAP holds around a fault.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingCheck {
    /// First and last cycle recorded.
    pub first_cycle: u64,
    pub last_cycle: u64,
    /// Cycle numbers missing between the first recorded cycle and the fault cycle.
    pub missing_before_fault: u64,
    /// First recorded cycle in the Fault state with fault flags set, and its commanded opening.
    pub fault_cycle: Option<u64>,
    pub fault_cycle_u: Option<f64>,
}

/// Check the recording: contiguous cycles up to the first Fault sample, and that sample.
pub fn check_recording(rows: &[StateRow]) -> RecordingCheck {
    let first_cycle = rows.first().map_or(0, |r| r.cycle);
    let last_cycle = rows.last().map_or(0, |r| r.cycle);
    let fault = rows
        .iter()
        .find(|r| r.machine_state == MACHINE_STATE_FAULT && r.fault_flags != 0);
    let end = fault.map_or(last_cycle, |r| r.cycle);
    let present = rows.iter().filter(|r| r.cycle <= end).count() as u64;
    RecordingCheck {
        first_cycle,
        last_cycle,
        missing_before_fault: (end + 1 - first_cycle).saturating_sub(present),
        fault_cycle: fault.map(|r| r.cycle),
        fault_cycle_u: fault.map(|r| r.u),
    }
}

/// The first recorded cycle at or after `from_cycle` where |y - y_d| exceeds `limit_m` (the
/// following-error condition as the daemon evaluates it on its own samples). Only Running
/// rows carry the reference the check used: a row out of Running publishes the trajectory's
/// start, so the first row after a Running one is judged against that row's reference moved on
/// by one period at its speed (`period_s`), which is what the loop checked in that cycle.
pub fn first_following_error_cycle(
    rows: &[StateRow],
    from_cycle: u64,
    limit_m: f64,
    period_s: f64,
) -> Option<u64> {
    const RUNNING: u32 = 3;
    let mut previous: Option<&StateRow> = None;
    for row in rows {
        let reference = if row.machine_state == RUNNING {
            Some(row.y_d)
        } else {
            previous
                .filter(|p| p.machine_state == RUNNING && p.cycle + 1 == row.cycle)
                .map(|p| p.y_d + p.y_d_dot * period_s)
        };
        if row.cycle >= from_cycle && reference.is_some_and(|y_d| (row.y - y_d).abs() > limit_m) {
            return Some(row.cycle);
        }
        previous = Some(row);
    }
    None
}

/// The last cycle before `fault_cycle` whose sample was valid (the cumulative missed count did
/// not grow in it): the last good sample before a loss of the DAQ.
pub fn last_valid_sample_before(rows: &[StateRow], fault_cycle: u64) -> Option<u64> {
    rows.windows(2)
        .rev()
        .find(|w| w[1].cycle < fault_cycle && w[1].missed_samples == w[0].missed_samples)
        .map(|w| w[1].cycle)
}

/// One row of the matrix as printed.
#[derive(Debug, Clone, PartialEq)]
pub struct MatrixRow {
    /// The fault, and how it was injected.
    pub fault: String,
    pub injection: String,
    /// The expected detection (fault flag, or "none: ..." for faults that must not disturb).
    pub expected: String,
    /// What was seen (flags raised, counters).
    pub detected: String,
    /// Cycles from the injection until the valve was safe, as measured (None: not applicable).
    pub cycles_to_safe: Option<u64>,
    /// How that was observed.
    pub observed_by: String,
    /// The documented bound, cycles, and where it comes from.
    pub bound_cycles: Option<u64>,
    pub bound_note: String,
    /// What the logs hold afterwards.
    pub logs: String,
    /// Whether the case met its expectation (detection, bound, logs).
    pub passed: bool,
    /// Why not, when it did not; for a row that passed, why it does not apply (shown `n/a`).
    pub problem: String,
}

fn cell(text: &str) -> String {
    text.replace('|', "\\|").replace('\n', " ")
}

/// The matrix as a markdown table.
pub fn render_table(rows: &[MatrixRow]) -> String {
    let mut out = String::new();
    out.push_str(
        "| fault | injected by | expected detection | detected | cycles to safe valve | observed by | bound (cycles) | logs afterwards | pass |\n",
    );
    out.push_str("|---|---|---|---|---|---|---|---|---|\n");
    for row in rows {
        let cycles = row.cycles_to_safe.map_or("-".to_owned(), |c| c.to_string());
        let bound = match row.bound_cycles {
            Some(b) => format!("{b} ({})", row.bound_note),
            None => row.bound_note.clone(),
        };
        let pass = if row.passed && !row.problem.is_empty() {
            format!("n/a: {}", row.problem)
        } else if row.passed {
            "yes".to_owned()
        } else {
            format!("NO: {}", row.problem)
        };
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            cell(&row.fault),
            cell(&row.injection),
            cell(&row.expected),
            cell(&row.detected),
            cycles,
            cell(&row.observed_by),
            cell(&bound),
            cell(&row.logs),
            cell(&pass)
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periods_to_safe_valve_counts_from_the_injection_sync() {
        let trace = "t,u,y\n0.000,0.5,0\n0.001,0.4,0\n0.002,0.3,0\n0.003,0,0\n0.004,0,0\n";
        let rows = parse_plant_trace(trace).unwrap();
        assert_eq!(periods_to_safe_valve(&rows, 0.001, 0.001), Some(2));
        assert_eq!(periods_to_safe_valve(&rows, 0.004, 0.001), Some(0));
        let never = parse_plant_trace("t,u\n0,0.5\n0.001,0.5\n").unwrap();
        assert_eq!(periods_to_safe_valve(&never, 0.0, 0.001), None);
        assert!(parse_plant_trace("t,u\nx,1\n").is_err());
    }

    fn row(cycle: u64, state: u32, flags: u32, missed: u64) -> StateRow {
        StateRow {
            cycle,
            machine_state: state,
            fault_flags: flags,
            y_d: 0.5,
            y: 0.5 + cycle as f64 * 0.01,
            y_d_dot: 0.0,
            u: if state == MACHINE_STATE_FAULT {
                0.0
            } else {
                0.2
            },
            missed_samples: missed,
        }
    }

    #[test]
    fn recording_check_finds_gaps_before_the_fault_and_the_fault_row() {
        let rows = vec![
            row(3, 3, 0, 0),
            row(4, 3, 0, 0),
            row(6, 3, 0, 1),
            row(7, 4, 1, 2),
            row(8, 4, 1, 3),
        ];
        let check = check_recording(&rows);
        assert_eq!((check.first_cycle, check.last_cycle), (3, 8));
        assert_eq!(check.missing_before_fault, 1);
        assert_eq!(check.fault_cycle, Some(7));
        assert_eq!(check.fault_cycle_u, Some(0.0));
        assert_eq!(last_valid_sample_before(&rows, 7), Some(4));
        assert_eq!(first_following_error_cycle(&rows, 0, 0.055, 0.001), Some(6));
    }

    /// The Fault row publishes the trajectory's start: the check's reference there is the last
    /// Running row's moved on by one period at its speed.
    #[test]
    fn the_fault_row_is_judged_against_the_running_reference_moved_on() {
        let running = |cycle: u64, y_d: f64| StateRow {
            y_d,
            y: 0.9,
            y_d_dot: -10.0,
            ..row(cycle, 3, 0, 0)
        };
        let fault = StateRow {
            y_d: 0.85,
            y: 0.9,
            ..row(12, 4, 32, 0)
        };
        // 0.9 - 0.81 = 0.09 in the last Running row; the check saw 0.9 - (0.81 - 0.01) = 0.1
        let rows = vec![running(10, 0.82), running(11, 0.81), fault];
        assert_eq!(
            first_following_error_cycle(&rows, 0, 0.095, 0.001),
            Some(12)
        );
        assert_eq!(first_following_error_cycle(&rows, 0, 0.2, 0.001), None);
    }

    #[test]
    fn state_csv_is_read_by_column_name() {
        let csv =
            "cycle,x,machine_state,fault_flags,y_d,y_d_dot,y,u,missed_samples\n5,9,4,32,0.5,-0.2,0.7,0,1\n";
        let rows = parse_state_csv(csv).unwrap();
        assert_eq!(rows[0].cycle, 5);
        assert_eq!(rows[0].fault_flags, 32);
        assert!((rows[0].y - 0.7).abs() < 1e-12);
        assert!((rows[0].y_d_dot + 0.2).abs() < 1e-12);
        assert!(parse_state_csv("cycle\n1\n").is_err());
    }

    #[test]
    fn table_has_one_line_per_row_and_escapes_pipes() {
        let row = MatrixRow {
            fault: "a|b".into(),
            injection: "x".into(),
            expected: "e".into(),
            detected: "d".into(),
            cycles_to_safe: Some(3),
            observed_by: "trace".into(),
            bound_cycles: Some(4),
            bound_note: "M+1".into(),
            logs: "ok".into(),
            passed: false,
            problem: "late".into(),
        };
        let table = render_table(&[row]);
        assert_eq!(table.lines().count(), 3);
        assert!(table.contains("a\\|b"));
        assert!(table.contains("| 3 |"));
        assert!(table.contains("4 (M+1)"));
        assert!(table.contains("NO: late"));
    }
}
