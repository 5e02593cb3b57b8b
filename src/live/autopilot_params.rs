//! What the autopilot's own parameters tell the filter, read with
//! PARAM_REQUEST_READ on connect (and after a reboot).
//!
//! - **PX4 `EKF2_GPS_DELAY`** (ms): PX4 stamps GPS_RAW_INT with the time its
//!   driver published the fix (`sensor_gps.timestamp`, or 0 when the
//!   receiver has no UTC time: then mavnav stamps it on arrival) and EKF2
//!   takes the fix as valid that long before. That is what mavnav's
//!   `gps.delay_ms` means, so unless the user's config file sets
//!   `gps.delay_ms` the autopilot's value replaces the preset's guess (the
//!   px4 preset's 110 ms is PX4's default; its SIH simulator sets 0).
//! - **PX4 `IMU_INTEG_RATE`** (Hz): HIGHRES_IMU goes out once per
//!   `vehicle_imu` integration, so it comes at most at this rate — and at
//!   the sensor's rate divided by a whole number of samples per integration
//!   (a 250 Hz sensor and 200 Hz asked give 125 Hz). Said beside the rate
//!   that arrives.
//! - **PX4 `EKF2_EV_DELAY`** (ms): how old EKF2 takes our estimates to be;
//!   the summary compares it with the latency measured on its clock.
//! - **ArduPilot `GPS1_DELAY_MS`** (`GPS_DELAY_MS` before 4.6): read and said
//!   only — 0 there means "the receiver driver's own lag", not zero.
//!
//! Each name is asked up to [`MAX_ASKS`] times, [`ASK_EVERY`] apart; one the
//! autopilot does not know (no PARAM_VALUE) is given up and said once.

use std::time::{Duration, Instant};

use mavlink::dialects::common::{MavParamType, PARAM_REQUEST_READ_DATA, PARAM_VALUE_DATA};

/// Ask again this long after an unanswered request.
pub const ASK_EVERY: Duration = Duration::from_secs(2);
/// Requests per name before giving up.
pub const MAX_ASKS: u32 = 4;

/// The parameters read, per autopilot family.
const PX4_PARAMS: [&str; 3] = ["EKF2_GPS_DELAY", "IMU_INTEG_RATE", "EKF2_EV_DELAY"];
const ARDUPILOT_PARAMS: [&str; 2] = ["GPS1_DELAY_MS", "GPS_DELAY_MS"];

/// Which autopilot's conventions (names, value encoding).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Family {
    Px4,
    ArduPilot,
}

/// One parameter: asked how often, when last, its value once answered.
#[derive(Debug, Clone, Copy)]
struct Wanted {
    name: &'static str,
    asks: u32,
    last_ask: Option<Instant>,
    value: Option<f64>,
}

/// The parameters of the autopilot being talked to.
#[derive(Debug, Clone, Default)]
pub struct AutopilotParams {
    family: Option<Family>,
    wanted: Vec<Wanted>,
}

/// What a PARAM_VALUE told.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Learned {
    pub name: &'static str,
    pub value: f64,
}

impl AutopilotParams {
    /// Start asking an autopilot of `family` (again after a reboot).
    pub fn start(&mut self, family: Family) {
        let names: &[&'static str] = match family {
            Family::Px4 => &PX4_PARAMS,
            Family::ArduPilot => &ARDUPILOT_PARAMS,
        };
        self.family = Some(family);
        self.wanted = names
            .iter()
            .map(|&name| Wanted {
                name,
                asks: 0,
                last_ask: None,
                value: None,
            })
            .collect();
    }

    /// Whether reading has started.
    pub fn started(&self) -> bool {
        self.family.is_some()
    }

    /// Forget (autopilot reboot): [`AutopilotParams::start`] again when it is back.
    pub fn reboot(&mut self) {
        *self = AutopilotParams::default();
    }

    /// The requests due now, to system `target`'s autopilot, and the names
    /// given up on at this call (asked [`MAX_ASKS`] times, never answered).
    pub fn due(
        &mut self,
        now: Instant,
        target: u8,
    ) -> (Vec<PARAM_REQUEST_READ_DATA>, Vec<&'static str>) {
        let mut out = Vec::new();
        let mut given_up = Vec::new();
        for w in self.wanted.iter_mut().filter(|w| w.value.is_none()) {
            if w.last_ask
                .is_some_and(|t| now.duration_since(t) < ASK_EVERY)
            {
                continue;
            }
            if w.asks >= MAX_ASKS {
                if w.asks == MAX_ASKS {
                    given_up.push(w.name);
                    w.asks += 1;
                }
                continue;
            }
            w.asks += 1;
            w.last_ask = Some(now);
            out.push(request(target, w.name));
        }
        (out, given_up)
    }

    /// A PARAM_VALUE from the autopilot: the value, if it is one asked for.
    pub fn on_value(&mut self, p: &PARAM_VALUE_DATA) -> Option<Learned> {
        let family = self.family?;
        let name = name_of(&p.param_id[..]);
        let w = self.wanted.iter_mut().find(|w| w.name == name)?;
        let value = decode_value(p, family)?;
        let first = w.value.is_none();
        w.value = Some(value);
        first.then_some(Learned {
            name: w.name,
            value,
        })
    }

    /// The value of `name`, once answered.
    pub fn value(&self, name: &str) -> Option<f64> {
        self.wanted
            .iter()
            .find(|w| w.name == name)
            .and_then(|w| w.value)
    }
}

/// PARAM_REQUEST_READ of `name` (by name: `param_index = -1`).
fn request(target: u8, name: &str) -> PARAM_REQUEST_READ_DATA {
    let mut id = [0u8; 16];
    for (d, s) in id.iter_mut().zip(name.bytes()) {
        *d = s;
    }
    PARAM_REQUEST_READ_DATA {
        param_index: -1,
        target_system: target,
        target_component: 1,
        param_id: id.into(),
    }
}

/// A parameter id: up to 16 bytes, NUL-terminated when shorter.
fn name_of(id: &[u8]) -> &str {
    let end = id.iter().position(|&b| b == 0).unwrap_or(id.len());
    std::str::from_utf8(&id[..end]).unwrap_or("")
}

/// The value a PARAM_VALUE carries. A float is a float; an integer is sent
/// by PX4 as its bytes in the float's place (MAV_PROTOCOL_CAPABILITY_
/// PARAM_ENCODE_BYTEWISE) and by ArduPilot as the float nearest it
/// (PARAM_ENCODE_C_CAST). Non-finite values are not values.
fn decode_value(p: &PARAM_VALUE_DATA, family: Family) -> Option<f64> {
    use MavParamType as T;
    let bits = p.param_value.to_bits();
    let v = match (p.param_type, family) {
        (T::MAV_PARAM_TYPE_REAL32 | T::MAV_PARAM_TYPE_REAL64, _) | (_, Family::ArduPilot) => {
            p.param_value as f64
        }
        (T::MAV_PARAM_TYPE_INT32, Family::Px4) => bits as i32 as f64,
        (T::MAV_PARAM_TYPE_UINT32, Family::Px4) => bits as f64,
        (T::MAV_PARAM_TYPE_INT16, Family::Px4) => bits as u16 as i16 as f64,
        (T::MAV_PARAM_TYPE_UINT16, Family::Px4) => (bits & 0xffff) as f64,
        (T::MAV_PARAM_TYPE_INT8, Family::Px4) => bits as u8 as i8 as f64,
        (T::MAV_PARAM_TYPE_UINT8, Family::Px4) => (bits & 0xff) as f64,
        _ => return None,
    };
    v.is_finite().then_some(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn value(name: &str, v: f32, t: MavParamType) -> PARAM_VALUE_DATA {
        PARAM_VALUE_DATA {
            param_value: v,
            param_count: 1000,
            param_index: 7,
            param_id: request(1, name).param_id,
            param_type: t,
        }
    }

    #[test]
    fn asks_each_name_until_answered_then_gives_up_once() {
        let mut p = AutopilotParams::default();
        p.start(Family::Px4);
        let t0 = Instant::now();
        let (reqs, gone) = p.due(t0, 1);
        assert_eq!(reqs.len(), 3);
        assert!(gone.is_empty());
        assert_eq!(name_of(&reqs[0].param_id[..]), "EKF2_GPS_DELAY");
        assert_eq!((reqs[0].param_index, reqs[0].target_system), (-1, 1));
        // Not again before ASK_EVERY.
        assert!(p.due(t0 + Duration::from_millis(100), 1).0.is_empty());
        let got = p.on_value(&value(
            "EKF2_GPS_DELAY",
            0.0,
            MavParamType::MAV_PARAM_TYPE_REAL32,
        ));
        assert_eq!(
            got,
            Some(Learned {
                name: "EKF2_GPS_DELAY",
                value: 0.0
            })
        );
        // Answered once: a second copy is not news.
        assert_eq!(
            p.on_value(&value(
                "EKF2_GPS_DELAY",
                0.0,
                MavParamType::MAV_PARAM_TYPE_REAL32
            )),
            None
        );
        let mut t = t0;
        let mut gone_all = vec![];
        for _ in 0..10 {
            t += ASK_EVERY;
            let (reqs, gone) = p.due(t, 1);
            assert!(
                reqs.iter()
                    .all(|r| name_of(&r.param_id[..]) != "EKF2_GPS_DELAY")
            );
            gone_all.extend(gone);
        }
        assert_eq!(gone_all, vec!["IMU_INTEG_RATE", "EKF2_EV_DELAY"]);
        assert_eq!(p.value("EKF2_GPS_DELAY"), Some(0.0));
    }

    #[test]
    fn px4_integers_are_bytewise_ardupilot_integers_are_cast() {
        let mut p = AutopilotParams::default();
        p.start(Family::Px4);
        let bytewise = f32::from_bits(200);
        let got = p.on_value(&value(
            "IMU_INTEG_RATE",
            bytewise,
            MavParamType::MAV_PARAM_TYPE_INT32,
        ));
        assert_eq!(got.map(|l| l.value), Some(200.0));
        let mut a = AutopilotParams::default();
        a.start(Family::ArduPilot);
        let got = a.on_value(&value(
            "GPS1_DELAY_MS",
            120.0,
            MavParamType::MAV_PARAM_TYPE_INT16,
        ));
        assert_eq!(got.map(|l| l.value), Some(120.0));
        // Not asked for, or not a number: nothing.
        assert!(
            a.on_value(&value(
                "SERIAL1_BAUD",
                57.0,
                MavParamType::MAV_PARAM_TYPE_INT32
            ))
            .is_none()
        );
        assert!(
            a.on_value(&value(
                "GPS_DELAY_MS",
                f32::NAN,
                MavParamType::MAV_PARAM_TYPE_REAL32
            ))
            .is_none()
        );
    }

    #[test]
    fn a_sixteen_character_name_has_no_terminator() {
        let r = request(1, "ABCDEFGHIJKLMNOP");
        assert_eq!(name_of(&r.param_id[..]), "ABCDEFGHIJKLMNOP");
    }
}
