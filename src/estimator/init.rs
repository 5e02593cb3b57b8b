//! Initialisation: when to start (rest long enough, or an air start), the
//! coarse alignment from rest (notes §III: gyro bias at rest; the
//! inclinometer gives roll and pitch; the magnetometer gives heading), the
//! air start (tilt from the specific force, velocity and position from GPS,
//! heading from the magnetometer or the GPS course), and the initial
//! covariance both share.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use tracing::info;

use super::aid::AidSources;
use super::aid::gps::GpsAid;
use super::aid::mag::{heading_bias_sensitivity, mag_heading};
use super::earth::Geodetic;
use super::estimate::NavMode;
use super::filter::Filter;
use super::filter::surgery::reset_block_of;
use super::options::EstimatorOptions;
use super::origin::{self, OriginContext};
use super::rest::WindowStats;
use super::state::{ATT, BA, BBARO, BG, Cov, GPS_ERR, MAG_B, MAG_N, N, Nominal, POS, VEL};
use crate::sample::{GpsSample, ImuSample, MagSample};

/// The 1σ a start gives the attitude, velocity, position and gyro bias
/// (from the alignment at rest, or an air start's priors).
pub struct StartStd {
    pub tilt: f64,
    pub yaw: f64,
    pub vel: f64,
    pub pos: f64,
    pub gyro_bias: f64,
}

/// Initial 1σ of every state: the start's for attitude, velocity, position
/// and gyro bias; the configuration's for the rest (the turn-on
/// accelerometer bias by the 3σ rule, the initial baro-bias, magnetic and
/// GPS-error σ). The initial `P` is its square on the diagonal; the
/// observability analysis weighs states by it.
pub fn initial_std(o: &EstimatorOptions, start: &StartStd) -> [f64; N] {
    let mut sd = [0.0; N];
    let mut set = |first: usize, len: usize, v: f64| sd[first..first + len].fill(v);
    set(ATT, 2, start.tilt);
    set(ATT + 2, 1, start.yaw);
    set(VEL, 3, start.vel);
    set(POS, 3, start.pos);
    set(BG, 3, start.gyro_bias);
    set(BA, 3, o.imu.accel_turn_on_bias_max / 3.0);
    set(BBARO, 1, o.baro.initial_bias_std_m);
    set(MAG_N, 3, o.mag.initial_earth_field_std_gauss);
    set(MAG_B, 3, o.mag.initial_bias_std_gauss);
    set(GPS_ERR, 2, o.gps.correlated_error_std_m);
    set(GPS_ERR + 2, 1, o.gps.correlated_error_std_v_m);
    sd
}

fn initial_covariance(o: &EstimatorOptions, start: &StartStd) -> Cov {
    let mut p = Cov::zeros();
    for (i, s) in initial_std(o, start).iter().enumerate() {
        p[(i, i)] = s * s;
    }
    p
}

/// How the estimator starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StartKind {
    /// At rest for `align.min_rest_s`: coarse alignment.
    Rest,
    /// Never at rest for `align.air_start_after_s`: from this recent good
    /// fix, or (twice as long, no usable GPS) from the IMU and magnetometer.
    Air(Option<GpsSample>),
}

/// The clocks of the start decision.
#[derive(Debug, Clone, Copy, Default)]
pub struct StartClock {
    /// The first IMU sample since the last reset or gap, µs.
    pub first_imu_us: Option<u64>,
    /// Rest since, µs.
    rest_since_us: Option<u64>,
}

impl StartClock {
    pub fn clear(&mut self) {
        *self = StartClock::default();
    }

    /// Whether to start on this sample, and how.
    pub fn decide(
        &mut self,
        s: &ImuSample,
        at_rest: bool,
        last_gps: Option<GpsSample>,
        gps: &mut GpsAid,
        o: &EstimatorOptions,
    ) -> Option<StartKind> {
        if at_rest {
            let since = *self.rest_since_us.get_or_insert(s.time_us);
            let rested_s = s.time_us.saturating_sub(since) as f64 * 1e-6;
            return (rested_s >= o.align.min_rest_s).then_some(StartKind::Rest);
        }
        self.rest_since_us = None;
        let waited = s
            .time_us
            .saturating_sub(self.first_imu_us.unwrap_or(s.time_us)) as f64
            * 1e-6;
        if waited < o.align.air_start_after_s {
            return None;
        }
        if let Some(g) = last_gps
            && g.vel_valid
            && s.time_us.saturating_sub(g.time_us) < 500_000
            && gps.ready(&g)
        {
            Some(StartKind::Air(Some(g)))
        } else if waited >= 2.0 * o.align.air_start_after_s {
            // Never at rest and no usable GPS (a bench log handled by hand,
            // a GPS-less vehicle started in the air): attitude from the
            // accelerometer and magnetometer, velocity unknown.
            Some(StartKind::Air(None))
        } else {
            None
        }
    }
}

/// The heading's reference, carried from the start to the origin.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct HeadingRef {
    /// Declination used at alignment (to correct yaw when the location
    /// becomes known), rad.
    pub declination_used_rad: f64,
    /// Yaw σ right after coarse alignment: what the magnetometer can give at
    /// rest, limited by the hard-iron bias (see `correlate_heading_with_mag_states`).
    pub yaw_floor_std_rad: f64,
}

/// What a start saw besides the filter.
#[derive(Debug, Clone, Copy)]
pub struct StartInputs<'a> {
    pub last_mag: Option<MagSample>,
    pub last_baro_alt_m: Option<f64>,
    pub opts: &'a EstimatorOptions,
}

/// Roll and pitch from a specific force (level: `f = (0, 0, −g)`).
fn roll_pitch(f: &Vector3<f64>) -> (f64, f64) {
    (
        (-f.y).atan2(-f.z),
        f.x.atan2((f.y * f.y + f.z * f.z).sqrt()),
    )
}

/// What a start did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Started {
    /// Aligning (at rest), navigating (an air start from a fix) or dead reckoning.
    pub mode: NavMode,
    /// The origin was set at the fix (a jump to count).
    pub origin_set: bool,
    /// An air start the GPS says moves: the vehicle flies.
    pub moving: bool,
}

/// Start as `kind` says, at the IMU sample `s` (`stats`: the rest window).
pub fn start(
    kind: StartKind,
    filter: &mut Filter,
    aids: &mut AidSources,
    s: &ImuSample,
    stats: Option<&WindowStats>,
    inputs: StartInputs,
    heading: &mut HeadingRef,
) -> Started {
    match kind {
        StartKind::Rest => {
            let st = stats.expect("at rest implies a full window");
            coarse_align(filter, aids, st, s.time_us, inputs, heading);
            Started {
                mode: NavMode::Aligning,
                origin_set: false,
                moving: false,
            }
        }
        StartKind::Air(gps) => {
            let f_b = stats.map(|st| st.mean_accel).unwrap_or(s.accel_mps2);
            let a = air_start(filter, aids, &f_b, s.time_us, gps.as_ref(), inputs, heading);
            Started {
                mode: a.mode,
                origin_set: gps.is_some(),
                moving: a.moving,
            }
        }
    }
}

/// Coarse alignment from the rest window `stats`, at `time_us`: the filter
/// starts aligning.
fn coarse_align(
    filter: &mut Filter,
    aids: &AidSources,
    stats: &WindowStats,
    time_us: u64,
    inputs: StartInputs,
    heading: &mut HeadingRef,
) {
    let o = inputs.opts;
    let (roll, pitch) = roll_pitch(&stats.mean_accel);
    let declination = aids.mag.declination_rad();
    let (yaw, yaw_std) = match (o.mag.enabled, inputs.last_mag) {
        (true, Some(m)) => (
            mag_heading(&m.field_gauss, roll, pitch, declination),
            10f64.to_radians(),
        ),
        _ => (0.0, std::f64::consts::PI),
    };
    heading.declination_used_rad = declination;
    let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
    let mut x = *filter.x();
    x.q_nb = q;
    x.vel_ned_mps = Vector3::zeros();
    x.pos_ned_m = Vector3::zeros();
    x.gyro_bias_radps = stats.mean_gyro - q.inverse_transform_vector(filter.earth_rate_n());
    x.accel_bias_mps2 = Vector3::zeros();
    x.baro_bias_m = 0.0;
    init_mag_states(&mut x, aids, inputs.last_mag, &q);
    let gravity = filter.gravity_mps2();
    let tilt_std = (o.imu.accel_turn_on_bias_max / 3.0 / gravity).max(1f64.to_radians());
    let n = stats.n as f64;
    let bg_std = (stats.gyro_std / n.sqrt()).max(0.02 * o.imu.gyro_turn_on_bias_max / 3.0);
    let mut p = initial_covariance(
        o,
        &StartStd {
            tilt: tilt_std,
            yaw: yaw_std,
            vel: 0.05,
            pos: 1.0,
            gyro_bias: bg_std,
        },
    );
    if let Some(floor) =
        correlate_heading_with_mag_states(&mut p, &x, inputs.last_mag, roll, pitch, tilt_std, o)
    {
        heading.yaw_floor_std_rad = floor;
    }
    filter.initialize(x, p, time_us);
    info!(
        t_s = time_us as f64 * 1e-6,
        roll_deg = roll.to_degrees(),
        pitch_deg = pitch.to_degrees(),
        yaw_deg = yaw.to_degrees(),
        "coarse alignment from rest"
    );
}

/// What an air start did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirStart {
    /// Navigating (from a fix: the origin is set there) or dead reckoning.
    pub mode: NavMode,
    /// The GPS says it moves faster than `zupt.gps_speed_max_mps`.
    pub moving: bool,
}

/// Start in the air: tilt from the mean specific force `f_b` (assumes low
/// acceleration), heading from the magnetometer or else the GPS course,
/// velocity and position from GPS, all with wide uncertainties. With a fix,
/// the origin is set there (a jump for the caller to count).
fn air_start(
    filter: &mut Filter,
    aids: &mut AidSources,
    f_b: &Vector3<f64>,
    time_us: u64,
    gps: Option<&GpsSample>,
    inputs: StartInputs,
    heading: &mut HeadingRef,
) -> AirStart {
    let o = inputs.opts;
    let (roll, pitch) = roll_pitch(f_b);
    let (vel_n, vel_e) = gps
        .map(|g| (g.vel_n_mps, g.vel_e_mps))
        .unwrap_or((0.0, 0.0));
    let course = vel_e.atan2(vel_n);
    let speed = vel_n.hypot(vel_e);
    // The GPS velocity is in true NED: take the heading in it too (the
    // declination at the fix), not magnetic + a guess to be turned later.
    if let Some(g) = gps {
        aids.mag.locate(g.lat_deg, g.lon_deg, g.alt_msl_m);
    }
    let declination = aids.mag.declination_rad();
    let yaw_from_mag = o.mag.enabled && inputs.last_mag.is_some();
    let (yaw, yaw_std) = match (o.mag.enabled, inputs.last_mag) {
        (true, Some(m)) => (
            mag_heading(&m.field_gauss, roll, pitch, declination),
            15f64.to_radians(),
        ),
        _ if speed > 3.0 => (course, 30f64.to_radians()),
        _ => (0.0, std::f64::consts::PI),
    };
    heading.declination_used_rad = declination;
    let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
    let mut x = *filter.x();
    x.q_nb = q;
    x.vel_ned_mps = Vector3::new(vel_n, vel_e, 0.0);
    x.pos_ned_m = Vector3::zeros();
    x.gyro_bias_radps = Vector3::zeros();
    x.accel_bias_mps2 = Vector3::zeros();
    init_mag_states(&mut x, aids, inputs.last_mag, &q);
    let tilt_std = o.align.air_start_tilt_std_deg.to_radians();
    let bg_std = o.imu.gyro_turn_on_bias_max / 3.0;
    let (sh, svel) = match gps {
        Some(g) => {
            let (sh, _, svel) = aids.gps.sigmas(g);
            (sh, svel.max(1.0))
        }
        None => (10.0, 2.0),
    };
    let mut p = initial_covariance(
        o,
        &StartStd {
            tilt: tilt_std,
            yaw: yaw_std,
            vel: svel,
            pos: sh,
            gyro_bias: bg_std,
        },
    );
    // Unless `vel` is known to be ground speed, a climb may be in it (the
    // vertical velocity is not known yet): the horizontal speed is then
    // anywhere in 0..|s|, so σ_NE ≥ |s|.
    if gps.is_some() && aids.gps.speed_meaning.p_3d() > 0.0 && speed > svel {
        reset_block_of(&mut p, VEL, 2, speed * speed);
    }
    if yaw_from_mag
        && let Some(floor) =
            correlate_heading_with_mag_states(&mut p, &x, inputs.last_mag, roll, pitch, tilt_std, o)
    {
        heading.yaw_floor_std_rad = floor;
    }
    filter.initialize(x, p, time_us);
    // Perhaps just lifting off (a vehicle armed and spinning): treat the
    // start height as the ground for the baro's ground effect.
    filter.set_ground_here(time_us);
    let mode = if let Some(g) = gps {
        origin::set_origin(
            filter,
            aids,
            Geodetic::from_deg(g.lat_deg, g.lon_deg, g.alt_msl_m),
            g,
            OriginContext {
                last_baro_alt_m: inputs.last_baro_alt_m,
                mag_seen: inputs.last_mag.is_some(),
            },
            &mut heading.declination_used_rad,
            o,
        );
        NavMode::Navigating
    } else {
        NavMode::DeadReckoning
    };
    info!(
        t_s = time_us as f64 * 1e-6,
        roll_deg = roll.to_degrees(),
        pitch_deg = pitch.to_degrees(),
        yaw_deg = yaw.to_degrees(),
        "air start (no rest seen): initialized from GPS velocity and the magnetometer"
    );
    // No rest seen and GPS says it moves: flying until something says
    // it is down. (Without GPS it may be a bench log picked up by hand.)
    AirStart {
        mode,
        moving: speed > o.zupt.gps_speed_max_mps,
    }
}

/// A heading from the magnetometer, taken with zero bias, is wrong by the
/// bias it ignored and the error of the field model's declination:
/// `δψ = J_b δb_m + J_n δm_n` (`J_b` from [`heading_bias_sensitivity`],
/// `J_n` the declination gradient of `m_n`). Give `P` that structure —
/// `P_ψψ = J_b P_b J_bᵀ + J_n P_n J_nᵀ + σ_w² + (σ_tilt tan I)²`,
/// `P_ψb = J_b P_b`, `P_ψn = J_n P_n` — so that the later field
/// measurements, which carry the same bias, are not counted as
/// independent heading information (with a 0.02 G bias σ across a
/// 0.24 G horizontal field the heading is known to ≈ 5°, not better).
/// Returns the yaw σ it gives (the floor alignment waits for), if any.
fn correlate_heading_with_mag_states(
    p: &mut Cov,
    x: &Nominal,
    last_mag: Option<MagSample>,
    roll: f64,
    pitch: f64,
    tilt_std: f64,
    o: &EstimatorOptions,
) -> Option<f64> {
    let m = last_mag?;
    let o = &o.mag;
    let j_b = heading_bias_sensitivity(&m.field_gauss, roll, pitch);
    let n = x.mag_earth_ned_gauss;
    let h2 = (n.x * n.x + n.y * n.y).max(1e-12);
    let j_n = Vector3::new(-n.y, n.x, 0.0) / h2;
    let var_b = o.initial_bias_std_gauss.powi(2);
    let var_n = o.initial_earth_field_std_gauss.powi(2);
    let level = Rotation3::from_euler_angles(roll, pitch, 0.0) * m.field_gauss;
    let tan_incl = level.z.abs() / level.xy().norm().max(1e-6);
    let var_w = (o.noise_gauss.powi(2) * h2.recip()).min(1.0);
    let var_yaw = j_b.norm_squared() * var_b
        + j_n.norm_squared() * var_n
        + var_w
        + (tilt_std * tan_incl).powi(2);
    let z = ATT + 2;
    for i in 0..N {
        p[(z, i)] = 0.0;
        p[(i, z)] = 0.0;
    }
    p[(z, z)] = var_yaw.min(std::f64::consts::PI.powi(2));
    for k in 0..3 {
        p[(z, MAG_B + k)] = j_b[k] * var_b;
        p[(MAG_B + k, z)] = j_b[k] * var_b;
        p[(z, MAG_N + k)] = j_n[k] * var_n;
        p[(MAG_N + k, z)] = j_n[k] * var_n;
    }
    Some(p[(z, z)].sqrt())
}

/// The magnetic states at a start: no body bias; the earth field from the
/// model, or else the measured field rotated to NED.
fn init_mag_states(
    x: &mut Nominal,
    aids: &AidSources,
    last_mag: Option<MagSample>,
    q: &UnitQuaternion<f64>,
) {
    x.mag_bias_body_gauss = Vector3::zeros();
    x.mag_earth_ned_gauss = match (&aids.mag.model, last_mag) {
        (Some(m), _) => m.ned_gauss,
        (None, Some(m)) => q * m.field_gauss,
        (None, None) => Vector3::zeros(),
    };
}
