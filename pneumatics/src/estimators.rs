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

use serde::{Deserialize, Serialize};

use crate::model::{CylinderParams, InvalidParam};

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
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            motion: MotionEstimatorKind::Observer,
            observer_bandwidth_rad_s: 100.0,
            svf_bandwidth_rad_s: 250.0,
            flow_filter_bandwidth_rad_s: 300.0,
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
        Ok(())
    }
}

/// Position, velocity and acceleration estimates.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MotionEstimate {
    /// Position, m.
    pub position_m: f64,
    /// Velocity, m/s.
    pub velocity_mps: f64,
    /// Acceleration, m/s^2.
    pub acceleration_mps2: f64,
}

// ---- small fixed-size linear algebra --------------------------------------------------------

type Mat<const N: usize> = [[f64; N]; N];

fn mat_mul<const N: usize>(a: &Mat<N>, b: &Mat<N>) -> Mat<N> {
    let mut c = [[0.0; N]; N];
    for i in 0..N {
        for j in 0..N {
            let mut s = 0.0;
            for k in 0..N {
                s += a[i][k] * b[k][j];
            }
            c[i][j] = s;
        }
    }
    c
}

fn identity<const N: usize>() -> Mat<N> {
    let mut m = [[0.0; N]; N];
    for (i, row) in m.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    m
}

/// Matrix exponential by scaling and squaring with a 16-term Taylor series (small matrices).
fn expm<const N: usize>(a: &Mat<N>) -> Mat<N> {
    let norm = a
        .iter()
        .map(|row| row.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut squarings = 0;
    let mut scale = 1.0;
    while norm * scale > 0.5 {
        scale *= 0.5;
        squarings += 1;
    }
    let mut scaled = *a;
    for row in scaled.iter_mut() {
        for x in row.iter_mut() {
            *x *= scale;
        }
    }
    let mut result = identity::<N>();
    let mut term = identity::<N>();
    for k in 1..=16 {
        term = mat_mul(&term, &scaled);
        let inv_k = 1.0 / k as f64;
        for row in term.iter_mut() {
            for x in row.iter_mut() {
                *x *= inv_k;
            }
        }
        for i in 0..N {
            for j in 0..N {
                result[i][j] += term[i][j];
            }
        }
    }
    for _ in 0..squarings {
        result = mat_mul(&result, &result);
    }
    result
}

fn inverse3(m: &Mat<3>) -> Option<Mat<3>> {
    let c =
        |r0: usize, c0: usize, r1: usize, c1: usize| m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0];
    let cof = [
        [c(1, 1, 2, 2), -c(1, 0, 2, 2), c(1, 0, 2, 1)],
        [-c(0, 1, 2, 2), c(0, 0, 2, 2), -c(0, 0, 2, 1)],
        [c(0, 1, 1, 2), -c(0, 0, 1, 2), c(0, 0, 1, 1)],
    ];
    let det = m[0][0] * cof[0][0] + m[0][1] * cof[0][1] + m[0][2] * cof[0][2];
    if det.abs() < 1e-300 || !det.is_finite() {
        return None;
    }
    let mut inv = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            inv[i][j] = cof[j][i] / det;
        }
    }
    Some(inv)
}

// ---- state-variable filter ------------------------------------------------------------------

/// 3rd-order state-variable filter `w^3 / (s + w)^3` of a sampled signal; its states are the
/// filtered signal and its first two derivatives. Discretized exactly for an input linear
/// between samples (first-order hold); coefficients recomputed only when the step changes.
#[derive(Debug, Clone, Copy, PartialEq)]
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

// ---- motion observer ------------------------------------------------------------------------

/// Observer of position, velocity and a disturbance acceleration `d = -F/M`:
/// `y' = v`, `v' = a_p + d`, `d' = 0`, with the measured input `a_p = A (p1 - p2) / M`.
/// Current-estimator form (predict with the mean `a_p` over the step, correct with the new
/// position); gains by Ackermann's formula for a triple error pole at `exp(-w dt)`.
#[derive(Debug, Clone, Copy, PartialEq)]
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

/// Either motion estimator, chosen by [`EstimatorConfig::motion`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MotionEstimator {
    /// Pressure-driven observer.
    Observer(MotionObserver),
    /// Position state-variable filter.
    Svf(StateVariableFilter3),
}

impl MotionEstimator {
    /// The estimator the config selects.
    pub fn from_config(cfg: &EstimatorConfig) -> Self {
        match cfg.motion {
            MotionEstimatorKind::Observer => {
                Self::Observer(MotionObserver::new(cfg.observer_bandwidth_rad_s))
            }
            MotionEstimatorKind::Svf => {
                Self::Svf(StateVariableFilter3::new(cfg.svf_bandwidth_rad_s))
            }
        }
    }

    /// One update with the measured position (m) and pressure acceleration A p_Delta / M (m/s^2).
    pub fn update(
        &mut self,
        position_m: f64,
        pressure_accel_mps2: f64,
        dt_s: f64,
    ) -> MotionEstimate {
        match self {
            Self::Observer(o) => o.update(position_m, pressure_accel_mps2, dt_s),
            Self::Svf(f) => {
                let [y, v, a] = f.update(position_m, dt_s);
                MotionEstimate {
                    position_m: y,
                    velocity_mps: v,
                    acceleration_mps2: a,
                }
            }
        }
    }

    /// Forgets the state.
    pub fn reset(&mut self) {
        match self {
            Self::Observer(o) => o.reset(),
            Self::Svf(f) => f.reset(),
        }
    }
}

// ---- low-pass and flow estimator ------------------------------------------------------------

/// Two cascaded first-order low-passes `(w/(s + w))^2`, discretized exactly for a held input;
/// unit DC gain. `N` channels share one coefficient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass2<const N: usize> {
    bandwidth_rad_s: f64,
    step_s: f64,
    pole: f64,
    stage1: [f64; N],
    stage2: [f64; N],
}

impl<const N: usize> LowPass2<N> {
    /// A filter with corner `bandwidth_rad_s`, starting at zero.
    pub fn new(bandwidth_rad_s: f64) -> Self {
        Self {
            bandwidth_rad_s,
            step_s: f64::NAN,
            pole: 0.0,
            stage1: [0.0; N],
            stage2: [0.0; N],
        }
    }

    /// Feeds one held input over `dt_s`; returns the filtered channels.
    pub fn update(&mut self, input: &[f64; N], dt_s: f64) -> [f64; N] {
        if dt_s != self.step_s {
            self.pole = (-self.bandwidth_rad_s * dt_s).exp();
            self.step_s = dt_s;
        }
        let (a, b) = (self.pole, 1.0 - self.pole);
        // eq. (P14): two first-order stages (w / (s + w))^2, exact for a held input
        for i in 0..N {
            self.stage1[i] = a * self.stage1[i] + b * input[i];
            self.stage2[i] = a * self.stage2[i] + b * self.stage1[i];
        }
        self.stage2
    }

    /// Back to zero.
    pub fn reset(&mut self) {
        self.stage1 = [0.0; N];
        self.stage2 = [0.0; N];
    }
}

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
/// low-passed by the same [`LowPass2`] (eq. (P13); see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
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
    fn expm_of_a_nilpotent_matrix() {
        let a = [[0.0, 2.0, 0.0], [0.0, 0.0, 3.0], [0.0, 0.0, 0.0]];
        let e = expm(&a);
        // I + A + A^2/2: A^2[0][2] = 6
        assert!((e[0][1] - 2.0).abs() < 1e-14 && (e[0][2] - 3.0).abs() < 1e-14);
        assert!((e[1][2] - 3.0).abs() < 1e-14 && (e[2][2] - 1.0).abs() < 1e-14);
    }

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
