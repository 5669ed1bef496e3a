//! The cascade controller with flow adaptation: one pure [`Controller::step`] per sampling
//! instant, from a [`Measurement`] and a [`Reference`] to a [`ControlOutput`] (the valve
//! command and everything worth logging). No allocation, no I/O, no clock.
//!
//! Order of one step at sampling instant k (command `u_{k-1}` was applied since k-1):
//! 0. the optional chamber pressure observer (eq. (P17)) replaces the measured pressures for
//!    everything below but the flow estimator;
//! 1. motion and flow estimators take the new samples (always run, so a switch of measurement
//!    source is seamless); the motion observer's input has the friction compensation F_hat
//!    taken out;
//! 2. velocity and acceleration: the plant's true ones when the measurement carries them
//!    ("exact" mode, docs/model.md#estimators), else the estimates ("estimated" mode);
//! 3. adaptation (eqs. (19)-(20)) over the interval k-1..k: exact mode uses the regressors
//!    `f(p_k, u_{k-1})` and the true flows, estimated mode the filtered pair of the
//!    [`FlowEstimator`];
//! 4. mechanical law (eqs. (12)-(13)) on the laws' position (measured, or the observer's,
//!    eq. (P19)) with the optionally filtered acceleration (eq. (P18)), plus the friction
//!    compensation and its adaptation (eqs. (P20)-(P22)) -> desired pressure difference and
//!    its rate;
//! 5. pneumatic law (eq. (14) or eqs. (15)-(16)), blended over `law_blend_s` after a switch;
//! 6. inversion of eq. (6) with Q_hat (eq. (18)) -> `u_k`, saturation reported.
//!
//! The derivations are in docs/model.md#controller; the equation map is in the crate's README.
//!
//! **Bumpless law switch** (eq. (P10)). Both laws are evaluated every step; after
//! [`Controller::set_law`] the law output is `(1 - w) u_hat_old + w u_hat_new` with `w` rising
//! linearly from 0 to 1 over `law_blend_s`. The switch itself therefore adds at most
//! `|u_hat_prop - u_hat_vs| * dt / law_blend_s` to the change of u_hat within one step (on top
//! of its normal variation), instead of the full difference; a switch back during a blend
//! reverses it from where it is, so `w` stays continuous.

use serde::{Deserialize, Serialize};

use crate::adaptation::FlowAdaptation;
use crate::estimators::LawPosition;
use crate::estimators::{
    FlowEstimator, MotionEstimate, MotionEstimator, PressureObserver, SignalFilter,
};
use crate::friction_adaptation::{FrictionAdaptation, FrictionEstimate, FrictionRegressor};
use crate::inversion::invert_u_hat;
use crate::laws::{
    mechanical_law, proportional_law, variable_structure_law, LawKind, MechanicalOutput,
};
use crate::mass_adaptation::MassAdaptation;
use crate::model::{FlowMaxima, InvalidParam};
use crate::trajectory::Reference;

mod settings;
pub use settings::{ControllerConfig, ControllerSettings};

/// What the plant's simulation knows and a rig does not ("exact" mode,
/// docs/model.md#estimators).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TrueSignals {
    /// Velocity y', m/s.
    pub velocity_mps: f64,
    /// Acceleration y'', m/s^2.
    pub acceleration_mps2: f64,
    /// Mass flow into chamber 1 under the command applied since the previous sample, kg/s.
    pub flow_1_kgps: f64,
    /// Mass flow into chamber 2 likewise, kg/s.
    pub flow_2_kgps: f64,
}

/// One sample of the DAQ, scaled to SI, plus the truth in exact mode.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Measurement {
    /// Position y, m.
    pub position_m: f64,
    /// Chamber 1 pressure, Pa absolute.
    pub pressure_1_pa: f64,
    /// Chamber 2 pressure, Pa absolute.
    pub pressure_2_pa: f64,
    /// Supply pressure, Pa absolute (used in the flow model when plausible).
    pub supply_pressure_pa: f64,
    /// True velocity, acceleration and flows ("exact" mode); `None` on a rig.
    pub truth: Option<TrueSignals>,
}

/// The result of one controller step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ControlOutput {
    /// Valve command u in [-1, 1] (normalized).
    pub command: f64,
    /// The inversion could not reach the desired u_hat (u at its limit), or the input was invalid.
    pub saturated: bool,
    /// The measurement was not finite: the command is the safe 0 and nothing was updated.
    pub invalid_input: bool,
    /// The law the controller is switching to or running.
    pub law: LawKind,
    /// Weight of `law` in the blended u_hat (1 = fully switched).
    pub law_weight: f64,
    /// The (blended) law output u_hat, Pa/s.
    pub u_hat_desired_pa_per_s: f64,
    /// The u_hat the command gives by the model with Q_hat, Pa/s.
    pub u_hat_achieved_pa_per_s: f64,
    /// Mechanical law outputs (errors, s, g_d, p_Delta_d and its rate).
    pub mechanical: MechanicalOutput,
    /// Pressure difference p_Delta = p1 - p2, Pa (measured; the pressure observer's when P17 is
    /// on).
    pub p_delta_pa: f64,
    /// p~_Delta = p_Delta - p_Delta_d, Pa (eq. (8)).
    pub p_delta_error_pa: f64,
    /// h_hat of eq. (7), Pa/s.
    pub h_hat_pa_per_s: f64,
    /// Velocity used by the laws, m/s (true or estimated).
    pub velocity_mps: f64,
    /// Acceleration used by the laws, m/s^2 (true or estimated).
    pub acceleration_mps2: f64,
    /// The motion estimator's output (whether used or not).
    pub motion_estimate: MotionEstimate,
    /// Q_hat after this step's update, kg/s.
    pub q_hat_kgps: FlowMaxima,
    /// Regressors fed to the adaptation this step.
    pub regressors: [f64; 4],
    /// Flows into chambers 1 and 2 fed to the adaptation this step, kg/s.
    pub flows_kgps: (f64, f64),
    /// Whether the adaptation updated this step.
    pub adapted: bool,
    /// The friction compensation in g_d this step ([`crate::friction_adaptation`]; zeros when
    /// off; absent from outputs recorded before it existed).
    #[serde(default)]
    pub friction: FrictionEstimate,
}

/// Law selection with a bumpless blend.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
struct LawBlend {
    from: LawKind,
    to: LawKind,
    /// weight of `to`, 0..=1
    weight: f64,
}

/// The cascade controller of the paper with flow adaptation and estimators. Plain data.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Controller {
    settings: ControllerSettings,
    law: LawBlend,
    adaptation: FlowAdaptation,
    motion: MotionEstimator,
    flows: FlowEstimator,
    previous_command: f64,
    // The parts beyond the paper. `serde(default)`: a loop state recorded before they existed
    // (a replay log, docs/replay.md) decodes with them off, and replays bit for bit.
    #[serde(default)]
    friction: FrictionAdaptation,
    /// The compensation of the previous step, N (the motion observer's known force).
    #[serde(default)]
    previous_friction_n: f64,
    /// Whether the previous command saturated (the friction estimate is held then).
    #[serde(default)]
    previous_saturated: bool,
    /// eq. (P17): the optional chamber pressure observer.
    #[serde(default)]
    pressures: Option<PressureObserver>,
    /// The measured position and the velocity the laws used at the previous step (the
    /// pressure observer's prediction over the interval since); `None` before the first step.
    #[serde(default)]
    previous_motion: Option<(f64, f64)>,
    /// eq. (P18): the optional low-pass on the acceleration of the rate term.
    #[serde(default)]
    acceleration: SignalFilter<1>,
    /// eq. (P23): the optional moving-mass estimate.
    #[serde(default)]
    mass: MassAdaptation,
}

impl Controller {
    /// A controller for loop period `period_s` (used only for validation of bandwidths).
    /// Errors name the dotted config key.
    pub fn new(settings: ControllerSettings, period_s: f64) -> Result<Self, InvalidParam> {
        crate::model::require_positive("loop.period", period_s)?;
        settings.validate(period_s)?;
        let law = settings.controller.law;
        Ok(Self {
            settings,
            law: LawBlend {
                from: law,
                to: law,
                weight: 1.0,
            },
            adaptation: FlowAdaptation::new(settings.adaptation),
            friction: FrictionAdaptation::new(settings.adaptation.friction),
            previous_friction_n: 0.0,
            previous_saturated: false,
            motion: MotionEstimator::from_config(&settings.estimator),
            flows: FlowEstimator::new(settings.estimator.flow_filter_bandwidth_rad_s),
            pressures: (settings.estimator.pressure_observer_bandwidth_rad_s > 0.0).then(|| {
                PressureObserver::new(settings.estimator.pressure_observer_bandwidth_rad_s)
            }),
            previous_motion: None,
            acceleration: SignalFilter::new(settings.estimator.acceleration_filter_bandwidth_rad_s),
            mass: MassAdaptation::new(settings.adaptation.mass, settings.cylinder.mass_kg),
            previous_command: 0.0,
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }

    /// The law running or being blended to.
    pub fn law(&self) -> LawKind {
        self.law.to
    }

    /// Switches the pneumatic law, bumplessly (see the module docs).
    pub fn set_law(&mut self, law: LawKind) {
        if law == self.law.to {
            return;
        }
        self.law = LawBlend {
            from: self.law.to,
            to: law,
            weight: 1.0 - self.law.weight,
        };
    }

    /// Replaces the gains and limits of `[controller]` at run time (validated first; the law
    /// itself is kept: switch it with [`Controller::set_law`]). Estimator and adaptation state
    /// are kept, so the next step continues from where this one ended.
    pub fn set_gains(&mut self, gains: ControllerConfig) -> Result<(), InvalidParam> {
        gains.validate()?;
        let law = self.settings.controller.law;
        self.settings.controller = ControllerConfig { law, ..gains };
        Ok(())
    }

    /// Current Q_hat, kg/s.
    pub fn q_hat(&self) -> &FlowMaxima {
        self.adaptation.q_hat()
    }

    /// The adaptation state (Q_hat, P).
    pub fn adaptation(&self) -> &FlowAdaptation {
        &self.adaptation
    }

    /// Turns the adaptation on or off.
    pub fn set_adaptation_enabled(&mut self, enabled: bool) {
        self.adaptation.set_enabled(enabled);
    }

    /// The friction compensation's state (estimates, config).
    pub fn friction(&self) -> &FrictionAdaptation {
        &self.friction
    }

    /// The mass the laws use, kg: the estimate M_hat when `[adaptation.mass]` is on, else
    /// `[cylinder] mass_kg`.
    pub fn mass_kg(&self) -> f64 {
        self.mass.mass_kg(self.settings.cylinder.mass_kg)
    }

    /// Resets Q_hat and P, and the friction and mass estimates, to their initial values.
    pub fn reset_adaptation(&mut self) {
        self.adaptation.reset();
        self.friction.reset();
        self.mass.reset();
    }

    /// The command sent last (u_{k-1}).
    pub fn previous_command(&self) -> f64 {
        self.previous_command
    }

    /// Forgets estimator state and the last command (e.g. before re-arming); keeps Q_hat.
    pub fn reset_estimators(&mut self) {
        self.motion.reset();
        self.flows.reset();
        if let Some(p) = self.pressures.as_mut() {
            p.reset();
        }
        self.acceleration.reset();
        self.previous_motion = None;
        self.previous_friction_n = 0.0;
        self.previous_saturated = false;
        self.previous_command = 0.0;
    }

    /// One control step at a sampling instant, `dt_s` after the previous one.
    pub fn step(
        &mut self,
        measurement: &Measurement,
        reference: &Reference,
        dt_s: f64,
    ) -> ControlOutput {
        let m = measurement;
        let finite =
            m.position_m.is_finite() && m.pressure_1_pa.is_finite() && m.pressure_2_pa.is_finite();
        if !finite || dt_s.is_nan() || dt_s <= 0.0 {
            self.previous_command = 0.0;
            return ControlOutput {
                invalid_input: true,
                saturated: true,
                law: self.law.to,
                law_weight: self.law.weight,
                q_hat_kgps: *self.adaptation.q_hat(),
                ..Default::default()
            };
        }
        let settings = &self.settings;
        let mut cylinder = settings.cylinder;
        if m.supply_pressure_pa.is_finite()
            && m.supply_pressure_pa > 1.05 * cylinder.atm_pressure_pa
        {
            cylinder.supply_pressure_pa = m.supply_pressure_pa;
        }
        let gains = &settings.controller;
        // eq. (P23): the mass the laws and the observer use (the configured one when off)
        let mass_kg = self.mass.mass_kg(cylinder.mass_kg);
        let y = m.position_m;
        let (p1_raw, p2_raw) = (m.pressure_1_pa, m.pressure_2_pa);
        // eq. (P17): the pressures the laws see (the measured ones when the observer is off)
        let [p1, p2] = match self.pressures.as_mut() {
            Some(observer) => {
                let (y_prev, v_prev) = self.previous_motion.unwrap_or((y, 0.0));
                observer.update(
                    &cylinder,
                    y_prev,
                    v_prev,
                    [p1_raw, p2_raw],
                    self.previous_command,
                    self.adaptation.q_hat(),
                    dt_s,
                )
            }
            None => [p1_raw, p2_raw],
        };
        // p_Delta = p1 - p2, the pressure difference of eq. (4)
        let p_delta_pa = p1 - p2;
        let u_prev = self.previous_command;

        // 1. estimators
        // eq. (4): the pressure part A p_Delta / M of y'' = (A p_Delta - F) / M (the observer
        // learns -F/M; with friction compensation on, the known part F_hat is taken out first
        // and the observer learns only the rest)
        let pressure_accel = (cylinder.area_m2 * p_delta_pa - self.previous_friction_n) / mass_kg;
        let motion_estimate = self.motion.update(y, pressure_accel, dt_s);
        // (the flow estimator filters flows and regressors itself, eq. (P14): raw pressures)
        let flow_estimate = self
            .flows
            .update(&cylinder, y, p1_raw, p2_raw, u_prev, dt_s);

        // 2.-3. measurement source, adaptation (eqs. (19)-(20))
        let (velocity_mps, acceleration_mps2, adaptation_input) = match m.truth {
            Some(truth) => (
                truth.velocity_mps,
                truth.acceleration_mps2,
                Some((
                    cylinder.flow_regressors(p1_raw, p2_raw, u_prev),
                    (truth.flow_1_kgps, truth.flow_2_kgps),
                )),
            ),
            None => (
                motion_estimate.velocity_mps,
                motion_estimate.acceleration_mps2,
                flow_estimate.map(|e| (e.regressors, e.flows_kgps)),
            ),
        };
        let (regressors, flows_kgps, adapted) = match adaptation_input {
            Some((f, q)) => (f, q, self.adaptation.update(&f, q, dt_s)),
            None => ([0.0; 4], (0.0, 0.0), false),
        };
        let q_hat = *self.adaptation.q_hat();
        // eq. (P18): the acceleration of the rate term s' (raw when the filter is off)
        let [acceleration_mps2] = self.acceleration.update(&[acceleration_mps2], dt_s);
        self.previous_motion = Some((y, velocity_mps));

        // 4. mechanical law, eqs. (12)-(13)
        // the position the laws see: the motion observer's estimate when so configured (and
        // the sample carries no truth), else the measured one (eq. (P19))
        let y_law = match (settings.estimator.law_position, m.truth) {
            (LawPosition::Estimated, None) => motion_estimate.position_m,
            _ => y,
        };
        let mut mechanical = mechanical_law(
            reference,
            y_law,
            velocity_mps,
            acceleration_mps2,
            mass_kg,
            cylinder.area_m2,
            gains.k_d_n_s_per_m,
            gains.lambda_per_s,
        );
        // eq. (P21): g_d = M y_r'' - K_D s + F_hat, F_hat adapted by eq. (P22)
        let (regressor_velocity_mps, regressor_accel_mps2) =
            match settings.adaptation.friction.regressor {
                FrictionRegressor::Desired => (reference.velocity_mps, reference.acceleration_mps2),
                // eq. (13): y_r' = y_d' - lambda y~, and its rate y_r''
                FrictionRegressor::Reference => (
                    reference.velocity_mps - gains.lambda_per_s * mechanical.position_error_m,
                    reference.acceleration_mps2
                        - gains.lambda_per_s * mechanical.velocity_error_mps,
                ),
            };
        let adapt_mechanics = self.adaptation.config().enabled && !self.previous_saturated;
        let friction = self.friction.update(
            regressor_velocity_mps,
            reference.velocity_mps,
            mechanical.sliding_mps,
            dt_s,
            adapt_mechanics,
        );
        // eq. (P23), held like the friction estimate (at a standstill the default regressor
        // y_d'' = 0 holds it)
        self.mass.update(
            self.law.to,
            [
                reference.acceleration_mps2,
                reference.acceleration_mps2 - gains.lambda_per_s * mechanical.velocity_error_mps,
            ],
            mechanical.sliding_mps,
            dt_s,
            adapt_mechanics,
        );
        if self.friction.is_enabled() {
            let rate = self
                .friction
                .estimate_rate(regressor_velocity_mps, regressor_accel_mps2);
            mechanical.add_force(friction.force_n, rate, cylinder.area_m2);
        }
        self.previous_friction_n = friction.force_n;
        // eq. (8). With it, eq. (11): the mechanical subsystem (9) sees the disturbance
        // d(t) = A p~_Delta - F, which law (12) rejects; d(t) is not computed (F is unknown).
        let p_delta_error_pa = p_delta_pa - mechanical.p_delta_desired_pa;
        let h_hat_pa_per_s = cylinder.h_hat(y, velocity_mps, p1, p2); // eq. (7)

        // 5. pneumatic laws (the u_hat of eq. (10)), blended
        let law_output = |law: LawKind| match law {
            LawKind::Proportional => proportional_law(
                mechanical.p_delta_desired_rate_pa_per_s,
                h_hat_pa_per_s,
                gains.k_p_per_s,
                p_delta_error_pa,
                cylinder.area_m2,
                mechanical.sliding_mps,
            ),
            LawKind::VariableStructure => variable_structure_law(
                h_hat_pa_per_s,
                cylinder.area_m2,
                mechanical.sliding_mps,
                gains.vs_gain_pa_per_s,
                gains.vs_boundary_layer_pa,
                p_delta_error_pa,
            ),
        };
        if self.law.weight < 1.0 {
            self.law.weight = if gains.law_blend_s > 0.0 {
                (self.law.weight + dt_s / gains.law_blend_s).min(1.0)
            } else {
                1.0
            };
        }
        let w = self.law.weight;
        // eq. (P10): u_hat = (1 - w) u_hat_old + w u_hat_new
        let u_hat_desired_pa_per_s = if w >= 1.0 {
            law_output(self.law.to)
        } else {
            (1.0 - w) * law_output(self.law.from) + w * law_output(self.law.to)
        };

        // 6. diffeomorphism: invert eq. (6) with Q_hat (eq. (18))
        let inversion = invert_u_hat(
            &cylinder,
            y,
            p1,
            p2,
            &q_hat,
            u_hat_desired_pa_per_s,
            gains.command_limit,
        );
        self.previous_command = inversion.command;
        self.previous_saturated = inversion.saturated;

        ControlOutput {
            command: inversion.command,
            saturated: inversion.saturated,
            invalid_input: false,
            law: self.law.to,
            law_weight: w,
            u_hat_desired_pa_per_s,
            u_hat_achieved_pa_per_s: inversion.u_hat_achieved_pa_per_s,
            mechanical,
            p_delta_pa,
            p_delta_error_pa,
            h_hat_pa_per_s,
            velocity_mps,
            acceleration_mps2,
            motion_estimate,
            q_hat_kgps: q_hat,
            regressors,
            flows_kgps,
            adapted,
            friction,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn measurement() -> Measurement {
        Measurement {
            position_m: 0.5,
            pressure_1_pa: 4.0e5,
            pressure_2_pa: 4.0e5,
            supply_pressure_pa: 7.0e5,
            truth: Some(TrueSignals::default()),
        }
    }

    #[test]
    fn first_step_of_the_paper_fills_chamber_1() {
        let mut c = Controller::new(ControllerSettings::default(), 1e-3).unwrap();
        let r = crate::trajectory::Trajectory::paper_sine().sample(0.0);
        let out = c.step(&measurement(), &r, 1e-3);
        assert!(out.command > 0.0, "{out:?}");
        assert!(out.mechanical.p_delta_desired_pa > 3e5);
    }

    #[test]
    fn invalid_input_commands_closed_centre() {
        let mut c = Controller::new(ControllerSettings::default(), 1e-3).unwrap();
        let mut m = measurement();
        m.pressure_1_pa = f64::NAN;
        let out = c.step(&m, &Reference::hold(0.5), 1e-3);
        assert!(out.invalid_input && out.command == 0.0);
    }

    #[test]
    fn law_switch_is_blended() {
        let mut settings = ControllerSettings::default();
        settings.controller.law_blend_s = 0.01;
        let mut c = Controller::new(settings, 1e-3).unwrap();
        let r = Reference::hold(0.6);
        let m = measurement();
        c.step(&m, &r, 1e-3);
        c.set_law(LawKind::VariableStructure);
        let out = c.step(&m, &r, 1e-3);
        assert!((out.law_weight - 0.1).abs() < 1e-12);
        assert_eq!(out.law, LawKind::VariableStructure);
        // switching back mid-blend continues from the current mix
        c.set_law(LawKind::Proportional);
        let out = c.step(&m, &r, 1e-3);
        // (weight of proportional: 1 - 0.1 = 0.9, plus one step of 0.1)
        assert_eq!(out.law, LawKind::Proportional);
        assert!((out.law_weight - 1.0).abs() < 1e-12, "{}", out.law_weight);
    }

    #[test]
    fn validation_names_dotted_keys() {
        let mut settings = ControllerSettings::default();
        settings.controller.k_p_per_s = -1.0;
        assert_eq!(
            Controller::new(settings, 1e-3).unwrap_err().field,
            "controller.k_p_per_s"
        );
        let mut settings = ControllerSettings::default();
        settings.estimator.observer_bandwidth_rad_s = 1e5;
        assert_eq!(
            Controller::new(settings, 1e-3).unwrap_err().field,
            "estimator.observer_bandwidth_rad_s"
        );
    }
}
