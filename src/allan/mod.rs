//! Noise identification from a static recording: the overlapping Allan
//! deviation per axis, streamed in bounded memory ([`oadev`]), the static and
//! sampling checks ([`intake`]), the fit of white noise, bias instability and
//! rate random walk ([`fit`]) and the writers — CSV, SVG plot, `[imu]` config
//! section, JSON ([`report`], [`plot`]). Method and recording how-to:
//! `docs/allan.md`.
//!
//! Entry points (in `analyzer`): [`run_allan`] over any iterator of samples
//! (the decoder's output), or [`AllanAnalyzer`] to push samples one by one.
//! The shared vocabulary: the sensor and its channels (`sensor`), options,
//! limits, errors and the report (`analysis`); this file only re-exports.
//!
//! Why not the `allan` crate (0.4): it computes the overlapping estimator
//! correctly and streams (it is our cross-check in the tests), but it has no
//! octave spacing (one `SingleTau` instance per octave means one ring buffer
//! and one integrator per octave and channel, ~2× the memory), it does not
//! expose the number of terms behind each point (which the fit's degrees of
//! freedom need), and its phase accumulator runs on the raw values (gravity
//! on an accelerometer axis costs digits over hours).

mod analysis;
mod analyzer;
pub mod fit;
pub mod from_tlog;
pub mod intake;
pub mod oadev;
pub mod plot;
pub mod report;
mod sensor;

pub use analysis::{
    AllanError, AllanOptions, AllanReport, DEFAULT_MAX_TAU_S, MIN_SPANS_PER_TAU, MIN_TAU_REACHED_S,
};
pub use analyzer::{AllanAnalyzer, run_allan};
pub use fit::{ChannelFit, Term};
pub use intake::{MotionEvent, MotionLimits, TimingStats};
pub use oadev::{AdevPoint, OverlappingAdev};
pub use sensor::{AllanSensor, Group};
