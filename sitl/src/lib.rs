//! Mock autopilot: simulates a vehicle (truth), its sensors, and speaks MAVLink
//! like PX4 or ArduPilot. It shares no code with the `mavnav` estimator, so a
//! bug cannot hide in both: its own geodesy, gravity, sensor models and unit
//! conversions.
//!
//! # API (what `mavnav sitl` / `demo` / `score` call)
//! - [`Scenario::load`]`(name_or_path) -> anyhow::Result<Scenario>` and
//!   [`list_scenarios`]`() -> Vec<&'static str>`: shipped scenarios (`survey`,
//!   `figure8`, `cruise`, `air_start`, `survey_faults`), embedded so names work
//!   from any directory, or a TOML file path. [`Scenario::from_toml_str`] for
//!   text; fields are public (tests may edit `faults`, `duration_s`, …).
//! - [`Flavour`] (`px4` | `ardupilot`, `FromStr` + `Display`).
//! - [`record()`]`(&sc, flavour, tlog_path, truth_csv_path) -> anyhow::Result<RecordSummary>`:
//!   as fast as possible, no network. The tlog is `[u64 BE UNIX µs][MAVLink 2
//!   frame]` per frame, stamped at arrival (after scripted link faults). The
//!   truth CSV has exactly the columns of [`record::TRUTH_HEADER`], one row per
//!   IMU sample, `time_usec` = autopilot boot µs (restarts at a reboot), x/y/z
//!   NED from the scenario origin (= the first row), biases = the true biases
//!   of IMU 1 (body, rad/s and m/s²). [`record_to_writers`] writes to memory.
//! - [`run_on_link`]`(&sc, flavour, url, speed, duration_s: Option<f64>) -> anyhow::Result<LiveScore>`
//!   (async, tokio UDP; `url` = `udpout:HOST:PORT` or `udpin:HOST:PORT`).
//!   For port 0 and a live status: [`LinkEndpoint::open`]`(url)` →
//!   [`LinkEndpoint::local_addr`], or [`LinkEndpoint::from_socket`] with a
//!   pre-bound socket, then [`run_on_endpoint`]`(&sc, flavour, endpoint,
//!   `[`RunOptions`]` { speed, duration_s, status: Some(watch::Sender<LiveScore>), wait_for_peer_s })`.
//!   `speed` = simulated s per wall s (> 0; use `record` for "as fast as
//!   possible"). [`LiveScore`] has `Display` (a summary) and
//!   [`LiveScore::status_line`] (one line).
//! - [`score_csv`]`(estimates_csv, truth_csv) -> anyhow::Result<ScoreReport>`
//!   (`Display`: a table), [`score_csv_with`] + [`ScoreOptions`] for a time
//!   window (e.g. a GPS outage).
//! - Lower level: [`Autopilot`] (step the simulation, feed it datagrams),
//!   [`wire::FlavourBehaviour`] (what a flavour does differently, implemented
//!   beside its encoders by [`wire::px4::Px4`] and [`wire::ardupilot::ArduPilot`]),
//!   [`acceptance`] (PX4 / ArduPilot ODOMETRY rules), [`timesync::Px4Timesync`]
//!   (PX4's offset filter), [`truth::TruthModel`], the sensor models
//!   ([`sensors::suite::SensorSuite`] samples them all on the IMU's clock).
//!
//! # What each flavour sends (defaults; MAV_CMD_SET_MESSAGE_INTERVAL changes them)
//! - PX4 (HEARTBEAT `MAV_AUTOPILOT_PX4`): HIGHRES_IMU at the IMU rate (200 Hz)
//!   with honest `fields_updated`; SCALED_PRESSURE 50 Hz; GPS_RAW_INT per fix
//!   (5 Hz), `time_usec` = boot µs at **arrival** (the fix is valid
//!   `gps.latency_ms`, default 60 ms, earlier); ATTITUDE and
//!   ATTITUDE_QUATERNION 50 Hz, LOCAL_POSITION_NED 30 Hz (the autopilot's own
//!   estimate: truth + slowly varying errors); SYSTEM_TIME and HEARTBEAT 1 Hz;
//!   EXTENDED_SYS_STATE 1 Hz (the land detector; see [`vehicle_state`]);
//!   TIMESYNC requests 10 Hz (id 111 can be sped up to the IMU rate with
//!   SET_MESSAGE_INTERVAL, which makes PX4's 500-exchange convergence quick).
//!   ESTIMATOR_STATUS 1 Hz (valid-output flags only: PX4 names no fused
//!   sources over MAVLink); ODOMETRY 30 Hz: its own estimate, or with
//!   `px4_odom_loopback` (PX4 `MAV_ODOM_LP`) the echo of the last accepted
//!   one, restamped on PX4's TIMESYNC clock.
//! - ArduPilot (`MAV_AUTOPILOT_ARDUPILOTMEGA`): SCALED_IMU, RAW_IMU (IMU 1) and
//!   SCALED_IMU2 (IMU 2, independent errors) at 50 Hz in mG / mrad/s / mgauss;
//!   SCALED_PRESSURE 50 Hz; GPS_RAW_INT per fix with `time_usec` = UNIX µs of
//!   the fix's validity (map it with SYSTEM_TIME); ATTITUDE and
//!   LOCAL_POSITION_NED 10 Hz; SYSTEM_TIME, HEARTBEAT 1 Hz. HIGHRES_IMU only
//!   when requested (capped at the IMU rate), EXTENDED_SYS_STATE too.
//!   Answers TIMESYNC, sends none.
//!   EKF_STATUS_REPORT (#193, ardupilotmega dialect, framed raw) at 1 Hz, and
//!   STATUSTEXT "EKF3 IMU0/IMU1 is using external nav data" once accepted
//!   estimates have flowed for 1 s without a gap over 300 ms.
//! - Both answer COMMAND_LONG (sysid 1 / compid 1 or broadcast) with
//!   COMMAND_ACK: SET_MESSAGE_INTERVAL (param2 > 0 µs, 0 = default, < 0 =
//!   off; unknown ids DENIED), REQUEST_MESSAGE(MESSAGE_INTERVAL) and
//!   GET_MESSAGE_INTERVAL (answered with MESSAGE_INTERVAL), others
//!   UNSUPPORTED. A reboot forgets requested intervals and restarts sequence
//!   numbers, the boot clock and TIMESYNC.
//! - Incoming ODOMETRY / VISION_POSITION_ESTIMATE / VISION_SPEED_ESTIMATE are
//!   scored against the truth at their `time_usec` (autopilot boot clock) and
//!   checked by both PX4's and ArduPilot's acceptance rules ([`acceptance`]).
//!
//! # Frames and units
//! Truth is in the NED tangent frame at the scenario origin (earth-fixed, so no
//! transport rate), body FRD, `q_nb` body → NED (Hamilton, w first).
//! Accelerometers measure specific force f = a − g + 2 ω_ie × v (at rest,
//! level: z ≈ −9.8 m/s²) with WGS-84 normal gravity along the local vertical;
//! gyros measure the rate relative to inertial space, earth rotation included
//! (ω_ib = ω_nb + R_nbᵀ ω_ie). Altitudes are MSL with the geoid undulation
//! taken as 0 (GPS `alt_ellipsoid` = `alt`). The magnetic field is the WMM
//! field at the origin and scenario date, in gauss.

pub mod acceptance;
pub mod autopilot;
pub mod faults;
pub mod flavour;
pub mod geodesy;
pub mod link;
pub mod live;
pub mod live_score;
pub mod record;
pub mod scenario;
pub mod score;
pub mod sensors;
pub mod streams;
pub mod timesync;
pub mod trajectory;
pub mod truth;
pub mod vehicle_state;
pub mod wire;

pub use autopilot::Autopilot;
pub use flavour::Flavour;
pub use live::{LinkEndpoint, LiveScore, RunOptions, run_on_endpoint, run_on_link};
pub use record::{RecordSummary, record, record_to_writers};
pub use scenario::{Scenario, list_scenarios};
pub use score::{ScoreOptions, ScoreReport, score_csv, score_csv_with};
