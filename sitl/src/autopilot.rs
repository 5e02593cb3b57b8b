//! The mock autopilot: advances the simulation one IMU sample at a time
//! (truth → sensors → faults), streams what a PX4 or an ArduPilot would send
//! for it, and answers what the companion sends (commands, TIMESYNC,
//! estimates). It knows nothing of sockets or files: frames go to a sink as
//! `(send time in scenario seconds, bytes)`, incoming datagrams come in the same way.

use std::collections::{BTreeMap, VecDeque};

use mavlink::Message;
use mavlink::dialects::common::{MavAutopilot, MavCmd, MavMessage, MavResult};
use nalgebra::Vector3;

use crate::flavour::Flavour;
use crate::faults::{Fault, sensor_faults_at};
use crate::geodesy::Geodetic;
use crate::live_score::{EstimateScorer, Rms, TruthPoint};
use crate::scenario::Scenario;
use crate::sensors::baro::{self, BaroModel, BaroReading};
use crate::sensors::gps::{GpsFix, GpsModel};
use crate::sensors::imu::{ImuModel, ImuReading};
use crate::sensors::mag::{MagModel, earth_field_ned_gauss};
use crate::sensors::onboard::OnboardModel;
use crate::sensors::{Stream, rng};
use crate::streams::{StreamTable, id};
use crate::timesync::Px4Timesync;
use crate::truth::{TruthModel, TruthState};
use crate::vehicle_state::VehicleState;
use crate::wire::{
    COMPONENT_ID, FrameWriter, Received, RxStats, SYSTEM_ID, ardupilot, common, parse_datagram, px4,
};

/// What one simulation step was, for the truth log.
#[derive(Debug, Clone, Copy)]
pub struct TickInfo {
    /// Scenario time, s.
    pub t_s: f64,
    /// Autopilot boot clock, µs (restarts from 0 at a reboot).
    pub boot_us: u64,
    /// The truth.
    pub truth: TruthState,
    /// True gyro bias of IMU 1, body rad/s.
    pub gyro_bias_radps: Vector3<f64>,
    /// True accelerometer bias of IMU 1, body m/s².
    pub accel_bias_mps2: Vector3<f64>,
    /// Whether the autopilot is up (not rebooting).
    pub up: bool,
}

/// Counters of the autopilot's side of the conversation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AutopilotStats {
    /// Frames sent by message name.
    pub sent_by_name: BTreeMap<&'static str, u64>,
    /// Frames sent.
    pub frames_sent: u64,
    /// Bytes sent.
    pub bytes_sent: u64,
    /// What arrived.
    pub rx: RxStats,
    /// SET_MESSAGE_INTERVAL accepted.
    pub intervals_accepted: u64,
    /// SET_MESSAGE_INTERVAL denied (unknown message, bad parameters).
    pub intervals_denied: u64,
    /// Other commands answered UNSUPPORTED.
    pub commands_unsupported: u64,
    /// TIMESYNC requests answered.
    pub timesync_answered: u64,
    /// Companion HEARTBEATs.
    pub companion_heartbeats: u64,
    /// Messages ignored because the autopilot was rebooting.
    pub ignored_while_rebooting: u64,
    /// Reboots so far.
    pub reboots: u64,
    /// IMU samples with a clipped accelerometer.
    pub imu_clipped: u64,
    /// IMU samples not sent (dropout).
    pub imu_dropped: u64,
    /// |PX4 vision timestamp − estimate time_usec|: what PX4's TIMESYNC mapping
    /// (or arrival stamping before convergence) makes of our stamps, ms.
    pub px4_stamp_error_ms: Rms,
}

/// Has the autopilot's EKF taken up the companion's estimate? Accepted
/// estimates with no gap beyond the rules' timeout, for long enough.
#[derive(Debug, Clone, Copy, Default)]
struct ExtNav {
    /// Boot time of the first accepted estimate of the current run, µs.
    since_us: Option<u64>,
    /// Boot time of the last accepted one, µs.
    last_us: u64,
    /// ArduPilot: "EKF3 IMUn is using external nav data" sent for this run.
    announced: bool,
}

impl ExtNav {
    /// Accepted estimates this long without a gap start fusion, µs.
    const START_US: u64 = 1_000_000;

    fn accepted(&mut self, now_us: u64, timeout_us: u64) {
        if self.since_us.is_none() || now_us.saturating_sub(self.last_us) > timeout_us {
            self.since_us = Some(now_us);
            self.announced = false;
        }
        self.last_us = now_us;
    }

    /// Fused at `now_us` (data fresh and flowing for `START_US`).
    fn fused(&self, now_us: u64, timeout_us: u64) -> bool {
        self.since_us.is_some_and(|s| {
            now_us.saturating_sub(self.last_us) <= timeout_us
                && self.last_us.saturating_sub(s) >= Self::START_US
        })
    }
}

/// The simulated vehicle and its autopilot.
pub struct Autopilot {
    flavour: Flavour,
    sc: Scenario,
    truth: TruthModel,
    origin: Geodetic,
    imu1: ImuModel,
    imu2: ImuModel,
    mag: MagModel,
    baro: BaroModel,
    gps: GpsModel,
    onboard: OnboardModel,
    rate_hz: f64,
    k: u64,
    n_ticks: u64,
    next_mag_t: f64,
    next_baro_t: f64,
    next_gps_t: f64,
    pending_gps: VecDeque<(f64, GpsFix)>,
    last_mag: Vector3<f64>,
    last_baro: BaroReading,
    mag_new: bool,
    baro_new: bool,
    streams: StreamTable,
    writer: FrameWriter,
    timesync: Px4Timesync,
    boot_start_t: f64,
    boot_offset_s: f64,
    up_at_t: f64,
    reboots: Vec<(f64, f64)>,
    next_reboot: usize,
    scorer: EstimateScorer,
    stats: AutopilotStats,
    buf: Vec<u8>,
    rx_buf: Vec<Received>,
    vehicle: VehicleState,
    ext_nav: ExtNav,
    /// PX4 MAV_ODOM_LP: the last accepted ODOMETRY, stamped as PX4 would, not yet echoed.
    echo: Option<mavlink::dialects::common::ODOMETRY_DATA>,
}

const EPS: f64 = 1e-9;

impl Autopilot {
    /// Build the simulation of `sc` as `flavour`.
    pub fn new(sc: &Scenario, flavour: Flavour) -> anyhow::Result<Autopilot> {
        let truth = TruthModel::new(sc)?;
        let rate = sc.imu_rate_hz(flavour);
        let earth = earth_field_ned_gauss(sc)?;
        let mut reboots: Vec<(f64, f64)> = sc
            .faults
            .iter()
            .filter_map(|f| match *f {
                Fault::Reboot { at_s, down_s } => Some((at_s, down_s)),
                _ => None,
            })
            .collect();
        reboots.sort_by(|a, b| a.0.total_cmp(&b.0));
        let n_ticks = (sc.duration_s() * rate).floor() as u64 + 1;
        Ok(Autopilot {
            flavour,
            origin: truth.origin(),
            imu1: ImuModel::new(&sc.imu, rate, rng(sc.seed, Stream::Imu1)),
            imu2: ImuModel::new(&sc.imu, rate, rng(sc.seed, Stream::Imu2)),
            mag: MagModel::new(&sc.mag, earth, rng(sc.seed, Stream::Mag)),
            baro: BaroModel::new(&sc.baro, rng(sc.seed, Stream::Baro)),
            gps: GpsModel::new(&sc.gps, rng(sc.seed, Stream::Gps)),
            onboard: OnboardModel::new(&sc.onboard, rng(sc.seed, Stream::Onboard)),
            truth,
            rate_hz: rate,
            k: 0,
            n_ticks,
            next_mag_t: 0.0,
            next_baro_t: 0.0,
            next_gps_t: 0.0,
            pending_gps: VecDeque::new(),
            last_mag: Vector3::zeros(),
            last_baro: BaroReading {
                pressure_pa: 101_325.0,
                temperature_c: 15.0,
            },
            mag_new: false,
            baro_new: false,
            streams: StreamTable::new(flavour, sc),
            writer: FrameWriter::default(),
            timesync: Px4Timesync::default(),
            boot_start_t: 0.0,
            boot_offset_s: sc.location.boot_time_at_start_s,
            up_at_t: 0.0,
            reboots,
            next_reboot: 0,
            scorer: EstimateScorer::new(30.0, rate),
            stats: AutopilotStats::default(),
            buf: Vec::with_capacity(300),
            rx_buf: Vec::new(),
            vehicle: VehicleState::new(sc, flavour),
            ext_nav: ExtNav::default(),
            echo: None,
            sc: sc.clone(),
        })
    }

    /// The flavour simulated.
    pub fn flavour(&self) -> Flavour {
        self.flavour
    }

    /// IMU sample rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    /// Scenario time of the next step, s (`None` when the scenario is over).
    pub fn next_tick_s(&self) -> Option<f64> {
        (self.k < self.n_ticks).then(|| self.k as f64 / self.rate_hz)
    }

    /// Steps in the whole scenario.
    pub fn n_ticks(&self) -> u64 {
        self.n_ticks
    }

    /// Autopilot boot clock at scenario time `t_s`, µs.
    pub fn boot_us_at(&self, t_s: f64) -> u64 {
        (((t_s - self.boot_start_t) + self.boot_offset_s).max(0.0) * 1e6).round() as u64
    }

    /// UNIX time at scenario time `t_s`, µs.
    pub fn unix_us_at(&self, t_s: f64) -> u64 {
        self.sc.location.start_unix_s * 1_000_000 + (t_s.max(0.0) * 1e6).round() as u64
    }

    /// Whether the autopilot is up at `t_s`.
    pub fn is_up(&self, t_s: f64) -> bool {
        t_s + EPS >= self.up_at_t
    }

    /// Counters so far.
    pub fn stats(&self) -> &AutopilotStats {
        &self.stats
    }

    /// PX4 TIMESYNC filter state.
    pub fn timesync(&self) -> &Px4Timesync {
        &self.timesync
    }

    /// Live estimate scoring.
    pub fn scorer(&self) -> &EstimateScorer {
        &self.scorer
    }

    /// Keep the covariance diagonal of every ODOMETRY received (tests).
    pub fn record_covariance(&mut self, on: bool) {
        self.scorer.record_covariance(on);
    }

    fn send(&mut self, msg: &MavMessage, t_s: f64, out: &mut impl FnMut(f64, &[u8])) {
        self.buf.clear();
        self.writer.encode_into(msg, &mut self.buf);
        *self
            .stats
            .sent_by_name
            .entry(msg.message_name())
            .or_default() += 1;
        self.stats.frames_sent += 1;
        self.stats.bytes_sent += self.buf.len() as u64;
        out(t_s, &self.buf);
    }

    /// Advance one IMU sample; frames go to `out`. `None` when the scenario is over.
    pub fn step(&mut self, out: &mut impl FnMut(f64, &[u8])) -> Option<TickInfo> {
        if self.k >= self.n_ticks {
            return None;
        }
        let t = self.k as f64 / self.rate_hz;
        self.k += 1;
        let dt = 1.0 / self.rate_hz;
        if let Some(&(at, down)) = self.reboots.get(self.next_reboot)
            && t + EPS >= at
        {
            self.next_reboot += 1;
            self.boot_start_t = at;
            self.boot_offset_s = 0.0;
            self.up_at_t = at + down;
            self.streams.reset();
            self.writer.reset();
            self.timesync.reset();
            self.scorer.reboot();
            self.ext_nav = ExtNav::default();
            self.echo = None;
            self.mag_new = false;
            self.baro_new = false;
            self.stats.reboots += 1;
        }
        let boot_us = self.boot_us_at(t);
        let truth = self.truth.at(t);
        let faults = sensor_faults_at(&self.sc.faults, t);
        let (gyro_bias, accel_bias) = (self.imu1.gyro_bias_radps, self.imu1.accel_bias_mps2);
        let imu1 = self.imu1.sample(
            &truth.omega_ib_b_radps,
            &truth.specific_force_b_mps2,
            faults.accel_clip_mps2,
        );
        let imu2 = self.imu2.sample(
            &truth.omega_ib_b_radps,
            &truth.specific_force_b_mps2,
            faults.accel_clip_mps2,
        );
        if imu1.clipped {
            self.stats.imu_clipped += 1;
        }
        let mut new_baro = false;
        if t + EPS >= self.next_mag_t {
            // Keep the sensor's own cadence; a sensor faster than the IMU runs once per step.
            self.next_mag_t = (self.next_mag_t + 1.0 / self.sc.mag.rate_hz).max(t + EPS);
            self.last_mag = self
                .mag
                .sample(&truth.q_nb, &Vector3::from(faults.mag_disturbance_gauss));
            self.mag_new = true;
        }
        if t + EPS >= self.next_baro_t {
            // Keep the sensor's own cadence; a sensor faster than the IMU runs once per step.
            self.next_baro_t = (self.next_baro_t + 1.0 / self.sc.baro.rate_hz).max(t + EPS);
            let rotors_on = self.sc.vehicle == "multicopter" && self.vehicle.rotors_on(t);
            let ground_effect = if rotors_on {
                baro::ground_effect_m(
                    truth.geo.height_m - self.sc.location.alt_m,
                    self.sc.baro.ground_effect_m,
                    self.sc.baro.ground_effect_height_m,
                )
            } else {
                0.0
            };
            self.last_baro = self.baro.sample(
                truth.geo.height_m,
                ground_effect + faults.baro_offset_m,
                1.0 / self.sc.baro.rate_hz,
                faults.baro_spikes,
            );
            self.baro_new = true;
            new_baro = true;
        }
        if t + EPS >= self.next_gps_t {
            // Keep the sensor's own cadence; a sensor faster than the IMU runs once per step.
            self.next_gps_t = (self.next_gps_t + 1.0 / self.sc.gps.rate_hz).max(t + EPS);
            let fix = self.gps.fix(
                &truth,
                &self.origin,
                faults.gps_outage,
                &Vector3::from(faults.gps_offset_ned_m),
            );
            self.pending_gps.push_back((t + self.gps.latency_s(), fix));
        }
        let onboard = self.onboard.estimate(&truth, dt);
        self.scorer.push_truth(TruthPoint {
            boot_us,
            pos_ned_m: truth.pos_ned_m,
            vel_ned_mps: truth.vel_ned_mps,
            q_nb: truth.q_nb,
        });
        let up = self.is_up(t);
        let mut gps_arrived = None;
        while self.pending_gps.front().is_some_and(|(a, _)| *a <= t + EPS) {
            gps_arrived = self.pending_gps.pop_front().map(|(_, f)| f);
        }
        if up {
            let imu_tol = (0.5e6 / self.rate_hz) as u64;
            if faults.imu_dropout {
                self.stats.imu_dropped += 1;
            } else {
                self.send_imu(t, boot_us, imu_tol, &imu1, &imu2, out);
            }
            if new_baro
                && self.streams.due(
                    id::SCALED_PRESSURE,
                    boot_us,
                    (0.5e6 / self.sc.baro.rate_hz) as u64,
                )
            {
                let m = common::scaled_pressure(boot_us, &self.last_baro);
                self.send(&m, t, out);
            }
            if let Some(fix) = gps_arrived
                && self.streams.due(
                    id::GPS_RAW_INT,
                    boot_us,
                    (0.5e6 / self.sc.gps.rate_hz) as u64,
                )
            {
                let stamp = match self.flavour {
                    // PX4 stamps the fix when its driver receives it (boot clock).
                    Flavour::Px4 => boot_us,
                    // ArduPilot sends AP_GPS::time_epoch_usec(): the fix's GPS
                    // epoch extrapolated to now, as UNIX µs. The receiver's
                    // latency sits before the stamp, as with PX4.
                    Flavour::ArduPilot => self.unix_us_at(t),
                };
                let m = common::gps_raw_int(stamp, &fix, self.sc.gps.speed_3d);
                self.send(&m, t, out);
            }
            self.send_periodic(t, boot_us, imu_tol, &onboard, out);
            self.send_ekf_status(t, boot_us, imu_tol, faults.gps_outage, &onboard, out);
        }
        Some(TickInfo {
            t_s: t,
            boot_us,
            truth,
            gyro_bias_radps: gyro_bias,
            accel_bias_mps2: accel_bias,
            up,
        })
    }

    fn send_imu(
        &mut self,
        t: f64,
        boot_us: u64,
        tol: u64,
        imu1: &ImuReading,
        imu2: &ImuReading,
        out: &mut impl FnMut(f64, &[u8]),
    ) {
        if self.streams.due(id::HIGHRES_IMU, boot_us, tol) {
            let m = px4::highres_imu(
                boot_us,
                imu1,
                &self.last_mag,
                &self.last_baro,
                self.mag_new,
                self.baro_new,
            );
            self.mag_new = false;
            self.baro_new = false;
            self.send(&m, t, out);
        }
        if self.streams.due(id::SCALED_IMU, boot_us, tol) {
            let m = ardupilot::scaled_imu(boot_us, imu1, &self.last_mag);
            self.send(&m, t, out);
        }
        if self.streams.due(id::RAW_IMU, boot_us, tol) {
            let m = ardupilot::raw_imu(boot_us, imu1, &self.last_mag);
            self.send(&m, t, out);
        }
        if self.streams.due(id::SCALED_IMU2, boot_us, tol) {
            let m = ardupilot::scaled_imu2(boot_us, imu2, &self.last_mag);
            self.send(&m, t, out);
        }
    }

    fn send_periodic(
        &mut self,
        t: f64,
        boot_us: u64,
        tol: u64,
        onboard: &crate::sensors::onboard::OnboardEstimate,
        out: &mut impl FnMut(f64, &[u8]),
    ) {
        if self.streams.due(id::HEARTBEAT, boot_us, tol) {
            let ap = match self.flavour {
                Flavour::Px4 => MavAutopilot::MAV_AUTOPILOT_PX4,
                Flavour::ArduPilot => MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            };
            let booting = boot_us < 1_000_000;
            let m = common::heartbeat(
                ap,
                self.sc.vehicle == "fixed_wing",
                self.vehicle.armed_flag(t),
                booting,
            );
            self.send(&m, t, out);
        }
        if self.vehicle.sends_landed_state()
            && self.streams.due(id::EXTENDED_SYS_STATE, boot_us, tol)
        {
            let m = common::extended_sys_state(self.vehicle.landed_state(t));
            self.send(&m, t, out);
        }
        if self.streams.due(id::SYSTEM_TIME, boot_us, tol) {
            let m = common::system_time(self.unix_us_at(t), boot_us);
            self.send(&m, t, out);
        }
        if self.streams.due(id::ATTITUDE, boot_us, tol) {
            let m = common::attitude(boot_us, onboard);
            self.send(&m, t, out);
        }
        if self.streams.due(id::ATTITUDE_QUATERNION, boot_us, tol) {
            let m = common::attitude_quaternion(boot_us, onboard);
            self.send(&m, t, out);
        }
        if self.streams.due(id::LOCAL_POSITION_NED, boot_us, tol) {
            let m = common::local_position_ned(boot_us, onboard);
            self.send(&m, t, out);
        }
        if self.flavour == Flavour::Px4 && self.streams.due(id::TIMESYNC, boot_us, tol) {
            // PX4 stamps requests with its boot clock in ns.
            let m = common::timesync(0, boot_us as i64 * 1000, 0, 0);
            self.send(&m, t, out);
        }
    }

    /// What the autopilot tells about its EKF: ArduPilot EKF_STATUS_REPORT and
    /// the "EKF3 IMUn is using external nav data" STATUSTEXT once it takes
    /// the companion's estimate up; PX4 ESTIMATOR_STATUS (no per-source
    /// bits: PX4 does not say over MAVLink which sources it fuses) and, with
    /// MAV_ODOM_LP, the echo of the ODOMETRY received.
    fn send_ekf_status(
        &mut self,
        t: f64,
        boot_us: u64,
        tol: u64,
        gps_outage: bool,
        onboard: &crate::sensors::onboard::OnboardEstimate,
        out: &mut impl FnMut(f64, &[u8]),
    ) {
        use mavlink::dialects::common::{EstimatorStatusFlags as F, MavSeverity};
        let timeout = match self.flavour {
            Flavour::Px4 => crate::acceptance::Rules::Px4.max_gap_us(),
            Flavour::ArduPilot => crate::acceptance::Rules::ArduPilot.max_gap_us(),
        };
        let fused = self.ext_nav.fused(boot_us, timeout);
        // Horizontal aiding: GPS, or the companion's estimate once fused.
        let aided = fused || !gps_outage;
        let o = &self.sc.onboard;
        match self.flavour {
            Flavour::ArduPilot => {
                if self.ext_nav.announced && !fused {
                    // The source timed out: with GPS gone too, EKF3 says so.
                    self.ext_nav.announced = false;
                    if !aided {
                        for imu in 0..2 {
                            let m = common::statustext(
                                MavSeverity::MAV_SEVERITY_INFO,
                                &format!("EKF3 IMU{imu} stopped aiding"),
                            );
                            self.send(&m, t, out);
                        }
                    }
                }
                if fused && !self.ext_nav.announced {
                    self.ext_nav.announced = true;
                    // One message per EKF3 core (one per IMU: the mock has two).
                    for imu in 0..2 {
                        let m = common::statustext(
                            MavSeverity::MAV_SEVERITY_INFO,
                            &format!("EKF3 IMU{imu} is using external nav data"),
                        );
                        self.send(&m, t, out);
                    }
                }
                if self.streams.due(id::EKF_STATUS_REPORT, boot_us, tol) {
                    use ardupilot::ekf_flags::*;
                    let flags = ATTITUDE
                        | VELOCITY_VERT
                        | POS_VERT_ABS
                        | if aided {
                            VELOCITY_HORIZ
                                | POS_HORIZ_REL
                                | POS_HORIZ_ABS
                                | PRED_POS_HORIZ_REL
                                | PRED_POS_HORIZ_ABS
                        } else {
                            CONST_POS_MODE
                        };
                    // Test ratios of a healthy EKF (innovation / gate).
                    let ratios = [0.1, 0.15, 0.1, 0.05, 0.0];
                    let p = ardupilot::ekf_status_report_payload(flags, ratios);
                    self.buf.clear();
                    self.writer.encode_raw_into(
                        ardupilot::EKF_STATUS_REPORT_ID,
                        ardupilot::EKF_STATUS_REPORT_CRC_EXTRA,
                        &p,
                        &mut self.buf,
                    );
                    *self
                        .stats
                        .sent_by_name
                        .entry("EKF_STATUS_REPORT")
                        .or_default() += 1;
                    self.stats.frames_sent += 1;
                    self.stats.bytes_sent += self.buf.len() as u64;
                    out(t, &self.buf);
                }
            }
            Flavour::Px4 => {
                if self.streams.due(id::ESTIMATOR_STATUS, boot_us, tol) {
                    let flags = F::ESTIMATOR_ATTITUDE
                        | F::ESTIMATOR_VELOCITY_VERT
                        | F::ESTIMATOR_POS_VERT_ABS
                        | if aided {
                            F::ESTIMATOR_VELOCITY_HORIZ
                                | F::ESTIMATOR_POS_HORIZ_REL
                                | F::ESTIMATOR_POS_HORIZ_ABS
                                | F::ESTIMATOR_PRED_POS_HORIZ_REL
                                | F::ESTIMATOR_PRED_POS_HORIZ_ABS
                        } else {
                            F::ESTIMATOR_CONST_POS_MODE
                        };
                    let m = common::estimator_status(
                        boot_us,
                        flags,
                        [0.1, 0.15],
                        o.pos_sigma_m as f32,
                        o.pos_sigma_m as f32,
                    );
                    self.send(&m, t, out);
                }
                // ODOMETRY (30 Hz in PX4's onboard mode): its own estimate, or
                // with MAV_ODOM_LP the echo of the last one received.
                if self.sc.px4_odom_loopback {
                    if self.echo.is_some()
                        && self.streams.due(id::ODOMETRY, boot_us, tol)
                        && let Some(e) = self.echo.take()
                    {
                        self.send(&MavMessage::ODOMETRY(e), t, out);
                    }
                } else if self.streams.due(id::ODOMETRY, boot_us, tol) {
                    let m = common::odometry(boot_us, onboard);
                    self.send(&m, t, out);
                }
            }
        }
    }

    /// Handle one datagram from the companion arriving at scenario time `t_s`;
    /// replies go to `out`.
    pub fn handle(&mut self, datagram: &[u8], t_s: f64, out: &mut impl FnMut(f64, &[u8])) {
        let mut msgs = std::mem::take(&mut self.rx_buf);
        msgs.clear();
        parse_datagram(datagram, &mut self.stats.rx, &mut msgs);
        let boot_us = self.boot_us_at(t_s);
        for r in msgs.drain(..) {
            if !self.is_up(t_s) {
                self.stats.ignored_while_rebooting += 1;
                continue;
            }
            self.handle_message(&r, t_s, boot_us, out);
        }
        self.rx_buf = msgs;
    }

    fn handle_message(
        &mut self,
        r: &Received,
        t_s: f64,
        boot_us: u64,
        out: &mut impl FnMut(f64, &[u8]),
    ) {
        let for_us = |sys: u8, comp: u8| {
            (sys == 0 || sys == SYSTEM_ID) && (comp == 0 || comp == COMPONENT_ID)
        };
        match &r.msg {
            MavMessage::HEARTBEAT(_) => self.stats.companion_heartbeats += 1,
            MavMessage::COMMAND_LONG(c) if for_us(c.target_system, c.target_component) => {
                // The message whose interval is asked for, if this is such a query:
                // REQUEST_MESSAGE(MESSAGE_INTERVAL = 244, id) or the older GET_MESSAGE_INTERVAL(id).
                #[allow(deprecated)]
                let interval_query = match c.command {
                    MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL => Some(c.param1),
                    MavCmd::MAV_CMD_REQUEST_MESSAGE if c.param1 == 244.0 => Some(c.param2),
                    _ => None,
                };
                let result = match (c.command, interval_query) {
                    (MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, _) => {
                        let res = self.streams.set_interval(c.param1, c.param2, boot_us);
                        if res == MavResult::MAV_RESULT_ACCEPTED {
                            self.stats.intervals_accepted += 1;
                        } else {
                            self.stats.intervals_denied += 1;
                        }
                        res
                    }
                    (_, Some(_)) => MavResult::MAV_RESULT_ACCEPTED,
                    _ => {
                        self.stats.commands_unsupported += 1;
                        MavResult::MAV_RESULT_UNSUPPORTED
                    }
                };
                let ack = common::command_ack(c.command, result, r.system_id, r.component_id);
                self.send(&ack, t_s, out);
                if let Some(q) = interval_query {
                    let iv = match self.streams.interval_us(q as u32) {
                        None => 0,
                        Some(None) => -1,
                        Some(Some(us)) => us.min(i32::MAX as u64) as i32,
                    };
                    let m = common::message_interval(q as u32, iv);
                    self.send(&m, t_s, out);
                }
            }
            MavMessage::TIMESYNC(ts) => {
                if ts.tc1 == 0 {
                    let m = common::timesync(
                        boot_us as i64 * 1000,
                        ts.ts1,
                        r.system_id,
                        r.component_id,
                    );
                    self.stats.timesync_answered += 1;
                    self.send(&m, t_s, out);
                } else if self.flavour == Flavour::Px4
                    && (ts.target_system == 0 || ts.target_system == SYSTEM_ID)
                {
                    self.timesync.update(boot_us, ts.tc1, ts.ts1);
                }
            }
            MavMessage::ODOMETRY(_)
            | MavMessage::VISION_POSITION_ESTIMATE(_)
            | MavMessage::VISION_SPEED_ESTIMATE(_) => {
                let stamp = match &r.msg {
                    MavMessage::ODOMETRY(o) => Some(o.time_usec),
                    MavMessage::VISION_POSITION_ESTIMATE(v) => Some(v.usec),
                    _ => None,
                };
                let mut px4_stamp = None;
                if let Some(s) = stamp {
                    let px4 = self.timesync.sync_stamp(s, boot_us);
                    px4_stamp = Some(px4);
                    self.stats
                        .px4_stamp_error_ms
                        .add((px4 as f64 - s as f64) / 1000.0);
                }
                let verdict = self.scorer.on_message(&r.msg, boot_us);
                let rules = match self.flavour {
                    Flavour::Px4 => crate::acceptance::Rules::Px4,
                    Flavour::ArduPilot => crate::acceptance::Rules::ArduPilot,
                };
                let accepted = verdict.is_some_and(|(px4, ap)| match self.flavour {
                    Flavour::Px4 => px4,
                    Flavour::ArduPilot => ap,
                });
                if accepted {
                    self.ext_nav.accepted(boot_us, rules.max_gap_us());
                    // PX4 MAV_ODOM_LP streams back vehicle_visual_odometry:
                    // the pose it received, stamped on its own clock.
                    if let (MavMessage::ODOMETRY(o), Some(ts)) = (&r.msg, px4_stamp)
                        && self.flavour == Flavour::Px4
                    {
                        self.echo = Some(mavlink::dialects::common::ODOMETRY_DATA {
                            time_usec: ts,
                            ..o.clone()
                        });
                    }
                }
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::parse_datagram;
    use mavlink::dialects::common::COMMAND_LONG_DATA;

    fn collect(ap: &mut Autopilot, seconds: f64) -> Vec<Received> {
        let mut frames: Vec<Vec<u8>> = vec![];
        let n = (seconds * ap.rate_hz()) as usize;
        for _ in 0..n {
            ap.step(&mut |_, b: &[u8]| frames.push(b.to_vec()));
        }
        let mut out = vec![];
        let mut st = RxStats::default();
        for f in &frames {
            parse_datagram(f, &mut st, &mut out);
        }
        assert_eq!(st.crc_errors, 0);
        out
    }

    fn count(msgs: &[Received], name: &str) -> usize {
        msgs.iter().filter(|m| m.msg.message_name() == name).count()
    }

    #[test]
    fn px4_streams_highres_imu_with_honest_flags() {
        let sc = Scenario::load("survey").unwrap();
        let mut ap = Autopilot::new(&sc, Flavour::Px4).unwrap();
        let msgs = collect(&mut ap, 2.0);
        assert_eq!(count(&msgs, "HIGHRES_IMU"), 400);
        assert_eq!(count(&msgs, "SCALED_IMU"), 0);
        assert!((9..=11).contains(&count(&msgs, "GPS_RAW_INT")));
        assert!(count(&msgs, "TIMESYNC") >= 19);
        // Its own estimate as ODOMETRY (MAV_ODOM_LP off) and ESTIMATOR_STATUS.
        assert_eq!(count(&msgs, "ODOMETRY"), 60);
        assert_eq!(count(&msgs, "ESTIMATOR_STATUS"), 2);
        let (mut mag, mut baro) = (0, 0);
        for m in &msgs {
            if let MavMessage::HIGHRES_IMU(h) = &m.msg {
                let b = h.fields_updated.bits();
                assert_eq!(b & 0x3F, 0x3F);
                assert!(b & 0x1C0 == 0 || b & 0x1C0 == 0x1C0);
                mag += (b & 0x1C0 != 0) as u32;
                baro += (b & 0x200 != 0) as u32;
                assert_eq!(b & 0x400, 0, "no differential pressure sensor");
                // Units: m/s² at rest ≈ −g on z (slightly tilted ground).
                assert!((h.zacc + 9.8).abs() < 0.2, "{}", h.zacc);
                assert!((900.0..1013.0).contains(&h.abs_pressure), "hPa");
            }
            if let MavMessage::HEARTBEAT(hb) = &m.msg {
                assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
            }
        }
        assert_eq!(mag, 100, "50 Hz magnetometer over 2 s");
        assert_eq!(baro, 100);
    }

    #[test]
    fn ardupilot_streams_scaled_imu_in_its_units_and_no_highres() {
        let sc = Scenario::load("survey").unwrap();
        let mut ap = Autopilot::new(&sc, Flavour::ArduPilot).unwrap();
        let msgs = collect(&mut ap, 2.0);
        assert_eq!(count(&msgs, "HIGHRES_IMU"), 0);
        assert_eq!(count(&msgs, "SCALED_IMU"), 100);
        assert_eq!(count(&msgs, "SCALED_IMU2"), 100);
        assert_eq!(count(&msgs, "RAW_IMU"), 100);
        assert_eq!(count(&msgs, "TIMESYNC"), 0);
        // EKF_STATUS_REPORT (ardupilotmega) at 1 Hz, outside the common dialect.
        assert_eq!(ap.stats().sent_by_name.get("EKF_STATUS_REPORT"), Some(&2));
        for m in &msgs {
            if let MavMessage::SCALED_IMU(s) = &m.msg {
                // mG: about −1000 on z at rest.
                assert!((s.zacc as i32 + 1000).abs() < 30, "{}", s.zacc);
                // mgauss: the earth field is about 480 mG.
                let b =
                    ((s.xmag as f64).powi(2) + (s.ymag as f64).powi(2) + (s.zmag as f64).powi(2))
                        .sqrt();
                assert!((430.0..530.0).contains(&b), "{b}");
            }
            if let MavMessage::GPS_RAW_INT(g) = &m.msg {
                // UNIX time stamps.
                assert!(g.time_usec >= sc.location.start_unix_s * 1_000_000);
            }
        }
    }

    #[test]
    fn set_message_interval_is_acked_and_applied() {
        let sc = Scenario::load("survey").unwrap();
        let mut ap = Autopilot::new(&sc, Flavour::ArduPilot).unwrap();
        collect(&mut ap, 0.1);
        let cmd = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 105.0,
            param2: 20_000.0,
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            target_system: 1,
            target_component: 1,
            ..COMMAND_LONG_DATA::default()
        });
        let mut w = FrameWriter::default();
        let bytes = w.encode(&cmd);
        let mut replies = vec![];
        ap.handle(&bytes, 0.1, &mut |_, b: &[u8]| replies.push(b.to_vec()));
        let mut out = vec![];
        parse_datagram(&replies.concat(), &mut RxStats::default(), &mut out);
        assert!(matches!(
            &out[0].msg,
            MavMessage::COMMAND_ACK(a) if a.result == MavResult::MAV_RESULT_ACCEPTED
                && a.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL
        ));
        let msgs = collect(&mut ap, 1.0);
        assert_eq!(count(&msgs, "HIGHRES_IMU"), 50);
    }

    #[test]
    fn sensor_faults_show_on_the_wire() {
        let mut sc = Scenario::load("survey").unwrap();
        sc.faults = vec![
            Fault::ImuDropout {
                start_s: 1.0,
                end_s: 1.5,
            },
            Fault::MagDisturbance {
                start_s: 2.0,
                end_s: 3.0,
                field_body_gauss: [0.5, 0.0, 0.0],
            },
            Fault::AccelClip {
                start_s: 3.0,
                end_s: 4.0,
                range_mps2: 5.0,
            },
        ];
        let mut ap = Autopilot::new(&sc, Flavour::Px4).unwrap();
        let msgs = collect(&mut ap, 5.0);
        let boot0 = sc.location.boot_time_at_start_s;
        let (mut mag_in, mut mag_out) = (vec![], vec![]);
        for m in &msgs {
            if let MavMessage::HIGHRES_IMU(h) = &m.msg {
                let t = h.time_usec as f64 * 1e-6 - boot0;
                assert!(
                    !(1.0..1.5).contains(&(t + 1e-9)),
                    "IMU sample during dropout at {t}"
                );
                if (3.0..4.0).contains(&t) {
                    assert!(h.zacc >= -5.0, "clipped at 5 m/s²: {}", h.zacc);
                }
                if h.fields_updated.bits() & 0x40 != 0 {
                    if (2.0..3.0).contains(&t) {
                        mag_in.push(h.xmag)
                    } else if t < 1.0 {
                        mag_out.push(h.xmag)
                    }
                }
            }
        }
        assert_eq!(ap.stats().imu_dropped, 100);
        assert!(ap.stats().imu_clipped >= 190);
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
        assert!((mean(&mag_in) - mean(&mag_out) - 0.5).abs() < 0.01);
    }

    /// ArduPilot stamps GPS with UNIX time, extrapolated to the send time;
    /// SYSTEM_TIME maps it onto the boot clock at the message's arrival,
    /// `latency_ms` after the fix's time of validity.
    #[test]
    fn ardupilot_gps_time_maps_through_system_time() {
        let sc = Scenario::load("survey").unwrap();
        let mut ap = Autopilot::new(&sc, Flavour::ArduPilot).unwrap();
        let msgs = collect(&mut ap, 3.0);
        let mut unix_minus_boot = None;
        let mut last_imu_boot_us = 0u64;
        let mut checked = 0;
        for m in &msgs {
            match &m.msg {
                MavMessage::SYSTEM_TIME(s) => {
                    unix_minus_boot = Some(s.time_unix_usec as i64 - s.time_boot_ms as i64 * 1000)
                }
                MavMessage::RAW_IMU(r) => last_imu_boot_us = r.time_usec,
                MavMessage::GPS_RAW_INT(g) => {
                    if let Some(off) = unix_minus_boot {
                        let stamp_boot = g.time_usec as i64 - off;
                        let lag_ms = (last_imu_boot_us as i64 - stamp_boot) as f64 / 1000.0;
                        assert!(lag_ms.abs() <= 1.0, "{lag_ms}");
                        checked += 1;
                    }
                }
                _ => {}
            }
        }
        assert!(checked >= 10);
    }

    /// ArduPilot: accepted estimates for 1 s → "is using external nav data"
    /// (once per EKF core); they stop while GPS is out → "stopped aiding";
    /// EKF_STATUS_REPORT shows the horizontal solution come and go.
    #[test]
    fn ardupilot_announces_external_nav_and_its_loss() {
        use mavlink::dialects::common::{MavEstimatorType, MavFrame, ODOMETRY_DATA};
        let mut sc = Scenario::load("survey").unwrap();
        sc.faults = vec![Fault::GpsOutage {
            start_s: 0.0,
            end_s: 100.0,
        }];
        let mut ap = Autopilot::new(&sc, Flavour::ArduPilot).unwrap();
        let mut w = FrameWriter::default();
        let mut texts = vec![];
        let mut ekf_flags = vec![];
        let sink = |bytes: &[u8], texts: &mut Vec<String>, flags: &mut Vec<u16>| {
            let mut out = vec![];
            parse_datagram(bytes, &mut RxStats::default(), &mut out);
            for m in out {
                if let MavMessage::STATUSTEXT(s) = m.msg {
                    texts.push(s.text.to_str().unwrap().to_string());
                }
            }
            // EKF_STATUS_REPORT: flags at payload offset 20.
            if bytes.len() >= 10 && bytes[0] == 0xFD && bytes[7] == 193 {
                let p = &bytes[10..10 + bytes[1] as usize];
                let mut b = [0u8; 26];
                b[..p.len()].copy_from_slice(p);
                flags.push(u16::from_le_bytes([b[20], b[21]]));
            }
        };
        for k in 0..(4.0 * ap.rate_hz()) as u64 {
            let t = k as f64 / ap.rate_hz();
            let mut frames: Vec<Vec<u8>> = vec![];
            ap.step(&mut |_, b: &[u8]| frames.push(b.to_vec()));
            // Estimates at 25 Hz for the first 2.5 s, then nothing.
            if k % 2 == 0 && t < 2.5 {
                let o = MavMessage::ODOMETRY(ODOMETRY_DATA {
                    time_usec: ap.boot_us_at(t),
                    q: [1.0, 0.0, 0.0, 0.0],
                    frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
                    child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
                    estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
                    quality: 80,
                    ..ODOMETRY_DATA::default()
                });
                ap.handle(&w.encode(&o), t, &mut |_, b: &[u8]| frames.push(b.to_vec()));
            }
            for f in frames {
                sink(&f, &mut texts, &mut ekf_flags);
            }
        }
        assert_eq!(
            texts,
            vec![
                "EKF3 IMU0 is using external nav data",
                "EKF3 IMU1 is using external nav data",
                "EKF3 IMU0 stopped aiding",
                "EKF3 IMU1 stopped aiding"
            ]
        );
        use crate::wire::ardupilot::ekf_flags::*;
        assert_eq!(ekf_flags.len(), 4, "1 Hz");
        assert_ne!(
            ekf_flags[0] & CONST_POS_MODE,
            0,
            "GPS out, nothing fused yet"
        );
        assert_ne!(ekf_flags[2] & POS_HORIZ_ABS, 0, "external nav fused");
        assert_ne!(ekf_flags[3] & CONST_POS_MODE, 0, "lost again");
    }

    #[test]
    fn reboot_restarts_the_boot_clock_and_the_defaults() {
        let mut sc = Scenario::load("survey").unwrap();
        sc.faults = vec![Fault::Reboot {
            at_s: 1.0,
            down_s: 0.5,
        }];
        let mut ap = Autopilot::new(&sc, Flavour::Px4).unwrap();
        let mut boots = vec![];
        let mut sent_while_down = 0;
        while let Some(tick) = ap.step(&mut |t, _: &[u8]| {
            if (1.0..1.5).contains(&t) {
                sent_while_down += 1;
            }
        }) {
            boots.push(tick.boot_us);
            if tick.t_s > 2.0 {
                break;
            }
        }
        assert_eq!(sent_while_down, 0);
        assert_eq!(boots[0], 12_000_000);
        assert_eq!(boots[200], 0, "boot clock restarts at the reboot");
        assert_eq!(ap.stats().reboots, 1);
    }
}
