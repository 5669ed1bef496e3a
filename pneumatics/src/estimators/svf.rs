//! The 3rd-order state-variable filter of the position (eq. (P12) in the README table).

use super::linalg::{expm, identity, Mat};

/// 3rd-order state-variable filter `w^3 / (s + w)^3` of a sampled signal; its states are the
/// filtered signal and its first two derivatives. Discretized exactly for an input linear
/// between samples (first-order hold); coefficients recomputed only when the step changes.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StateVariableFilter3 {
    bandwidth_rad_s: f64,
    step_s: f64,
    phi: Mat<3>,
    gamma_hold: [f64; 3],
    gamma_ramp: [f64; 3],
    last_sample: f64,
    /// balanced states [y, y'/w, y''/w^2]
    state: [f64; 3],
    initialized: bool,
}

impl StateVariableFilter3 {
    /// A filter with corner `bandwidth_rad_s` (rad/s).
    pub fn new(bandwidth_rad_s: f64) -> Self {
        Self {
            bandwidth_rad_s,
            step_s: f64::NAN,
            phi: identity(),
            gamma_hold: [0.0; 3],
            gamma_ramp: [0.0; 3],
            last_sample: 0.0,
            state: [0.0; 3],
            initialized: false,
        }
    }

    fn discretize(&mut self, dt_s: f64) {
        // eq. (P12): w^3 / (s + w)^3 in balanced states.
        // Balanced states [y, y'/w, y''/w^2] keep the matrix well scaled (the companion form
        // has entries up to w^3). First-order hold (the input is linear between samples):
        // expm([[A dt, B dt, 0], [0, 0, 1], [0, 0, 0]]) = [[Phi, Gamma0, Gamma1], [0, 1, 1], [0, 0, 1]]
        // and x_k = Phi x_{k-1} + Gamma0 u_{k-1} + Gamma1 (u_k - u_{k-1}). (A zero-order hold
        // would feed the filter a staircase whose 1 kHz ripple biases the acceleration state by
        // several m/s^2 at the sampling instants.)
        let wdt = self.bandwidth_rad_s * dt_s;
        let mut aug = [[0.0; 5]; 5];
        aug[0][1] = wdt;
        aug[1][2] = wdt;
        aug[2][0] = -wdt;
        aug[2][1] = -3.0 * wdt;
        aug[2][2] = -3.0 * wdt;
        aug[2][3] = wdt;
        aug[3][4] = 1.0;
        let e = expm(&aug);
        for i in 0..3 {
            for j in 0..3 {
                self.phi[i][j] = e[i][j];
            }
            self.gamma_hold[i] = e[i][3];
            self.gamma_ramp[i] = e[i][4];
        }
        self.step_s = dt_s;
    }

    /// Feeds one sample taken `dt_s` after the previous one; returns
    /// `[value, first derivative, second derivative]` (units of the input per s^0, s^1, s^2).
    pub fn update(&mut self, sample: f64, dt_s: f64) -> [f64; 3] {
        if !self.initialized {
            self.state = [sample, 0.0, 0.0];
            self.last_sample = sample;
            self.initialized = true;
            return [sample, 0.0, 0.0];
        }
        if dt_s != self.step_s {
            self.discretize(dt_s);
        }
        let x = self.state;
        let mut next = [0.0; 3];
        for (i, n) in next.iter_mut().enumerate() {
            *n = self.phi[i][0] * x[0]
                + self.phi[i][1] * x[1]
                + self.phi[i][2] * x[2]
                + self.gamma_hold[i] * self.last_sample
                + self.gamma_ramp[i] * (sample - self.last_sample);
        }
        self.state = next;
        self.last_sample = sample;
        let w = self.bandwidth_rad_s;
        [next[0], next[1] * w, next[2] * w * w]
    }

    /// Forgets the state (the next sample re-initializes it).
    pub fn reset(&mut self) {
        self.initialized = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn svf_differentiates_a_parabola_after_settling() {
        let mut f = StateVariableFilter3::new(300.0);
        let dt = 1e-3;
        let mut out = [0.0; 3];
        for k in 0..=1000 {
            let t = k as f64 * dt;
            out = f.update(0.5 * 2.0 * t * t, dt);
        }
        // a = 2 exactly; v lags by 3/w: v = 2 (t - 3/w)
        assert!((out[2] - 2.0).abs() < 1e-3, "{out:?}");
        assert!((out[1] - 2.0 * (1.0 - 3.0 / 300.0)).abs() < 5e-3, "{out:?}");
    }
}
