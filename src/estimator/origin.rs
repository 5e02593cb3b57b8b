//! The local origin: set at the first good GPS fix, then moved to the
//! autopilot's own origin (GPS_GLOBAL_ORIGIN) when it says one, so that the
//! ODOMETRY positions are in the autopilot's frame (a restarted mavnav, or
//! one that saw another first fix, lands in the same frame); without one,
//! moved to the vehicle on long flights (re-anchoring). Each changes the
//! navigation frame, through the filter's frame surgery (`filter::surgery`).

use nalgebra::{Rotation3, Vector3};
use tracing::info;

use super::aid::AidSources;
use super::earth::{Geodetic, LocalFrame};
use super::filter::Filter;
use super::options::EstimatorOptions;
use super::state::POS;
use crate::sample::GpsSample;

/// What the origin is set from, besides the fix.
#[derive(Debug, Clone, Copy)]
pub struct OriginContext {
    /// The latest baro altitude (ISA, m): the baro bias is set so that baro
    /// and GPS agree.
    pub last_baro_alt_m: Option<f64>,
    /// A magnetometer sample has been seen (the heading came from it).
    pub mag_seen: bool,
}

/// The first good fix sets the local origin: position re-referenced to it
/// (keeping the motion since the fix's time of validity), the barometer
/// bias set so that baro and GPS agree, gravity and the magnetic model
/// evaluated there, and the heading corrected for the difference between
/// the declination used at alignment (`declination_used_rad`, updated) and
/// the real one. The caller counts the jump.
pub fn set_origin(
    filter: &mut Filter,
    aids: &mut AidSources,
    fix: Geodetic,
    g: &GpsSample,
    ctx: OriginContext,
    declination_used_rad: &mut f64,
    o: &EstimatorOptions,
) {
    let t_valid = aids.gps.validity_us(g);
    let past = filter.state_at(t_valid).pos_ned_m;
    filter.shift_origin(&-past);
    let (sh, sv, _) = aids.gps.sigmas(g);
    filter.reset_block(POS, 2, sh * sh);
    filter.reset_block(POS + 2, 1, sv * sv);
    filter.reset_gps_error(
        o.gps.correlated_error_std_m.powi(2),
        o.gps.correlated_error_std_v_m.powi(2),
    );
    filter.set_frame(LocalFrame::new(fix), fix.alt_m);
    let bias_m = match ctx.last_baro_alt_m {
        Some(h) => h - (fix.alt_m - filter.x().pos_ned_m.z),
        None => 0.0,
    };
    filter.reset_baro_bias(bias_m, o.baro.initial_bias_std_m.powi(2));
    filter.set_location(fix.lat_rad, fix.alt_m);
    aids.mag.locate(g.lat_deg, g.lon_deg, g.alt_msl_m);
    let new_decl = aids.mag.declination_rad();
    let d_decl = new_decl - *declination_used_rad;
    if o.mag.enabled && ctx.mag_seen && d_decl.abs() > 1e-6 {
        // The heading was magnetic + the declination guessed at
        // alignment: turn the whole navigation frame (state and P) by
        // the difference.
        let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), d_decl);
        filter.rotate_nav_frame(&rz, &Vector3::zeros());
    }
    *declination_used_rad = new_decl;
    if let Some(m) = aids.mag.model {
        filter.reset_earth_field(m.ned_gauss, o.mag.initial_earth_field_std_gauss.powi(2));
    }
    info!(
        lat_deg = g.lat_deg,
        lon_deg = g.lon_deg,
        alt_m = g.alt_msl_m,
        declination_deg = new_decl.to_degrees(),
        "local origin set at the first good GPS fix"
    );
}

/// After a fused or rejected fix: gravity and earth rate at the new
/// location, and, beyond `filter.reanchor_distance_m` from the origin, the
/// origin moved to the vehicle — unless the frame is the autopilot's
/// (`autopilot_frame`), which stays put as the autopilot's does. True when
/// it moved (a jump to count).
pub fn follow_location(filter: &mut Filter, o: &EstimatorOptions, autopilot_frame: bool) -> bool {
    let Some(frame) = filter.frame() else {
        return false;
    };
    let here = frame.to_geodetic(&filter.x().pos_ned_m);
    filter.set_location(here.lat_rad, here.alt_m);
    let far = o.filter.reanchor_distance_m;
    if !autopilot_frame && far > 0.0 && filter.x().pos_ned_m.xy().norm() > far {
        reanchor(filter, frame, here);
        return true;
    }
    false
}

/// Move the local origin to the autopilot's `origin` when the frame is set
/// and anchored elsewhere (by more than a millimetre). The same surgery as
/// re-anchoring, about the new origin: latitude, longitude and altitude of
/// everything are kept, the local position jumps by where the old origin
/// lies in the new frame. True when it moved (a jump to count).
pub fn adopt_autopilot_origin(filter: &mut Filter, origin: Geodetic) -> bool {
    let Some(old) = filter.frame() else {
        return false;
    };
    let p0 = old.to_ned(&origin);
    if p0.norm() < 1e-3 {
        return false;
    }
    move_frame(filter, old, origin, &p0);
    info!(
        lat_deg = origin.lat_rad.to_degrees(),
        lon_deg = origin.lon_rad.to_degrees(),
        alt_m = origin.alt_m,
        shift_n_m = -p0.x,
        shift_e_m = -p0.y,
        shift_d_m = -p0.z,
        "local origin moved to the autopilot's (GPS_GLOBAL_ORIGIN): positions are in its frame"
    );
    true
}

/// Move the local origin to the vehicle (`here`), so that the frame's
/// axes stay the local NED ones on long flights. Every NED-resolved
/// quantity is rotated by `C = R_en,new R_en,oldᵀ` — attitude, velocity,
/// earth field, GPS error, the history — position becomes relative to
/// the new origin, and `P ← T P Tᵀ` with `T` = C on those blocks. The
/// local position jumps, so the reset counter moves (ODOMETRY consumers
/// see a position reset); latitude/longitude are continuous.
fn reanchor(filter: &mut Filter, old: LocalFrame, here: Geodetic) {
    let p0 = filter.x().pos_ned_m;
    move_frame(filter, old, here, &p0);
    filter.set_location(here.lat_rad, here.alt_m);
    info!(
        lat_deg = here.lat_rad.to_degrees(),
        lon_deg = here.lon_rad.to_degrees(),
        "local origin moved to the vehicle (re-anchored)"
    );
}

/// The frame surgery of both moves: the local frame from `old` to one
/// anchored at `origin`, which lies at `p0` in the old frame (every
/// NED-resolved quantity rotated by `C = R_en,new R_en,oldᵀ`, positions
/// made relative to the new origin, `P ← T P Tᵀ`).
fn move_frame(filter: &mut Filter, old: LocalFrame, origin: Geodetic, p0: &Vector3<f64>) {
    let new = LocalFrame::new(origin);
    let c = Rotation3::from_matrix_unchecked(old.rot_to(&new));
    filter.rotate_nav_frame(&c, p0);
    filter.set_frame(new, origin.alt_m);
}
