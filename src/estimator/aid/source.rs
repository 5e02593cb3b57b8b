//! The one interface every aiding source implements (the shape of PX4 EKF2's
//! `aid_sources/`): what input it takes, its starting and continuing
//! conditions by name, the fusion itself (its measurement model through the
//! shared update routine, `Filter::fuse`), its status records and its reset.
//! The registry in `aid/mod.rs` runs them in registration order: the
//! estimator never lists them.

use nalgebra::Vector3;

use crate::estimator::earth::Geodetic;
use crate::estimator::filter::Filter;
use crate::estimator::options::EstimatorOptions;
use crate::estimator::update::{AidStatus, Outcome};
use crate::sample::{BaroSample, GpsSample, MagSample};

/// An input for the aiding sources: a sensor sample, or the IMU's window
/// after a prediction (what the pseudo-measurements take).
#[derive(Debug, Clone, Copy)]
pub enum AidInput<'a> {
    Gps(&'a GpsSample),
    Baro(&'a BaroSample),
    Mag(&'a MagSample),
    Quiet(&'a QuietWindow),
}

impl<'a> AidInput<'a> {
    /// The GPS fix, if this input is one.
    pub fn gps(&self) -> Option<&'a GpsSample> {
        match *self {
            AidInput::Gps(s) => Some(s),
            _ => None,
        }
    }

    /// The baro sample, if this input is one.
    pub fn baro(&self) -> Option<&'a BaroSample> {
        match *self {
            AidInput::Baro(s) => Some(s),
            _ => None,
        }
    }

    /// The magnetometer sample, if this input is one.
    pub fn mag(&self) -> Option<&'a MagSample> {
        match *self {
            AidInput::Mag(s) => Some(s),
            _ => None,
        }
    }

    /// The IMU window, if this input is one.
    pub fn quiet(&self) -> Option<&'a QuietWindow> {
        match *self {
            AidInput::Quiet(q) => Some(q),
            _ => None,
        }
    }

    /// The input's time, µs.
    pub fn time_us(&self) -> u64 {
        match self {
            AidInput::Gps(s) => s.time_us,
            AidInput::Baro(s) => s.time_us,
            AidInput::Mag(s) => s.time_us,
            AidInput::Quiet(q) => q.time_us,
        }
    }
}

/// The rest detector's window, judged, after the prediction to its end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuietWindow {
    pub time_us: u64,
    pub mean_gyro_radps: Vector3<f64>,
    pub mean_accel_mps2: Vector3<f64>,
    /// The IMU's rest test passed and nothing vetoed it.
    pub at_rest: bool,
    /// Not at rest, but dead reckoning with low dynamics and no banked turn
    /// (`estimator::rest::low_dynamics_without_gps`): a loose inclinometer.
    pub low_dynamics_without_gps: bool,
}

/// What the estimator knows at the input's time, and what the sources run
/// before this one did with it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AidContext {
    /// Initialized (aligned or air-started): the filter has a state to correct.
    pub initialized: bool,
    /// Known to fly (`estimator::airborne`).
    pub in_air: bool,
    /// GPS height is being fused: the baro bias is observable.
    pub gps_height_fused: bool,
    /// The zero-velocity update of this window, if one ran.
    pub zero_velocity: Option<Outcome>,
}

/// What a source's fusion asks of the estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AidEvent {
    /// A good GPS fix and no local origin yet: set it here.
    SetOrigin(Geodetic),
    /// A GPS fix was fused or rejected: the location moved.
    Located,
    /// A state was reset to the measurement (logged by the source);
    /// `jump`: the position jumped (ODOMETRY's reset counter moves).
    Reset { jump: bool },
}

pub trait AidSource {
    /// Built from the estimator's options (its own section, and any other
    /// it depends on).
    fn from_options(o: &EstimatorOptions) -> Self
    where
        Self: Sized;

    /// The name of its first status record.
    fn name(&self) -> &'static str {
        let mut name = "";
        self.statuses(&mut |st| {
            if name.is_empty() {
                name = st.name;
            }
        });
        name
    }

    /// Whether this input is one it fuses.
    fn takes(&self, input: &AidInput) -> bool;

    /// Bookkeeping on every input it takes, fusing or not (e.g. how long the
    /// GPS checks have passed). Default: none.
    fn observe(&mut self, _input: &AidInput, _ctx: &AidContext) {}

    /// May fusion begin with this input? (PX4 `starting_conditions_passing`.)
    fn starting_conditions_passing(&self, input: &AidInput, ctx: &AidContext) -> bool;

    /// May fusion go on with this input, once begun? (PX4
    /// `continuing_conditions_passing`.) By default the starting ones.
    fn continuing_conditions_passing(&self, input: &AidInput, ctx: &AidContext) -> bool {
        self.starting_conditions_passing(input, ctx)
    }

    /// Fuse this input (the conditions passed); returns what the estimator
    /// must do beyond the fusion, if anything. `ctx` may be updated for the
    /// sources that run after this one.
    fn fuse(
        &mut self,
        filter: &mut Filter,
        input: &AidInput,
        ctx: &mut AidContext,
    ) -> Option<AidEvent>;

    /// Its status records, in order.
    fn statuses(&self, f: &mut dyn FnMut(&AidStatus));

    /// An estimator reset: forget what depends on the old state and clock.
    fn reset(&mut self);
}

/// The IMU's own low-pass filter delays it by `imu.lag_ms`: the state
/// integrated up to a sample stamped `t` is the vehicle's at `t − lag`. A GPS
/// fix or field reading valid at `t_v` therefore matches the history entry
/// stamped `t_v + lag`: its delay, counted on the IMU's stamps, is
/// `delay − lag`. (The output is predicted forward by the lag instead:
/// `estimate::predicted`.)
pub fn lag_adjusted_delay_ms(delay_ms: f64, o: &EstimatorOptions) -> f64 {
    (delay_ms - o.imu.lag_ms).max(0.0)
}
