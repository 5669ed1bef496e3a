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

/// An optional [`LowPass2`] on `N` measured channels that starts at the first input (no
/// start-up transient from zero) and passes the input through unchanged when its bandwidth is
/// 0 ("off").
/// The default is off.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct SignalFilter<const N: usize> {
    filter: Option<LowPass2<N>>,
    started: bool,
}

impl<const N: usize> SignalFilter<N> {
    /// A filter with corner `bandwidth_rad_s`; 0 = pass-through.
    pub fn new(bandwidth_rad_s: f64) -> Self {
        Self {
            filter: (bandwidth_rad_s > 0.0).then(|| LowPass2::new(bandwidth_rad_s)),
            started: false,
        }
    }

    /// Whether the filter acts (bandwidth > 0).
    pub fn is_on(&self) -> bool {
        self.filter.is_some()
    }

    /// Feeds one input held over `dt_s`; returns the filtered channels (the input itself when
    /// off).
    pub fn update(&mut self, input: &[f64; N], dt_s: f64) -> [f64; N] {
        let Some(filter) = self.filter.as_mut() else {
            return *input;
        };
        // eq. (P18): the double low-pass, started at the first input
        if !self.started {
            filter.stage1 = *input;
            filter.stage2 = *input;
            self.started = true;
            return *input;
        }
        filter.update(input, dt_s)
    }

    /// Forgets the state: the next input starts the filter again.
    pub fn reset(&mut self) {
        self.started = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_off_filter_passes_through_and_an_on_filter_starts_at_the_first_input() {
        let mut off = SignalFilter::<1>::new(0.0);
        assert_eq!(off.update(&[3.0], 1e-3), [3.0]);
        let mut on = SignalFilter::<1>::new(100.0);
        assert_eq!(on.update(&[3.0], 1e-3), [3.0]);
        assert_eq!(on.update(&[3.0], 1e-3), [3.0]);
        // a step of 1 reaches 1 - (1 + w t) e^{-w t} after t (double pole)
        let mut y = 0.0;
        for _ in 0..10 {
            y = on.update(&[4.0], 1e-3)[0] - 3.0;
        }
        let expected = 1.0 - (1.0 + 1.0) * (-1.0f64).exp();
        assert!((y - expected).abs() < 0.05, "{y} vs {expected}");
    }
}
