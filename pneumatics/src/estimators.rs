//! Estimators a real rig needs ("estimated" measurement mode, docs/model.md#estimators); none of
//! them is in the paper, whose simulations know every state. The DAQ delivers only quantized,
//! noisy position and pressures at the sampling instants; velocity, acceleration and the mass
//! flows the adaptation needs are estimated here. All allocation-free, fixed-size state.
//!
//! - [`StateVariableFilter3`] (eq. (P12)): a 3rd-order state-variable filter `w^3/(s + w)^3` of
//!   the position whose states are the filtered position, velocity and acceleration. Simple and
//!   model-free, but all three lag by about 3/w and the acceleration is noisy (double
//!   derivative of a quantized signal).
//! - [`MotionObserver`] (eq. (P11), the default): a Luenberger observer of eq. (4) as
//!   `y' = v`, `v' = A p_Delta / M + d`, `d' = 0`, driven by the measured pressure force and
//!   corrected by the measured position. Its acceleration `A p_Delta / M + d_hat` follows the
//!   pressures without lag; the disturbance `d_hat = -F/M` (friction, load, model error) is
//!   learnt at the observer bandwidth. This avoids a pitfall: the friction-free `A p_Delta / M`
//!   alone is off by F/M (about 20 m/s^2 here), ten times the trajectory's acceleration.
//! - [`FlowEstimator`] (eq. (P13)): the chamber mass flows from eqs. (2)-(3) written per
//!   sampling interval, `r R T q1 = d(V1 p1)/dt + (r - 1) A y' p1` and
//!   `r R T q2 = d(V2 p2)/dt - (r - 1) A y' p2`, evaluated with differences over the interval,
//!   and the regressors `f_i^j` at the interval's mean pressures with the command that was
//!   applied over it. Both go through the same low-pass filter ([`LowPass2`], eq. (P14)), so the
//!   regression `q = Q f` holds between the filtered signals (the standard "filtered regressor"
//!   trick) and the adaptation sees no lag bias.

mod flow;
mod linalg;
mod low_pass;
mod motion;
mod observer;
mod pressure;
mod svf;

pub use flow::{FlowEstimate, FlowEstimator};
pub use low_pass::{LowPass2, SignalFilter};
pub use motion::{MotionEstimate, MotionEstimator};
pub use observer::MotionObserver;
pub use pressure::PressureObserver;
pub use svf::StateVariableFilter3;

use serde::{Deserialize, Serialize};

use crate::model::InvalidParam;

/// Which motion estimator runs in estimated mode (`[estimator] motion`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum MotionEstimatorKind {
    /// [`MotionObserver`] (pressure-driven, with a disturbance state).
    #[default]
    Observer,
    /// [`StateVariableFilter3`] of the position.
    Svf,
}

/// Which position the laws use in estimated mode (`[estimator] law_position`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LawPosition {
    /// The measured position (as the paper, whose positions are exact).
    #[default]
    Measured,
    /// The motion observer's position estimate (eq. (P19)): the sensor's noise and its
    /// quantization steps reach the laws only through the observer's correction gain, the
    /// same filtering the velocity already gets. (Only in estimated mode: with "exact"
    /// measurements the measured position is the truth.)
    Estimated,
}

/// Configuration of the estimators (`[estimator]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorConfig {
    /// Motion estimator: "observer" or "svf". Default "observer".
    pub motion: MotionEstimatorKind,
    /// Observer error poles (triple) at -w, rad/s. Default 100 (in the estimated paper
    /// scenarios 150 tracks 0.3 mm closer but the noisier acceleration makes u 15 % busier).
    pub observer_bandwidth_rad_s: f64,
    /// State-variable filter corner w of w^3/(s+w)^3, rad/s. Default 250.
    pub svf_bandwidth_rad_s: f64,
    /// Corner of the (double, critically damped) low-pass on flows and regressors, rad/s.
    /// Default 300.
    pub flow_filter_bandwidth_rad_s: f64,
    /// Bandwidth of the chamber pressure observer ([`PressureObserver`], eq. (P17)) whose
    /// estimates the laws, the motion observer and the inversion use instead of the measured
    /// pressures, rad/s; 0 = off (the measured pressures, as the paper). Default 0.
    pub pressure_observer_bandwidth_rad_s: f64,
    /// Corner of the (double) low-pass on the acceleration estimate the mechanical law's rate
    /// term uses, rad/s; 0 = off. Default 0.
    pub acceleration_filter_bandwidth_rad_s: f64,
    /// The position the laws use in estimated mode: "measured" or "estimated" (the motion
    /// observer's). Default "measured".
    pub law_position: LawPosition,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            motion: MotionEstimatorKind::Observer,
            observer_bandwidth_rad_s: 100.0,
            svf_bandwidth_rad_s: 250.0,
            flow_filter_bandwidth_rad_s: 300.0,
            pressure_observer_bandwidth_rad_s: 0.0,
            acceleration_filter_bandwidth_rad_s: 0.0,
            law_position: LawPosition::Measured,
        }
    }
}

impl EstimatorConfig {
    /// Checks the config for a loop period `period_s`; errors name the key relative to
    /// `[estimator]`. Bandwidths must be positive and below the Nyquist rate pi/period.
    pub fn validate(&self, period_s: f64) -> Result<(), InvalidParam> {
        let nyquist = std::f64::consts::PI / period_s;
        for (name, w) in [
            ("observer_bandwidth_rad_s", self.observer_bandwidth_rad_s),
            ("svf_bandwidth_rad_s", self.svf_bandwidth_rad_s),
            (
                "flow_filter_bandwidth_rad_s",
                self.flow_filter_bandwidth_rad_s,
            ),
        ] {
            crate::model::require_positive(name, w)?;
            if w >= nyquist {
                return Err(InvalidParam::new(
                    name,
                    format!(
                        "must be below the Nyquist rate pi/period = {nyquist:.1} rad/s, got {w}"
                    ),
                ));
            }
        }
        for (name, w) in [
            (
                "pressure_observer_bandwidth_rad_s",
                self.pressure_observer_bandwidth_rad_s,
            ),
            (
                "acceleration_filter_bandwidth_rad_s",
                self.acceleration_filter_bandwidth_rad_s,
            ),
        ] {
            if !(w.is_finite() && w >= 0.0 && w < nyquist) {
                return Err(InvalidParam::new(
                    name,
                    format!("must be 0 (off) or in (0, pi/period = {nyquist:.1}) rad/s, got {w}"),
                ));
            }
        }
        Ok(())
    }
}
