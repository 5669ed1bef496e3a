//! The plant in time: state, derivatives and the fixed-step RK4 integrator (docs/model.md#plant).
//!
//! State `x = [y, y_dot, p1, p2, z, spool position, spool velocity]` (m, m/s, Pa, Pa, m, 1, 1/s):
//! - mechanics, eq. (1): `M y_dd = A (p1 - p2) - F_friction(y_dot, z) - F_external`;
//! - chambers, eqs. (2)-(3) with the valve's mass flows (as `pneumatics::model::pressure_rates`,
//!   regrouped so that the divisions by the volumes need not wait for the flows, see
//!   `evaluate`);
//! - LuGre bristle state `z` (see [`crate::friction`]);
//! - optional spool dynamics (see [`crate::valve::SpoolConfig`]).
//!
//! End stops at 0 and L are inelastic: while the piston is at a stop and moving or pushed into
//! it, its velocity (as seen by the friction and the chambers) is 0 and its acceleration into
//! the stop is 0; after each step the position is clamped to [0, L] and a velocity into the
//! stop is zeroed. The piston never passes through.
//!
//! Integration ([`Plant::advance`], the command held over the call: zero-order hold, as the
//! DAQ does), by `integrator.method`:
//! - `dopri5` (default): Dormand-Prince 5(4) with error control, one adaptive sequence of
//!   steps per call (module `integrator`);
//! - `rk4` (the reference): classical RK4 at the configured step `h` (default 10 us),
//!   sub-stepped where the dynamics are stiffer than the step allows (module `stiffness`).
//!
//! [`Plant::step`] and [`Plant::step_by`] are single RK4 steps whatever the method.
//!
//! - `integrator`: Dopri5 and the end-stop clamp shared with RK4;
//! - `state`: the plain data ([`PlantState`], [`EndStop`], [`PlantSignals`]);
//! - `stiffness`: the sub-step rule and the stiffness check of [`Plant::new`];
//! - `validate`: what a valid [`PlantConfig`] is (its fields, then the plant's stiffness).

mod integrator;
mod state;
mod stiffness;
mod validate;

pub use integrator::StepCounts;
pub use state::{EndStop, PlantSignals, PlantState};

use crate::config::{ConfigError, IntegratorMethod, PlantConfig};
use crate::friction::LuGre;
use crate::sensors::SensorModel;
use crate::valve::{OpeningGains, Valve};
use pneumatics::model::{CylinderParams, InvalidParam};

/// Integrated variables, in state order.
type Vector = [f64; 7];
const Y: usize = 0;
const V: usize = 1;
const P1: usize = 2;
const P2: usize = 3;
const Z: usize = 4;
const SPOOL_X: usize = 5;
const SPOOL_V: usize = 6;

/// Everything a derivative evaluation computes besides the rates.
#[derive(Debug, Clone, Copy)]
struct Evaluation {
    rates: Vector,
    friction_n: f64,
    q1_kgps: f64,
    q2_kgps: f64,
    opening: f64,
    end_stop: EndStop,
}

/// The plant: parameters plus run-time switches. Stepping is `&self` and pure.
#[derive(Debug, Clone)]
pub struct Plant {
    config: PlantConfig,
    cylinder: CylinderParams,
    valve: Valve,
    friction: LuGre,
    external_force_n: f64,
    piston_locked: bool,
    inverse_mass: f64,
    /// r R T, J/kg.
    rrt: f64,
    /// r A, m^2.
    heat_ratio_area: f64,
    spool_omega: f64,
    /// Bound of |dq/dp| times r R T, (Pa m^3/kg)(kg/(s Pa)) = m^3/s.
    pneumatic_gain_bound: f64,
    /// Fast stiffness check: the local rate is at most `rate_bound_at_rest_per_s +
    /// rate_bound_per_speed * |v|` (1/s, 1/m) while both pressures stay below
    /// `rate_bound_pressure_ceiling_pa` (worst-case volumes, see module `stiffness`).
    rate_bound_at_rest_per_s: f64,
    rate_bound_per_speed: f64,
    rate_bound_pressure_ceiling_pa: f64,
}

impl Plant {
    /// A plant for a config; fails with every problem named when the config is invalid: the
    /// checks of the config alone ([`PlantConfig::field_problems`]) first, then, when they all
    /// pass, whether the plant can be integrated at its step (`Plant::stiffness_problem`,
    /// named by the parameter behind the fastest rate and `integrator.step_s`).
    pub fn new(config: PlantConfig) -> Result<Self, ConfigError> {
        Self::checked(config).map_err(ConfigError::Invalid)
    }

    /// [`Plant::new`] with the problems as a list (empty never: `Err` has at least one).
    pub(crate) fn checked(config: PlantConfig) -> Result<Self, Vec<InvalidParam>> {
        let problems = config.field_problems();
        if !problems.is_empty() {
            return Err(problems);
        }
        let plant = Self::build(config);
        match plant.stiffness_problem() {
            Some(problem) => Err(vec![problem]),
            None => Ok(plant),
        }
    }

    /// The plant of a config whose field checks passed (the stiffness check is the caller's).
    fn build(config: PlantConfig) -> Self {
        let cylinder = config.cylinder;
        let valve = Valve::new(&config.valve, &cylinder);
        let mut plant = Self {
            config,
            cylinder,
            valve,
            friction: LuGre::new(config.friction),
            external_force_n: config.external_force_n,
            piston_locked: false,
            inverse_mass: 1.0 / cylinder.mass_kg,
            rrt: cylinder.rrt(),
            heat_ratio_area: cylinder.heat_ratio * cylinder.area_m2,
            spool_omega: std::f64::consts::TAU * config.spool.natural_frequency_hz,
            pneumatic_gain_bound: cylinder.rrt() * valve.flow_pressure_slope_bound(),
            rate_bound_at_rest_per_s: 0.0,
            rate_bound_per_speed: 0.0,
            rate_bound_pressure_ceiling_pa: 0.0,
        };
        plant.set_rate_bounds();
        plant
    }

    /// The config the plant was built from.
    pub fn config(&self) -> &PlantConfig {
        &self.config
    }

    /// The valve model.
    pub fn valve(&self) -> &Valve {
        &self.valve
    }

    /// The friction model.
    pub fn friction(&self) -> &LuGre {
        &self.friction
    }

    /// The integrator step, s.
    pub fn step_s(&self) -> f64 {
        self.config.integrator.step_s
    }

    /// Changes the integrator step, s (must be finite and > 0; ignored otherwise).
    pub fn set_step_s(&mut self, step_s: f64) {
        if step_s.is_finite() && step_s > 0.0 {
            self.config.integrator.step_s = step_s;
        }
    }

    /// The external force now acting, N.
    pub fn external_force_n(&self) -> f64 {
        self.external_force_n
    }

    /// Sets the external force on the piston, N (against positive y, as friction).
    pub fn set_external_force_n(&mut self, force_n: f64) {
        if force_n.is_finite() {
            self.external_force_n = force_n;
        }
    }

    /// Locks the piston in place (a brake or a test fixture): velocity 0, position held,
    /// while the chambers go on filling and exhausting.
    pub fn set_piston_locked(&mut self, locked: bool) {
        self.piston_locked = locked;
    }

    /// The sensors of this plant with the given noise seed (temperature from the cylinder).
    pub fn sensor_model(&self, seed: u64) -> SensorModel {
        let mut sensors = SensorModel::new(&self.config.sensors, seed);
        sensors.set_temperature_k(self.cylinder.temperature_k);
        sensors
    }

    /// The configured initial state at time 0.
    pub fn initial_state(&self) -> PlantState {
        let init = &self.config.initial;
        PlantState {
            time_s: 0.0,
            position_m: init.position_m,
            velocity_mps: init.velocity_mps,
            p1_pa: init.p1_pa,
            p2_pa: init.p2_pa,
            bristle_z_m: init.bristle_z_m,
            spool_position: 0.0,
            spool_velocity_per_s: 0.0,
        }
    }

    /// The integration method of [`Self::advance`].
    pub fn integrator_method(&self) -> IntegratorMethod {
        self.config.integrator.method
    }

    /// Changes the integration method of [`Self::advance`].
    pub fn set_integrator_method(&mut self, method: IntegratorMethod) {
        self.config.integrator.method = method;
    }

    /// Advances `state` by `duration_s` at the command `command` (held constant), with the
    /// configured method: `rk4` in fixed steps of [`Self::step_s`] (the last one shortened to
    /// land on the duration), `dopri5` in one adaptive sequence of steps (module docs). A
    /// non-finite command counts as 0 (closed centre). Allocation-free. Returns the steps
    /// taken (RK4 steps, or Dopri5's accepted and rejected ones).
    pub fn advance(&self, state: &mut PlantState, command: f64, duration_s: f64) -> StepCounts {
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return StepCounts::default();
        }
        match self.config.integrator.method {
            IntegratorMethod::Rk4 => {
                let h = self.step_s();
                // number of steps, tolerant of rounding (1e-3 / 1e-5 = 100.00000000000001)
                let steps = ((duration_s / h - 1e-6).ceil() as u64).max(1);
                for _ in 1..steps {
                    self.step_by(state, command, h);
                }
                self.step_by(state, command, duration_s - (steps - 1) as f64 * h);
                StepCounts {
                    accepted: steps,
                    rejected: 0,
                }
            }
            IntegratorMethod::Dopri5 => {
                let command = held_command(command);
                let mut x = to_vector(state, command, self.config.spool.enabled);
                let counts = self.dopri5(&mut x, command, duration_s);
                from_vector(state, &x);
                state.time_s += duration_s;
                counts
            }
        }
    }

    /// One integrator step of [`Self::step_s`].
    #[inline]
    pub fn step(&self, state: &mut PlantState, command: f64) {
        self.step_by(state, command, self.step_s());
    }

    /// One step of `h` seconds (sub-stepped where stiff, see the module docs); a step that is
    /// not finite and positive does nothing.
    pub fn step_by(&self, state: &mut PlantState, command: f64, h: f64) {
        if !(h.is_finite() && h > 0.0) {
            return;
        }
        let command = held_command(command);
        let mut x = to_vector(state, command, self.config.spool.enabled);
        let substeps = self.substeps(&x, h);
        let sub_h = h / f64::from(substeps);
        for _ in 0..substeps {
            self.rk4(&mut x, command, sub_h);
        }
        from_vector(state, &x);
        state.time_s += h;
    }

    /// One classical RK4 step of `h` on `x`, then the end-stop clamp.
    #[inline]
    fn rk4(&self, x: &mut Vector, command: f64, h: f64) {
        // without spool dynamics the opening, hence its flow gains, is constant over the step
        let gains = self.valve.opening_gains(command);
        let k1 = self.evaluate(x, command, &gains).rates;
        let k2 = self.evaluate(&axpy(x, 0.5 * h, &k1), command, &gains).rates;
        let k3 = self.evaluate(&axpy(x, 0.5 * h, &k2), command, &gains).rates;
        let k4 = self.evaluate(&axpy(x, h, &k3), command, &gains).rates;
        let sixth = h / 6.0;
        for i in 0..7 {
            x[i] += sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
        // inelastic end stops: no pass-through, velocity into the stop is lost
        self.clamp(x);
    }

    /// The state derivative at `x` and the quantities it is made of; `command_gains` are the
    /// valve's [`Valve::opening_gains`] at the command (used when the spool dynamics are off).
    #[inline(always)]
    fn evaluate(&self, x: &Vector, command: f64, command_gains: &OpeningGains) -> Evaluation {
        let c = &self.cylinder;
        let stroke = c.stroke_m;
        let end_stop = if x[Y] <= 0.0 && x[V] <= 0.0 {
            EndStop::Lower
        } else if x[Y] >= stroke && x[V] >= 0.0 {
            EndStop::Upper
        } else {
            EndStop::None
        };
        let held = self.piston_locked || end_stop != EndStop::None;
        let velocity = if held { 0.0 } else { x[V] };
        let position = x[Y].clamp(0.0, stroke);

        // valve opening: the command, or the spool position (2nd order lag)
        let (opening, spool_x_rate, spool_v_rate) = if self.config.spool.enabled {
            let w = self.spool_omega;
            let zeta = self.config.spool.damping_ratio;
            (
                x[SPOOL_X].clamp(-1.0, 1.0),
                x[SPOOL_V],
                w * w * (command - x[SPOOL_X]) - 2.0 * zeta * w * x[SPOOL_V],
            )
        } else {
            (command, 0.0, 0.0)
        };
        // Each RK4 stage waits for the previous one, so the factors that depend on the
        // position or velocity only are formed beside the chain pressure -> flow -> pressure
        // rate, not in it.
        let (volume_1, volume_2) = c.volumes(position);
        let (inverse_volume_1, inverse_volume_2) = (1.0 / volume_1, 1.0 / volume_2);
        let rav = self.heat_ratio_area * velocity;
        let spool_gains;
        let gains = if self.config.spool.enabled {
            spool_gains = self.valve.opening_gains(opening);
            &spool_gains
        } else {
            command_gains
        };
        let (q1_kgps, q2_kgps) = self.valve.mass_flows_with(gains, x[P1], x[P2]);
        let (p1_rate, p2_rate) = pressure_rates(
            (self.rrt * inverse_volume_1, self.rrt * inverse_volume_2),
            (rav * inverse_volume_1, rav * inverse_volume_2),
            (x[P1], x[P2]),
            (q1_kgps, q2_kgps),
        );
        // LuGre
        let (bristle_rate, friction_n) = self.friction.rates(velocity, x[Z]);
        // eq. (1)
        let drive_n = c.area_m2 * (x[P1] - x[P2]) - self.external_force_n;
        let mut acceleration = (drive_n - friction_n) * self.inverse_mass;
        acceleration = match end_stop {
            _ if self.piston_locked => 0.0,
            EndStop::Lower => acceleration.max(0.0),
            EndStop::Upper => acceleration.min(0.0),
            EndStop::None => acceleration,
        };
        Evaluation {
            rates: [
                velocity,
                acceleration,
                p1_rate,
                p2_rate,
                bristle_rate,
                spool_x_rate,
                spool_v_rate,
            ],
            friction_n,
            q1_kgps,
            q2_kgps,
            opening,
            end_stop,
        }
    }

    /// The true signals at `state` under `command` (what the state derivative is made of).
    pub fn signals(&self, state: &PlantState, command: f64) -> PlantSignals {
        let command = held_command(command);
        let x = to_vector(state, command, self.config.spool.enabled);
        let e = self.evaluate(&x, command, &self.valve.opening_gains(command));
        let detail = self.valve.flow_detail(x[P1], x[P2], e.opening);
        PlantSignals {
            acceleration_mps2: e.rates[V],
            friction_n: e.friction_n,
            q1_kgps: e.q1_kgps,
            q2_kgps: e.q2_kgps,
            p1_rate_pa_per_s: e.rates[P1],
            p2_rate_pa_per_s: e.rates[P2],
            bristle_rate_mps: e.rates[Z],
            valve_opening: e.opening,
            regressors: detail.regressors,
            flow_maxima: detail.flow_maxima,
            end_stop: e.end_stop,
        }
    }
}

/// Chamber pressure rates `(p1_dot, p2_dot)`, Pa/s, eqs. (2)-(3), written with the factors
/// `r R T / V_i` and `r A y_dot / V_i` precomputed:
/// `p1_dot = (r R T / V1) q1 - (r A y_dot / V1) p1`, `p2_dot = (r R T / V2) q2 + (r A y_dot / V2) p2`.
#[inline(always)]
fn pressure_rates(
    (rrt_over_v1, rrt_over_v2): (f64, f64),
    (rav_over_v1, rav_over_v2): (f64, f64),
    (p1_pa, p2_pa): (f64, f64),
    (q1_kgps, q2_kgps): (f64, f64),
) -> (f64, f64) {
    (
        // eq. (2)
        rrt_over_v1 * q1_kgps - rav_over_v1 * p1_pa,
        // eq. (3)
        rrt_over_v2 * q2_kgps + rav_over_v2 * p2_pa,
    )
}

/// The command as the valve sees it: clamped to [-1, 1], 0 (closed centre) when not finite.
#[inline]
fn held_command(command: f64) -> f64 {
    if command.is_finite() {
        command.clamp(-1.0, 1.0)
    } else {
        0.0
    }
}

#[inline]
fn to_vector(state: &PlantState, command: f64, spool_enabled: bool) -> Vector {
    let (spool_x, spool_v) = if spool_enabled {
        (state.spool_position, state.spool_velocity_per_s)
    } else {
        (command, 0.0)
    };
    [
        state.position_m,
        state.velocity_mps,
        state.p1_pa,
        state.p2_pa,
        state.bristle_z_m,
        spool_x,
        spool_v,
    ]
}

#[inline]
fn from_vector(state: &mut PlantState, x: &Vector) {
    state.position_m = x[Y];
    state.velocity_mps = x[V];
    state.p1_pa = x[P1];
    state.p2_pa = x[P2];
    state.bristle_z_m = x[Z];
    state.spool_position = x[SPOOL_X];
    state.spool_velocity_per_s = x[SPOOL_V];
}

/// `x + a k`.
#[inline]
fn axpy(x: &Vector, a: f64, k: &Vector) -> Vector {
    let mut out = *x;
    for i in 0..7 {
        out[i] += a * k[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pressure_rates_agree_with_the_shared_model() {
        let c = CylinderParams::default();
        for (y, v, p1, p2, q1, q2) in [
            (0.0, 0.0, 4e5, 4e5, 0.0, 0.0),
            (0.3, 0.7, 5e5, 2e5, 3e-3, -4e-3),
            (1.0, -1.2, 1.2e5, 6.9e5, -1e-2, 1e-2),
        ] {
            let (v1, v2) = c.volumes(y);
            let rav = c.heat_ratio * c.area_m2 * v;
            let ours = pressure_rates(
                (c.rrt() / v1, c.rrt() / v2),
                (rav / v1, rav / v2),
                (p1, p2),
                (q1, q2),
            );
            let shared = c.pressure_rates(y, v, p1, p2, q1, q2);
            let scale = shared.0.abs().max(shared.1.abs()).max(1.0);
            assert!(
                (ours.0 - shared.0).abs() < 1e-12 * scale,
                "{ours:?} {shared:?}"
            );
            assert!(
                (ours.1 - shared.1).abs() < 1e-12 * scale,
                "{ours:?} {shared:?}"
            );
        }
    }
}
