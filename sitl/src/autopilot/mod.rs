//! The mock autopilot: advances the simulation one IMU sample at a time
//! (truth → sensors → faults), streams what a PX4 or an ArduPilot would send
//! for it, and answers what the companion sends (commands, TIMESYNC,
//! estimates). It knows nothing of sockets or files: frames go to a sink as
//! `(send time in scenario seconds, bytes)`, incoming datagrams come in the same way.
//!
//! What both flavours do alike is here: the step loop, the common streams,
//! the intake of estimates; COMMAND_LONG in [`commands`]. What each does
//! differently is asked of its [`FlavourBehaviour`], chosen once at the start.

mod commands;
mod ext_nav;
mod outbox;
mod stats;
#[cfg(test)]
mod tests;

pub use stats::{AutopilotStats, TickInfo};

use mavlink::dialects::common::MavMessage;

use crate::acceptance::Rules;
use crate::faults::{Fault, SensorFaults, sensor_faults_at};
use crate::flavour::Flavour;
use crate::live_score::{EstimateScorer, TruthPoint};
use crate::scenario::Scenario;
use crate::sensors::imu::ImuReading;
use crate::sensors::onboard::OnboardEstimate;
use crate::sensors::suite::{Samples, SensorSuite};
use crate::streams::{StreamTable, id};
use crate::timesync::Px4Timesync;
use crate::truth::TruthModel;
use crate::vehicle_state::VehicleState;
use crate::wire::{
    COMPONENT_ID, EkfView, FlavourBehaviour, Outbox, Received, SYSTEM_ID, ardupilot, behaviour_of,
    common, parse_datagram, px4,
};
use ext_nav::ExtNav;
use outbox::Sender;

/// The simulated vehicle and its autopilot.
pub struct Autopilot {
    flavour: Flavour,
    behaviour: Box<dyn FlavourBehaviour>,
    sc: Scenario,
    truth: TruthModel,
    sensors: SensorSuite,
    rate_hz: f64,
    k: u64,
    n_ticks: u64,
    streams: StreamTable,
    sender: Sender,
    timesync: Px4Timesync,
    boot_start_t: f64,
    boot_offset_s: f64,
    up_at_t: f64,
    reboots: Vec<(f64, f64)>,
    next_reboot: usize,
    scorer: EstimateScorer,
    stats: AutopilotStats,
    rx_buf: Vec<Received>,
    vehicle: VehicleState,
    ext_nav: ExtNav,
}

const EPS: f64 = 1e-9;

impl Autopilot {
    /// Build the simulation of `sc` as `flavour`.
    pub fn new(sc: &Scenario, flavour: Flavour) -> anyhow::Result<Autopilot> {
        let truth = TruthModel::new(sc)?;
        let rate = sc.imu_rate_hz(flavour);
        let sensors = SensorSuite::new(sc, rate, truth.origin())?;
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
        let behaviour = behaviour_of(flavour, sc);
        Ok(Autopilot {
            flavour,
            streams: StreamTable::new(behaviour.default_streams(sc), behaviour.stream_schedule()),
            behaviour,
            truth,
            sensors,
            rate_hz: rate,
            k: 0,
            n_ticks,
            sender: Sender::new(),
            timesync: Px4Timesync::default(),
            boot_start_t: 0.0,
            boot_offset_s: sc.location.boot_time_at_start_s,
            up_at_t: 0.0,
            reboots,
            next_reboot: 0,
            scorer: EstimateScorer::new(30.0, rate),
            stats: AutopilotStats::default(),
            rx_buf: Vec::new(),
            vehicle: VehicleState::new(sc, flavour),
            ext_nav: ExtNav::default(),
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
        self.sender.at(&mut self.stats, t_s, out).send(msg);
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
            self.reboot(at, down);
        }
        let boot_us = self.boot_us_at(t);
        let truth = self.truth.at(t);
        let faults = sensor_faults_at(&self.sc.faults, t);
        let (gyro_bias, accel_bias) = self.sensors.imu1_biases();
        let rotors_on = self.vehicle.rotors_on(t);
        let samples = self.sensors.sample(t, dt, &truth, &faults, rotors_on);
        if samples.imu1.clipped {
            self.stats.imu_clipped += 1;
        }
        self.scorer.push_truth(TruthPoint {
            boot_us,
            pos_ned_m: truth.pos_ned_m,
            vel_ned_mps: truth.vel_ned_mps,
            q_nb: truth.q_nb,
        });
        let up = self.is_up(t);
        if up {
            self.send_streams(t, boot_us, &samples, &faults, out);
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

    /// The reboot scripted at `at` for `down` seconds: the boot clock
    /// restarts, requested intervals, sequence numbers and TIMESYNC are forgotten.
    fn reboot(&mut self, at: f64, down: f64) {
        self.next_reboot += 1;
        self.boot_start_t = at;
        self.boot_offset_s = 0.0;
        self.up_at_t = at + down;
        self.streams.reset();
        self.sender.reset();
        self.timesync.reset();
        self.scorer.reboot();
        self.ext_nav = ExtNav::default();
        self.behaviour.reboot();
        self.sensors.reboot();
        self.stats.reboots += 1;
    }

    /// Everything due at one step while the autopilot is up.
    fn send_streams(
        &mut self,
        t: f64,
        boot_us: u64,
        s: &Samples,
        faults: &SensorFaults,
        out: &mut impl FnMut(f64, &[u8]),
    ) {
        let imu_tol = (0.5e6 / self.rate_hz) as u64;
        if faults.imu_dropout {
            self.stats.imu_dropped += 1;
        } else {
            self.send_imu(t, boot_us, imu_tol, &s.imu1, &s.imu2, out);
        }
        if s.new_baro
            && self.streams.due(
                id::SCALED_PRESSURE,
                boot_us,
                (0.5e6 / self.sc.baro.rate_hz) as u64,
            )
        {
            let m = common::scaled_pressure(boot_us, self.sensors.last_baro());
            self.send(&m, t, out);
        }
        if let Some(fix) = &s.gps
            && self.streams.due(
                id::GPS_RAW_INT,
                boot_us,
                (0.5e6 / self.sc.gps.rate_hz) as u64,
            )
        {
            let stamp = self.behaviour.gps_time_usec(boot_us, self.unix_us_at(t));
            let m = common::gps_raw_int(stamp, fix, self.sc.gps.speed_3d);
            self.send(&m, t, out);
        }
        self.send_periodic(t, boot_us, imu_tol, &s.onboard, out);
        let fused = self
            .ext_nav
            .fused(boot_us, self.behaviour.rules().max_gap_us());
        let view = EkfView {
            boot_us,
            tol_us: imu_tol,
            fused,
            aided: fused || !faults.gps_outage,
            onboard: &s.onboard,
        };
        let mut tx = self.sender.at(&mut self.stats, t, out);
        self.behaviour
            .send_own_streams(&view, &mut self.streams, &mut tx);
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
            let (new_mag, new_baro) = self.sensors.take_new_mag_baro();
            let [b_acc, b_gyro, b_mag] = self.behaviour.highres_bias(t);
            let corrected = ImuReading {
                accel_mps2: imu1.accel_mps2 - b_acc,
                gyro_radps: imu1.gyro_radps - b_gyro,
                ..*imu1
            };
            let m = px4::highres_imu(
                boot_us,
                &corrected,
                &(self.sensors.last_mag() - b_mag),
                self.sensors.last_baro(),
                new_mag,
                new_baro,
            );
            self.send(&m, t, out);
        }
        let mag = *self.sensors.last_mag();
        if self.streams.due(id::SCALED_IMU, boot_us, tol) {
            let m = ardupilot::scaled_imu(boot_us, imu1, &mag);
            self.send(&m, t, out);
        }
        if self.streams.due(id::RAW_IMU, boot_us, tol) {
            let m = ardupilot::raw_imu(boot_us, imu1, &mag);
            self.send(&m, t, out);
        }
        if self.streams.due(id::SCALED_IMU2, boot_us, tol) {
            let m = ardupilot::scaled_imu2(boot_us, imu2, &mag);
            self.send(&m, t, out);
        }
    }

    /// The housekeeping and onboard-estimate streams both flavours send.
    fn send_periodic(
        &mut self,
        t: f64,
        boot_us: u64,
        tol: u64,
        onboard: &OnboardEstimate,
        out: &mut impl FnMut(f64, &[u8]),
    ) {
        if self.streams.due(id::HEARTBEAT, boot_us, tol) {
            let booting = boot_us < 1_000_000;
            let m = common::heartbeat(
                self.behaviour.heartbeat_autopilot(),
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
                let from = (r.system_id, r.component_id);
                let (ack, interval) =
                    commands::answer(c, from, boot_us, &mut self.streams, &mut self.stats);
                self.send(&ack, t_s, out);
                if let Some(m) = interval {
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
                } else {
                    self.behaviour
                        .timesync_answer(ts, boot_us, &mut self.timesync);
                }
            }
            MavMessage::PARAM_REQUEST_READ(q) if for_us(q.target_system, q.target_component) => {
                let end = q.param_id.iter().position(|&b| b == 0).unwrap_or(16);
                let name = std::str::from_utf8(&q.param_id[..end]).unwrap_or("");
                if let Some(v) = self.behaviour.parameter(name) {
                    self.stats.params_answered += 1;
                    self.send(&MavMessage::PARAM_VALUE(v), t_s, out);
                }
            }
            MavMessage::ODOMETRY(_)
            | MavMessage::VISION_POSITION_ESTIMATE(_)
            | MavMessage::VISION_SPEED_ESTIMATE(_) => self.take_estimate(&r.msg, boot_us),
            _ => {}
        }
    }

    /// An incoming estimate arriving at boot time `boot_us`: scored against
    /// the truth, its stamp mapped as PX4 would, checked by the flavour's rules.
    fn take_estimate(&mut self, msg: &MavMessage, boot_us: u64) {
        let stamp = match msg {
            MavMessage::ODOMETRY(o) => Some(o.time_usec),
            MavMessage::VISION_POSITION_ESTIMATE(v) => Some(v.usec),
            _ => None,
        };
        let synced = stamp.map(|s| {
            let px4 = self.timesync.sync_stamp(s, boot_us);
            self.stats
                .px4_stamp_error_ms
                .add((px4 as f64 - s as f64) / 1000.0);
            px4
        });
        let verdict = self.scorer.on_message(msg, boot_us);
        let rules = self.behaviour.rules();
        let accepted = verdict.is_some_and(|(px4, ap)| match rules {
            Rules::Px4 => px4,
            Rules::ArduPilot => ap,
        });
        if accepted {
            let new_run = self.ext_nav.accepted(boot_us, rules.max_gap_us());
            self.behaviour.estimate_accepted(msg, synced, new_run);
        }
    }
}
