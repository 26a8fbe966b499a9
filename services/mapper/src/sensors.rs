//! Where the robot's range sensors sit and what a reading means:
//! [`tankerino_model::sensors`], the model the localizer and the simulator
//! use too, so that the map and the pose are built from the same geometry.

pub use tankerino_model::sensors::{
    rays, Ray, LIDAR_MAX_M, ULTRASONIC_ANGLES, ULTRASONIC_HALF_CONE, ULTRASONIC_MAX_M,
    ULTRASONIC_RADIUS_M,
};
