//! Vehicles: the ego's kinematic bicycle, IDM car following, MOBIL lane changes and the
//! driving styles that parametrise surrounding vehicles.

pub mod idm;
pub mod kinematics;
pub mod mobil;
pub mod style;

pub use kinematics::{BicycleLimits, BicycleState};
pub use style::{DrivingStyle, StyleParams};

/// Length of a car body (m).
pub const CAR_LENGTH: f64 = 4.5;
/// Width of a car body (m).
pub const CAR_WIDTH: f64 = 1.8;
