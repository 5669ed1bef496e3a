//! Desired trajectories `y_d(t)` with analytic derivatives up to 3rd order (eq. (P9);
//! docs/model.md#paper-scenarios for the paper's).
//!
//! The cascade controller needs `y_d`, `y_d'`, `y_d''` for the mechanical law, eqs. (12)-(13),
//! and `y_d'''` for the rate of the desired pressure difference in the proportional law,
//! eq. (14); the paper (Section 6.1) requires `y_d` continuous up to its 3rd derivative. Three
//! shapes:
//! - [`Trajectory::Sine`]: `y_d = offset + amplitude sin(omega t + phase)` (the paper's Section 7
//!   uses 0.5 + 0.45 sin(2 t): it prints amplitude 0.45 m and 2 rad/s; the centre 0.5 m,
//!   mid-stroke, is the project's reading);
//! - [`Trajectory::PointToPoint`]: a 7th-order polynomial move (zero velocity, acceleration and
//!   jerk at both ends, so derivatives up to 3rd order are continuous), optionally repeated back
//!   and forth with dwell times;
//! - [`Trajectory::Hold`]: a constant position.
//!
//! [`TrajectoryConfig`] is the flat, TOML-friendly form (`[trajectory]` in the daemon config).

use serde::{Deserialize, Serialize};

use crate::model::InvalidParam;

/// One sample of the desired trajectory at time `t`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Reference {
    /// Desired position y_d, m.
    pub position_m: f64,
    /// Desired velocity y_d', m/s.
    pub velocity_mps: f64,
    /// Desired acceleration y_d'', m/s^2.
    pub acceleration_mps2: f64,
    /// Desired jerk y_d''', m/s^3.
    pub jerk_mps3: f64,
}

impl Reference {
    /// A constant position (all derivatives zero).
    pub fn hold(position_m: f64) -> Self {
        Self {
            position_m,
            ..Default::default()
        }
    }
}

/// Which trajectory shape (`[trajectory] kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TrajectoryKind {
    /// `offset + amplitude sin(omega t + phase)`.
    #[default]
    Sine,
    /// Smooth 7th-order point-to-point move(s).
    PointToPoint,
    /// Constant position.
    Hold,
}

/// Flat configuration of a trajectory (`[trajectory]`); only the keys of `kind` are used.
/// Defaults reproduce the paper's Section 7 sine, 0.5 + 0.45 sin(2 t) m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrajectoryConfig {
    /// Shape: "sine", "point_to_point" or "hold". Default "sine".
    pub kind: TrajectoryKind,
    /// Sine: centre position, m. Default 0.5.
    pub offset_m: f64,
    /// Sine: amplitude, m. Default 0.45.
    pub amplitude_m: f64,
    /// Sine: angular frequency, rad/s. Default 2.0.
    pub frequency_rad_s: f64,
    /// Sine: phase at t = 0, rad. Default 0.
    pub phase_rad: f64,
    /// Point-to-point: start position, m. Default 0.3.
    pub from_m: f64,
    /// Point-to-point: target position, m. Default 0.7.
    pub to_m: f64,
    /// Point-to-point: time the first move starts, s (holds `from_m` before). Default 0.5.
    pub start_s: f64,
    /// Point-to-point: duration of one move, s. Default 1.0.
    pub move_duration_s: f64,
    /// Point-to-point: dwell at each end between moves when repeating, s. Default 0.5.
    pub dwell_s: f64,
    /// Point-to-point: go back and forth forever (true) or stop at `to_m` (false). Default true.
    pub repeat: bool,
    /// Hold: the constant position, m. Default 0.5.
    pub hold_m: f64,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self {
            kind: TrajectoryKind::Sine,
            offset_m: 0.5,
            amplitude_m: 0.45,
            frequency_rad_s: 2.0,
            phase_rad: 0.0,
            from_m: 0.3,
            to_m: 0.7,
            start_s: 0.5,
            move_duration_s: 1.0,
            dwell_s: 0.5,
            repeat: true,
            hold_m: 0.5,
        }
    }
}

/// A desired trajectory, sampled with [`Trajectory::sample`]. Plain data; `Copy`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Trajectory {
    /// `y_d = offset + amplitude sin(omega t + phase)`.
    Sine {
        /// Centre, m.
        offset_m: f64,
        /// Amplitude, m.
        amplitude_m: f64,
        /// Angular frequency, rad/s.
        omega_rad_s: f64,
        /// Phase, rad.
        phase_rad: f64,
    },
    /// 7th-order polynomial moves between `from_m` and `to_m`.
    PointToPoint {
        /// Start position, m.
        from_m: f64,
        /// Target position, m.
        to_m: f64,
        /// Start of the first move, s.
        start_s: f64,
        /// Duration of one move, s (> 0).
        move_duration_s: f64,
        /// Dwell between moves when repeating, s (>= 0).
        dwell_s: f64,
        /// Back and forth forever.
        repeat: bool,
    },
    /// Constant position, m.
    Hold {
        /// The position, m.
        position_m: f64,
    },
}

/// The 7th-order "smoothstep" `s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7` on [0, 1]
/// and its first three derivatives with respect to tau. s(0) = 0, s(1) = 1, and s', s'', s'''
/// vanish at both ends.
#[inline]
pub fn smoothstep7(tau: f64) -> [f64; 4] {
    // eq. (P9): the 7th-order move and its derivatives
    let t = tau.clamp(0.0, 1.0);
    let t2 = t * t;
    let t3 = t2 * t;
    let t4 = t3 * t;
    [
        t4 * (35.0 + t * (-84.0 + t * (70.0 - 20.0 * t))),
        t3 * (140.0 + t * (-420.0 + t * (420.0 - 140.0 * t))),
        t2 * (420.0 + t * (-1680.0 + t * (2100.0 - 840.0 * t))),
        t * (840.0 + t * (-5040.0 + t * (8400.0 - 4200.0 * t))),
    ]
}

impl Trajectory {
    /// Builds and validates a trajectory from its config (errors name the key, relative to the
    /// `[trajectory]` section).
    pub fn from_config(cfg: &TrajectoryConfig) -> Result<Self, InvalidParam> {
        let finite = |name: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(InvalidParam::new(name, format!("must be finite, got {v}")))
            }
        };
        match cfg.kind {
            TrajectoryKind::Sine => {
                finite("offset_m", cfg.offset_m)?;
                finite("amplitude_m", cfg.amplitude_m)?;
                finite("phase_rad", cfg.phase_rad)?;
                if !(cfg.frequency_rad_s.is_finite() && cfg.frequency_rad_s >= 0.0) {
                    return Err(InvalidParam::new(
                        "frequency_rad_s",
                        format!("must be finite and >= 0, got {}", cfg.frequency_rad_s),
                    ));
                }
                Ok(Self::Sine {
                    offset_m: cfg.offset_m,
                    amplitude_m: cfg.amplitude_m,
                    omega_rad_s: cfg.frequency_rad_s,
                    phase_rad: cfg.phase_rad,
                })
            }
            TrajectoryKind::PointToPoint => {
                finite("from_m", cfg.from_m)?;
                finite("to_m", cfg.to_m)?;
                finite("start_s", cfg.start_s)?;
                crate::model::require_positive("move_duration_s", cfg.move_duration_s)?;
                if !(cfg.dwell_s.is_finite() && cfg.dwell_s >= 0.0) {
                    return Err(InvalidParam::new(
                        "dwell_s",
                        format!("must be finite and >= 0, got {}", cfg.dwell_s),
                    ));
                }
                Ok(Self::PointToPoint {
                    from_m: cfg.from_m,
                    to_m: cfg.to_m,
                    start_s: cfg.start_s,
                    move_duration_s: cfg.move_duration_s,
                    dwell_s: cfg.dwell_s,
                    repeat: cfg.repeat,
                })
            }
            TrajectoryKind::Hold => {
                finite("hold_m", cfg.hold_m)?;
                Ok(Self::Hold {
                    position_m: cfg.hold_m,
                })
            }
        }
    }

    /// The paper's Section 7 trajectory, `y_d = 0.5 + 0.45 sin(2 t)` m.
    pub fn paper_sine() -> Self {
        Self::Sine {
            offset_m: 0.5,
            amplitude_m: 0.45,
            omega_rad_s: 2.0,
            phase_rad: 0.0,
        }
    }

    /// The lowest and highest position the trajectory ever asks for, m.
    pub fn position_range_m(&self) -> (f64, f64) {
        match *self {
            Self::Sine {
                offset_m,
                amplitude_m,
                ..
            } => (offset_m - amplitude_m.abs(), offset_m + amplitude_m.abs()),
            Self::PointToPoint { from_m, to_m, .. } => (from_m.min(to_m), from_m.max(to_m)),
            Self::Hold { position_m } => (position_m, position_m),
        }
    }

    /// `(y_d, y_d', y_d'', y_d''')` at time `t_s` (s since the trajectory started).
    pub fn sample(&self, t_s: f64) -> Reference {
        // eq. (P9): y_d and its analytic derivatives up to 3rd order
        match *self {
            Self::Sine {
                offset_m,
                amplitude_m,
                omega_rad_s: w,
                phase_rad,
            } => {
                let (sin, cos) = (w * t_s + phase_rad).sin_cos();
                Reference {
                    position_m: offset_m + amplitude_m * sin,
                    velocity_mps: amplitude_m * w * cos,
                    acceleration_mps2: -amplitude_m * w * w * sin,
                    jerk_mps3: -amplitude_m * w * w * w * cos,
                }
            }
            Self::PointToPoint {
                from_m,
                to_m,
                start_s,
                move_duration_s,
                dwell_s,
                repeat,
            } => {
                let t = t_s - start_s;
                if t <= 0.0 {
                    return Reference::hold(from_m);
                }
                let (a, b, t_in_move) = if repeat {
                    let period = 2.0 * (move_duration_s + dwell_s);
                    let phase = t.rem_euclid(period);
                    let half = move_duration_s + dwell_s;
                    if phase < half {
                        (from_m, to_m, phase)
                    } else {
                        (to_m, from_m, phase - half)
                    }
                } else {
                    (from_m, to_m, t)
                };
                if t_in_move >= move_duration_s {
                    return Reference::hold(b);
                }
                let d = b - a;
                let inv_t = 1.0 / move_duration_s;
                let [s0, s1, s2, s3] = smoothstep7(t_in_move * inv_t);
                Reference {
                    position_m: a + d * s0,
                    velocity_mps: d * s1 * inv_t,
                    acceleration_mps2: d * s2 * inv_t * inv_t,
                    jerk_mps3: d * s3 * inv_t * inv_t * inv_t,
                }
            }
            Self::Hold { position_m } => Reference::hold(position_m),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Central-difference derivative check of every output against the next one.
    fn check_derivatives(traj: &Trajectory, t0: f64, t1: f64) {
        let h = 1e-5;
        let mut t = t0;
        while t < t1 {
            let (m, p) = (traj.sample(t - h), traj.sample(t + h));
            let r = traj.sample(t);
            let d = |a: f64, b: f64| (b - a) / (2.0 * h);
            assert!(
                (d(m.position_m, p.position_m) - r.velocity_mps).abs() < 1e-5,
                "t={t}"
            );
            assert!(
                (d(m.velocity_mps, p.velocity_mps) - r.acceleration_mps2).abs() < 1e-4,
                "t={t}"
            );
            assert!(
                (d(m.acceleration_mps2, p.acceleration_mps2) - r.jerk_mps3).abs() < 1e-3,
                "t={t}"
            );
            t += 0.0137;
        }
    }

    #[test]
    fn sine_derivatives_are_consistent() {
        check_derivatives(&Trajectory::paper_sine(), 0.0, 5.0);
        let r = Trajectory::paper_sine().sample(0.0);
        assert_eq!(r.position_m, 0.5);
        assert!((r.velocity_mps - 0.9).abs() < 1e-12);
    }

    #[test]
    fn point_to_point_is_smooth_and_reaches_its_ends() {
        let traj = Trajectory::from_config(&TrajectoryConfig {
            kind: TrajectoryKind::PointToPoint,
            ..Default::default()
        })
        .unwrap();
        check_derivatives(&traj, 0.0, 6.0);
        assert_eq!(traj.sample(0.0).position_m, 0.3);
        assert!((traj.sample(1.5).position_m - 0.7).abs() < 1e-12);
        assert!((traj.sample(1.7).position_m - 0.7).abs() < 1e-12);
        assert!((traj.sample(3.0).position_m - 0.3).abs() < 1e-12);
        // continuity of all derivatives at the joints (move start/end)
        for joint in [0.5, 1.5, 2.0, 3.0] {
            let (a, b) = (traj.sample(joint - 1e-9), traj.sample(joint + 1e-9));
            assert!(
                (a.jerk_mps3 - b.jerk_mps3).abs() < 1e-5,
                "jerk jump at {joint}"
            );
            assert!((a.acceleration_mps2 - b.acceleration_mps2).abs() < 1e-6);
        }
    }

    #[test]
    fn config_errors_name_the_key() {
        let bad = TrajectoryConfig {
            kind: TrajectoryKind::PointToPoint,
            move_duration_s: 0.0,
            ..Default::default()
        };
        assert_eq!(
            Trajectory::from_config(&bad).unwrap_err().field,
            "move_duration_s"
        );
    }
}
