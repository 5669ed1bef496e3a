//! Positioning figures of a point-to-point run (issue 19, item 4): per move of a
//! [`Trajectory::PointToPoint`], the overshoot past the target, the settling time to within
//! [`SETTLING_BAND_M`] of it after the reference arrived, and the steady-state error at the end
//! of the dwell. Pure function over (time, true position) samples; `summary.json` reports the
//! worst move (`positioning`).

use pneumatics::Trajectory;
use serde::Serialize;

/// The settling band, m (±1 mm).
pub const SETTLING_BAND_M: f64 = 1e-3;

/// The share of a dwell, at its end, over which the steady-state error is averaged.
pub const STEADY_STATE_SHARE: f64 = 0.2;

/// One move's figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MoveFigures {
    /// When the reference left, s.
    pub start_s: f64,
    /// The move's target, m.
    pub target_m: f64,
    /// Largest excursion past the target in the direction of the move, mm (0: none).
    pub overshoot_mm: f64,
    /// From the reference's arrival until the position stays within ±1 mm of the target for
    /// the rest of the dwell, ms; `None` if it never does.
    pub settling_ms: Option<f64>,
    /// Mean |position - target| over the last [`STEADY_STATE_SHARE`] of the dwell, mm.
    pub steady_state_error_mm: f64,
}

/// The worst of a run's moves (`summary.json` `positioning`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PositioningSummary {
    /// Moves whose dwell ended within the run.
    pub moves: usize,
    /// Largest overshoot, mm.
    pub max_overshoot_mm: f64,
    /// Longest settling time, ms; `None` if a move never settled.
    pub max_settling_ms: Option<f64>,
    /// Largest steady-state error, mm.
    pub max_steady_state_error_mm: f64,
    /// Every move, in order.
    pub each: Vec<MoveFigures>,
}

/// The moves of `trajectory` as (start, arrival, dwell end, from, to), up to `until_s`.
fn moves(trajectory: &Trajectory, until_s: f64) -> Vec<(f64, f64, f64, f64, f64)> {
    let Trajectory::PointToPoint {
        from_m,
        to_m,
        start_s,
        move_duration_s,
        dwell_s,
        repeat,
    } = *trajectory
    else {
        return Vec::new();
    };
    let mut out = Vec::new();
    let mut start = start_s;
    let (mut from, mut to) = (from_m, to_m);
    loop {
        let arrival = start + move_duration_s;
        // a single move dwells until the end of the run
        let dwell_end = if repeat { arrival + dwell_s } else { until_s };
        if dwell_end > until_s + 1e-9 || arrival >= dwell_end {
            break;
        }
        out.push((start, arrival, dwell_end, from, to));
        if !repeat {
            break;
        }
        start = dwell_end;
        std::mem::swap(&mut from, &mut to);
    }
    out
}

/// The positioning figures of the samples `(time_s, true_position_m)` (in time order) for
/// `trajectory`; `None` unless it is a point-to-point trajectory with at least one whole move.
pub fn positioning(samples: &[(f64, f64)], trajectory: &Trajectory) -> Option<PositioningSummary> {
    let until_s = samples.last()?.0;
    let each: Vec<MoveFigures> = moves(trajectory, until_s)
        .into_iter()
        .map(|(start, arrival, dwell_end, from, to)| {
            let direction = (to - from).signum();
            let in_move = samples
                .iter()
                .filter(|(t, _)| *t >= start - 1e-9 && *t < dwell_end - 1e-9);
            let overshoot = in_move
                .clone()
                .map(|(_, y)| (y - to) * direction)
                .fold(0.0f64, f64::max);
            // the last sample outside the band after the arrival
            let mut settled_at = Some(arrival);
            for (t, y) in in_move.clone().filter(|(t, _)| *t >= arrival - 1e-9) {
                if (y - to).abs() > SETTLING_BAND_M {
                    settled_at = None;
                } else if settled_at.is_none() {
                    settled_at = Some(*t);
                }
            }
            let steady_from = dwell_end - STEADY_STATE_SHARE * (dwell_end - arrival);
            let (sum, n) = in_move
                .filter(|(t, _)| *t >= steady_from - 1e-9)
                .fold((0.0, 0u64), |(sum, n), (_, y)| {
                    (sum + (y - to).abs(), n + 1)
                });
            MoveFigures {
                start_s: start,
                target_m: to,
                overshoot_mm: overshoot * 1e3,
                settling_ms: settled_at.map(|t| (t - arrival).max(0.0) * 1e3),
                steady_state_error_mm: if n > 0 { sum / n as f64 * 1e3 } else { 0.0 },
            }
        })
        .collect();
    if each.is_empty() {
        return None;
    }
    Some(PositioningSummary {
        moves: each.len(),
        max_overshoot_mm: each.iter().map(|m| m.overshoot_mm).fold(0.0, f64::max),
        max_settling_ms: each
            .iter()
            .try_fold(0.0f64, |acc, m| m.settling_ms.map(|s| acc.max(s))),
        max_steady_state_error_mm: each
            .iter()
            .map(|m| m.steady_state_error_mm)
            .fold(0.0, f64::max),
        each,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn back_and_forth() -> Trajectory {
        Trajectory::PointToPoint {
            from_m: 0.2,
            to_m: 0.6,
            start_s: 0.5,
            move_duration_s: 1.0,
            dwell_s: 1.0,
            repeat: true,
        }
    }

    /// A response that follows the reference, overshoots the target by 3 mm, rings back inside
    /// the band 150 ms after the arrival and ends 0.4 mm off.
    fn response(t: f64, trajectory: &Trajectory) -> f64 {
        let reference = trajectory.sample(t).position_m;
        let moves = moves(trajectory, 10.0);
        for (_, arrival, dwell_end, from, to) in moves {
            if t >= arrival && t < dwell_end {
                let direction = (to - from).signum();
                let after = t - arrival;
                let off = if after < 0.15 { 3e-3 } else { 0.4e-3 };
                return to + direction * off;
            }
        }
        reference
    }

    #[test]
    fn overshoot_settling_and_steady_state_error_of_each_move() {
        let trajectory = back_and_forth();
        let samples: Vec<(f64, f64)> = (0..=6000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                (t, response(t, &trajectory))
            })
            .collect();
        let summary = positioning(&samples, &trajectory).unwrap();
        // moves start at 0.5, 2.5, 4.5 s; the third's dwell ends at 6.5 s, after the run
        assert_eq!(summary.moves, 2);
        assert_eq!(summary.each[1].target_m, 0.2);
        for m in &summary.each {
            assert!((m.overshoot_mm - 3.0).abs() < 1e-6, "{m:?}");
            assert!((m.settling_ms.unwrap() - 150.0).abs() < 1.01, "{m:?}");
            assert!((m.steady_state_error_mm - 0.4).abs() < 1e-6, "{m:?}");
        }
        assert!((summary.max_settling_ms.unwrap() - 150.0).abs() < 1.01);
    }

    #[test]
    fn a_move_that_never_settles_and_a_sine_have_no_settling_time() {
        let trajectory = back_and_forth();
        let off: Vec<(f64, f64)> = (0..=3000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                (t, trajectory.sample(t).position_m + 2e-3)
            })
            .collect();
        let summary = positioning(&off, &trajectory).unwrap();
        assert_eq!(summary.max_settling_ms, None);
        assert!((summary.max_steady_state_error_mm - 2.0).abs() < 1e-6);
        assert_eq!(positioning(&off, &Trajectory::paper_sine()), None);
    }
}
