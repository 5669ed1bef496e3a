//! The motion estimate and the motion estimator the configuration selects (observer or
//! state-variable filter).

use serde::{Deserialize, Serialize};

use super::{EstimatorConfig, MotionEstimatorKind, MotionObserver, StateVariableFilter3};

/// Position, velocity and acceleration estimates.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MotionEstimate {
    /// Position, m.
    pub position_m: f64,
    /// Velocity, m/s.
    pub velocity_mps: f64,
    /// Acceleration, m/s^2.
    pub acceleration_mps2: f64,
}

/// Either motion estimator, chosen by [`EstimatorConfig::motion`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum MotionEstimator {
    /// Pressure-driven observer.
    Observer(MotionObserver),
    /// Position state-variable filter.
    Svf(StateVariableFilter3),
}

impl MotionEstimator {
    /// The estimator the config selects.
    pub fn from_config(cfg: &EstimatorConfig) -> Self {
        match cfg.motion {
            MotionEstimatorKind::Observer => {
                Self::Observer(MotionObserver::new(cfg.observer_bandwidth_rad_s))
            }
            MotionEstimatorKind::Svf => {
                Self::Svf(StateVariableFilter3::new(cfg.svf_bandwidth_rad_s))
            }
        }
    }

    /// One update with the measured position (m) and pressure acceleration A p_Delta / M (m/s^2).
    pub fn update(
        &mut self,
        position_m: f64,
        pressure_accel_mps2: f64,
        dt_s: f64,
    ) -> MotionEstimate {
        match self {
            Self::Observer(o) => o.update(position_m, pressure_accel_mps2, dt_s),
            Self::Svf(f) => {
                let [y, v, a] = f.update(position_m, dt_s);
                MotionEstimate {
                    position_m: y,
                    velocity_mps: v,
                    acceleration_mps2: a,
                }
            }
        }
    }

    /// Forgets the state.
    pub fn reset(&mut self) {
        match self {
            Self::Observer(o) => o.reset(),
            Self::Svf(f) => f.reset(),
        }
    }
}
