//! Positioning figures of a point-to-point run (issue 19, item 4): per move of a
//! [`Trajectory::PointToPoint`], the overshoot past the target, the settling time to within
//! [`SETTLING_BAND_M`] of it after the reference arrived, and the steady-state error at the end
//! of the dwell; and the stick-slip near standstill of each move ([`stick_slip`]: slips after
//! a stick, velocity reversals, the dwell's residual excursion, the share of it spent stuck off
//! the target). Pure functions over [`MotionSample`]s (time, true position, true velocity);
//! `summary.json` reports each move and the worst (and, for stick-slip, the mean) of them
//! (`positioning`).

use pneumatics::Trajectory;
use serde::Serialize;

pub mod stick_slip;

use stick_slip::{MoveStickSlip, StickSlipSummary};

/// One sample of the axis's true motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionSample {
    /// Time, s.
    pub time_s: f64,
    /// Position, m.
    pub position_m: f64,
    /// Velocity, m/s.
    pub velocity_mps: f64,
}

/// The settling band, m (±1 mm).
pub const SETTLING_BAND_M: f64 = 1e-3;

/// The share of a dwell, at its end, over which the steady-state error is averaged.
pub const STEADY_STATE_SHARE: f64 = 0.2;

/// One move's figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MoveFigures {
    /// When the reference left, s.
    pub start_s: f64,
    /// When the reference arrived (stopped at the target), s.
    pub arrival_s: f64,
    /// When the dwell ended (the next move left, or the run ended), s.
    pub dwell_end_s: f64,
    /// The move's target, m.
    pub target_m: f64,
    /// Largest excursion past the target in the direction of the move, mm (0: none).
    pub overshoot_mm: f64,
    /// From the reference's arrival until the position stays within ±1 mm of the target for
    /// the rest of the dwell, ms; `None` if it never does.
    pub settling_ms: Option<f64>,
    /// Mean |position - target| over the last [`STEADY_STATE_SHARE`] of the dwell, mm.
    pub steady_state_error_mm: f64,
    /// Stick-slip over the move and its dwell.
    pub stick_slip: MoveStickSlip,
}

impl MoveFigures {
    /// The move's span of time and target.
    pub fn window(&self) -> MoveWindow {
        MoveWindow {
            start_s: self.start_s,
            arrival_s: self.arrival_s,
            dwell_end_s: self.dwell_end_s,
            target_m: self.target_m,
        }
    }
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
    /// Stick-slip of the moves: the thresholds, the worst and the mean.
    pub stick_slip: StickSlipSummary,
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

/// One move's span of time and target (what [`stick_slip`] needs of it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveWindow {
    /// When the reference left, s.
    pub start_s: f64,
    /// When the reference arrived, s.
    pub arrival_s: f64,
    /// When the dwell ended, s.
    pub dwell_end_s: f64,
    /// The target, m.
    pub target_m: f64,
}

impl MoveWindow {
    /// The samples from the move's start (included) to its dwell's end (excluded), of samples in
    /// time order.
    pub fn of<'a>(&self, samples: &'a [MotionSample]) -> &'a [MotionSample] {
        let from = samples.partition_point(|s| s.time_s < self.start_s - 1e-9);
        let to = samples.partition_point(|s| s.time_s < self.dwell_end_s - 1e-9);
        &samples[from..to.max(from)]
    }

    /// Whether `time_s` is in the dwell (at or after the arrival).
    pub fn in_dwell(&self, time_s: f64) -> bool {
        time_s >= self.arrival_s - 1e-9
    }
}

/// The positioning figures of `samples` (in time order) for `trajectory`; `None` unless it is
/// a point-to-point trajectory with at least one whole move.
pub fn positioning(
    samples: &[MotionSample],
    trajectory: &Trajectory,
) -> Option<PositioningSummary> {
    let until_s = samples.last()?.time_s;
    let each: Vec<MoveFigures> = moves(trajectory, until_s)
        .into_iter()
        .map(|(start, arrival, dwell_end, from, to)| {
            let window = MoveWindow {
                start_s: start,
                arrival_s: arrival,
                dwell_end_s: dwell_end,
                target_m: to,
            };
            let in_move = window.of(samples);
            let direction = (to - from).signum();
            let overshoot = in_move
                .iter()
                .map(|s| (s.position_m - to) * direction)
                .fold(0.0f64, f64::max);
            // the last sample outside the band after the arrival
            let mut settled_at = Some(arrival);
            for s in in_move.iter().filter(|s| window.in_dwell(s.time_s)) {
                if (s.position_m - to).abs() > SETTLING_BAND_M {
                    settled_at = None;
                } else if settled_at.is_none() {
                    settled_at = Some(s.time_s);
                }
            }
            let steady_from = dwell_end - STEADY_STATE_SHARE * (dwell_end - arrival);
            let (sum, n) = in_move
                .iter()
                .filter(|s| s.time_s >= steady_from - 1e-9)
                .fold((0.0, 0u64), |(sum, n), s| {
                    (sum + (s.position_m - to).abs(), n + 1)
                });
            // the dwell's residual motion: after settling, or over the steady-state share
            let still_from = settled_at.unwrap_or(steady_from);
            MoveFigures {
                start_s: start,
                arrival_s: arrival,
                dwell_end_s: dwell_end,
                target_m: to,
                overshoot_mm: overshoot * 1e3,
                settling_ms: settled_at.map(|t| (t - arrival).max(0.0) * 1e3),
                steady_state_error_mm: if n > 0 { sum / n as f64 * 1e3 } else { 0.0 },
                stick_slip: stick_slip::of_move(in_move, &window, still_from),
            }
        })
        .collect();
    if each.is_empty() {
        return None;
    }
    let stick_slip: Vec<MoveStickSlip> = each.iter().map(|m| m.stick_slip).collect();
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
        stick_slip: stick_slip::summarize(&stick_slip),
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

    /// Samples every 1 ms from 0 to `until_ms` of `position(t)`, at the reference's velocity.
    fn sampled(
        until_ms: u32,
        trajectory: &Trajectory,
        position: impl Fn(f64) -> f64,
    ) -> Vec<MotionSample> {
        (0..=until_ms)
            .map(|k| {
                let t = f64::from(k) * 1e-3;
                MotionSample {
                    time_s: t,
                    position_m: position(t),
                    velocity_mps: trajectory.sample(t).velocity_mps,
                }
            })
            .collect()
    }

    #[test]
    fn overshoot_settling_and_steady_state_error_of_each_move() {
        let trajectory = back_and_forth();
        let samples = sampled(6000, &trajectory, |t| response(t, &trajectory));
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
        // no stick-slip: the velocity is the reference's, which starts from and returns to rest
        // once per move (the breakaway at the start is not a stick-slip); but the first 150 ms
        // of each 1 s dwell stand still 3 mm past the target, outside the band
        for m in &summary.each {
            let s = &m.stick_slip;
            assert_eq!(
                (s.events, s.dwell_slips, s.dwell_reversals),
                (0, 0, 0),
                "{m:?}"
            );
            assert!((s.stuck_short_fraction - 0.15).abs() < 1.5e-3, "{m:?}");
            assert_eq!(s.dwell_excursion_mm, 0.0, "{m:?}");
        }
        assert_eq!(summary.stick_slip.events, 0);
        assert!((summary.stick_slip.mean_stuck_short_fraction - 0.15).abs() < 1.5e-3);
    }

    #[test]
    fn a_move_that_never_settles_and_a_sine_have_no_settling_time() {
        let trajectory = back_and_forth();
        let off = sampled(3000, &trajectory, |t| {
            trajectory.sample(t).position_m + 2e-3
        });
        let summary = positioning(&off, &trajectory).unwrap();
        assert_eq!(summary.max_settling_ms, None);
        assert!((summary.max_steady_state_error_mm - 2.0).abs() < 1e-6);
        // standing still 2 mm off for the whole dwell: stuck short all of it
        assert!((summary.stick_slip.max_stuck_short_fraction - 1.0).abs() < 1e-12);
        assert_eq!(positioning(&off, &Trajectory::paper_sine()), None);
    }
}
