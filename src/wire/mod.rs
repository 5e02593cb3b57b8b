//! The MAVLink byte level, at the bottom of the crate: bytes → CRC-checked
//! frames ([`frame`]), recorded files of them ([`tlog`]), the one message
//! outside the common dialect that is read from its bytes
//! ([`ekf_status`]), and which sender is an autopilot ([`heartbeat`]).
//! Nothing here knows samples, the estimator or the live loop.

pub mod ekf_status;
pub mod frame;
pub mod heartbeat;
pub mod tlog;
