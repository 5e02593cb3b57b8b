//! mavnav: hybrid inertial navigation for a drone's companion computer.
//!
//! The modules form layers in the order data flows, each importing only
//! layers below it (`python3 ../shared/tools/layers.py src` checks):
//! - the MAVLink byte level: [`wire`] (frames, tlog files, the
//!   EKF_STATUS_REPORT parser, which sender is an autopilot), and the typed
//!   SI samples of [`sample`];
//! - frames → samples ([`decode`]), the time-ordered buffer ([`timeline`]),
//!   the estimator ([`estimator`], which knows nothing of MAVLink);
//! - what leaves mavnav: CSV files and the estimate's MAVLink messages
//!   ([`output`]); the configuration ([`config`]);
//! - [`pipeline`]: frame → decoder → timeline → ordered events, the one
//!   path shared by live runs and replay;
//! - the file commands ([`replay`], [`decode_command`], [`allan`]) and the
//!   transports ([`link`]: bytes in and out, below the live wing);
//! - the live wing ([`live`]: the loop, the autopilot-fusion monitor,
//!   timesync, stream requests, the sender, the status line);
//! - [`demo`] (the mock autopilot and the live loop on loopback) and
//!   [`cli`].
//!
//! Beside them: [`noise`] (noise terms from error figures) and [`fixture`]
//! (a synthetic stream for tests and benchmarks).

pub mod allan;
pub mod cli;
pub mod config;
pub mod decode;
pub mod decode_command;
pub mod demo;
pub mod estimator;
pub mod fixture;
pub mod link;
pub mod live;
pub mod noise;
pub mod output;
pub mod pipeline;
pub mod replay;
pub mod sample;
#[cfg(test)]
pub(crate) mod test_rng;
pub mod timeline;
pub mod validate;
pub mod wire;
