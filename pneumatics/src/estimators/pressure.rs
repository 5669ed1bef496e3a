//! The chamber pressure observer (eq. (P17) in the README table): the pressures the laws, the
//! motion observer, h_hat and the inversion see when `[estimator]
//! pressure_observer_bandwidth_rad_s` is set (in both measurement modes; the flow estimator
//! keeps the measured ones).
//!
//! The measured pressures carry sensor noise (and 16-bit quantization) that the cascade laws
//! pass to the valve almost unattenuated: the pressure loop's feedback gain is K_p (or k/Phi)
//! plus K_D/M + lambda through the feedforward p_Delta_d', about 150 1/s, and a plain low-pass
//! on the pressures puts its lag inside that loop (with a double pole at 300 rad/s the loop
//! already goes unstable; docs/model.md#quiet-valve). The observer instead predicts each chamber
//! pressure over the sampling interval with the model, eqs. (2)-(3), under the command actually
//! applied and the adapted flow maxima Q_hat (eq. (18)), and corrects the prediction with the
//! measurement at its bandwidth w:
//!
//! `p_hat_k^- = p_hat_{k-1} + dt p_dot(p_hat_{k-1}, y_{k-1}, y'_{k-1}, Q_hat f(p_hat_{k-1}, u_{k-1}))`,
//! `p_hat_k = p_hat_k^- + (1 - e^{-w dt}) (p_k - p_hat_k^-)`.
//!
//! What the command does to the pressures is in the prediction, so the loop sees it without
//! lag; only the model's error (Q_hat, the temperature, leaks) is corrected at w, and sensor
//! noise reaches the estimate only through the correction gain, attenuated like a first-order
//! low-pass at w. With the exact model the estimate error obeys `e' = -w e` plus the noise.

use serde::{Deserialize, Serialize};

use crate::model::{mass_flows, CylinderParams, FlowMaxima};

/// Predict-correct observer of the two chamber pressures; see the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PressureObserver {
    bandwidth_rad_s: f64,
    step_s: f64,
    gain: f64,
    /// [p1, p2], Pa; `None` until the first sample.
    state: Option<[f64; 2]>,
}

impl PressureObserver {
    /// An observer whose correction acts at `bandwidth_rad_s` (rad/s).
    pub fn new(bandwidth_rad_s: f64) -> Self {
        Self {
            bandwidth_rad_s,
            step_s: f64::NAN,
            gain: 1.0,
            state: None,
        }
    }

    /// Feeds the pressures measured `dt_s` after the previous ones. `position_m` and
    /// `velocity_mps` describe the piston over the interval, `command` is the valve command held
    /// over it and `q_hat` the flow maxima of the model. Returns the estimate `[p1, p2]`, Pa.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        cylinder: &CylinderParams,
        position_m: f64,
        velocity_mps: f64,
        measured_pa: [f64; 2],
        command: f64,
        q_hat: &FlowMaxima,
        dt_s: f64,
    ) -> [f64; 2] {
        let Some([p1, p2]) = self.state else {
            self.state = Some(measured_pa);
            return measured_pa;
        };
        if dt_s != self.step_s {
            self.gain = 1.0 - (-self.bandwidth_rad_s * dt_s).exp();
            self.step_s = dt_s;
        }
        // eq. (17): the flows the model gives at the estimated pressures under the held command
        let regressors = cylinder.flow_regressors(p1, p2, command);
        let (q1, q2) = mass_flows(&regressors, q_hat);
        // eqs. (2)-(3): predict over the interval
        let (p1_dot, p2_dot) = cylinder.pressure_rates(position_m, velocity_mps, p1, p2, q1, q2);
        let predicted = [p1 + dt_s * p1_dot, p2 + dt_s * p2_dot];
        // eq. (P17): correct with the measurement
        let estimate = [
            predicted[0] + self.gain * (measured_pa[0] - predicted[0]),
            predicted[1] + self.gain * (measured_pa[1] - predicted[1]),
        ];
        self.state = Some(estimate);
        estimate
    }

    /// Forgets the state: the next measurement starts the observer again.
    pub fn reset(&mut self) {
        self.state = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::REFERENCE_FLOW_MAXIMA;

    /// Integrates eqs. (2)-(3) finely under a constant command; returns the pressures after
    /// each interval of `dt`.
    fn plant_pressures(c: &CylinderParams, u: f64, steps: usize, dt: f64) -> Vec<[f64; 2]> {
        let (mut p1, mut p2) = (3e5, 4e5);
        let mut out = Vec::new();
        for _ in 0..steps {
            for _ in 0..100 {
                let f = c.flow_regressors(p1, p2, u);
                let (q1, q2) = mass_flows(&f, &REFERENCE_FLOW_MAXIMA);
                let (d1, d2) = c.pressure_rates(0.3, 0.0, p1, p2, q1, q2);
                p1 += d1 * dt / 100.0;
                p2 += d2 * dt / 100.0;
            }
            out.push([p1, p2]);
        }
        out
    }

    #[test]
    fn with_the_true_model_it_follows_the_pressures_without_the_lag_of_a_low_pass() {
        let c = CylinderParams::default();
        let dt = 1e-3;
        let truth = plant_pressures(&c, 0.3, 50, dt);
        let mut observer = PressureObserver::new(50.0);
        observer.update(&c, 0.3, 0.0, [3e5, 4e5], 0.3, &REFERENCE_FLOW_MAXIMA, dt);
        let mut low_pass = super::super::SignalFilter::<2>::new(50.0);
        low_pass.update(&[3e5, 4e5], dt);
        let (mut worst_observer, mut worst_low_pass) = (0.0f64, 0.0f64);
        for p in &truth {
            let e = observer.update(&c, 0.3, 0.0, *p, 0.3, &REFERENCE_FLOW_MAXIMA, dt);
            let l = low_pass.update(p, dt);
            worst_observer = worst_observer.max((e[0] - p[0]).abs());
            worst_low_pass = worst_low_pass.max((l[0] - p[0]).abs());
        }
        // the pressure rises by ~1e5 Pa in 50 ms: the low-pass lags by thousands of Pa, the
        // observer by the Euler step's error only
        assert!(worst_low_pass > 5e3, "{worst_low_pass}");
        assert!(
            worst_observer < 0.05 * worst_low_pass,
            "{worst_observer} vs {worst_low_pass}"
        );
    }

    #[test]
    fn sensor_noise_is_attenuated_by_the_correction_gain() {
        let c = CylinderParams::default();
        let dt = 1e-3;
        let mut observer = PressureObserver::new(100.0);
        let mut rng = 12345u64;
        let mut sum_sq = 0.0;
        let n = 2000;
        for k in 0..n {
            // a closed valve at rest: constant pressures plus +-200 Pa of uniform noise
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let noise = ((rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 400.0;
            let e = observer.update(
                &c,
                0.3,
                0.0,
                [3e5 + noise, 4e5],
                0.0,
                &REFERENCE_FLOW_MAXIMA,
                dt,
            );
            if k > 100 {
                sum_sq += (e[0] - 3e5).powi(2);
            }
        }
        let rms = (sum_sq / (n - 101) as f64).sqrt();
        // uniform +-200 Pa has rms 115 Pa; a first-order filter at w dt = 0.1 passes
        // sqrt(g / (2 - g)) of it, about 0.23
        assert!(rms < 0.3 * 115.0 && rms > 0.15 * 115.0, "{rms}");
    }
}
