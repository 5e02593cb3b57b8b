//! The navigation mode's transitions: fine alignment ends when the attitude
//! σ is small enough (or the vehicle moves first); navigating and dead
//! reckoning follow whether GPS is being fused.

use tracing::{info, warn};

use super::estimate::NavMode;
use super::filter::Filter;
use super::options::EstimatorOptions;

/// The fine alignment in progress.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Alignment {
    /// When it began, µs.
    pub started_us: Option<u64>,
    /// The yaw σ the magnetometer can give at rest (`init::HeadingRef`).
    pub yaw_floor_std_rad: f64,
}

/// The mode after the IMU sample at `time_us` (`gps_ok`: GPS fused within
/// `gps.timeout_s`).
pub fn next_mode(
    mode: NavMode,
    time_us: u64,
    at_rest: bool,
    gps_ok: bool,
    filter: &Filter,
    alignment: Alignment,
    o: &EstimatorOptions,
) -> NavMode {
    match mode {
        NavMode::Aligning => {
            let started = alignment.started_us.unwrap_or(time_us);
            let elapsed = time_us.saturating_sub(started) as f64 * 1e-6;
            let std = filter.att_std_rpy(&filter.x().q_nb);
            let tilt_ok = std.x.max(std.y) <= o.align.tilt_std_deg.to_radians();
            // At rest the heading comes from the magnetometer at once, as
            // good as the hard-iron bias allows; waiting cannot improve it.
            let yaw_limit = o
                .align
                .yaw_std_deg
                .to_radians()
                .max(1.01 * alignment.yaw_floor_std_rad);
            let yaw_ok = std.z <= yaw_limit || !o.mag.enabled;
            let done = elapsed >= o.align.min_fine_s && tilt_ok && yaw_ok;
            if !done && at_rest {
                return mode;
            }
            if done {
                info!(
                    t_s = time_us as f64 * 1e-6,
                    tilt_std_deg = std.x.max(std.y).to_degrees(),
                    yaw_std_deg = std.z.to_degrees(),
                    "aligned"
                );
            } else {
                warn!(
                    t_s = time_us as f64 * 1e-6,
                    "motion before fine alignment completed"
                );
            }
            if gps_ok {
                NavMode::Navigating
            } else {
                NavMode::DeadReckoning
            }
        }
        NavMode::Navigating if !gps_ok => {
            info!(t_s = time_us as f64 * 1e-6, "GPS not fused: dead reckoning");
            NavMode::DeadReckoning
        }
        NavMode::DeadReckoning if gps_ok => {
            info!(t_s = time_us as f64 * 1e-6, "GPS fused: navigating");
            NavMode::Navigating
        }
        _ => mode,
    }
}
