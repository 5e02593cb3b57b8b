//! Aiding sources, one file each (as PX4 EKF2's `aid_sources/`). Each
//! implements [`AidSource`]: a *control* part (the input it takes, its
//! starting and continuing conditions, its reset) and a *measurement model*
//! — pure functions named after what they return (`*_measurement`, the
//! innovation and the Jacobian `H`). All of them fuse through
//! `Filter::fuse`, the one shared update routine.
//!
//! The registry below is the only list of them: adding a source is its
//! file, one line in `aid_sources!` and its config section. They run in
//! registration order on every input; a source later in the list sees what
//! those before it did with the same input (`AidContext`).

pub mod baro;
pub mod gps;
pub mod gps_speed;
pub mod mag;
pub mod source;
pub mod tilt;
pub mod window;
pub mod zero_rate;
pub mod zero_velocity;

pub use source::{AidContext, AidEvent, AidInput, AidSource, QuietWindow};

use crate::estimator::filter::Filter;
use crate::estimator::options::EstimatorOptions;
use crate::estimator::update::AidStatus;

/// The most sources the registry holds (its activity flags are an array).
const MAX_SOURCES: usize = 16;
/// The most events the sources' fusions of one input return.
pub const MAX_EVENTS: usize = 4;

macro_rules! aid_sources {
    ($($field:ident: $ty:ty),* $(,)?) => {
        /// Every aiding source, in the order they run.
        #[derive(Debug, Clone)]
        pub struct AidSources {
            $(pub $field: $ty,)*
            /// Fusing (started and not stopped), per source in order.
            active: [bool; MAX_SOURCES],
        }

        impl AidSources {
            pub fn new(o: &EstimatorOptions) -> AidSources {
                AidSources {
                    $($field: <$ty as AidSource>::from_options(o),)*
                    active: [false; MAX_SOURCES],
                }
            }

            /// Each source, with its index in the registration order.
            fn for_each_mut(&mut self, mut f: impl FnMut(usize, &mut dyn AidSource)) {
                let mut i = 0;
                $(
                    f(i, &mut self.$field);
                    i += 1;
                )*
                debug_assert!(i <= MAX_SOURCES);
            }

            fn for_each(&self, mut f: impl FnMut(&dyn AidSource)) {
                $(f(&self.$field);)*
            }
        }
    };
}

aid_sources! {
    gps: gps::GpsAid,
    baro: baro::BaroAid,
    mag: mag::MagAid,
    zero_velocity: zero_velocity::ZeroVelocityAid,
    zero_rate: zero_rate::ZeroRateAid,
    tilt: tilt::TiltAid,
}

/// How many status records the sources keep (gps: position and velocity;
/// mag: 3-D and heading; one each for the others).
pub const STATUS_COUNT: usize = 8;

impl AidSources {
    /// Give `input` to every source that takes it, in registration order:
    /// each one fuses while its starting (then continuing) conditions pass.
    /// Returns, in order, what their fusions ask of the estimator beyond a
    /// plain fusion (whose outcome is in the sources' status records).
    pub fn run(
        &mut self,
        filter: &mut Filter,
        input: &AidInput,
        ctx: &mut AidContext,
    ) -> [Option<AidEvent>; MAX_EVENTS] {
        let mut events = [None; MAX_EVENTS];
        let mut n = 0;
        let mut on_event = |e: AidEvent| {
            debug_assert!(n < MAX_EVENTS, "at most {MAX_EVENTS} events per input");
            if let Some(slot) = events.get_mut(n) {
                *slot = Some(e);
            }
            n += 1;
        };
        let mut active = self.active;
        self.for_each_mut(|i, src| {
            if !src.takes(input) {
                return;
            }
            src.observe(input, ctx);
            let passing = if active[i] {
                src.continuing_conditions_passing(input, ctx)
            } else {
                src.starting_conditions_passing(input, ctx)
            };
            active[i] = passing;
            if passing && let Some(event) = src.fuse(filter, input, ctx) {
                on_event(event);
            }
        });
        self.active = active;
        events
    }

    /// Every status record, in registration order.
    pub fn statuses(&self) -> [AidStatus; STATUS_COUNT] {
        let mut out = [AidStatus::default(); STATUS_COUNT];
        let mut n = 0;
        self.for_each(|src| {
            src.statuses(&mut |st| {
                if let Some(slot) = out.get_mut(n) {
                    *slot = *st;
                }
                n += 1;
            })
        });
        debug_assert_eq!(
            n, STATUS_COUNT,
            "STATUS_COUNT is the sum of the sources' records"
        );
        out
    }

    /// An estimator reset: every source forgets the old state and clock.
    pub fn reset(&mut self) {
        self.for_each_mut(|_, src| src.reset());
        self.active = [false; MAX_SOURCES];
    }
}

#[cfg(test)]
pub(crate) mod jacobian_check {
    //! Finite-difference check of a measurement Jacobian: perturb the nominal
    //! state by `±ε eᵢ` through the same injection the filter uses, and
    //! compare the central difference of the prediction `h(x)` with `H`'s column.
    use nalgebra::{SMatrix, SVector};

    use crate::estimator::state::{ErrVec, N, Nominal};

    pub fn check<const M: usize>(
        x: &Nominal,
        h_of: impl Fn(&Nominal) -> SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        tol: f64,
    ) {
        let eps = 1e-6;
        for i in 0..N {
            let mut plus = *x;
            let mut minus = *x;
            let mut d = ErrVec::zeros();
            d[i] = eps;
            plus.inject(&d);
            d[i] = -eps;
            minus.inject(&d);
            let col = (h_of(&plus) - h_of(&minus)) / (2.0 * eps);
            for r in 0..M {
                let err = (col[r] - h[(r, i)]).abs();
                assert!(
                    err < tol * (1.0 + h[(r, i)].abs()),
                    "H[{r},{i}] = {} but finite difference gives {}",
                    h[(r, i)],
                    col[r]
                );
            }
        }
    }

    /// An IMU sample at rest, level (200 Hz streams in these tests).
    pub fn imu_at_rest(time_us: u64) -> crate::sample::Sample {
        crate::sample::Sample::Imu(crate::sample::ImuSample {
            time_us,
            accel_mps2: nalgebra::Vector3::new(0.0, 0.0, -9.81),
            gyro_radps: nalgebra::Vector3::zeros(),
            temperature_c: None,
        })
    }

    /// A nominal state with every component non-trivial.
    pub fn generic_state() -> Nominal {
        use nalgebra::{UnitQuaternion, Vector3};
        Nominal {
            q_nb: UnitQuaternion::from_euler_angles(0.3, -0.2, 2.1),
            vel_ned_mps: Vector3::new(3.0, -1.0, 0.5),
            pos_ned_m: Vector3::new(10.0, 20.0, -30.0),
            gyro_bias_radps: Vector3::new(0.01, -0.02, 0.005),
            accel_bias_mps2: Vector3::new(0.1, 0.05, -0.1),
            baro_bias_m: 1.5,
            mag_earth_ned_gauss: Vector3::new(0.21, 0.01, 0.43),
            mag_bias_body_gauss: Vector3::new(0.02, -0.01, 0.03),
            gps_err_ned_m: Vector3::new(0.3, -0.4, 0.8),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_status_count_is_what_the_sources_keep() {
        let o = crate::config::Config::embedded_default().estimator_options();
        let aids = AidSources::new(&o);
        let mut n = 0;
        aids.for_each(|src| src.statuses(&mut |_| n += 1));
        assert_eq!(n, STATUS_COUNT);
        let names: Vec<_> = aids.statuses().iter().map(|s| s.name).collect();
        assert_eq!(
            names,
            [
                "gps_pos",
                "gps_vel",
                "baro",
                "mag_3d",
                "mag_heading",
                "zero_velocity",
                "zero_rate",
                "tilt"
            ]
        );
    }
}
