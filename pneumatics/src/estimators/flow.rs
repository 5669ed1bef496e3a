//! The flow estimator: chamber mass flows per sampling interval and the matching regressors,
//! low-passed alike (eq. (P13) in the README table).

use serde::{Deserialize, Serialize};

use super::LowPass2;
use crate::model::CylinderParams;

/// What the flow estimator delivers for the adaptation (all low-passed identically).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FlowEstimate {
    /// Filtered regressors `[f1^1 f1^2 f2^1 f2^2]` (dimensionless).
    pub regressors: [f64; 4],
    /// Filtered mass flows into chambers 1 and 2, kg/s.
    pub flows_kgps: (f64, f64),
    /// Filtered pressure rates of chambers 1 and 2, Pa/s.
    pub pressure_rates_pa_per_s: (f64, f64),
}

/// Mass flows from eqs. (2)-(3) per sampling interval, and the matching regressors, both
/// low-passed by the same [`LowPass2`] (eq. (P13); see the
/// [`estimators`](crate::estimators) module docs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlowEstimator {
    filter: LowPass2<8>,
    previous: Option<(f64, f64, f64)>,
}

impl FlowEstimator {
    /// An estimator whose low-pass corner is `bandwidth_rad_s`.
    pub fn new(bandwidth_rad_s: f64) -> Self {
        Self {
            filter: LowPass2::new(bandwidth_rad_s),
            previous: None,
        }
    }

    /// Feeds the samples `(y, p1, p2)` taken `dt_s` after the previous ones and the valve
    /// command that was applied over that interval. `None` on the first sample (no interval yet).
    pub fn update(
        &mut self,
        cylinder: &CylinderParams,
        position_m: f64,
        p1_pa: f64,
        p2_pa: f64,
        command_over_interval: f64,
        dt_s: f64,
    ) -> Option<FlowEstimate> {
        let previous = self.previous.replace((position_m, p1_pa, p2_pa));
        let (y0, p10, p20) = previous?;
        if dt_s.is_nan() || dt_s <= 0.0 {
            return None;
        }
        let (v1_0, v2_0) = cylinder.volumes(y0);
        let (v1, v2) = cylinder.volumes(position_m);
        let p1_mean = 0.5 * (p10 + p1_pa);
        let p2_mean = 0.5 * (p20 + p2_pa);
        let inv_dt = 1.0 / dt_s;
        let dy = (position_m - y0) * inv_dt;
        let r_minus_1 = cylinder.heat_ratio - 1.0;
        let inv_rrt = 1.0 / cylinder.rrt();
        // eq. (2): r R T q1 = d(V1 p1)/dt + (r - 1) A y' p1
        let q1 = ((v1 * p1_pa - v1_0 * p10) * inv_dt + r_minus_1 * cylinder.area_m2 * dy * p1_mean)
            * inv_rrt;
        // eq. (3): r R T q2 = d(V2 p2)/dt - (r - 1) A y' p2
        let q2 = ((v2 * p2_pa - v2_0 * p20) * inv_dt - r_minus_1 * cylinder.area_m2 * dy * p2_mean)
            * inv_rrt;
        // eq. (P13): the regressors of eq. (17) over the interval, filtered like the flows
        let f = cylinder.flow_regressors(p1_mean, p2_mean, command_over_interval);
        let out = self.filter.update(
            &[
                f[0],
                f[1],
                f[2],
                f[3],
                q1,
                q2,
                (p1_pa - p10) * inv_dt,
                (p2_pa - p20) * inv_dt,
            ],
            dt_s,
        );
        Some(FlowEstimate {
            regressors: [out[0], out[1], out[2], out[3]],
            flows_kgps: (out[4], out[5]),
            pressure_rates_pa_per_s: (out[6], out[7]),
        })
    }

    /// Forgets the history and the filter state.
    pub fn reset(&mut self) {
        self.filter.reset();
        self.previous = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flow_estimator_inverts_eqs_2_3() {
        // integrate eqs. (2)-(3) finely with constant flows; the estimator must return them
        let c = CylinderParams::default();
        let (q1, q2) = (0.004, -0.003);
        let (mut y, v) = (0.3, 0.2);
        let (mut p1, mut p2) = (3e5, 4e5);
        let mut est = FlowEstimator::new(300.0);
        let dt = 1e-3;
        let mut last = None;
        est.update(&c, y, p1, p2, 0.0, dt);
        for _ in 0..100 {
            for _ in 0..1000 {
                let (d1, d2) = c.pressure_rates(y, v, p1, p2, q1, q2);
                p1 += d1 * dt / 1000.0;
                p2 += d2 * dt / 1000.0;
                y += v * dt / 1000.0;
            }
            last = est.update(&c, y, p1, p2, 0.5, dt);
        }
        let e = last.unwrap();
        assert!((e.flows_kgps.0 - q1).abs() < 1e-3 * q1.abs(), "{e:?}");
        assert!((e.flows_kgps.1 - q2).abs() < 1e-3 * q2.abs(), "{e:?}");
    }
}
