//! The integrator's stiffness guard: before each step the fastest local rate `lambda` is
//! bounded (LuGre bristles `sigma0 |v| / F_c`, chamber pressure `(r R T |dq/dp| + r A |v|) /
//! V_i`, mechanical `sqrt(k/M) + (sigma1+sigma2)/M` with the bristle and gas-spring stiffness
//! `k`, the spool's natural frequency), and the step is split into `n = ceil(lambda h / 0.5)`
//! equal sub-steps (RK4 is stable to `lambda h = 2.78` and accurate to about 1e-4 per step at
//! 0.5). A bound precomputed for the worst-case volumes makes the check a multiply-add per
//! step: with the reference values at 10 us it needs no sub-steps below 4.6 m/s (polynomial
//! valve) or 2.3 m/s (ISO valve); a coarse step (e.g. 1 ms) is sub-stepped only where needed.
//! This keeps the explicit method deterministic and allocation-free without an implicit solve
//! for `z`. A plant that needs more than [`MAX_SUBSTEPS`] at rest is refused by [`Plant::new`]
//! ([`Plant::stiffness_problem`]).

use super::{Plant, Vector, P1, P2, V, Y};
use pneumatics::model::InvalidParam;

/// RK4's accuracy target for `lambda h` per (sub-)step.
pub(super) const STIFFNESS_STEP_LIMIT: f64 = 0.5;
/// At most this many sub-steps per step (reached only by absurd configs).
pub(super) const MAX_SUBSTEPS: u32 = 1000;

impl Plant {
    /// Precomputes the fast bound of [`Self::local_rate_per_s`] (the `rate_bound_*` fields):
    /// its worst case over the stroke, both chambers at their dead volume (smaller than any
    /// real pair, so an upper bound) and both pressures at the ceiling (twice the supply;
    /// above it the exact rate is computed instead).
    pub(super) fn set_rate_bounds(&mut self) {
        let cylinder = self.cylinder;
        let ceiling = 2.0 * cylinder.supply_pressure_pa;
        let smallest = cylinder.dead_volume_1_m3.min(cylinder.dead_volume_2_m3);
        let worst_case_state = [0.0, 0.0, ceiling, ceiling, 0.0, 0.0, 0.0];
        self.rate_bound_at_rest_per_s = self.local_rate_per_s(
            &worst_case_state,
            cylinder.dead_volume_1_m3,
            cylinder.dead_volume_2_m3,
        );
        self.rate_bound_per_speed = self
            .friction
            .stiffness_bound_per_s(1.0)
            .max(cylinder.heat_ratio * cylinder.area_m2 / smallest);
        self.rate_bound_pressure_ceiling_pa = ceiling;
    }

    /// `Some` when the plant at rest is too stiff for its integrator step: more than
    /// `MAX_SUBSTEPS` sub-steps per step (beyond the cap RK4 goes unstable and the state turns
    /// to NaN: docs/fuzzing.md finding 3, `friction.sigma1_ns_per_m = 8.9e56`). Names the
    /// parameter behind the fastest rate. [`Plant::new`] refuses such a plant.
    pub(super) fn stiffness_problem(&self) -> Option<InvalidParam> {
        let h = self.config.integrator.step_s;
        let needed = self.rate_bound_at_rest_per_s * h / STIFFNESS_STEP_LIMIT;
        if needed.is_finite() && needed <= f64::from(MAX_SUBSTEPS) {
            return None;
        }
        let c = &self.cylinder;
        let f = self.friction.config();
        let smallest = c.dead_volume_1_m3.min(c.dead_volume_2_m3);
        let pneumatic = self.pneumatic_gain_bound / smallest;
        let (stiffness, damping) = if f.enabled {
            (
                (f.sigma0_n_per_m * self.inverse_mass).sqrt(),
                (f.sigma1_ns_per_m + f.sigma2_ns_per_m) * self.inverse_mass,
            )
        } else {
            (0.0, 0.0)
        };
        let spool = if self.config.spool.enabled {
            self.spool_omega
        } else {
            0.0
        };
        let candidates = [
            (
                pneumatic,
                "valve",
                "the valve's flow gain over the smallest dead volume",
            ),
            (
                damping,
                if f.sigma1_ns_per_m >= f.sigma2_ns_per_m {
                    "friction.sigma1_ns_per_m"
                } else {
                    "friction.sigma2_ns_per_m"
                },
                "LuGre damping (sigma1 + sigma2) / cylinder.mass_kg",
            ),
            (
                stiffness,
                "friction.sigma0_n_per_m",
                "sqrt(sigma0 / cylinder.mass_kg)",
            ),
            (
                spool,
                "spool.natural_frequency_hz",
                "the spool's natural frequency",
            ),
        ];
        let (rate, field, what) = candidates
            .into_iter()
            .map(|(rate, field, what)| {
                (if rate.is_finite() { rate } else { f64::MAX }, field, what)
            })
            .fold((f64::MIN, "integrator.step_s", "the plant"), |best, c| {
                if c.0 > best.0 {
                    c
                } else {
                    best
                }
            });
        Some(InvalidParam::new(
            field,
            format!(
                "makes the plant too stiff for integrator.step_s = {h:e} s: {what} is {rate:e} \
                 1/s, which needs {needed:e} RK4 sub-steps per step (at most {MAX_SUBSTEPS}); \
                 lower it or the step"
            ),
        ))
    }

    /// How many sub-steps the step `h` needs at `x` (see the module docs).
    #[inline]
    pub(super) fn substeps(&self, x: &Vector, h: f64) -> u32 {
        // fast path: the precomputed bound says one step is enough
        let speed = x[V].abs();
        let bound = self.rate_bound_at_rest_per_s + self.rate_bound_per_speed * speed;
        let below_ceiling = x[P1].max(x[P2]) <= self.rate_bound_pressure_ceiling_pa;
        if below_ceiling && bound * h <= STIFFNESS_STEP_LIMIT {
            return 1;
        }
        let (v1, v2) = self
            .cylinder
            .volumes(x[Y].clamp(0.0, self.cylinder.stroke_m));
        let needed = (self.local_rate_per_s(x, v1, v2) * h / STIFFNESS_STEP_LIMIT).ceil();
        if needed.is_finite() && needed > 1.0 {
            (needed as u32).min(MAX_SUBSTEPS)
        } else {
            1
        }
    }

    /// Upper bound of the fastest local rate at `x` with chamber volumes `v1, v2`, 1/s:
    /// chamber pressure `(r R T |dq/dp| + r A |v|) / V_i`, LuGre bristles `sigma0 |v| / F_c`,
    /// mechanical `sqrt(k/M) + (sigma1 + sigma2)/M` with the bristle and gas-spring stiffness
    /// `k = sigma0 + r p A^2 (1/V1 + 1/V2)`, and the spool's natural frequency.
    pub(super) fn local_rate_per_s(&self, x: &Vector, v1: f64, v2: f64) -> f64 {
        let c = &self.cylinder;
        let speed = x[V].abs();
        let pneumatic = (self.pneumatic_gain_bound + c.heat_ratio * c.area_m2 * speed) / v1.min(v2);
        let bristle = self.friction.stiffness_bound_per_s(speed);
        let f = self.friction.config();
        let highest_pressure = x[P1].max(x[P2]).max(c.supply_pressure_pa);
        let gas_stiffness =
            c.heat_ratio * highest_pressure * c.area_m2 * c.area_m2 * (1.0 / v1 + 1.0 / v2);
        let (bristle_stiffness, damping) = if f.enabled {
            (f.sigma0_n_per_m, f.sigma1_ns_per_m + f.sigma2_ns_per_m)
        } else {
            (0.0, 0.0)
        };
        let mechanical = ((bristle_stiffness + gas_stiffness) * self.inverse_mass).sqrt()
            + damping * self.inverse_mass;
        let spool = if self.config.spool.enabled {
            self.spool_omega
        } else {
            0.0
        };
        pneumatic.max(bristle).max(mechanical).max(spool)
    }
}
