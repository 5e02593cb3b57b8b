//! mavnav: hybrid inertial navigation for a drone's companion computer.
//!
//! Data flows one way through the modules:
//! bytes (`link`, `tlog`) → MAVLink frames (`frame`) → typed SI samples
//! (`decode`, [`sample`]) → time-ordered buffer (`timeline`) → estimator
//! (`estimator`, which knows nothing of MAVLink) → estimate → outgoing MAVLink
//! or CSV (`output`). `pipeline` is the one path shared by live runs and replay.

pub mod allan;
pub mod cli;
pub mod config;
pub mod decode;
pub mod demo;
pub mod estimator;
pub mod fixture;
pub mod frame;
pub mod fusion;
pub mod link;
pub mod live;
pub mod noise;
pub mod output;
pub mod pipeline;
pub mod replay;
pub mod sample;
pub mod status_line;
#[cfg(test)]
pub(crate) mod test_rng;
pub mod timeline;
pub mod timesync;
pub mod tlog;
pub mod validate;
