//! Stick-slip of a point-to-point move (issue 19, item 4): from the true velocity `v` and
//! position `y` of the samples of one move and its dwell (from the reference leaving until the
//! next move leaves, [`MoveWindow`]).
//!
//! Two velocity thresholds, fixed so that figures compare across runs, plants and the rig
//! (which does not know its friction), chosen against the reference plant's Stribeck velocity
//! v_s = 10 mm/s (docs/model.md#friction):
//! - **stuck**: |v| < [`V_STICK_MPS`] = 2 mm/s = v_s / 5. There the Stribeck curve
//!   `g(v) = F_c + (F_s - F_c) exp(-(v/v_s)^2)` is within 4 % of the way from F_s to F_c: the
//!   friction is still static; the bristles' presliding creep stays well under it;
//! - **slipping**: |v| > [`V_SLIP_MPS`] = 10 mm/s = v_s. There `g` has dropped 63 % of the way
//!   to F_c: the friction has broken away. The gap between the two is the hysteresis that keeps
//!   a slow creep (2-10 mm/s, e.g. tracking a slow reference smoothly) from counting.
//!
//! The figures of one move ([`MoveStickSlip`]):
//! - `events`: **stick-slip events**, stuck -> slipping transitions: a sample slipping after
//!   one stuck with no slipping sample in between, over the move and its dwell. A stuck spell
//!   that is already on at the window's first sample (the axis at rest when the reference
//!   leaves) ends in the move's **breakaway**, which is not counted: a clean move, which leaves
//!   from rest and comes to rest, has no event. A spell that begins later (the axis, having
//!   moved at |v| >= v_stick, stuck again) counts when it slips;
//! - `dwell_slips`: the events whose slip falls in the dwell (after the reference stopped);
//! - `dwell_reversals`: **velocity sign reversals** in the dwell: samples with |v| > v_stick of
//!   the sign opposite to the last such sample (since the move's start); a limit cycle about
//!   the target is two reversals;
//! - `dwell_excursion_mm`: **peak-to-peak position excursion** (max y - min y) in the dwell
//!   after settling into ±1 mm; for a move that never settles, over the last
//!   [`STEADY_STATE_SHARE`](super::STEADY_STATE_SHARE) of the dwell (the steady-state error's
//!   window);
//! - `stuck_short_fraction`: the share of the dwell's samples **stuck off target**: |v| <
//!   v_stick while |y - target| > 1 mm ([`SETTLING_BAND_M`]), short of the target or past it.
//!   The samples are evenly spaced, so it is the share of the dwell's time.
//!
//! [`StickSlipSummary`] holds the thresholds and, over the run's moves, the sum, worst and mean.

use serde::Serialize;

use super::{MotionSample, MoveWindow, SETTLING_BAND_M};

/// Below this speed the axis is stuck, m/s (v_s / 5 of the reference plant; see the module).
pub const V_STICK_MPS: f64 = 2e-3;

/// Above this speed the axis slips, m/s (v_s of the reference plant; see the module).
pub const V_SLIP_MPS: f64 = 10e-3;

/// One move's stick-slip (definitions in the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MoveStickSlip {
    /// Stuck -> slipping transitions over the move and its dwell, the breakaway excluded.
    pub events: u32,
    /// Of `events`, those that slipped in the dwell.
    pub dwell_slips: u32,
    /// Velocity sign reversals (|v| > v_stick on either side) in the dwell.
    pub dwell_reversals: u32,
    /// Peak-to-peak position in the dwell after settling (or over its last share), mm.
    pub dwell_excursion_mm: f64,
    /// Share of the dwell stuck (|v| < v_stick) more than 1 mm off the target, 0..1.
    pub stuck_short_fraction: f64,
}

/// Stick-slip over a run's moves (`summary.json` `positioning.stick_slip`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StickSlipSummary {
    /// The stuck threshold used, m/s.
    pub v_stick_mps: f64,
    /// The slipping threshold used, m/s.
    pub v_slip_mps: f64,
    /// Stick-slip events of all moves.
    pub events: u32,
    /// Most events in one move.
    pub max_events_per_move: u32,
    /// Mean events per move.
    pub mean_events_per_move: f64,
    /// Events of all moves that slipped in a dwell.
    pub dwell_slips: u32,
    /// Most velocity reversals in one dwell.
    pub max_dwell_reversals: u32,
    /// Mean velocity reversals per dwell.
    pub mean_dwell_reversals: f64,
    /// Largest dwell excursion, mm.
    pub max_dwell_excursion_mm: f64,
    /// Mean dwell excursion, mm.
    pub mean_dwell_excursion_mm: f64,
    /// Largest share of a dwell stuck off target.
    pub max_stuck_short_fraction: f64,
    /// Mean share of a dwell stuck off target.
    pub mean_stuck_short_fraction: f64,
}

/// The instants, s, of the stick-slip events of `samples` (one move's window, in time order):
/// see the module docs.
pub fn slip_instants(samples: &[MotionSample]) -> Vec<f64> {
    let mut out = Vec::new();
    // Some(counts) while stuck since the last slip; `false` for the spell on at the start
    let mut stuck: Option<bool> = None;
    for (k, s) in samples.iter().enumerate() {
        let speed = s.velocity_mps.abs();
        if speed < V_STICK_MPS {
            stuck.get_or_insert(k > 0);
        } else if speed > V_SLIP_MPS {
            if stuck == Some(true) {
                out.push(s.time_s);
            }
            stuck = None;
        }
    }
    out
}

/// The stick-slip of one move: `samples` its window (`window.of`), `still_from_s` when its
/// residual excursion is measured from (the settling instant, or the steady-state window's
/// start).
pub(super) fn of_move(
    samples: &[MotionSample],
    window: &MoveWindow,
    still_from_s: f64,
) -> MoveStickSlip {
    let slips = slip_instants(samples);
    let mut reversals = 0u32;
    let mut sign = 0.0f64;
    let (mut dwell_samples, mut stuck_off) = (0u32, 0u32);
    let (mut low, mut high) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in samples {
        let dwell = window.in_dwell(s.time_s);
        let speed = s.velocity_mps.abs();
        if speed > V_STICK_MPS {
            let now = s.velocity_mps.signum();
            if dwell && sign != 0.0 && now != sign {
                reversals += 1;
            }
            sign = now;
        }
        if dwell {
            dwell_samples += 1;
            let off = (s.position_m - window.target_m).abs() > SETTLING_BAND_M;
            stuck_off += u32::from(speed < V_STICK_MPS && off);
        }
        if s.time_s >= still_from_s - 1e-9 {
            low = low.min(s.position_m);
            high = high.max(s.position_m);
        }
    }
    MoveStickSlip {
        events: slips.len() as u32,
        dwell_slips: slips.iter().filter(|t| window.in_dwell(**t)).count() as u32,
        dwell_reversals: reversals,
        dwell_excursion_mm: if high >= low { (high - low) * 1e3 } else { 0.0 },
        stuck_short_fraction: if dwell_samples > 0 {
            f64::from(stuck_off) / f64::from(dwell_samples)
        } else {
            0.0
        },
    }
}

/// The sum, worst and mean of the moves' stick-slip.
pub(super) fn summarize(each: &[MoveStickSlip]) -> StickSlipSummary {
    let n = each.len().max(1) as f64;
    let mean = |f: fn(&MoveStickSlip) -> f64| each.iter().map(f).sum::<f64>() / n;
    let max = |f: fn(&MoveStickSlip) -> f64| each.iter().map(f).fold(0.0, f64::max);
    StickSlipSummary {
        v_stick_mps: V_STICK_MPS,
        v_slip_mps: V_SLIP_MPS,
        events: each.iter().map(|m| m.events).sum(),
        max_events_per_move: each.iter().map(|m| m.events).max().unwrap_or(0),
        mean_events_per_move: mean(|m| f64::from(m.events)),
        dwell_slips: each.iter().map(|m| m.dwell_slips).sum(),
        max_dwell_reversals: each.iter().map(|m| m.dwell_reversals).max().unwrap_or(0),
        mean_dwell_reversals: mean(|m| f64::from(m.dwell_reversals)),
        max_dwell_excursion_mm: max(|m| m.dwell_excursion_mm),
        mean_dwell_excursion_mm: mean(|m| m.dwell_excursion_mm),
        max_stuck_short_fraction: max(|m| m.stuck_short_fraction),
        mean_stuck_short_fraction: mean(|m| m.stuck_short_fraction),
    }
}

#[cfg(test)]
mod tests {
    use super::super::positioning;
    use super::*;
    use pneumatics::Trajectory;

    /// 10 mm up (0.5 -> 0.51 m) in 1 s from 0.5 s, 1 s dwells, then back down.
    fn small_steps() -> Trajectory {
        Trajectory::PointToPoint {
            from_m: 0.5,
            to_m: 0.51,
            start_s: 0.5,
            move_duration_s: 1.0,
            dwell_s: 1.0,
            repeat: true,
        }
    }

    /// The velocity of the stick-slipping first move at millisecond `k`, m/s:
    /// - at rest until 0.6 s (the move starts at 0.5 s: stuck when it leaves);
    /// - 0.6-1.4 s: eight 100 ms cycles of 40 ms slipping at 20 mm/s then 60 ms stuck;
    /// - the dwell (1.5-2.5 s): stuck but for a 20 ms slip at 2.0 s and, 2.2-2.4 s, two cycles
    ///   of ±5 mm/s (between the thresholds: reversals, not slips), 50 ms each way.
    fn stick_slipping_velocity(k: u32) -> f64 {
        match k {
            600..=1399 if (k - 600) % 100 < 40 => 0.02,
            2000..=2019 => 0.02,
            2200..=2399 if ((k - 2200) / 50).is_multiple_of(2) => 5e-3,
            2200..=2399 => -5e-3,
            _ => 0.0,
        }
    }

    /// First move: the stick-slip above, the position its integral from 0.5 m (it stops
    /// 2.95-3.6 mm short of 0.51 m). Second move (from 2.5 s): the reference itself, clean.
    fn trace() -> Vec<MotionSample> {
        let trajectory = small_steps();
        let mut y = 0.5;
        (0..=4500u32)
            .map(|k| {
                let t = f64::from(k) * 1e-3;
                if k < 2500 {
                    let v = stick_slipping_velocity(k);
                    let s = MotionSample {
                        time_s: t,
                        position_m: y,
                        velocity_mps: v,
                    };
                    y += v * 1e-3;
                    s
                } else {
                    let r = trajectory.sample(t);
                    MotionSample {
                        time_s: t,
                        position_m: r.position_m,
                        velocity_mps: r.velocity_mps,
                    }
                }
            })
            .collect()
    }

    #[test]
    fn stick_slip_of_a_stick_slipping_move_and_of_a_clean_one() {
        let summary = positioning(&trace(), &small_steps()).unwrap();
        assert_eq!(summary.moves, 2);
        let (a, b) = (summary.each[0].stick_slip, summary.each[1].stick_slip);
        // slips at 0.7, 0.8, ..., 1.3 s (7) and 2.0 s; the one at 0.6 s is the breakaway
        assert_eq!(a.events, 8, "{a:?}");
        assert_eq!(a.dwell_slips, 1, "{a:?}");
        // +, then -, +, - at 2.25, 2.3, 2.35 s
        assert_eq!(a.dwell_reversals, 3, "{a:?}");
        // never settles (>= 3.2 mm short): over the last 0.2 s of the dwell, 2.3-2.5 s, the
        // cycle at 2.3-2.4 s rises 50 ms x 5 mm/s = 0.25 mm and comes back
        assert_eq!(summary.each[0].settling_ms, None);
        assert!((a.dwell_excursion_mm - 0.25).abs() < 1e-9, "{a:?}");
        // the dwell's 1000 samples: 20 slipping, 200 at 5 mm/s, the other 780 stuck short
        assert!((a.stuck_short_fraction - 0.78).abs() < 1e-12, "{a:?}");
        // the clean move: leaves from rest (breakaway), arrives on target and stays
        assert_eq!(summary.each[1].settling_ms, Some(0.0));
        assert_eq!(
            b,
            MoveStickSlip {
                events: 0,
                dwell_slips: 0,
                dwell_reversals: 0,
                dwell_excursion_mm: 0.0,
                stuck_short_fraction: 0.0,
            }
        );
        let all = summary.stick_slip;
        assert_eq!((all.v_stick_mps, all.v_slip_mps), (V_STICK_MPS, V_SLIP_MPS));
        assert_eq!(
            (all.events, all.max_events_per_move, all.dwell_slips),
            (8, 8, 1)
        );
        assert!((all.mean_events_per_move - 4.0).abs() < 1e-12);
        assert_eq!(all.max_dwell_reversals, 3);
        assert!((all.mean_dwell_reversals - 1.5).abs() < 1e-12);
        assert!((all.max_dwell_excursion_mm - 0.25).abs() < 1e-9);
        assert!((all.mean_dwell_excursion_mm - 0.125).abs() < 1e-9);
        assert!((all.max_stuck_short_fraction - 0.78).abs() < 1e-12);
        assert!((all.mean_stuck_short_fraction - 0.39).abs() < 1e-12);
    }

    #[test]
    fn a_slow_creep_between_the_thresholds_is_no_stick_slip() {
        // stuck, creeping at 5 mm/s, stuck, creeping again: never above v_slip
        let samples: Vec<MotionSample> = (0..1000u32)
            .map(|k| MotionSample {
                time_s: f64::from(k) * 1e-3,
                position_m: 0.5,
                velocity_mps: if (k / 100) % 2 == 1 { 5e-3 } else { 0.0 },
            })
            .collect();
        assert!(slip_instants(&samples).is_empty());
        // the same at 20 mm/s: slips at 0.1, 0.3, ..., 0.9 s; the first ends the spell on at
        // the start (the breakaway), the other four are events
        let fast: Vec<MotionSample> = samples
            .iter()
            .map(|s| MotionSample {
                velocity_mps: s.velocity_mps * 4.0,
                ..*s
            })
            .collect();
        let instants = slip_instants(&fast);
        assert_eq!(instants.len(), 4);
        assert!((instants[0] - 0.3).abs() < 1e-12 && (instants[3] - 0.9).abs() < 1e-12);
    }
}
