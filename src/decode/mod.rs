//! MAVLink messages → typed SI samples, in one place, at the edge.
//!
//! The [`Decoder`] owns everything that needs state across messages:
//! - which system is the autopilot (`decode.sysid`, or the first autopilot
//!   HEARTBEAT: `autopilot != MAV_AUTOPILOT_INVALID` and `type != MAV_TYPE_GCS`;
//!   a sensor message before any heartbeat locks its sender provisionally,
//!   so no data is lost while waiting for the 1 Hz heartbeat). Frames of other
//!   systems are counted and ignored;
//! - the clocks (`clock`): UNIX↔boot from SYSTEM_TIME, arrival↔boot;
//! - which source each sensor comes from. One IMU instance and one message
//!   family, never mixed: `auto` locks onto the first family that delivers and
//!   only ever moves up in preference (HIGHRES_IMU > SCALED_IMU* > RAW_IMU;
//!   SCALED_PRESSURE* > HIGHRES_IMU abs_pressure; ATTITUDE_QUATERNION >
//!   ATTITUDE), logged. The preferred family locks on its first message, a
//!   lesser one only after a few of its messages with no better one seen
//!   (those few are counted as "waiting for the preferred source"). The
//!   magnetometer follows the IMU family;
//! - stale copies: a mag (or HIGHRES baro) reading bit-identical to the
//!   previous one of the same message is a held value, not a new sample
//!   (ArduPilot flags `fields_updated = 0x1FFF` on every HIGHRES_IMU, and
//!   SCALED_IMU carries whatever the compass last gave);
//! - the autopilot's armed flag (its HEARTBEAT) and land detector
//!   (EXTENDED_SYS_STATE) become vehicle-state samples, stamped with the
//!   boot time of the latest time-stamped message;
//! - the same GPS fix sent twice (same `time_usec`): the copy is dropped;
//!   GPS messages without a fix (`fix_type` 0 or 1) give no sample.
//!
//! NaN/inf/out-of-range fields reject that sample: counted per message and
//! field, logged once per message type with the byte offset.

pub mod autopilot;
pub mod baro;
mod check;
pub mod clock;
pub mod gps;
pub mod imu;
mod messages;
pub mod options;
pub mod px4_bias;
mod source;
mod stats;
mod system;

use std::collections::BTreeSet;

use mavlink::dialects::common::*;

use crate::sample::{AutopilotEstimate, LandedState, NavOrigin, Sample, VehicleStateSample};
use crate::wire::frame::{Frame, message_name};
use crate::wire::heartbeat::is_autopilot_heartbeat;
pub use check::Rejected;
use clock::Clock;
use imu::IntImu;
use messages::is_decoded;
use options::{BaroSource, DecodeOptions, ImuSource};
use source::{AttFamily, BaroFamily, ImuFamily, SourceLock};
pub use stats::{DecodeStats, FrameOrigin};
use system::SystemFilter;

/// The autopilot's component id (its armed flag and land detector are
/// taken from it alone).
const MAV_COMP_ID_AUTOPILOT1: u8 = 1;

/// What the decoder produces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decoded {
    Sample(Sample),
    Autopilot(AutopilotEstimate),
}

/// The stateful decoder. See the module docs.
pub struct Decoder {
    cfg: DecodeOptions,
    system: SystemFilter,
    clock: Clock,
    imu_lock: SourceLock<ImuFamily>,
    baro_lock: SourceLock<BaroFamily>,
    att_lock: SourceLock<AttFamily>,
    last_highres_mag: Option<[u32; 3]>,
    last_highres_baro: Option<u32>,
    last_int_mag: Option<[i16; 3]>,
    last_gps_time_usec: Option<u64>,
    /// EKF2's biases, added back to PX4's HIGHRES_IMU ([`px4_bias`]).
    px4_bias: px4_bias::Px4BiasRestore,
    /// The autopilot's origin said before any time-stamped message (as it
    /// answers a request on connect): handed on with the first boot time.
    pending_origin: Option<NavOrigin>,
    logged: BTreeSet<&'static str>,
    stats: DecodeStats,
}

impl Decoder {
    pub fn new(cfg: &DecodeOptions) -> Decoder {
        let imu_fixed = match cfg.imu_source {
            ImuSource::HighresImu => Some(ImuFamily::Highres),
            ImuSource::ScaledImu => Some(ImuFamily::Scaled),
            ImuSource::RawImu => Some(ImuFamily::Raw),
            ImuSource::Auto => None,
        };
        let baro_fixed = match cfg.baro_source {
            BaroSource::HighresImu => Some(BaroFamily::Highres),
            BaroSource::ScaledPressure => Some(BaroFamily::Scaled),
            BaroSource::Auto => None,
        };
        Decoder {
            cfg: cfg.clone(),
            system: SystemFilter::new(cfg.sysid),
            clock: Clock::default(),
            imu_lock: SourceLock::new("IMU source", imu_fixed, ImuFamily::Highres),
            baro_lock: SourceLock::new("barometer source", baro_fixed, BaroFamily::Scaled),
            att_lock: SourceLock::new("autopilot attitude source", None, AttFamily::Quaternion),
            last_highres_mag: None,
            last_highres_baro: None,
            last_int_mag: None,
            last_gps_time_usec: None,
            px4_bias: px4_bias::Px4BiasRestore::new(cfg.restore_px4_mag_bias),
            pending_origin: None,
            logged: BTreeSet::new(),
            stats: DecodeStats {
                autopilot_sysid: (cfg.sysid != 0).then_some(cfg.sysid),
                ..Default::default()
            },
        }
    }

    pub fn stats(&self) -> &DecodeStats {
        &self.stats
    }

    /// Whether the reorder buffer holds a stamp far behind (a reboot not
    /// yet confirmed): the clock learns the new boot's mappings aside.
    pub fn suspect_reboot(&mut self, suspected: bool) {
        self.clock.suspect_reboot(suspected);
    }

    /// The clock mappings (for consumers that need UNIX ↔ boot).
    pub fn clock(&self) -> &Clock {
        &self.clock
    }

    /// Forget per-boot state after an autopilot reboot (clock offsets and
    /// stale-copy memory); the source locks and sysid stay, and so does
    /// what the clock learned since the reboot was suspected.
    pub fn reboot(&mut self) {
        self.clock.reboot();
        self.px4_bias.reset();
        self.last_highres_mag = None;
        self.last_highres_baro = None;
        self.last_int_mag = None;
        self.last_gps_time_usec = None;
        self.pending_origin = None;
    }

    /// Decode one CRC-checked frame; samples and estimates go to `out`.
    pub fn decode(&mut self, frame: &Frame, origin: FrameOrigin, out: &mut impl FnMut(Decoded)) {
        let name = self.count(frame.msgid);
        let locked = self.stats.autopilot_sysid;
        let accepted = self.system.accept(frame, name, origin, &mut self.stats);
        if locked.is_some() && self.stats.autopilot_sysid != locked {
            // Another system took over: the clock was the old one's.
            self.clock.reset();
        }
        if !accepted || !is_decoded(frame.msgid) {
            return;
        }
        let msg = match frame.parse() {
            Ok(m) => m,
            Err(e) => {
                *self.stats.parse_errors.entry(name).or_insert(0) += 1;
                self.log_once(name, || format!("{name} {origin} does not parse ({e}); counted and skipped, further ones not logged"));
                return;
            }
        };
        let a = origin.arrival_unix_us;
        // SCALED_IMU, SCALED_IMU2 and SCALED_IMU3 are three types with the same fields.
        macro_rules! scaled_fields {
            ($m:expr) => {
                int_imu(
                    $m.time_boot_ms,
                    [$m.xacc, $m.yacc, $m.zacc],
                    [$m.xgyro, $m.ygyro, $m.zgyro],
                    [$m.xmag, $m.ymag, $m.zmag],
                    $m.temperature,
                )
            };
        }
        // GPS_RAW_INT and GPS2_RAW carry the fix in the same fields.
        macro_rules! raw_gps {
            ($m:expr) => {
                gps::RawGps {
                    lat_e7: $m.lat,
                    lon_e7: $m.lon,
                    alt_mm: $m.alt,
                    vel_cms: $m.vel,
                    cog_cdeg: $m.cog,
                    fix_type: $m.fix_type as u8,
                    satellites: $m.satellites_visible,
                    h_acc_mm: $m.h_acc,
                    v_acc_mm: $m.v_acc,
                    vel_acc_mmps: $m.vel_acc,
                }
            };
        }
        match msg {
            MavMessage::SYSTEM_TIME(m) => {
                if let Err(r) = self.clock.system_time(m.time_unix_usec, m.time_boot_ms, a) {
                    self.reject(name, r, origin);
                }
                self.stats.unix_resyncs = self.clock.unix_resyncs;
            }
            MavMessage::HIGHRES_IMU(m) => self.highres(&m, name, origin, out),
            MavMessage::SCALED_IMU(m) => {
                let i = scaled_fields!(m);
                self.int_imu(0, ImuFamily::Scaled, &i, name, a, out)
            }
            MavMessage::SCALED_IMU2(m) => {
                let i = scaled_fields!(m);
                self.int_imu(1, ImuFamily::Scaled, &i, name, a, out)
            }
            MavMessage::SCALED_IMU3(m) => {
                let i = scaled_fields!(m);
                self.int_imu(2, ImuFamily::Scaled, &i, name, a, out)
            }
            MavMessage::RAW_IMU(m) => {
                if !self.cfg.raw_imu_is_scaled {
                    self.ignore(name, "decode.raw_imu_is_scaled = false");
                    self.log_once("RAW_IMU units", || {
                        "RAW_IMU ignored: its units depend on the sensor. ArduPilot fills it like SCALED_IMU (mg, mrad/s, mgauss): set decode.raw_imu_is_scaled = true (config/ardupilot.toml does) to use it".to_string()
                    });
                    return;
                }
                let i = IntImu {
                    time_us: m.time_usec,
                    acc: [m.xacc, m.yacc, m.zacc],
                    gyro: [m.xgyro, m.ygyro, m.zgyro],
                    mag: [m.xmag, m.ymag, m.zmag],
                    temperature_cdeg: m.temperature,
                };
                self.int_imu(m.id, ImuFamily::Raw, &i, name, a, out)
            }
            MavMessage::SCALED_PRESSURE(m) => self.pressure(
                0,
                m.time_boot_ms,
                m.press_abs,
                m.temperature,
                name,
                origin,
                out,
            ),
            MavMessage::SCALED_PRESSURE2(m) => self.pressure(
                1,
                m.time_boot_ms,
                m.press_abs,
                m.temperature,
                name,
                origin,
                out,
            ),
            MavMessage::SCALED_PRESSURE3(m) => self.pressure(
                2,
                m.time_boot_ms,
                m.press_abs,
                m.temperature,
                name,
                origin,
                out,
            ),
            MavMessage::GPS_RAW_INT(m) => self.gps(0, m.time_usec, &raw_gps!(m), name, origin, out),
            MavMessage::GPS2_RAW(m) => self.gps(1, m.time_usec, &raw_gps!(m), name, origin, out),
            MavMessage::ATTITUDE(m) => {
                self.clock.saw_sample_time(m.time_boot_ms as u64 * 1000, a);
                if self.att_lock.admit(AttFamily::Euler) {
                    self.emit_estimate(autopilot::from_attitude(&m), name, origin, out);
                } else {
                    self.ignore(name, "attitude: ATTITUDE_QUATERNION in use or awaited");
                }
            }
            MavMessage::ATTITUDE_QUATERNION(m) => {
                self.clock.saw_sample_time(m.time_boot_ms as u64 * 1000, a);
                if self.att_lock.admit(AttFamily::Quaternion) {
                    self.emit_estimate(autopilot::from_attitude_quaternion(&m), name, origin, out);
                }
            }
            MavMessage::LOCAL_POSITION_NED(m) => {
                self.clock.saw_sample_time(m.time_boot_ms as u64 * 1000, a);
                self.emit_estimate(autopilot::from_local_position(&m), name, origin, out);
            }
            MavMessage::GPS_GLOBAL_ORIGIN(m) => {
                let o = autopilot::from_origin(&m);
                if frame.compid == MAV_COMP_ID_AUTOPILOT1
                    && let Ok(AutopilotEstimate::Origin {
                        lat_deg,
                        lon_deg,
                        alt_msl_m,
                    }) = o
                {
                    let nav = NavOrigin {
                        lat_deg,
                        lon_deg,
                        alt_msl_m,
                    };
                    self.vehicle_state(None, None, Some(nav), name, out);
                }
                self.emit_estimate(o, name, origin, out)
            }
            // Only the autopilot's own HEARTBEAT (its other components' say
            // nothing of the vehicle, even one that names an autopilot type).
            MavMessage::HEARTBEAT(m)
                if is_autopilot_heartbeat(frame) && frame.compid == MAV_COMP_ID_AUTOPILOT1 =>
            {
                let armed = m
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                self.vehicle_state(Some(armed), None, None, name, out);
            }
            MavMessage::EXTENDED_SYS_STATE(_) if frame.compid != MAV_COMP_ID_AUTOPILOT1 => {
                self.ignore(name, "not from the autopilot's component (1)")
            }
            MavMessage::EXTENDED_SYS_STATE(m) => {
                let landed = match m.landed_state {
                    MavLandedState::MAV_LANDED_STATE_ON_GROUND => Some(LandedState::OnGround),
                    MavLandedState::MAV_LANDED_STATE_IN_AIR => Some(LandedState::InAir),
                    MavLandedState::MAV_LANDED_STATE_TAKEOFF => Some(LandedState::Takeoff),
                    MavLandedState::MAV_LANDED_STATE_LANDING => Some(LandedState::Landing),
                    MavLandedState::MAV_LANDED_STATE_UNDEFINED => None,
                };
                match landed {
                    Some(l) => self.vehicle_state(None, Some(l), None, name, out),
                    None => self.ignore(name, "landed_state undefined"),
                }
            }
            _ => {}
        }
        if self.pending_origin.is_some() && self.clock.latest_boot_us().is_some() {
            let o = self.pending_origin.take();
            self.vehicle_state(None, None, o, "GPS_GLOBAL_ORIGIN", out);
        }
    }

    /// The autopilot's armed flag, landed state or origin, stamped with the
    /// boot time of the latest time-stamped message (none carries a time).
    fn vehicle_state(
        &mut self,
        armed: Option<bool>,
        landed: Option<LandedState>,
        nav_origin: Option<NavOrigin>,
        name: &'static str,
        out: &mut impl FnMut(Decoded),
    ) {
        if nav_origin.is_some() && self.clock.latest_boot_us().is_none() {
            self.pending_origin = nav_origin;
            return self.ignore(name, "origin: held until the first boot time");
        }
        match self.clock.latest_boot_us() {
            Some(time_us) => out(Decoded::Sample(Sample::Vehicle(VehicleStateSample {
                time_us,
                armed,
                landed,
                nav_origin,
            }))),
            None => self.ignore(
                name,
                "vehicle state: no boot time yet (no time-stamped message before it)",
            ),
        }
    }

    /// Count a valid frame by message id; returns its name.
    fn count(&mut self, msgid: u32) -> &'static str {
        let e = self
            .stats
            .messages
            .entry(msgid)
            .or_insert_with(|| (message_name(msgid).unwrap_or("UNKNOWN"), 0));
        e.1 += 1;
        e.0
    }

    fn highres(
        &mut self,
        m: &HIGHRES_IMU_DATA,
        name: &'static str,
        origin: FrameOrigin,
        out: &mut impl FnMut(Decoded),
    ) {
        if m.id != self.cfg.imu_instance {
            return self.ignore(name, "other IMU instance");
        }
        self.clock
            .saw_boot_time(m.time_usec, origin.arrival_unix_us);
        let mut parts = imu::from_highres(m);
        if self.restoring_px4_bias() {
            self.restore_px4_bias(&mut parts);
        }
        match parts.imu {
            Ok(Some(s)) => {
                if self.imu_lock.admit(ImuFamily::Highres) {
                    self.stats.imu_source = Some(ImuFamily::Highres.name());
                    out(Decoded::Sample(Sample::Imu(s)));
                } else {
                    self.ignore(name, "IMU: another source in use or awaited");
                }
            }
            Ok(None) => {}
            Err(r) => self.reject(name, r, origin),
        }
        if parts.mag_in_microgauss && matches!(parts.mag, Ok(Some(_))) {
            let n = self
                .stats
                .ignored
                .entry((name, "mag in µG, read as such (ArduPilot's scaling)"))
                .or_insert(0);
            if *n == 0 {
                tracing::warn!(
                    "HIGHRES_IMU mag {origin} is in µG, not gauss (ArduPilot's send_highres_imu \
                     scales its mG by 1000): read as µG; counted in the summary"
                );
            }
            *n += 1;
        }
        match parts.mag {
            Ok(Some(s)) if self.imu_lock.current == Some(ImuFamily::Highres) => {
                let bits = [m.xmag.to_bits(), m.ymag.to_bits(), m.zmag.to_bits()];
                if self.last_highres_mag.replace(bits) == Some(bits) {
                    self.ignore(name, "mag repeated (held copy)");
                } else {
                    out(Decoded::Sample(Sample::Mag(s)));
                }
            }
            Ok(_) => {}
            Err(r) => self.reject(name, r, origin),
        }
        match parts.baro {
            Ok(Some(s)) if self.cfg.baro_instance == 0 => {
                if self.last_highres_baro.replace(m.abs_pressure.to_bits())
                    == Some(m.abs_pressure.to_bits())
                {
                    self.ignore(name, "abs_pressure repeated (held copy)");
                } else if self.baro_lock.admit(BaroFamily::Highres) {
                    out(Decoded::Sample(Sample::Baro(s)));
                } else {
                    self.ignore(name, "baro: another source in use or awaited");
                }
            }
            Ok(_) => {}
            Err(r) => self.reject(name, r, origin),
        }
    }

    /// Whether EKF2's biases are added back to HIGHRES_IMU: a PX4, and
    /// `decode.restore_px4_bias`.
    fn restoring_px4_bias(&self) -> bool {
        self.cfg.restore_px4_bias && self.stats.autopilot_family.as_deref() == Some("PX4")
    }

    /// HIGHRES_IMU's parts plus EKF2's bias, once known ([`px4_bias`]).
    fn restore_px4_bias(&mut self, parts: &mut imu::HighresParts) {
        if let Ok(Some(s)) = parts.imu.as_mut() {
            self.px4_bias
                .on_highres(s.time_us, &s.accel_mps2, &s.gyro_radps);
            if let Some(b) = self.px4_bias.bias() {
                s.accel_mps2 += b.accel_mps2;
                s.gyro_radps += b.gyro_radps;
            }
        }
        if let Ok(Some(f)) = parts.mag.as_mut() {
            self.px4_bias.on_highres_mag(f.time_us, &f.field_gauss);
            if let Some(c) = self.px4_bias.mag_correction() {
                f.field_gauss += c;
            }
        }
        self.stats.px4_bias_restored = self.px4_bias.restored;
        self.stats.px4_bias_not_one_imu = self.px4_bias.not_one_imu;
    }

    fn int_imu(
        &mut self,
        instance: u8,
        family: ImuFamily,
        m: &IntImu,
        name: &'static str,
        arrival: Option<u64>,
        out: &mut impl FnMut(Decoded),
    ) {
        if instance != self.cfg.imu_instance {
            return self.ignore(name, "other IMU instance");
        }
        self.clock.saw_boot_time(m.time_us, arrival);
        if family == ImuFamily::Scaled && self.restoring_px4_bias() {
            let s = imu::int_to_imu(m);
            let mag = imu::int_to_mag(m).map(|x| x.field_gauss);
            self.px4_bias
                .on_scaled(m.time_us, &s.accel_mps2, &s.gyro_radps, mag.as_ref());
        }
        if !self.imu_lock.admit(family) {
            return self.ignore(name, "IMU: another source in use or awaited");
        }
        self.stats.imu_source = Some(family.name());
        out(Decoded::Sample(Sample::Imu(imu::int_to_imu(m))));
        if let Some(mag) = imu::int_to_mag(m) {
            if self.last_int_mag.replace(m.mag) == Some(m.mag) {
                self.ignore(name, "mag repeated (held copy)");
            } else {
                out(Decoded::Sample(Sample::Mag(mag)));
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn pressure(
        &mut self,
        instance: u8,
        time_boot_ms: u32,
        press_abs: f32,
        temperature: i16,
        name: &'static str,
        origin: FrameOrigin,
        out: &mut impl FnMut(Decoded),
    ) {
        if instance != self.cfg.baro_instance {
            return self.ignore(name, "other barometer instance");
        }
        self.clock
            .saw_sample_time(time_boot_ms as u64 * 1000, origin.arrival_unix_us);
        match baro::to_sample(time_boot_ms, press_abs, temperature) {
            Ok(s) if self.baro_lock.admit(BaroFamily::Scaled) => {
                out(Decoded::Sample(Sample::Baro(s)))
            }
            Ok(_) => self.ignore(name, "baro: another source in use or awaited"),
            Err(r) => self.reject(name, r, origin),
        }
    }

    fn gps(
        &mut self,
        instance: u8,
        time_usec: u64,
        g: &gps::RawGps,
        name: &'static str,
        origin: FrameOrigin,
        out: &mut impl FnMut(Decoded),
    ) {
        if instance != self.cfg.gps_instance {
            return self.ignore(name, "other GPS instance");
        }
        // No fix (GPS_FIX_TYPE_NO_GPS / NO_FIX): the position fields are not a
        // measurement (often 0/0, or a stale guess), so no sample.
        if g.fix_type < 2 {
            return self.ignore(name, "no fix (fix_type 0 or 1)");
        }
        if time_usec != 0 && self.last_gps_time_usec.replace(time_usec) == Some(time_usec) {
            return self.ignore(name, "same fix again (repeated time_usec)");
        }
        let Some((boot_us, src)) = self.clock.gps_to_boot(time_usec, origin.arrival_unix_us) else {
            return self.reject(
                name,
                Rejected {
                    field: "time_usec",
                    why: "cannot be put on the boot clock yet (no SYSTEM_TIME, no arrival time)",
                },
                origin,
            );
        };
        match gps::to_sample(g, boot_us) {
            Ok(s) => {
                *self.stats.gps_time.entry(src).or_insert(0) += 1;
                out(Decoded::Sample(Sample::Gps(s)));
            }
            Err(r) => self.reject(name, r, origin),
        }
    }

    fn emit_estimate(
        &mut self,
        r: Result<AutopilotEstimate, Rejected>,
        name: &'static str,
        origin: FrameOrigin,
        out: &mut impl FnMut(Decoded),
    ) {
        match r {
            Ok(e) => out(Decoded::Autopilot(e)),
            Err(r) => self.reject(name, r, origin),
        }
    }

    fn ignore(&mut self, name: &'static str, why: &'static str) {
        *self.stats.ignored.entry((name, why)).or_insert(0) += 1;
    }

    fn reject(&mut self, name: &'static str, r: Rejected, origin: FrameOrigin) {
        *self.stats.rejected.entry((name, r)).or_insert(0) += 1;
        self.log_once(name, || format!("{name} {origin}: sample rejected ({r}); further rejections of {name} are counted, not logged"));
    }

    /// Log `msg` the first time `key` is seen.
    fn log_once(&mut self, key: &'static str, msg: impl FnOnce() -> String) {
        if self.logged.insert(key) {
            tracing::warn!("{}", msg());
        }
    }
}

fn int_imu(
    time_boot_ms: u32,
    acc: [i16; 3],
    gyro: [i16; 3],
    mag: [i16; 3],
    temperature_cdeg: i16,
) -> IntImu {
    IntImu {
        time_us: time_boot_ms as u64 * 1000,
        acc,
        gyro,
        mag,
        temperature_cdeg,
    }
}
