//! The reference the loop follows and how a trajectory command changes it without a step
//! (docs/design.md#commands-and-states): [`ReferencePlan`] = an optional [`Transition`] from
//! the reference as it was when the command came, then a [`Trajectory`].
//!
//! A [`Transition`] is the 7th-order polynomial that matches position, velocity, acceleration
//! and jerk at both ends (the same order as the trajectory's smoothstep, eq. (P9), so y_d stays
//! continuous up to its 3rd derivative as the cascade law needs). A move is one transition from
//! the present reference to the target at rest; a sine is a transition from the present
//! reference into the sine's state at its t = 0, then the sine.
//!
//! Every plan is checked against [`CommandLimits`] before it replaces the present one:
//! positions in the window, peak speed and acceleration within the limits
//! ([`Transition::peaks`] samples the polynomial; [`PEAK_MARGIN`] covers the sampling).
//! Pure and allocation-free.

use pneumatics::{Reference, Trajectory};
use shm_schema::{CommandLimits, Violation};

/// Samples per transition for its peaks.
const PEAK_SAMPLES: u32 = 256;
/// A transition's sampled peaks must stay this fraction below a limit, so that the peaks
/// between the samples are within it too (256 samples of a 7th-order polynomial: the sampled
/// maximum is within 1e-4 of the true one relative to the range).
pub const PEAK_MARGIN: f64 = 1e-3;
/// Durations tried, shortest first, for the transition into a sine, s.
pub const SINE_TRANSITION_S: [f64; 5] = [0.25, 0.5, 1.0, 2.0, 4.0];

/// A 7th-order polynomial from one reference state to another in `duration_s`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Transition {
    /// Coefficients c_i of p(tau) = sum c_i tau^i, tau = t / duration in [0, 1].
    coefficients: [f64; 8],
    duration_s: f64,
}

/// The extremes of a reference over a transition.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Peaks {
    /// Lowest and highest position, m.
    pub min_m: f64,
    /// Highest position, m.
    pub max_m: f64,
    /// Largest |velocity|, m/s.
    pub speed_mps: f64,
    /// Largest |acceleration|, m/s^2.
    pub acceleration_mps2: f64,
}

impl Transition {
    /// The polynomial from `start` to `end` (position, velocity, acceleration, jerk matched at
    /// both ends) over `duration_s` (> 0).
    pub fn new(start: &Reference, end: &Reference, duration_s: f64) -> Self {
        let t = duration_s;
        let c0 = start.position_m;
        let c1 = start.velocity_mps * t;
        let c2 = start.acceleration_mps2 * t * t / 2.0;
        let c3 = start.jerk_mps3 * t * t * t / 6.0;
        // what c4..c7 must add at tau = 1 to reach the end state (scaled to tau)
        let r0 = end.position_m - (c0 + c1 + c2 + c3);
        let r1 = end.velocity_mps * t - (c1 + 2.0 * c2 + 3.0 * c3);
        let r2 = end.acceleration_mps2 * t * t - (2.0 * c2 + 6.0 * c3);
        let r3 = end.jerk_mps3 * t * t * t - 6.0 * c3;
        // the inverse of the 4x4 system of the end conditions on c4..c7
        let c4 = 35.0 * r0 - 15.0 * r1 + 2.5 * r2 - r3 / 6.0;
        let c5 = -84.0 * r0 + 39.0 * r1 - 7.0 * r2 + 0.5 * r3;
        let c6 = 70.0 * r0 - 34.0 * r1 + 6.5 * r2 - 0.5 * r3;
        let c7 = -20.0 * r0 + 10.0 * r1 - 2.0 * r2 + r3 / 6.0;
        Self {
            coefficients: [c0, c1, c2, c3, c4, c5, c6, c7],
            duration_s,
        }
    }

    /// Duration, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The reference at `t_s` in [0, duration] (clamped).
    pub fn sample(&self, t_s: f64) -> Reference {
        let tau = (t_s / self.duration_s).clamp(0.0, 1.0);
        let c = &self.coefficients;
        let (mut p, mut v, mut a, mut j) = (0.0, 0.0, 0.0, 0.0);
        for i in (0..8).rev() {
            let n = i as f64;
            p = p * tau + c[i];
            if i >= 1 {
                v = v * tau + n * c[i];
            }
            if i >= 2 {
                a = a * tau + n * (n - 1.0) * c[i];
            }
            if i >= 3 {
                j = j * tau + n * (n - 1.0) * (n - 2.0) * c[i];
            }
        }
        let t = self.duration_s;
        Reference {
            position_m: p,
            velocity_mps: v / t,
            acceleration_mps2: a / (t * t),
            jerk_mps3: j / (t * t * t),
        }
    }

    /// The extremes, from [`PEAK_SAMPLES`] + 1 samples.
    pub fn peaks(&self) -> Peaks {
        let mut peaks = Peaks {
            min_m: f64::INFINITY,
            max_m: f64::NEG_INFINITY,
            speed_mps: 0.0,
            acceleration_mps2: 0.0,
        };
        for k in 0..=PEAK_SAMPLES {
            let r = self.sample(self.duration_s * f64::from(k) / f64::from(PEAK_SAMPLES));
            peaks.min_m = peaks.min_m.min(r.position_m);
            peaks.max_m = peaks.max_m.max(r.position_m);
            peaks.speed_mps = peaks.speed_mps.max(r.velocity_mps.abs());
            peaks.acceleration_mps2 = peaks.acceleration_mps2.max(r.acceleration_mps2.abs());
        }
        peaks
    }

    /// Checks the transition against `limits` (with [`PEAK_MARGIN`] on speed and acceleration).
    pub fn check(&self, limits: &CommandLimits, start_m: f64) -> Result<(), Violation> {
        let p = self.peaks();
        let inflate = 1.0 + PEAK_MARGIN;
        limits
            .check_peaks(
                start_m,
                p.min_m,
                p.max_m,
                p.speed_mps * inflate,
                p.acceleration_mps2 * inflate,
            )
            .map_err(|v| Violation {
                value: v.value
                    / if v.key.starts_with("limits.max_") {
                        inflate
                    } else {
                        1.0
                    },
                ..v
            })
    }
}

/// What the loop follows: an optional transition, then a trajectory (whose time starts when
/// the transition ends).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReferencePlan {
    /// The transition from the reference at the command, if any.
    pub transition: Option<Transition>,
    /// The trajectory after it.
    pub trajectory: Trajectory,
}

impl ReferencePlan {
    /// A plan that is just `trajectory` from its t = 0.
    pub fn of(trajectory: Trajectory) -> Self {
        Self {
            transition: None,
            trajectory,
        }
    }

    /// The reference `t_s` after the plan's start.
    pub fn sample(&self, t_s: f64) -> Reference {
        match self.transition {
            Some(transition) if t_s < transition.duration_s() => transition.sample(t_s),
            Some(transition) => self.trajectory.sample(t_s - transition.duration_s()),
            None => self.trajectory.sample(t_s),
        }
    }

    /// A move from `present` to `to_m` at rest in `time_s`, then a hold at `to_m`; checked.
    pub fn for_move(
        present: &Reference,
        to_m: f64,
        time_s: f64,
        limits: &CommandLimits,
    ) -> Result<Self, Violation> {
        let transition = Transition::new(present, &Reference::hold(to_m), time_s);
        transition.check(limits, present.position_m)?;
        Ok(Self {
            transition: Some(transition),
            trajectory: Trajectory::Hold { position_m: to_m },
        })
    }

    /// A sine `offset + amplitude sin(omega t)` entered from `present` through the shortest
    /// transition of [`SINE_TRANSITION_S`] within the limits (the sine itself already checked,
    /// [`shm_schema::Command::validate`]); the last candidate's violation when none fits.
    pub fn for_sine(
        present: &Reference,
        sine: Trajectory,
        limits: &CommandLimits,
    ) -> Result<Self, Violation> {
        let entry = sine.sample(0.0);
        let mut last = None;
        for duration_s in SINE_TRANSITION_S {
            let transition = Transition::new(present, &entry, duration_s);
            match transition.check(limits, present.position_m) {
                Ok(()) => {
                    return Ok(Self {
                        transition: Some(transition),
                        trajectory: sine,
                    })
                }
                Err(violation) => last = Some(violation),
            }
        }
        Err(last.unwrap_or_else(|| {
            Violation::above("transition", 0.0, "s", "no transition duration", 0.0)
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(p: f64, v: f64, a: f64, j: f64) -> Reference {
        Reference {
            position_m: p,
            velocity_mps: v,
            acceleration_mps2: a,
            jerk_mps3: j,
        }
    }

    fn close(a: &Reference, b: &Reference) -> bool {
        (a.position_m - b.position_m).abs() < 1e-9
            && (a.velocity_mps - b.velocity_mps).abs() < 1e-8
            && (a.acceleration_mps2 - b.acceleration_mps2).abs() < 1e-6
            && (a.jerk_mps3 - b.jerk_mps3).abs() < 1e-4
    }

    #[test]
    fn a_transition_matches_both_ends_up_to_jerk() {
        let start = state(0.3, 0.4, -2.0, 10.0);
        let end = state(0.6, -0.5, 1.0, -8.0);
        let t = Transition::new(&start, &end, 0.7);
        assert!(close(&t.sample(0.0), &start), "{:?}", t.sample(0.0));
        assert!(close(&t.sample(0.7), &end), "{:?}", t.sample(0.7));
    }

    #[test]
    fn a_move_from_rest_is_the_smoothstep_with_its_known_peak_speed() {
        let limits = CommandLimits::default();
        let plan = ReferencePlan::for_move(&Reference::hold(0.2), 0.6, 1.0, &limits).unwrap();
        let peaks = plan.transition.unwrap().peaks();
        // 35/16 * distance / time
        assert!(
            (peaks.speed_mps - 35.0 / 16.0 * 0.4).abs() < 1e-9,
            "{peaks:?}"
        );
        assert!((plan.sample(5.0).position_m - 0.6).abs() < 1e-12);
        // 0.9 m in 0.5 s: 3.94 m/s
        let v = ReferencePlan::for_move(&Reference::hold(0.05), 0.95, 0.5, &limits).unwrap_err();
        assert_eq!(v.key, "limits.max_speed_mps");
        assert!((v.value - 35.0 / 16.0 * 0.9 / 0.5).abs() < 1e-6, "{v}");
    }

    #[test]
    fn a_sine_is_entered_without_a_step() {
        let limits = CommandLimits::default();
        let present = state(0.7, -0.3, 1.0, 0.0);
        let sine = Trajectory::Sine {
            offset_m: 0.5,
            amplitude_m: 0.3,
            omega_rad_s: 2.0,
            phase_rad: 0.0,
        };
        let plan = ReferencePlan::for_sine(&present, sine, &limits).unwrap();
        assert!(close(&plan.sample(0.0), &present));
        let d = plan.transition.unwrap().duration_s();
        assert!(close(&plan.sample(d), &sine.sample(0.0)));
        assert!(close(&plan.sample(d + 0.3), &sine.sample(0.3)));
    }
}
