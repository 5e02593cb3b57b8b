//! Drives `fusion-nav` 0.1 (15-state ESKF, f32) from mavnav samples, the way
//! its README and GUIDE prescribe: a static IMU window (with the magnetometer
//! and barometer readings that arrived inside it) initializes it, `predict`
//! runs on every IMU sample, each GNSS fix is fused at its time of validity
//! (arrival − receiver delay), the barometer as altitude, the magnetometer as
//! heading. Its state is converted into mavnav's [`Estimate`] so both are
//! written by the same CSV writer.
//!
//! The setup is taken from mavnav's own options wherever fusion-nav has the
//! same figure (GPS delay, quality checks, σ floors, baro noise, mag noise,
//! mag fusion rate); see [`FusionSetup::from_mavnav`].

use std::collections::VecDeque;

use fusion_nav::prelude::*;
use mavnav::estimator::aid::baro::pressure_altitude_m;
use mavnav::estimator::earth::{Geodetic as MavGeodetic, LocalFrame, normal_gravity_mps2};
use mavnav::estimator::{Estimate, EstimatorOptions, NavMode};
use mavnav::sample::{BaroSample, GpsSample, ImuSample as MavImu, MagSample, Sample};
use nalgebra::{Quaternion, SMatrix, UnitQuaternion, Vector3};

/// Vertical σ given to the GNSS velocity's down axis, which GPS_RAW_INT does not
/// carry (fused as 0 with this σ, so it informs nothing; m/s).
const UNMEASURED_VD_SIGMA_MPS: f32 = 100.0;
/// Upper bound on any GNSS σ (fusion-nav's README uses 100 m).
const MAX_SIGMA: f32 = 100.0;
/// How often the not-yet-initialized driver tests its window for stillness, IMU samples.
const WINDOW_CHECK_EVERY: u32 = 10;

/// Which IMU noise figures fusion-nav runs with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImuFigures {
    /// mavnav's `[imu]` densities, bias walks and turn-on bias σ (max/3).
    Mavnav,
    /// fusion-nav's `ImuNoise::default()` / `Initialization::default()`: its own
    /// tuning, ten times PX4's white noise on purpose (vibration, coning).
    Own,
}

/// Everything the driver sets; printed in the report.
#[derive(Debug, Clone)]
pub struct FusionSetup {
    pub config: Config,
    pub gps_delay_s: f64,
    pub gps_min_fix_type: u8,
    pub gps_min_satellites: u8,
    pub gps_max_h_acc_m: f64,
    pub gps_good_time_s: f64,
    pub gps_default_h_acc_m: f64,
    pub gps_default_v_acc_m: f64,
    pub gps_default_vel_acc_mps: f64,
    pub gps_min_pos_std_m: f32,
    pub gps_min_vel_std_mps: f32,
    pub baro_noise_m: f32,
    pub mag_noise_gauss: f64,
    pub mag_period_us: u64,
    /// Start coarse (in motion) when no static window came within this long of the first IMU sample.
    pub patience_s: f64,
}

impl FusionSetup {
    /// fusion-nav's defaults (its IMU densities are its own tuned figures, see
    /// `ImuNoise::default`), with mavnav's figures where fusion-nav has the same
    /// knob, and gravity at the flight's first usable fix (mavnav computes it there too).
    pub fn from_mavnav(
        opts: &EstimatorOptions,
        first_fix: Option<&GpsSample>,
        imu: ImuFigures,
    ) -> FusionSetup {
        let (lat_deg, alt_m) = first_fix.map_or(
            (opts.filter.default_lat_deg, opts.filter.default_alt_m),
            |g| (g.lat_deg, g.alt_msl_m),
        );
        let mut config = Config {
            gravity: normal_gravity_mps2(lat_deg.to_radians(), alt_m) as f32,
            ..Config::default()
        };
        if imu == ImuFigures::Mavnav {
            let i = &opts.imu;
            config.imu = ImuNoise {
                gyro_white: i.gyro_noise_density as f32,
                accel_white: i.accel_noise_density as f32,
                gyro_bias_walk: i.gyro_bias_random_walk as f32,
                accel_bias_walk: i.accel_bias_random_walk as f32,
            };
            config.init.sigma_gyro_bias =
                RadiansPerSecond::from_rad_per_s((i.gyro_turn_on_bias_max / 3.0) as f32);
            config.init.sigma_accel_bias =
                MetersPerSecond2::from_m_per_s2((i.accel_turn_on_bias_max / 3.0) as f32);
        }
        FusionSetup {
            config,
            gps_delay_s: opts.gps.delay_ms * 1e-3,
            gps_min_fix_type: opts.gps.min_fix_type,
            gps_min_satellites: opts.gps.min_satellites,
            gps_max_h_acc_m: opts.gps.max_h_acc_m,
            gps_good_time_s: opts.gps.good_time_s,
            gps_default_h_acc_m: opts.gps.default_h_acc_m,
            gps_default_v_acc_m: opts.gps.default_v_acc_m,
            gps_default_vel_acc_mps: opts.gps.default_vel_acc_mps,
            gps_min_pos_std_m: opts.gps.min_pos_std_m as f32,
            gps_min_vel_std_mps: opts.gps.min_vel_std_mps as f32,
            baro_noise_m: opts.baro.noise_m as f32,
            mag_noise_gauss: opts.mag.noise_gauss,
            mag_period_us: (1e6 / opts.mag.fuse_rate_hz.max(0.1)) as u64,
            patience_s: 20.0,
        }
    }

    /// Whether a fix passes the same receiver checks mavnav applies (fusion-nav
    /// leaves them to the application: "hand it one that passed").
    fn usable(&self, g: &GpsSample) -> bool {
        g.fix_type >= self.gps_min_fix_type
            && g.satellites.is_none_or(|n| n >= self.gps_min_satellites)
            && g.h_acc_m.is_none_or(|h| h <= self.gps_max_h_acc_m)
            && g.lat_deg.is_finite()
            && g.lon_deg.is_finite()
            && (g.lat_deg != 0.0 || g.lon_deg != 0.0)
    }
}

/// Outcome counts per source, for the summary.
#[derive(Debug, Clone, Copy, Default)]
pub struct Counts {
    pub accepted: u64,
    pub rejected: u64,
    pub reset: u64,
    pub refused: u64,
}

impl Counts {
    fn add(&mut self, f: Fusion) {
        match f {
            Fusion::Accepted { .. } => self.accepted += 1,
            Fusion::Rejected { .. } => self.rejected += 1,
            Fusion::Reset => self.reset += 1,
            _ => self.refused += 1,
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
pub struct FusionStats {
    pub imu_samples: u64,
    pub not_propagated: u64,
    pub initialized_at_us: Option<u64>,
    pub static_start: bool,
    pub gnss_horizontal: Counts,
    pub gnss_height: Counts,
    pub gnss_velocity: Counts,
    pub baro: Counts,
    pub mag: Counts,
}

pub struct FusionNav {
    setup: FusionSetup,
    eskf: Eskf,
    initialized: bool,
    window: VecDeque<StaticSample>,
    window_capacity: usize,
    /// Nominal IMU period, µs: the interval a first sample, or one after a gap, stands for.
    nominal_period_us: u64,
    since_check: u32,
    first_imu_us: Option<u64>,
    last_imu_us: Option<u64>,
    pending_mag: Option<MagField<Body>>,
    pending_baro: Option<Altitude>,
    last_mag_fused_us: Option<u64>,
    gps_good_since_us: Option<u64>,
    frame: Option<(Geodetic, LocalFrame)>,
    reset_counter: u8,
    last_gyro_radps: Vector3<f64>,
    pub stats: FusionStats,
}

impl FusionNav {
    /// `imu_rate_hz` sizes the initialization window (no allocation after this).
    pub fn new(setup: FusionSetup, imu_rate_hz: f64) -> anyhow::Result<FusionNav> {
        let eskf = Eskf::new(setup.config)
            .map_err(|e| anyhow::anyhow!("fusion-nav refused its config: {e:?}"))?;
        let span = f64::from(setup.config.init.min_duration.as_secs());
        let window_capacity = ((span * imu_rate_hz * 1.2).ceil() as usize).max(8);
        Ok(FusionNav {
            setup,
            eskf,
            initialized: false,
            window: VecDeque::with_capacity(window_capacity + 1),
            window_capacity,
            nominal_period_us: (1e6 / imu_rate_hz.max(1.0)) as u64,
            since_check: 0,
            first_imu_us: None,
            last_imu_us: None,
            pending_mag: None,
            pending_baro: None,
            last_mag_fused_us: None,
            gps_good_since_us: None,
            frame: None,
            reset_counter: 0,
            last_gyro_radps: Vector3::zeros(),
            stats: FusionStats::default(),
        })
    }

    pub fn setup(&self) -> &FusionSetup {
        &self.setup
    }

    /// One sample in; an estimate out for every IMU sample once initialized.
    pub fn process(&mut self, s: &Sample) -> Option<Estimate> {
        match s {
            Sample::Imu(imu) => return self.imu(imu),
            Sample::Gps(g) => self.gps(g),
            Sample::Baro(b) => self.baro(b),
            Sample::Mag(m) => self.mag(m),
            // fusion-nav has no notion of rest from the autopilot's state.
            Sample::Vehicle(_) => {}
        }
        None
    }

    fn imu(&mut self, s: &MavImu) -> Option<Estimate> {
        self.stats.imu_samples += 1;
        let first = *self.first_imu_us.get_or_insert(s.time_us);
        let dt_us = match self.last_imu_us {
            Some(last) if s.time_us <= last => {
                self.stats.not_propagated += 1;
                return None;
            }
            Some(last) => s.time_us - last,
            None => 0,
        };
        self.last_imu_us = Some(s.time_us);
        self.last_gyro_radps = s.gyro_radps;
        let max_us = (self.setup.config.max_predict_dt.as_secs() * 1e6) as u64;
        // The interval each reading stands for; a first sample or a gap stands for
        // one nominal step (the gap itself is `predict`'s to coast across).
        let interval_us = if dt_us == 0 || dt_us > max_us {
            self.nominal_period_us.min(max_us)
        } else {
            dt_us
        };
        let imu = fusion_nav::ImuSample::from_rates(
            Timestamp::from_micros(s.time_us),
            AngularRate::body(
                s.gyro_radps.x as f32,
                s.gyro_radps.y as f32,
                s.gyro_radps.z as f32,
            ),
            Acceleration::body(
                s.accel_mps2.x as f32,
                s.accel_mps2.y as f32,
                s.accel_mps2.z as f32,
            ),
            Seconds::from_secs(interval_us as f32 * 1e-6),
        );
        if !self.initialized {
            return self.initialize_with(imu, s.time_us - first);
        }
        if !self.eskf.predict(imu).is_propagated() {
            self.stats.not_propagated += 1;
        }
        Some(self.estimate(s.time_us))
    }

    /// The start policy of fusion-nav's replay example, simplified: slide a window
    /// of the latest `Initialization::min_duration`, start as soon as fusion-nav
    /// calls it static, or coarse after `patience_s` without one.
    fn initialize_with(&mut self, imu: fusion_nav::ImuSample, waited_us: u64) -> Option<Estimate> {
        let sample = StaticSample {
            imu,
            mag: self.pending_mag.take(),
            baro: self.pending_baro.take(),
            ..StaticSample::default()
        };
        if self.window.len() == self.window_capacity {
            self.window.pop_front();
        }
        self.window.push_back(sample);
        self.since_check += 1;
        if self.since_check < WINDOW_CHECK_EVERY {
            return None;
        }
        self.since_check = 0;
        let mut window = StaticWindow::new();
        if window.try_extend(self.window.iter().copied()).is_err() {
            // A refused sample (non-finite): start the window over.
            self.window.clear();
            return None;
        }
        if !window.is_long_enough(self.eskf.config()) {
            return None;
        }
        let patient = waited_us as f64 * 1e-6 < self.setup.patience_s;
        match self.eskf.alignment_of(&window) {
            Ok(a) if a.is_static() || !patient => {}
            _ => return None,
        }
        match self.eskf.initialize(&window) {
            Ok(a) => {
                self.initialized = true;
                self.stats.static_start = a.is_static();
                self.stats.initialized_at_us = Some(imu.time.as_micros());
                Some(self.estimate(imu.time.as_micros()))
            }
            Err(_) => None,
        }
    }

    fn gps(&mut self, g: &GpsSample) {
        if !self.setup.usable(g) {
            self.gps_good_since_us = None;
            return;
        }
        let since = *self.gps_good_since_us.get_or_insert(g.time_us);
        if !self.initialized
            || (g.time_us.saturating_sub(since) as f64) * 1e-6 < self.setup.gps_good_time_s
        {
            return;
        }
        let su = &self.setup;
        let taken =
            Timestamp::from_micros(g.time_us).before(Seconds::from_secs(su.gps_delay_s as f32));
        let h = g.h_acc_m.unwrap_or(su.gps_default_h_acc_m) as f32;
        let v = g.v_acc_m.unwrap_or(su.gps_default_v_acc_m) as f32;
        let noise = PositionNoise::clamped(
            h,
            v,
            SigmaBounds::new(su.gps_min_pos_std_m, MAX_SIGMA),
            SigmaBounds::new(su.gps_min_pos_std_m, MAX_SIGMA),
        );
        let fix = Geodetic::from_degrees(g.lat_deg, g.lon_deg, g.alt_msl_m);
        let out = self
            .eskf
            .fuse_gnss_geodetic(taken, fix, noise, Position::zero());
        self.stats.gnss_horizontal.add(out.horizontal);
        self.stats.gnss_height.add(out.height);
        if g.vel_valid {
            let s = (g.vel_acc_mps.unwrap_or(su.gps_default_vel_acc_mps) as f32)
                .clamp(su.gps_min_vel_std_mps, MAX_SIGMA);
            let noise = VelocityNoise::horizontal_vertical(s, UNMEASURED_VD_SIGMA_MPS);
            let vel = Velocity::ned(g.vel_n_mps as f32, g.vel_e_mps as f32, 0.0);
            let out = self
                .eskf
                .fuse_gnss_velocity(taken, vel, noise, Position::zero());
            self.stats.gnss_velocity.add(out);
        }
    }

    fn baro(&mut self, b: &BaroSample) {
        let alt = Altitude::from_meters(pressure_altitude_m(b.pressure_pa) as f32);
        if !self.initialized {
            self.pending_baro = Some(alt);
            return;
        }
        let out = self.eskf.fuse_baro_altitude(
            Timestamp::from_micros(b.time_us),
            alt,
            AltitudeNoise::from_sigma(self.setup.baro_noise_m),
        );
        self.stats.baro.add(out);
    }

    fn mag(&mut self, m: &MagSample) {
        let f = m.field_gauss;
        let field = MagField::body(f.x as f32, f.y as f32, f.z as f32);
        if !self.initialized {
            self.pending_mag = Some(field);
            return;
        }
        if self
            .last_mag_fused_us
            .is_some_and(|t| m.time_us < t + self.setup.mag_period_us)
        {
            return;
        }
        // Heading σ from mavnav's per-axis field σ: σ_ψ = σ_B / |B_h|, with the
        // field levelled by the current tilt (yaw does not change |B_h|).
        let q = self.q_nb();
        let (roll, pitch, _) = q.euler_angles();
        let levelled = UnitQuaternion::from_euler_angles(roll, pitch, 0.0) * f;
        let b_h = levelled.xy().norm();
        if b_h < 1e-3 {
            return;
        }
        self.last_mag_fused_us = Some(m.time_us);
        let sigma = (self.setup.mag_noise_gauss / b_h) as f32;
        let out = self.eskf.fuse_mag_heading(
            Timestamp::from_micros(m.time_us),
            field,
            HeadingNoise::from_sigma(sigma),
        );
        self.stats.mag.add(out);
    }

    fn q_nb(&self) -> UnitQuaternion<f64> {
        let q = self.eskf.state().attitude.body_to_ned();
        UnitQuaternion::from_quaternion(Quaternion::new(
            f64::from(q.w),
            f64::from(q.x),
            f64::from(q.y),
            f64::from(q.z),
        ))
    }

    /// fusion-nav's state as mavnav's `Estimate` (f32 → f64; covariance
    /// reordered to mavnav's (δθ NED, δv, δp)).
    fn estimate(&mut self, time_us: u64) -> Estimate {
        let state = self.eskf.state();
        let q_nb = self.q_nb();
        let r_nb = q_nb.to_rotation_matrix().into_inner();
        if let Some(origin) = self.eskf.origin() {
            let o = origin.geodetic();
            if self.frame.as_ref().is_none_or(|(g, _)| *g != o) {
                if self.frame.is_some() {
                    self.reset_counter = self.reset_counter.wrapping_add(1);
                }
                let frame = LocalFrame::new(MavGeodetic::from_deg(
                    o.latitude_deg(),
                    o.longitude_deg(),
                    o.height(),
                ));
                self.frame = Some((o, frame));
            }
        }
        let v3 = |a: [f32; 3]| Vector3::new(f64::from(a[0]), f64::from(a[1]), f64::from(a[2]));
        let p = self.eskf.covariance().to_rows();
        // fusion-nav order: δp 0..3, δv 3..6, δθ body 6..9; mavnav's: δθ NED, δv, δp.
        const ORDER: [usize; 9] = [6, 7, 8, 3, 4, 5, 0, 1, 2];
        let reordered = SMatrix::<f64, 9, 9>::from_fn(|i, j| f64::from(p[ORDER[i]][ORDER[j]]));
        let mut a = SMatrix::<f64, 9, 9>::identity();
        a.fixed_view_mut::<3, 3>(0, 0).copy_from(&r_nb);
        let cov = a * reordered * a.transpose();
        let std = |i: usize| f64::from(p[i][i]).max(0.0).sqrt();
        let att = self.eskf.attitude_variance();
        let (_, _, yaw) = q_nb.euler_angles();
        let (c, s) = (yaw.cos(), yaw.sin());
        // Roll is about the horizontal forward axis (cos ψ, sin ψ), pitch about the
        // horizontal right axis (−sin ψ, cos ψ); north–east cross terms neglected.
        let (vn, ve) = (f64::from(att.tilt_north), f64::from(att.tilt_east));
        let att_std = Vector3::new(
            (c * c * vn + s * s * ve).sqrt(),
            (s * s * vn + c * c * ve).sqrt(),
            f64::from(att.heading).sqrt(),
        );
        let pos = v3(state.position.to_array());
        let gyro_bias = v3(state.gyro_bias.to_array());
        let mode = match state.status {
            Status::Aligning => NavMode::Aligning,
            Status::DeadReckoning => NavMode::DeadReckoning,
            Status::Healthy | Status::Degraded => NavMode::Navigating,
        };
        Estimate {
            time_us,
            mode,
            q_nb,
            vel_ned_mps: v3(state.velocity.to_array()),
            pos_ned_m: self.frame.as_ref().map(|_| pos),
            pos_rel_start_ned_m: pos,
            frame: self.frame.as_ref().map(|(_, f)| *f),
            gyro_bias_radps: gyro_bias,
            gyro_bias_std_radps: Vector3::repeat(f64::NAN),
            accel_bias_mps2: v3(state.accel_bias.to_array()),
            angular_rate_body_radps: self.last_gyro_radps - gyro_bias,
            pos_std_ned_m: Vector3::new(std(0), std(1), std(2)),
            vel_std_ned_mps: Vector3::new(std(3), std(4), std(5)),
            att_std_rpy_rad: att_std,
            cov_att_vel_pos: cov,
            reset_counter: self.reset_counter,
            at_rest: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavnav::config::Config as MavConfig;

    /// A level vehicle at rest: IMU at 200 Hz, baro and mag at 10 Hz, a 5 Hz GPS fix.
    fn at_rest(seconds: u64) -> Vec<Sample> {
        let mut out = Vec::new();
        for i in 1..=seconds * 200 {
            let t = i * 5_000;
            out.push(Sample::Imu(MavImu {
                time_us: t,
                accel_mps2: Vector3::new(0.0, 0.0, -9.7958),
                gyro_radps: Vector3::zeros(),
                temperature_c: None,
            }));
            if i % 20 == 0 {
                out.push(Sample::Baro(BaroSample {
                    time_us: t,
                    pressure_pa: 94_500.0 + if i % 40 == 0 { 1.0 } else { -1.0 },
                    temperature_c: None,
                }));
                out.push(Sample::Mag(MagSample {
                    time_us: t,
                    field_gauss: Vector3::new(0.24, 0.0, -0.5),
                }));
            }
            if i % 40 == 0 {
                out.push(Sample::Gps(GpsSample {
                    time_us: t,
                    lat_deg: -35.363261,
                    lon_deg: 149.1652299,
                    alt_msl_m: 584.09,
                    vel_n_mps: 0.0,
                    vel_e_mps: 0.0,
                    vel_valid: true,
                    h_acc_m: Some(0.8),
                    v_acc_m: Some(0.8),
                    vel_acc_mps: Some(0.1),
                    fix_type: 3,
                    satellites: Some(10),
                }));
            }
        }
        out
    }

    #[test]
    fn starts_static_and_stays_level_and_at_the_fix() {
        let opts = MavConfig::embedded_default().estimator_options();
        let samples = at_rest(8);
        let setup = FusionSetup::from_mavnav(&opts, None, ImuFigures::Own);
        let mut f = FusionNav::new(setup, 200.0).expect("valid config");
        let estimates: Vec<Estimate> = samples.iter().filter_map(|s| f.process(s)).collect();
        assert!(f.stats.static_start, "{:?}", f.stats);
        let t0 = f.stats.initialized_at_us.expect("initialized");
        assert!(
            (2_000_000..=2_200_000).contains(&t0),
            "initialized at {t0} µs"
        );
        let last = estimates.last().expect("estimates");
        let (roll, pitch, _) = last.euler_rad();
        assert!(roll.abs() < 0.01 && pitch.abs() < 0.01, "{roll} {pitch}");
        assert!(f.stats.gnss_horizontal.accepted > 0, "{:?}", f.stats);
        let (lat, lon, _) = last.lat_lon_alt().expect("origin placed by the fix");
        assert!((lat + 35.363261).abs() < 1e-5 && (lon - 149.1652299).abs() < 1e-5);
        assert!(last.vel_ned_mps.norm() < 0.1, "{}", last.vel_ned_mps);
        assert!(last.pos_std_ned_m.x > 0.0 && last.att_std_rpy_rad.z > 0.0);
    }

    #[test]
    fn refuses_unusable_fixes_like_mavnav() {
        let opts = MavConfig::embedded_default().estimator_options();
        let su = FusionSetup::from_mavnav(&opts, None, ImuFigures::Mavnav);
        let Sample::Gps(good) = at_rest(1)
            .into_iter()
            .find(|s| matches!(s, Sample::Gps(_)))
            .unwrap()
        else {
            unreachable!()
        };
        assert!(su.usable(&good));
        assert!(!su.usable(&GpsSample {
            fix_type: 2,
            ..good
        }));
        assert!(!su.usable(&GpsSample {
            satellites: Some(4),
            ..good
        }));
        assert!(!su.usable(&GpsSample {
            lat_deg: 0.0,
            lon_deg: 0.0,
            ..good
        }));
        assert!(!su.usable(&GpsSample {
            h_acc_m: Some(9.0),
            ..good
        }));
    }
}
