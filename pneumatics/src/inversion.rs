//! The diffeomorphism (Section 3.1, docs/model.md#controller): invert eq. (6) for the valve
//! command `u` that makes the estimated flows (eq. (18), `q_hat_i^j = Q_hat_i^j f_i^j`) give the
//! desired `u_hat`, in closed form (eq. (P4)).
//!
//! With the reference flow model (eq. (17), docs/model.md#valve-flow-model) the regressors
//! factor as
//! `f_i^j = f_p(x_i) f_u(|u|)`, so for `u >= 0`
//! `u_hat(u) = r R T f_u(u) [Q_hat1^1 f_p_fill(x1)/V1 + Q_hat2^2 f_p_exh(x2)/V2] = f_u(u) U+`
//! and for `u < 0` `u_hat(u) = -f_u(-u) [Q_hat1^2 f_p_exh(x1)/V1 + Q_hat2^1 f_p_fill(x2)/V2] r R T
//! = -f_u(-u) U-`. Both branches are monotone in `u`, so the sign of `u` is the sign of `u_hat`
//! and `|u| = f_u^-1(|u_hat| / U±)` is the real root of a monotone cubic
//! ([`crate::model::f_u_inverse`]). When `|u_hat| > U±`, or the command limit is reached, the
//! result saturates and says so.

use serde::{Deserialize, Serialize};

use crate::model::{f_p_exh, f_p_fill, f_u, f_u_inverse, CylinderParams, FlowMaxima};
use crate::model::{Q1_EXH, Q1_FILL, Q2_EXH, Q2_FILL};

/// The result of inverting eq. (6).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Inversion {
    /// Valve command u in [-limit, limit] (normalized; 0 = closed centre).
    pub command: f64,
    /// True when the desired u_hat could not be reached (|u| at its limit).
    pub saturated: bool,
    /// The u_hat the model predicts for `command`, Pa/s (= the desired one unless saturated).
    pub u_hat_achieved_pa_per_s: f64,
    /// Largest u_hat a full positive command gives, U+ (Pa/s, >= 0).
    pub u_hat_max_positive_pa_per_s: f64,
    /// Largest |u_hat| a full negative command gives, U- (Pa/s, >= 0).
    pub u_hat_max_negative_pa_per_s: f64,
}

/// The two branch gains `(U+, U-)` of eq. (6) at this state: u_hat = f_u(u) U+ for u >= 0 and
/// u_hat = -f_u(-u) U- for u < 0, Pa/s (eq. (P4)). `x1, x2` are normalized pressures.
#[inline]
pub fn branch_gains(
    cylinder: &CylinderParams,
    position_m: f64,
    x1: f64,
    x2: f64,
    q_hat: &FlowMaxima,
) -> (f64, f64) {
    let (v1, v2) = cylinder.volumes(position_m);
    let rrt = cylinder.rrt();
    // eq. (P4): eq. (6) with the estimated flows of eq. (18), q_hat_i^j = Q_hat_i^j f_i^j,
    // and f_i^j = f_p(x_i) f_u(|u|) of eq. (17) with f_u factored out
    let plus = rrt * (q_hat[Q1_FILL] * f_p_fill(x1) / v1 + q_hat[Q2_EXH] * f_p_exh(x2) / v2);
    let minus = rrt * (q_hat[Q1_EXH] * f_p_exh(x1) / v1 + q_hat[Q2_FILL] * f_p_fill(x2) / v2);
    (plus.max(0.0), minus.max(0.0))
}

/// Inverts eq. (6) with the flow maxima `q_hat` (eq. (18)): the command `u` in
/// [-`command_limit`, `command_limit`] whose modelled `u_hat` equals `u_hat_desired_pa_per_s`,
/// or the limit in its direction (saturated) when that is out of reach.
///
/// `position_m`, `p1_pa`, `p2_pa` are the measured states; `command_limit` in (0, 1].
pub fn invert_u_hat(
    cylinder: &CylinderParams,
    position_m: f64,
    p1_pa: f64,
    p2_pa: f64,
    q_hat: &FlowMaxima,
    u_hat_desired_pa_per_s: f64,
    command_limit: f64,
) -> Inversion {
    let x1 = cylinder.normalized_pressure(p1_pa);
    let x2 = cylinder.normalized_pressure(p2_pa);
    let (plus, minus) = branch_gains(cylinder, position_m, x1, x2, q_hat);
    let limit = command_limit.clamp(0.0, 1.0);
    let fu_limit = f_u(limit);
    let mut out = Inversion {
        u_hat_max_positive_pa_per_s: plus * fu_limit,
        u_hat_max_negative_pa_per_s: minus * fu_limit,
        ..Default::default()
    };
    let desired = u_hat_desired_pa_per_s;
    if !desired.is_finite() {
        // a non-finite demand cannot be honoured: closed centre, flagged
        out.saturated = true;
        return out;
    }
    let (gain, sign) = if desired >= 0.0 {
        (plus, 1.0)
    } else {
        (minus, -1.0)
    };
    let needed = desired.abs();
    if needed == 0.0 {
        return out;
    }
    if gain <= 0.0 || needed >= gain * fu_limit {
        out.command = sign * limit;
        out.saturated = true;
        out.u_hat_achieved_pa_per_s = sign * gain * fu_limit;
        return out;
    }
    // eq. (P4): |u| = f_u^-1(|u_hat| / U±), the inversion of eq. (6)
    let magnitude = f_u_inverse(needed / gain).min(limit);
    out.command = sign * magnitude;
    out.u_hat_achieved_pa_per_s = sign * gain * f_u(magnitude);
    out
}

/// The forward model: eq. (6) with estimated flows, eq. (18), for command `u`, Pa/s.
pub fn u_hat_of_command(
    cylinder: &CylinderParams,
    position_m: f64,
    p1_pa: f64,
    p2_pa: f64,
    q_hat: &FlowMaxima,
    command: f64,
) -> f64 {
    let f = cylinder.flow_regressors(p1_pa, p2_pa, command);
    // eq. (18): q_hat = Q_hat f, then eq. (6)
    let (q1, q2) = crate::model::mass_flows(&f, q_hat);
    cylinder.u_hat_of_flows(position_m, q1, q2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::REFERENCE_FLOW_MAXIMA;

    #[test]
    fn round_trip_in_both_directions() {
        let c = CylinderParams::default();
        for u_hat in [-5e6, -1e5, -1.0, 0.0, 1.0, 2e5, 4e6] {
            let inv = invert_u_hat(&c, 0.4, 4e5, 3e5, &REFERENCE_FLOW_MAXIMA, u_hat, 1.0);
            assert!(!inv.saturated, "{u_hat}");
            let back = u_hat_of_command(&c, 0.4, 4e5, 3e5, &REFERENCE_FLOW_MAXIMA, inv.command);
            assert!(
                (back - u_hat).abs() <= 1e-9 * u_hat.abs().max(1.0),
                "{u_hat}: {back}"
            );
            assert!((inv.u_hat_achieved_pa_per_s - u_hat).abs() <= 1e-9 * u_hat.abs().max(1.0));
        }
    }

    #[test]
    fn saturates_beyond_reach() {
        let c = CylinderParams::default();
        let inv = invert_u_hat(&c, 0.5, 4e5, 4e5, &REFERENCE_FLOW_MAXIMA, 1e12, 1.0);
        assert!(inv.saturated);
        assert_eq!(inv.command, 1.0);
        let inv = invert_u_hat(&c, 0.5, 4e5, 4e5, &REFERENCE_FLOW_MAXIMA, -1e12, 0.8);
        assert!(inv.saturated);
        assert_eq!(inv.command, -0.8);
        let inv = invert_u_hat(&c, 0.5, 4e5, 4e5, &REFERENCE_FLOW_MAXIMA, f64::NAN, 1.0);
        assert!(inv.saturated);
        assert_eq!(inv.command, 0.0);
    }
}
