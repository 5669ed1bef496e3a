//! The cascade control laws of the paper (Section 3, docs/model.md#controller): the mechanical
//! law, eqs. (12)-(13), that asks for a force `g_d = A p_Delta_d` (the input of the mechanical
//! subsystem, eq. (9)), and the two pneumatic laws that give the input `u_hat` of the pneumatic
//! subsystem, eq. (10), so that the pressure difference tracks it: the proportional law with
//! feedback linearization, eq. (14), and the variable structure law with boundary layer,
//! eqs. (15)-(16).
//!
//! Units (docs/model.md#gains-and-their-units; the paper does not print them, they follow from
//! which reading of its Table 2 reproduces the paper's ~8 mm): `K_D` in N s/m and `lambda` in
//! 1/s act in SI (the steady error under a friction force F is about F/(K_D lambda) =
//! 35 N / 5000 N/m = 7 mm); `K_p` in 1/s is unit-free in pressure; the variable structure gain
//! `k` and the boundary layer `Phi` of Table 2 are in bar/s and bar (k = 2000 bar/s =
//! 2e8 Pa/s, Phi = 20 bar = 2e6 Pa), so that inside the boundary layer the robust term acts as
//! a proportional gain k/Phi = 100 1/s. Read in plain SI (k = 2000 Pa/s) the robust term would
//! be 1e5 times too weak to track.

use serde::{Deserialize, Serialize};

use crate::trajectory::Reference;

/// Which pneumatic law runs (`[controller] law`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LawKind {
    /// Proportional control with feedback linearization, eq. (14).
    #[default]
    Proportional,
    /// Variable structure control with boundary layer, eqs. (15)-(16).
    VariableStructure,
}

impl LawKind {
    /// Short name for logs and CSV ("prop" / "vsc").
    pub fn short_name(self) -> &'static str {
        match self {
            Self::Proportional => "prop",
            Self::VariableStructure => "vsc",
        }
    }

    /// Numeric code for traces: 0 = proportional, 1 = variable structure.
    pub fn code(self) -> u8 {
        match self {
            Self::Proportional => 0,
            Self::VariableStructure => 1,
        }
    }
}

/// Result of the mechanical law, eqs. (12)-(13), at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MechanicalOutput {
    /// Position error y~ = y - y_d, m (eq. (13)).
    pub position_error_m: f64,
    /// Velocity error y~' = y' - y_d', m/s.
    pub velocity_error_mps: f64,
    /// Velocity tracking measure s = y~' + lambda y~, m/s (eq. (13)).
    pub sliding_mps: f64,
    /// Rate of s, s' = y~'' + lambda y~', m/s^2 (needs the acceleration).
    pub sliding_rate_mps2: f64,
    /// Desired force g_d = M y_r'' - K_D s, N (eq. (12)).
    pub force_desired_n: f64,
    /// Its rate g_d' = M y_r''' - K_D s', N/s.
    pub force_desired_rate_n_per_s: f64,
    /// Desired pressure difference p_Delta_d = g_d / A, Pa (g_d = A p_Delta_d, eq. (9)).
    pub p_delta_desired_pa: f64,
    /// Its rate p_Delta_d' = g_d' / A, Pa/s (the feedforward of eq. (14); eq. (P8)).
    pub p_delta_desired_rate_pa_per_s: f64,
}

impl MechanicalOutput {
    /// Adds a force `force_n` (N) with rate `rate_n_per_s` (N/s) to g_d and its rate, and the
    /// matching `/ A` to p_Delta_d and its rate (the friction compensation, eq. (P21)).
    #[inline]
    pub fn add_force(&mut self, force_n: f64, rate_n_per_s: f64, area_m2: f64) {
        self.force_desired_n += force_n;
        self.force_desired_rate_n_per_s += rate_n_per_s;
        self.p_delta_desired_pa = self.force_desired_n / area_m2;
        self.p_delta_desired_rate_pa_per_s = self.force_desired_rate_n_per_s / area_m2;
    }
}

/// The mechanical law, eqs. (12)-(13), and the derivative of its output (eq. (P8)).
///
/// Inputs: the reference, measured (or estimated) position `y` (m), velocity `y'` (m/s) and
/// acceleration `y''` (m/s^2); `k_d_n_s_per_m` is K_D (N s/m), `lambda_per_s` is lambda (1/s),
/// `mass_kg` is M and `area_m2` is A. With `y_r' = y_d' - lambda y~` (eq. (13)):
/// `y_r'' = y_d'' - lambda y~'`, `y_r''' = y_d''' - lambda y~''`.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn mechanical_law(
    reference: &Reference,
    position_m: f64,
    velocity_mps: f64,
    acceleration_mps2: f64,
    mass_kg: f64,
    area_m2: f64,
    k_d_n_s_per_m: f64,
    lambda_per_s: f64,
) -> MechanicalOutput {
    let position_error_m = position_m - reference.position_m;
    let velocity_error_mps = velocity_mps - reference.velocity_mps;
    let acceleration_error_mps2 = acceleration_mps2 - reference.acceleration_mps2;
    // eq. (13): s = y~' + lambda y~
    let sliding_mps = velocity_error_mps + lambda_per_s * position_error_m;
    // eq. (P8): s' = y~'' + lambda y~'
    let sliding_rate_mps2 = acceleration_error_mps2 + lambda_per_s * velocity_error_mps;
    // eq. (13): y_r'' = d/dt (y_d' - lambda y~); eq. (P8): its rate y_r'''
    let ref_accel = reference.acceleration_mps2 - lambda_per_s * velocity_error_mps;
    let ref_jerk = reference.jerk_mps3 - lambda_per_s * acceleration_error_mps2;
    // eq. (12): g_d = M y_r'' - K_D s
    let force_desired_n = mass_kg * ref_accel - k_d_n_s_per_m * sliding_mps;
    // eq. (P8): g_d' = M y_r''' - K_D s'
    let force_desired_rate_n_per_s = mass_kg * ref_jerk - k_d_n_s_per_m * sliding_rate_mps2;
    MechanicalOutput {
        position_error_m,
        velocity_error_mps,
        sliding_mps,
        sliding_rate_mps2,
        force_desired_n,
        force_desired_rate_n_per_s,
        // eq. (9): the mechanical subsystem's input g_d = A p_Delta_d
        p_delta_desired_pa: force_desired_n / area_m2,
        p_delta_desired_rate_pa_per_s: force_desired_rate_n_per_s / area_m2,
    }
}

/// The proportional law with feedback linearization, eq. (14), Pa/s:
/// `u_hat = p_Delta_d' - h_hat - K_p p~_Delta - A s`.
///
/// `k_p_per_s` is K_p (1/s), `p_delta_error_pa` is p~_Delta = p_Delta - p_Delta_d (eq. (8)),
/// `h_hat_pa_per_s` from eq. (7). The result is the input `u_hat` of the pneumatic subsystem,
/// eq. (10): with it `p~_Delta' = -K_p p~_Delta - A s`. The `A s` term (m^3/s read as Pa/s, as
/// printed) cancels the cross term of the Lyapunov function (21); with SI values it is tiny.
#[inline]
pub fn proportional_law(
    p_delta_desired_rate_pa_per_s: f64,
    h_hat_pa_per_s: f64,
    k_p_per_s: f64,
    p_delta_error_pa: f64,
    area_m2: f64,
    sliding_mps: f64,
) -> f64 {
    // eq. (14)
    p_delta_desired_rate_pa_per_s
        - h_hat_pa_per_s
        - k_p_per_s * p_delta_error_pa
        - area_m2 * sliding_mps
}

/// The saturation function of eq. (16): `x` clamped to [-1, 1] (NaN stays NaN).
#[inline]
pub fn sat(x: f64) -> f64 {
    // eq. (16)
    x.clamp(-1.0, 1.0)
}

/// The variable structure law with boundary layer, eq. (15), Pa/s:
/// `u_hat = -h_hat - A s - k sat(p~_Delta / Phi)`, the input `u_hat` of eq. (10).
///
/// `gain_pa_per_s` is k (Pa/s; Table 2's 2000 read as bar/s = 2e8 Pa/s) and
/// `boundary_layer_pa` is Phi (Pa; Table 2's 20 read as bar = 2e6 Pa). As printed in the
/// paper, eq. (15) has no feedforward `p_Delta_d'` (eq. (14) has); the code follows the paper
/// and leaves that term to the robust part `k sat(.)`.
#[inline]
pub fn variable_structure_law(
    h_hat_pa_per_s: f64,
    area_m2: f64,
    sliding_mps: f64,
    gain_pa_per_s: f64,
    boundary_layer_pa: f64,
    p_delta_error_pa: f64,
) -> f64 {
    // eq. (15), with sat() of eq. (16)
    -h_hat_pa_per_s
        - area_m2 * sliding_mps
        - gain_pa_per_s * sat(p_delta_error_pa / boundary_layer_pa)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mechanical_law_matches_hand_computation() {
        // the paper's start: at rest at 0.5 m, y_d' = 0.9 m/s
        let r = Reference {
            position_m: 0.5,
            velocity_mps: 0.9,
            acceleration_mps2: 0.0,
            jerk_mps3: -3.6,
        };
        let out = mechanical_law(&r, 0.5, 0.0, 0.0, 1.5, 4.19e-4, 100.0, 50.0);
        assert!((out.sliding_mps + 0.9).abs() < 1e-12);
        // g_d = M (0 - 50 (-0.9)) - 100 (-0.9) = 67.5 + 90
        assert!((out.force_desired_n - 157.5).abs() < 1e-9);
        assert!((out.p_delta_desired_pa - 157.5 / 4.19e-4).abs() < 1e-6);
        // s' = 0 + 50 (-0.9) = -45; y_r''' = -3.6 - 0; g_d' = 1.5 (-3.6) + 100 * 45
        assert!((out.force_desired_rate_n_per_s - (-5.4 + 4500.0)).abs() < 1e-9);
    }

    #[test]
    fn vs_law_is_proportional_inside_the_boundary_layer() {
        let inside = variable_structure_law(0.0, 0.0, 0.0, 2e8, 2e6, 1e5);
        assert!((inside - (-1e7)).abs() < 1e-3);
        let outside = variable_structure_law(0.0, 0.0, 0.0, 2e8, 2e6, 5e6);
        assert_eq!(outside, -2e8);
        assert_eq!(sat(-3.0), -1.0);
        assert_eq!(sat(0.25), 0.25);
    }

    #[test]
    fn proportional_law_signs() {
        // pressure difference above its target -> negative u_hat
        assert!(proportional_law(0.0, 0.0, 40.0, 1e5, 4.19e-4, 0.0) < 0.0);
        // feedback linearization cancels h_hat
        assert_eq!(proportional_law(0.0, 3.0, 40.0, 0.0, 0.0, 0.0), -3.0);
    }
}
