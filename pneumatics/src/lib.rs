//! Pure math of the pneumatic servo axis, no I/O, no clock, no allocation in any `step`:
//! the model of the paper (eqs. 1-7, 17), trajectories, the cascade laws (12)-(16), the
//! diffeomorphism (inversion of eq. 6), flow-maxima adaptation (18)-(20) and the estimators a
//! real rig needs. Equation numbers refer to the paper in `shared/seed/`; see MODEL.md.

pub mod model;
