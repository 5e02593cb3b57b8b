//! Sensor models (reference notes §II "sizing the noise terms"): each turns the
//! truth into what a real sensor would report, with its own seeded random
//! stream so that adding a fault to one sensor does not change the noise of
//! another.

pub mod baro;
pub mod gps;
pub mod imu;
pub mod mag;
pub mod noise;
pub mod onboard;
pub mod suite;

pub use noise::{GaussMarkov3, Stream, gauss, gauss3, rng};
