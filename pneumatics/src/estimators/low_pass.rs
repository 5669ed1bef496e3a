//! The double low-pass shared by flows and regressors (eq. (P14) in the README table).

/// Two cascaded first-order low-passes `(w/(s + w))^2`, discretized exactly for a held input;
/// unit DC gain. `N` channels share one coefficient.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LowPass2<const N: usize> {
    bandwidth_rad_s: f64,
    step_s: f64,
    pole: f64,
    #[serde(with = "crate::serde_array")]
    stage1: [f64; N],
    #[serde(with = "crate::serde_array")]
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
