//! What the two flavours do differently, behind one trait: [`FlavourBehaviour`]
//! is implemented beside each flavour's encoders ([`super::px4::Px4`],
//! [`super::ardupilot::ArduPilot`]); the autopilot picks one when it starts
//! ([`super::behaviour_of`]) and asks it, instead of matching on the flavour.
//! Everything both flavours do alike stays in the autopilot.

use mavlink::dialects::common::{MavAutopilot, MavMessage, PARAM_VALUE_DATA, TIMESYNC_DATA};
use nalgebra::Vector3;

use crate::acceptance::Rules;
use crate::scenario::Scenario;
use crate::sensors::onboard::OnboardEstimate;
use crate::streams::{Schedule, StreamTable};
use crate::timesync::Px4Timesync;

/// Where a flavour sends its frames: the autopilot encodes them (its
/// sequence counter), counts them and hands them on, stamped with the
/// current scenario time.
pub trait Outbox {
    /// Send one common-dialect message.
    fn send(&mut self, msg: &MavMessage);
    /// Send one message outside the common dialect, framed from its payload
    /// (see [`super::FrameWriter::encode_raw_into`]) and counted as `name`.
    fn send_raw(&mut self, name: &'static str, msgid: u32, crc_extra: u8, payload: &[u8]);
}

/// What the autopilot's EKF status reports see at one step.
#[derive(Debug, Clone, Copy)]
pub struct EkfView<'a> {
    /// Boot clock, µs.
    pub boot_us: u64,
    /// Slack of the stream schedule, µs.
    pub tol_us: u64,
    /// The companion's estimate is fused (flowing without a gap for long enough).
    pub fused: bool,
    /// Horizontal aiding: GPS, or the companion's estimate once fused.
    pub aided: bool,
    /// The autopilot's own estimate.
    pub onboard: &'a OnboardEstimate,
}

/// One flavour's own ways: the default streams, the clock of its GPS
/// stamps, its EKF's acceptance rules and status messages, its side of
/// TIMESYNC. State it keeps (an echo, an announcement) is forgotten at a
/// reboot.
pub trait FlavourBehaviour: Send {
    /// HEARTBEAT `autopilot`.
    fn heartbeat_autopilot(&self) -> MavAutopilot;

    /// The streams it sends unasked, `(message id, interval µs)`, and those
    /// it knows but sends only when asked (`None`); SET_MESSAGE_INTERVAL of
    /// any other id is denied.
    fn default_streams(&self, sc: &Scenario) -> Vec<(u32, Option<u64>)>;

    /// What it subtracts from HIGHRES_IMU at scenario time `t_s`: accel
    /// m/s², gyro rad/s, mag G (PX4: EKF2's bias estimates; zero elsewhere).
    fn highres_bias(&self, _t_s: f64) -> [Vector3<f64>; 3] {
        [Vector3::zeros(); 3]
    }

    /// How its stream scheduler decides a message is due.
    fn stream_schedule(&self) -> Schedule;

    /// GPS_RAW_INT `time_usec` for a fix arriving at boot time `boot_us`,
    /// UNIX time `unix_us`.
    fn gps_time_usec(&self, boot_us: u64, unix_us: u64) -> u64;

    /// The rules its EKF applies to incoming estimates.
    fn rules(&self) -> Rules;

    /// The PARAM_VALUE it answers a PARAM_REQUEST_READ of `name` with
    /// (`None`: a name it does not have, left unanswered). The few
    /// parameters a companion reads to know its data: their values are
    /// what the scenario simulates, as a correctly set-up autopilot holds.
    fn parameter(&self, name: &str) -> Option<PARAM_VALUE_DATA>;

    /// A TIMESYNC answer (`tc1` ≠ 0) to one of its requests arrived at boot
    /// time `boot_us`.
    fn timesync_answer(&self, ts: &TIMESYNC_DATA, boot_us: u64, filter: &mut Px4Timesync);

    /// An incoming estimate passed its rules; `synced_stamp` is its
    /// `time_usec` as PX4's TIMESYNC maps it (ODOMETRY and
    /// VISION_POSITION_ESTIMATE), `new_run` whether it starts a new run of
    /// estimates (the previous one timed out).
    fn estimate_accepted(&mut self, msg: &MavMessage, synced_stamp: Option<u64>, new_run: bool);

    /// The streams of its own, after the common ones of a step: TIMESYNC
    /// requests, what it tells about its EKF.
    fn send_own_streams(&mut self, v: &EkfView, streams: &mut StreamTable, tx: &mut dyn Outbox);

    /// Forget the state kept (an autopilot reboot).
    fn reboot(&mut self);
}
