//! Pure math of the pneumatic servo axis, no I/O, no clock, no allocation in any `step`:
//! the model of the paper (eqs. 1-7, 17), trajectories, the cascade laws (12)-(16), the
//! diffeomorphism (inversion of eq. 6), flow-maxima adaptation (18)-(20) and the estimators a
//! real rig needs. Equation numbers refer to the paper in `shared/seed/`; see MODEL.md.
//!
//! Where to start: [`controller::Controller::step`] ties everything together; its module docs
//! list the order of one step. [`laws`] documents the units of the paper's gains.

// Index loops are the clearest form for the small fixed-size matrix code here.
#![allow(clippy::needless_range_loop)]

pub mod adaptation;
pub mod controller;
pub mod estimators;
pub mod inversion;
pub mod laws;
pub mod model;
pub mod trajectory;

pub use adaptation::{AdaptationConfig, FlowAdaptation};
pub use controller::{
    ControlOutput, Controller, ControllerConfig, ControllerSettings, Measurement, TrueSignals,
};
pub use estimators::{EstimatorConfig, MotionEstimatorKind};
pub use laws::LawKind;
pub use trajectory::{Reference, Trajectory, TrajectoryConfig, TrajectoryKind};
