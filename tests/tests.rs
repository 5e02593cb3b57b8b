//! The one integration-test binary (one link step): every topic is a module.

mod accuracy;
mod allan;
mod alloc;
mod common;
mod decode;
mod estimator;
mod link;
mod loopback;
mod pipeline;
mod real_data;
mod rest;
mod tlog;
