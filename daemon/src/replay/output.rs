//! What `pneumad replay` writes into `--out`: `replay.csv` (a row per cycle), `summary.json`
//! and two PNG plots, recorded against replayed.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::style::RGBColor;
use serde::Serialize;

use super::engine::Replay;
use crate::plots::{write_chart, Series};
use crate::sim_trace::{write_file, OutputError};

/// Creates `dir` and writes `summary.json` (pretty) into it; returns its path.
fn write_summary(dir: &Path, summary: &impl Serialize) -> Result<PathBuf, OutputError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let path = dir.join("summary.json");
    let text = serde_json::to_string_pretty(summary).unwrap_or_default();
    write_file(&path, format!("{text}\n").as_bytes())?;
    Ok(path)
}

/// Writes `replay.csv`, `summary.json`, `replay_u.png` and `replay_reference.png` into `dir`
/// (created if missing); returns the files written.
pub fn write_replay(dir: &Path, replay: &Replay) -> Result<Vec<PathBuf>, OutputError> {
    let mut written = vec![write_summary(dir, &replay.summary)?];
    let mut csv = String::from(
        "cycle,t_s,y_m,y_d_recorded_m,y_d_replayed_m,u_recorded,u_replayed,state_recorded,state_replayed,faults_recorded,faults_replayed,differing\n",
    );
    for r in &replay.rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            r.cycle,
            r.t_s,
            r.y_m,
            r.y_d_recorded_m,
            r.y_d_replayed_m,
            r.u_recorded,
            r.u_replayed,
            r.state_recorded,
            r.state_replayed,
            r.faults_recorded,
            r.faults_replayed,
            r.differing.join(";")
        );
    }
    let path = dir.join("replay.csv");
    write_file(&path, csv.as_bytes())?;
    written.push(path);

    const RECORDED: RGBColor = RGBColor(31, 119, 180);
    const REPLAYED: RGBColor = RGBColor(214, 39, 40);
    let identical = if replay.summary.bit_identical {
        "bit-identical"
    } else {
        "differs"
    };
    let u = [
        Series {
            label: "u recorded",
            color: RECORDED,
            points: replay.rows.iter().map(|r| (r.t_s, r.u_recorded)).collect(),
        },
        Series {
            label: "u replayed",
            color: REPLAYED,
            points: replay.rows.iter().map(|r| (r.t_s, r.u_replayed)).collect(),
        },
    ];
    written.push(write_chart(
        &dir.join("replay_u.png"),
        (1000, 500),
        &format!(
            "valve command, recorded vs replayed ({identical}; max |du| {:.3e})",
            replay.summary.max_abs_u_diff
        ),
        ("t [s]", "u [-]"),
        &u,
    )?);
    let reference = [
        Series {
            label: "y (read)",
            color: RGBColor(44, 160, 44),
            points: replay.rows.iter().map(|r| (r.t_s, r.y_m * 1e3)).collect(),
        },
        Series {
            label: "y_d recorded",
            color: RECORDED,
            points: replay
                .rows
                .iter()
                .map(|r| (r.t_s, r.y_d_recorded_m * 1e3))
                .collect(),
        },
        Series {
            label: "y_d replayed",
            color: REPLAYED,
            points: replay
                .rows
                .iter()
                .map(|r| (r.t_s, r.y_d_replayed_m * 1e3))
                .collect(),
        },
    ];
    written.push(write_chart(
        &dir.join("replay_reference.png"),
        (1000, 500),
        "position read and reference, recorded vs replayed",
        ("t [s]", "position [mm]"),
        &reference,
    )?);
    Ok(written)
}

/// Writes `closed_loop.csv`, `summary.json`, `closed_loop_position.png` and
/// `closed_loop_u.png` into `dir` (created if missing); returns the files written.
pub fn write_closed_loop(
    dir: &Path,
    what_if: &super::closed_loop::ClosedLoop,
) -> Result<Vec<PathBuf>, OutputError> {
    let mut written = vec![write_summary(dir, &what_if.summary)?];
    let mut csv =
        String::from("cycle,t_s,y_d_m,y_recorded_m,y_simulated_m,u_recorded,u_simulated,state\n");
    for r in &what_if.rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{}",
            r.cycle,
            r.t_s,
            r.y_d_m,
            r.y_recorded_m,
            r.y_simulated_m,
            r.u_recorded,
            r.u_simulated,
            r.state
        );
    }
    let path = dir.join("closed_loop.csv");
    write_file(&path, csv.as_bytes())?;
    written.push(path);

    const RECORDED: RGBColor = RGBColor(31, 119, 180);
    const SIMULATED: RGBColor = RGBColor(214, 39, 40);
    let rows = &what_if.rows;
    let position = [
        Series {
            label: "y_d",
            color: RGBColor(120, 120, 120),
            points: rows.iter().map(|r| (r.t_s, r.y_d_m * 1e3)).collect(),
        },
        Series {
            label: "y recorded (rig)",
            color: RECORDED,
            points: rows.iter().map(|r| (r.t_s, r.y_recorded_m * 1e3)).collect(),
        },
        Series {
            label: "y simulated (what-if)",
            color: SIMULATED,
            points: rows
                .iter()
                .map(|r| (r.t_s, r.y_simulated_m * 1e3))
                .collect(),
        },
    ];
    written.push(write_chart(
        &dir.join("closed_loop_position.png"),
        (1000, 500),
        &format!(
            "closed-loop what-if (simulation): position, max |y_sim - y_rec| {:.2} mm",
            what_if.summary.max_abs_y_diff_m * 1e3
        ),
        ("t [s]", "position [mm]"),
        &position,
    )?);
    let u = [
        Series {
            label: "u recorded (rig)",
            color: RECORDED,
            points: rows.iter().map(|r| (r.t_s, r.u_recorded)).collect(),
        },
        Series {
            label: "u simulated (what-if)",
            color: SIMULATED,
            points: rows.iter().map(|r| (r.t_s, r.u_simulated)).collect(),
        },
    ];
    written.push(write_chart(
        &dir.join("closed_loop_u.png"),
        (1000, 500),
        "closed-loop what-if (simulation): valve command",
        ("t [s]", "u [-]"),
        &u,
    )?);
    Ok(written)
}
