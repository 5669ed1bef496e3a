//! `pneumatics`: the pure math of the pneumatic servo axis (no I/O, no clock, no allocation in
//! any `step`), after Sobczyk, Perondi and Cunha, "Cascade nonlinear control with parameter
//! adaptation applied to a pneumatic servodrive": the model (eqs. (1)-(7), (17)), trajectories,
//! the cascade laws (eqs. (12)-(16)), the diffeomorphism (inversion of eq. (6)), the adaptation
//! of the valve's maximum mass flow rates (eqs. (18)-(20)), and beyond the paper the estimators
//! a real rig needs, an adaptive friction compensation and an adapted moving mass.
//! Equation numbers are the paper's; `P1`, `P2`, ... are the project's own additions.
//!
//! `pneumatics/README.md` maps every equation to the function and file that implement it
//! (`tests/equation_labels.rs` keeps the labels and the table honest); the derivations are in
//! `docs/model.md`.
//!
//! Where to start: [`controller::Controller::step`] ties everything together; its module docs
//! list the order of one step. [`laws`] documents the units of the paper's gains.

// Index loops are the clearest form for the small fixed-size matrix code here.
#![allow(clippy::needless_range_loop)]

pub mod adaptation;
pub mod controller;
pub mod estimators;
pub mod friction_adaptation;
pub mod inversion;
pub mod laws;
pub mod mass_adaptation;
pub mod model;
mod serde_array;
pub mod trajectory;

pub use adaptation::{AdaptationConfig, FlowAdaptation};
pub use controller::{
    ControlOutput, Controller, ControllerConfig, ControllerSettings, Measurement, TrueSignals,
};
pub use estimators::{EstimatorConfig, LawPosition, MotionEstimatorKind};
pub use friction_adaptation::{
    FrictionAdaptation, FrictionAdaptationConfig, FrictionEstimate, FrictionRegressor,
};
pub use laws::LawKind;
pub use mass_adaptation::{MassAdaptation, MassAdaptationConfig, MassRegressor};
pub use trajectory::{Reference, Trajectory, TrajectoryConfig, TrajectoryKind};
