//! The filter: nominal state, covariance and state history, behind the
//! operations the rest of the estimator needs — predict over an IMU interval,
//! fuse a measurement (through the shared routine in `update`), and the
//! covariance surgery of resets and frame changes (`surgery`, as OpenVINS
//! keeps it in `state/StateHelper`). Its fields are private: aiding sources
//! and the estimator's phases read the state through accessors and change it
//! only through these operations.

pub mod kalman;
pub mod surgery;

pub use kalman::Filter;
