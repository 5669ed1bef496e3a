//! The motion observer of position, velocity and disturbance acceleration (eq. (P11) in the
//! README table).

use super::linalg::{inverse3, mat_mul, Mat};
use super::MotionEstimate;

/// Observer of position, velocity and a disturbance acceleration `d = -F/M`:
/// `y' = v`, `v' = a_p + d`, `d' = 0`, with the measured input `a_p = A (p1 - p2) / M`.
/// Current-estimator form (predict with the mean `a_p` over the step, correct with the new
/// position); gains by Ackermann's formula for a triple error pole at `exp(-w dt)`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MotionObserver {
    bandwidth_rad_s: f64,
    step_s: f64,
    gain: [f64; 3],
    /// [position m, velocity m/s, disturbance acceleration m/s^2]
    state: [f64; 3],
    last_pressure_accel_mps2: f64,
    initialized: bool,
}

impl MotionObserver {
    /// An observer with its triple error pole at `-bandwidth_rad_s` (rad/s).
    pub fn new(bandwidth_rad_s: f64) -> Self {
        Self {
            bandwidth_rad_s,
            step_s: f64::NAN,
            gain: [0.0; 3],
            state: [0.0; 3],
            last_pressure_accel_mps2: 0.0,
            initialized: false,
        }
    }

    fn transition(dt: f64) -> Mat<3> {
        [[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]]
    }

    fn discretize(&mut self, dt_s: f64) {
        // eq. (P11): observer gains by Ackermann's formula
        let phi = Self::transition(dt_s);
        let rho = (-self.bandwidth_rad_s * dt_s).exp();
        // alpha(Phi) = (Phi - rho I)^3
        let mut shifted = phi;
        for (i, row) in shifted.iter_mut().enumerate() {
            row[i] -= rho;
        }
        let alpha = mat_mul(&mat_mul(&shifted, &shifted), &shifted);
        // O = [C Phi; C Phi^2; C Phi^3] with C = [1 0 0]
        let phi2 = mat_mul(&phi, &phi);
        let phi3 = mat_mul(&phi2, &phi);
        let o = [phi[0], phi2[0], phi3[0]];
        self.gain = match inverse3(&o) {
            Some(o_inv) => {
                let e3 = [o_inv[0][2], o_inv[1][2], o_inv[2][2]];
                let mut l = [0.0; 3];
                for (i, li) in l.iter_mut().enumerate() {
                    *li = alpha[i][0] * e3[0] + alpha[i][1] * e3[1] + alpha[i][2] * e3[2];
                }
                l
            }
            None => [0.0; 3],
        };
        self.step_s = dt_s;
    }

    /// The observer gains `[l_y, l_v, l_d]` for step `dt_s` (1, 1/s, 1/s^2).
    pub fn gains(&mut self, dt_s: f64) -> [f64; 3] {
        if dt_s != self.step_s {
            self.discretize(dt_s);
        }
        self.gain
    }

    /// Feeds the position measured `dt_s` after the previous one and the pressure acceleration
    /// `a_p = A (p1 - p2) / M` (m/s^2) at the same instant.
    pub fn update(
        &mut self,
        position_m: f64,
        pressure_accel_mps2: f64,
        dt_s: f64,
    ) -> MotionEstimate {
        if !self.initialized {
            // starts at rest, with the disturbance balancing the pressure force
            self.state = [position_m, 0.0, -pressure_accel_mps2];
            self.last_pressure_accel_mps2 = pressure_accel_mps2;
            self.initialized = true;
        } else {
            let l = self.gains(dt_s);
            let [y, v, d] = self.state;
            // eqs. (1), (4): y'' = A (p1 - p2) / M - F / M, with the disturbance d = -F/M
            // learnt; eq. (P11): predict over the step, correct with the new position
            let a_mean = 0.5 * (self.last_pressure_accel_mps2 + pressure_accel_mps2) + d;
            let y_pred = y + v * dt_s + 0.5 * dt_s * dt_s * a_mean;
            let v_pred = v + dt_s * a_mean;
            let innovation = position_m - y_pred;
            self.state = [
                y_pred + l[0] * innovation,
                v_pred + l[1] * innovation,
                d + l[2] * innovation,
            ];
            self.last_pressure_accel_mps2 = pressure_accel_mps2;
        }
        MotionEstimate {
            position_m: self.state[0],
            velocity_mps: self.state[1],
            acceleration_mps2: pressure_accel_mps2 + self.state[2],
        }
    }

    /// The disturbance estimate d_hat = -F/M, m/s^2.
    pub fn disturbance_mps2(&self) -> f64 {
        self.state[2]
    }

    /// Forgets the state.
    pub fn reset(&mut self) {
        self.initialized = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observer_error_poles_are_where_asked() {
        let mut o = MotionObserver::new(150.0);
        let dt = 1e-3;
        let l = o.gains(dt);
        // closed-loop error matrix (I - L C) Phi must have char. poly (z - rho)^3:
        // check trace = 3 rho
        let phi = MotionObserver::transition(dt);
        let mut m = phi;
        for j in 0..3 {
            for (i, row) in m.iter_mut().enumerate() {
                row[j] = phi[i][j] - l[i] * phi[0][j];
            }
        }
        let rho = (-150.0f64 * dt).exp();
        let trace = m[0][0] + m[1][1] + m[2][2];
        assert!((trace - 3.0 * rho).abs() < 1e-9, "{trace} vs {}", 3.0 * rho);
    }

    #[test]
    fn observer_learns_a_constant_disturbance() {
        let mut o = MotionObserver::new(150.0);
        let dt = 1e-3;
        // true motion: a = a_p + d with a_p = 3, d = -5 -> a = -2, from rest at 0.5
        let mut est = MotionEstimate::default();
        for k in 0..=400 {
            let t = k as f64 * dt;
            est = o.update(0.5 - t * t, 3.0, dt);
        }
        assert!((est.acceleration_mps2 + 2.0).abs() < 1e-3, "{est:?}");
        assert!((est.velocity_mps + 0.8).abs() < 1e-3, "{est:?}");
    }
}
