//! The controller's declared, validated parameters: the gains and limits of `[controller]`
//! and the four sections a controller is built from ([`ControllerSettings`]).

use serde::{Deserialize, Serialize};

use crate::adaptation::AdaptationConfig;
use crate::estimators::EstimatorConfig;
use crate::laws::LawKind;
use crate::model::{CylinderParams, InvalidParam};

/// Gains and limits of the cascade laws (`[controller]`). Defaults: the paper's Table 2 in the
/// unit reading documented in [`crate::laws`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerConfig {
    /// Pneumatic law at start: "proportional" (eq. (14)) or "variable_structure"
    /// (eqs. (15)-(16)).
    /// Default "proportional".
    pub law: LawKind,
    /// K_D of eq. (12), N s/m. Default 100.
    pub k_d_n_s_per_m: f64,
    /// lambda of eq. (13), 1/s. Default 50.
    pub lambda_per_s: f64,
    /// K_p of eq. (14), 1/s. Default 40.
    pub k_p_per_s: f64,
    /// k of eq. (15), Pa/s (Table 2's 2000 bar/s). Default 2e8.
    pub vs_gain_pa_per_s: f64,
    /// Phi of eqs. (15)-(16), Pa (Table 2's 20 bar). Default 2e6.
    pub vs_boundary_layer_pa: f64,
    /// Duration of the bumpless blend after a law switch, s (0 = switch at once). Default 0.05.
    pub law_blend_s: f64,
    /// Largest |u| the inversion may command, in (0, 1]. Default 1.
    pub command_limit: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            law: LawKind::Proportional,
            k_d_n_s_per_m: 100.0,
            lambda_per_s: 50.0,
            k_p_per_s: 40.0,
            vs_gain_pa_per_s: 2e8,
            vs_boundary_layer_pa: 2e6,
            law_blend_s: 0.05,
            command_limit: 1.0,
        }
    }
}

impl ControllerConfig {
    /// Checks the config; errors name the key relative to `[controller]`.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        use crate::model::require_positive;
        require_positive("k_d_n_s_per_m", self.k_d_n_s_per_m)?;
        require_positive("lambda_per_s", self.lambda_per_s)?;
        require_positive("k_p_per_s", self.k_p_per_s)?;
        require_positive("vs_gain_pa_per_s", self.vs_gain_pa_per_s)?;
        require_positive("vs_boundary_layer_pa", self.vs_boundary_layer_pa)?;
        if !(self.law_blend_s.is_finite() && self.law_blend_s >= 0.0) {
            return Err(InvalidParam::new(
                "law_blend_s",
                format!("must be finite and >= 0, got {}", self.law_blend_s),
            ));
        }
        if !(self.command_limit > 0.0 && self.command_limit <= 1.0) {
            return Err(InvalidParam::new(
                "command_limit",
                format!("must be in (0, 1], got {}", self.command_limit),
            ));
        }
        Ok(())
    }
}

/// Everything the controller needs to be built: the model it assumes and its three sections.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerSettings {
    /// The cylinder the controller assumes (`[cylinder]`).
    pub cylinder: CylinderParams,
    /// Gains and limits (`[controller]`).
    pub controller: ControllerConfig,
    /// Flow adaptation (`[adaptation]`).
    pub adaptation: AdaptationConfig,
    /// Estimators (`[estimator]`).
    pub estimator: EstimatorConfig,
}

impl ControllerSettings {
    /// Checks all sections for loop period `period_s`; the error's field is the dotted key
    /// (`controller.k_p_per_s`, `adaptation.initial_information_s`, ...).
    pub fn validate(&self, period_s: f64) -> Result<(), InvalidParam> {
        fn prefix(section: &'static str) -> impl Fn(InvalidParam) -> InvalidParam {
            move |e| InvalidParam::new(format!("{section}.{}", e.field), e.reason)
        }
        self.cylinder.validate().map_err(prefix("cylinder"))?;
        self.controller.validate().map_err(prefix("controller"))?;
        self.adaptation.validate().map_err(prefix("adaptation"))?;
        self.adaptation
            .friction
            .validate(&self.cylinder)
            .map_err(prefix("adaptation.friction"))?;
        self.adaptation
            .mass
            .validate(&self.cylinder)
            .map_err(prefix("adaptation.mass"))?;
        self.estimator
            .validate(period_s)
            .map_err(prefix("estimator"))?;
        Ok(())
    }
}
