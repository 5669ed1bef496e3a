//! The six axes of a sweep's grid and what each one changes in a [`SimulationFile`]: the
//! simulated plant's mass, friction, supply and valve, its sensor noise, and the loop period.
//! Only the plant is changed (the controller keeps its own `[cylinder]` and `[adaptation]`
//! assumptions) except for `period_us`, the loop's own period.

use crate::config::SimulationFile;

/// One axis of a grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Axis {
    /// `mass_kg`: the plant's moving mass `plant.cylinder.mass_kg`, kg. The controller keeps
    /// its own `cylinder.mass_kg` (the mass it assumes).
    MassKg,
    /// `friction_scale`: multiplies the plant's LuGre force levels: Coulomb `coulomb_n`,
    /// static `static_n` and viscous `sigma2_ns_per_m` (the bristles' sigma0, sigma1 and the
    /// Stribeck velocity stay).
    FrictionScale,
    /// `supply_pressure_pa`: the plant's supply `plant.cylinder.supply_pressure_pa`, Pa
    /// absolute. The controller uses the measured supply; the initial chamber pressures keep
    /// their place between atmosphere and supply (the default: half way).
    SupplyPressurePa,
    /// `valve_flow_scale`: multiplies the plant valve's maximum flows (the four `q*_kgps`
    /// and, for an ISO 6358 valve, the four sonic conductances). The controller's Q_hat(0)
    /// stays, so adaptation has to find the new Q; the Q_hat error is relative to it.
    ValveFlowScale,
    /// `sensor_noise_scale`: multiplies the position and pressure sensor noise
    /// (`plant.sensors.position_noise_m`, `pressure_noise_pa`; estimated measurement only).
    SensorNoiseScale,
    /// `period_us`: the loop period `loop.period_us`, us (an integer).
    PeriodUs,
}

impl Axis {
    /// Every axis, in grid order (the first varies slowest).
    pub const ALL: [Axis; 6] = [
        Axis::MassKg,
        Axis::FrictionScale,
        Axis::SupplyPressurePa,
        Axis::ValveFlowScale,
        Axis::SensorNoiseScale,
        Axis::PeriodUs,
    ];

    /// The key in the sweep file and the column in `sweep.csv`.
    pub fn name(self) -> &'static str {
        match self {
            Axis::MassKg => "mass_kg",
            Axis::FrictionScale => "friction_scale",
            Axis::SupplyPressurePa => "supply_pressure_pa",
            Axis::ValveFlowScale => "valve_flow_scale",
            Axis::SensorNoiseScale => "sensor_noise_scale",
            Axis::PeriodUs => "period_us",
        }
    }

    /// The axis of a sweep-file key.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == name)
    }

    /// The known keys, for error messages.
    pub fn names() -> String {
        Self::ALL.map(Axis::name).join(", ")
    }

    /// A human label with the unit of [`Axis::display_value`] (plots, markdown).
    pub fn label(self) -> &'static str {
        match self {
            Axis::MassKg => "plant mass [kg]",
            Axis::FrictionScale => "friction scale [x]",
            Axis::SupplyPressurePa => "supply [bar abs]",
            Axis::ValveFlowScale => "valve flow scale [x]",
            Axis::SensorNoiseScale => "sensor noise scale [x]",
            Axis::PeriodUs => "period [us]",
        }
    }

    /// `value` in the unit of [`Axis::label`] (bar for the supply), short.
    pub fn display_value(self, value: f64) -> String {
        let v = match self {
            Axis::SupplyPressurePa => value / 1e5,
            _ => value,
        };
        let text = format!("{v:.4}");
        let text = text.trim_end_matches('0').trim_end_matches('.');
        text.to_string()
    }

    /// Whether only whole numbers are values of this axis.
    pub fn is_integer(self) -> bool {
        self == Axis::PeriodUs
    }

    /// The value of this axis in `file` before the grid changes it: the plant's mass and
    /// supply, the loop period, 1 for the scales.
    pub fn base_value(self, file: &SimulationFile) -> f64 {
        match self {
            Axis::MassKg => file.plant.cylinder.mass_kg,
            Axis::SupplyPressurePa => file.plant.cylinder.supply_pressure_pa,
            Axis::PeriodUs => f64::from(file.daemon.loop_.period_us),
            Axis::FrictionScale | Axis::ValveFlowScale | Axis::SensorNoiseScale => 1.0,
        }
    }

    /// Sets this axis to `value` in `file` (a scale multiplies what `file` has).
    pub fn apply(self, file: &mut SimulationFile, value: f64) {
        let plant = &mut file.plant;
        match self {
            Axis::MassKg => plant.cylinder.mass_kg = value,
            Axis::FrictionScale => {
                let f = &mut plant.friction;
                f.coulomb_n *= value;
                f.static_n *= value;
                f.sigma2_ns_per_m *= value;
            }
            Axis::SupplyPressurePa => {
                let cyl = &mut plant.cylinder;
                let atm = cyl.atm_pressure_pa;
                let ratio = (value - atm) / (cyl.supply_pressure_pa - atm);
                cyl.supply_pressure_pa = value;
                let init = &mut plant.initial;
                if ratio.is_finite() && ratio > 0.0 {
                    init.p1_pa = atm + (init.p1_pa - atm) * ratio;
                    init.p2_pa = atm + (init.p2_pa - atm) * ratio;
                }
            }
            Axis::ValveFlowScale => {
                let v = &mut plant.valve;
                for q in [
                    &mut v.q1_fill_kgps,
                    &mut v.q1_exh_kgps,
                    &mut v.q2_fill_kgps,
                    &mut v.q2_exh_kgps,
                    &mut v.c1_fill_m3_per_s_pa,
                    &mut v.c1_exh_m3_per_s_pa,
                    &mut v.c2_fill_m3_per_s_pa,
                    &mut v.c2_exh_m3_per_s_pa,
                ] {
                    *q *= value;
                }
            }
            Axis::SensorNoiseScale => {
                let s = &mut plant.sensors;
                s.position_noise_m *= value;
                s.pressure_noise_pa *= value;
            }
            Axis::PeriodUs => file.daemon.loop_.period_us = value.round() as u32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for axis in Axis::ALL {
            assert_eq!(Axis::from_name(axis.name()), Some(axis));
        }
        assert_eq!(Axis::from_name("mass"), None);
    }

    #[test]
    fn each_axis_changes_the_plant_or_the_period() {
        let base = crate::sim::scenario("paper-vsc-under50-estimated").unwrap();
        let mut f = base.clone();
        Axis::FrictionScale.apply(&mut f, 2.0);
        assert_eq!(
            f.plant.friction.coulomb_n,
            2.0 * base.plant.friction.coulomb_n
        );
        assert_eq!(
            f.plant.friction.sigma0_n_per_m,
            base.plant.friction.sigma0_n_per_m
        );
        let mut f = base.clone();
        Axis::SupplyPressurePa.apply(&mut f, 4.0e5);
        let atm = f.plant.cylinder.atm_pressure_pa;
        assert!((f.plant.initial.p1_pa - 0.5 * (4.0e5 + atm)).abs() < 1e-6);
        assert_eq!(f.daemon.cylinder, base.daemon.cylinder);
        let mut f = base.clone();
        Axis::ValveFlowScale.apply(&mut f, 0.5);
        assert_eq!(
            f.plant.valve.q1_fill_kgps,
            0.5 * base.plant.valve.q1_fill_kgps
        );
        assert_eq!(f.daemon.adaptation, base.daemon.adaptation);
        let mut f = base.clone();
        Axis::PeriodUs.apply(&mut f, 500.0);
        assert_eq!(f.daemon.loop_.period_us, 500);
        assert_eq!(Axis::SupplyPressurePa.display_value(5.5e5), "5.5");
        assert_eq!(Axis::PeriodUs.display_value(1000.0), "1000");
    }
}
