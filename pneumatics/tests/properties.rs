//! Property tests of the controller's math: the inversion round trip (eq. (6) of the inverted u
//! gives u_hat back wherever not saturated), sat() of eq. (16), the adaptation's P staying
//! symmetric positive definite and bounded by P(0), Q_hat staying inside its projection, and
//! eq. (5): the pressure-difference rate from eqs. (2)-(3) equals `h_hat` (eq. (7)) plus
//! `u_hat` (eq. (6)).

use pneumatics::adaptation::{AdaptationConfig, FlowAdaptation};
use pneumatics::inversion::{invert_u_hat, u_hat_of_command};
use pneumatics::laws::sat;
use pneumatics::model::{CylinderParams, REFERENCE_FLOW_MAXIMA};
use proptest::prelude::*;

proptest! {
    #[test]
    fn inversion_round_trips_where_not_saturated(
        position in 0.0f64..1.0,
        p1 in 1.013e5f64..7.0e5,
        p2 in 1.013e5f64..7.0e5,
        scale in prop::array::uniform4(0.2f64..3.0),
        u_hat in -2.0e7f64..2.0e7,
        limit in 0.1f64..=1.0,
    ) {
        let c = CylinderParams::default();
        let mut q_hat = REFERENCE_FLOW_MAXIMA;
        for i in 0..4 { q_hat[i] *= scale[i]; }
        let inv = invert_u_hat(&c, position, p1, p2, &q_hat, u_hat, limit);
        prop_assert!(inv.command.abs() <= limit + 1e-15);
        let back = u_hat_of_command(&c, position, p1, p2, &q_hat, inv.command);
        if inv.saturated {
            // saturated: full command in the direction asked, and not enough
            prop_assert!((inv.command.abs() - limit).abs() < 1e-12);
            prop_assert!(back.abs() <= u_hat.abs() * (1.0 + 1e-9));
            prop_assert!(u_hat == 0.0 || back == 0.0 || back.signum() == u_hat.signum());
        } else {
            prop_assert!((back - u_hat).abs() <= 1e-9 * u_hat.abs().max(1.0),
                "u_hat {} -> u {} -> {}", u_hat, inv.command, back);
            prop_assert!((inv.u_hat_achieved_pa_per_s - back).abs() <= 1e-9 * back.abs().max(1.0));
        }
    }

    #[test]
    fn eq_5_is_eq_2_minus_eq_3(
        position in 0.0f64..1.0,
        velocity in -2.0f64..2.0,
        p1 in 1.013e5f64..7.0e5,
        p2 in 1.013e5f64..7.0e5,
        q1 in -0.02f64..0.02,
        q2 in -0.02f64..0.02,
    ) {
        let c = CylinderParams::default();
        let (p1_dot, p2_dot) = c.pressure_rates(position, velocity, p1, p2, q1, q2);
        let eq_5 = c.h_hat(position, velocity, p1, p2) + c.u_hat_of_flows(position, q1, q2);
        let scale = p1_dot.abs().max(p2_dot.abs()).max(1.0);
        prop_assert!((p1_dot - p2_dot - eq_5).abs() <= 1e-12 * scale,
            "eqs. (2)-(3): {} vs eq. (5): {}", p1_dot - p2_dot, eq_5);
    }

    #[test]
    fn sat_is_eq_16(x in -1e6f64..1e6) {
        let s = sat(x);
        prop_assert!((-1.0..=1.0).contains(&s));
        if x.abs() <= 1.0 { prop_assert_eq!(s, x); } else { prop_assert_eq!(s, x.signum()); }
    }

    #[test]
    fn p_stays_spd_and_bounded_and_q_hat_stays_in_bounds(
        steps in prop::collection::vec(
            (prop::array::uniform4(0.0f64..1.0), -0.05f64..0.05, -0.05f64..0.05, 0.0f64..=1.0),
            1..300),
        forgetting in prop_oneof![Just(0.0), 0.0f64..50.0],
        r0 in 1e-10f64..1e-5,
    ) {
        let cfg = AdaptationConfig {
            initial_information_s: r0,
            forgetting_rate_per_s: forgetting,
            min_q_hat_kgps: [0.002, 0.003, 0.002, 0.003],
            max_q_hat_kgps: [0.03, 0.02, 0.025, 0.04],
            initial_q_hat_kgps: [0.01, 0.01, 0.01, 0.01],
            ..Default::default()
        };
        let mut ad = FlowAdaptation::new(cfg);
        for (f, q1, q2, mix) in steps {
            // both filtered regressors of a chamber may be non-zero (estimated mode); mix scales
            // one of them to also cover the paper's one-process-at-a-time case (mix = 0)
            let f = [f[0], f[1] * mix, f[2] * mix, f[3]];
            ad.update(&f, (q1, q2), 1e-3);
            for chamber in 0..2 {
                let p = ad.covariance(chamber);
                let (lo, hi) = p.eigenvalues();
                prop_assert!(lo > 0.0, "P not positive definite: {:?}", p);
                // P <= P(0) = 1/r0 (up to rounding)
                prop_assert!(hi <= (1.0 / r0) * (1.0 + 1e-9), "P above P(0): {} > {}", hi, 1.0 / r0);
                let r = ad.information(chamber);
                prop_assert!(r.a.is_finite() && r.b.is_finite() && r.c.is_finite());
            }
            for i in 0..4 {
                let q = ad.q_hat()[i];
                prop_assert!(q >= cfg.min_q_hat_kgps[i] && q <= cfg.max_q_hat_kgps[i], "Q_hat[{}] = {}", i, q);
            }
        }
    }
}
