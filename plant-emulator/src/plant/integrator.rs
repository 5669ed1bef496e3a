//! The plant's adaptive integrator: Dormand-Prince 5(4) (`method = "dopri5"`) with a PI
//! step-size controller, one sequence of steps per [`Plant::advance`] call (docs/model.md#plant).
//!
//! Why this method: callers advance the plant once per control period (1 ms) under a command
//! held over the period (zero-order hold), so the right-hand side is smooth inside a period and
//! jumps at its boundaries. One adaptive sequence per period, restarted at the boundary (fresh
//! first stage; first attempt the whole period or the stability limit on the bristle rate,
//! shortened from its error estimate when rejected), never steps across a jump. Inside, the fastest dynamics
//! (LuGre bristles, about 260 rad/s; bristle relaxation `sigma0 |v| / g(v)`, up to ~1e4 1/s at
//! speed; the gas spring near the stops) set steps of tens to hundreds of microseconds where
//! RK4 takes 10 us everywhere: the error control keeps the local error below `tolerance`
//! times each variable's scale, and keeps the explicit method stable on the stiff bristle
//! state by shrinking the step where needed (no implicit solve).
//!
//! End stops: after each accepted step the state is clamped exactly as after an RK4 step
//! (position into [0, L], velocity into the stop zeroed, locked piston held). A clamp changes
//! the state, so the next step re-evaluates its first stage instead of reusing the last one
//! (FSAL). A contact inside a step is an event: a step that would carry the piston past a
//! stop is redone shortened to end just past the contact (y interpolated linearly, repeated
//! until the travel past the contact lasts less than `min_step_s`), so the contact instant is
//! resolved to `min_step_s` and the clamp takes only that sliver; and a step of `min_step_s`
//! is accepted whatever its error, so the controller never fights the clamp.
//!
//! Pure (`&self`, state in and out), allocation-free (fixed-size arrays), deterministic.

use super::{Plant, Vector, V, Y};
use crate::valve::OpeningGains;

// Dormand-Prince 5(4) tableau (Dormand and Prince 1980; Hairer, Norsett and Wanner, Solving
// ODEs I, table 5.2). Stage times are not needed: the command is held over the period.
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
/// Fifth-order weights (also the 7th stage's row: first same as last).
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
/// Fifth minus fourth-order weights: the local error estimate is `h sum E_i k_i`.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

/// Step-size controller (Hairer's PI controller for DOPRI5): `h_new = h / fac` with
/// `fac = err^ALPHA / err_prev^BETA / SAFETY`, bounded to [1/MAX_GROWTH, 1/MIN_SHRINK].
const SAFETY: f64 = 0.9;
const BETA: f64 = 0.04;
const ALPHA: f64 = 0.2 - 0.75 * BETA;
const MAX_GROWTH: f64 = 10.0;
const MIN_SHRINK: f64 = 0.2;
/// Lower bound of the previous error in the PI term (as in Hairer's DOPRI5).
const ERROR_FLOOR: f64 = 1.0e-4;
/// `lambda h` of the first attempt of a period on the bristle relaxation rate lambda: below
/// Dopri5's stability limit on the negative real axis (about 3.3).
const BRISTLE_STABILITY_LIMIT: f64 = 3.0;
/// Velocity scale of the error norm, m/s.
const VELOCITY_SCALE_MPS: f64 = 1.0;

/// What a period's integration did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StepCounts {
    /// Steps accepted.
    pub accepted: u64,
    /// Steps rejected (redone shorter).
    pub rejected: u64,
}

impl Plant {
    /// The error-norm scale of each state variable: stroke, 1 m/s, p_s - p_atm (twice),
    /// F_s / sigma0, 1, spool omega (the tolerance is a fraction of these).
    pub(super) fn error_scales(&self) -> Vector {
        let c = &self.cylinder;
        let f = self.friction.config();
        let pressure = c.supply_pressure_pa - c.atm_pressure_pa;
        [
            c.stroke_m,
            VELOCITY_SCALE_MPS,
            pressure,
            pressure,
            f.static_n / f.sigma0_n_per_m,
            1.0,
            self.spool_omega.max(1.0),
        ]
    }

    /// Advances `x` by `duration_s` (> 0) at the (clamped, finite) `command` with Dopri5: see
    /// the module docs.
    pub(super) fn dopri5(&self, x: &mut Vector, command: f64, duration_s: f64) -> StepCounts {
        let gains = self.valve.opening_gains(command);
        let tolerance = self.config.integrator.tolerance;
        let min_step_s = self.config.integrator.min_step_s.min(duration_s);
        let inverse_scales = self.error_scales().map(|s| 1.0 / (tolerance * s));
        let mut counts = StepCounts::default();
        let mut k1 = self.rates(x, command, &gains);
        // first attempt: the whole period (most periods of smooth motion take one step; a
        // rejection's error estimate sets the next try), at most Dopri5's stability limit on
        // the bristle relaxation rate sigma0 |v| / F_c (a step beyond it is always rejected)
        let bristle_rate = self.friction.stiffness_bound_per_s(x[V].abs());
        let mut h = if bristle_rate * duration_s > BRISTLE_STABILITY_LIMIT {
            (BRISTLE_STABILITY_LIMIT / bristle_rate).max(min_step_s)
        } else {
            duration_s
        };
        let mut previous_error = ERROR_FLOOR;
        let mut elapsed = 0.0;
        let mut rejected_last = false;
        while elapsed < duration_s {
            let remaining = duration_s - elapsed;
            // land on the period's end; a sliver left over is taken in this step instead
            let last = h >= remaining * (1.0 - 1e-9) || remaining - h < 0.01 * min_step_s;
            if last {
                h = remaining;
            }
            let (next, k7, error) = self.dopri5_step(x, &k1, h, command, &gains, &inverse_scales);
            // an end-stop contact inside the step is an event: retry the step shortened to
            // end just past the contact (linear in y), until the travel past it is shorter
            // than min_step_s; then the clamp below takes the rest, as after an RK4 step
            if let Some(to_contact_s) = self.time_to_contact_s(x, &next, h) {
                if h - to_contact_s > min_step_s {
                    counts.rejected += 1;
                    h = (to_contact_s + 0.5 * min_step_s).max(min_step_s);
                    rejected_last = true;
                    continue;
                }
            }
            if error <= 1.0 || h <= min_step_s {
                counts.accepted += 1;
                elapsed = if last { duration_s } else { elapsed + h };
                *x = next;
                if last {
                    self.clamp(x);
                    break;
                }
                k1 = if self.clamp(x) {
                    self.rates(x, command, &gains)
                } else {
                    k7
                };
                let shrink = (error.powf(ALPHA) / previous_error.powf(BETA) / SAFETY)
                    .clamp(1.0 / MAX_GROWTH, 1.0 / MIN_SHRINK);
                let grown = h / shrink;
                h = if rejected_last { grown.min(h) } else { grown };
                previous_error = error.max(ERROR_FLOOR);
                rejected_last = false;
            } else {
                counts.rejected += 1;
                let shrink = (error.powf(ALPHA) / SAFETY).min(1.0 / MIN_SHRINK);
                h = (h / shrink).max(min_step_s);
                rejected_last = true;
            }
            h = h.max(min_step_s);
        }
        counts
    }

    /// One Dopri5 step of `h` from `x` with first stage `k1`: the fifth-order solution, its
    /// last stage (the next step's first when no clamp intervenes) and the scaled error norm
    /// (max over the variables of |error| / (tolerance x scale); NaN counts as infinite).
    #[inline]
    fn dopri5_step(
        &self,
        x: &Vector,
        k1: &Vector,
        h: f64,
        command: f64,
        gains: &OpeningGains,
        inverse_scales: &Vector,
    ) -> (Vector, Vector, f64) {
        let stage = |weights: &[(f64, &Vector)]| {
            let mut out = *x;
            for (a, k) in weights {
                for i in 0..7 {
                    out[i] += h * a * k[i];
                }
            }
            self.rates(&out, command, gains)
        };
        let k2 = stage(&[(A21, k1)]);
        let k3 = stage(&[(A31, k1), (A32, &k2)]);
        let k4 = stage(&[(A41, k1), (A42, &k2), (A43, &k3)]);
        let k5 = stage(&[(A51, k1), (A52, &k2), (A53, &k3), (A54, &k4)]);
        let k6 = stage(&[(A61, k1), (A62, &k2), (A63, &k3), (A64, &k4), (A65, &k5)]);
        let mut next = *x;
        for i in 0..7 {
            next[i] += h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]);
        }
        let k7 = self.rates(&next, command, gains);
        let mut error: f64 = 0.0;
        for i in 0..7 {
            let e =
                h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
            let scaled = (e * inverse_scales[i]).abs();
            error = if scaled.is_nan() {
                f64::INFINITY
            } else {
                error.max(scaled)
            };
        }
        (next, k7, error)
    }

    /// When a step of `h` from `x` to `next` crosses an end stop from inside the stroke: the
    /// time to the contact, s, interpolating y linearly over the step (in [0, h]).
    #[inline]
    fn time_to_contact_s(&self, x: &Vector, next: &Vector, h: f64) -> Option<f64> {
        let stroke = self.cylinder.stroke_m;
        let stop = if x[Y] < stroke && next[Y] > stroke {
            stroke
        } else if x[Y] > 0.0 && next[Y] < 0.0 {
            0.0
        } else {
            return None;
        };
        let fraction = ((stop - x[Y]) / (next[Y] - x[Y])).clamp(0.0, 1.0);
        Some(fraction * h)
    }

    /// The end-stop clamp after a step (see the module docs of `plant`); `true` when it
    /// changed `x`.
    #[inline]
    pub(super) fn clamp(&self, x: &mut Vector) -> bool {
        let before = *x;
        let stroke = self.cylinder.stroke_m;
        if x[Y] <= 0.0 {
            x[Y] = 0.0;
            x[V] = x[V].max(0.0);
        } else if x[Y] >= stroke {
            x[Y] = stroke;
            x[V] = x[V].min(0.0);
        }
        if self.piston_locked {
            x[V] = 0.0;
        }
        // positions and velocities only: the other variables are never touched
        before[Y].to_bits() != x[Y].to_bits() || before[V].to_bits() != x[V].to_bits()
    }

    /// The state derivative alone.
    #[inline(always)]
    fn rates(&self, x: &Vector, command: f64, gains: &OpeningGains) -> Vector {
        self.evaluate(x, command, gains).rates
    }
}
