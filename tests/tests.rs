//! The one integration-test binary (one link step): every topic is a module.

mod allan;
mod alloc;
mod common;
mod accuracy;
mod decode;
mod estimator;
mod link;
mod loopback;
mod pipeline;
mod real_data;
mod tlog;
