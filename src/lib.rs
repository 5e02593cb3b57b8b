//! mavnav: hybrid inertial navigation for a drone's companion computer.
//!
//! Data flows one way through the modules:
//! bytes (`link`, `tlog`) → MAVLink frames (`frame`) → typed SI samples
//! (`decode`, [`sample`]) → time-ordered buffer (`timeline`) → estimator
//! (`estimator`, which knows nothing of MAVLink) → estimate → outgoing MAVLink
//! or CSV (`output`).

pub mod allan;
pub mod config;
pub mod noise;
pub mod sample;
