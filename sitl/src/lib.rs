//! Mock autopilot: simulates a vehicle (truth), its sensors, and speaks MAVLink
//! like PX4 or ArduPilot. It shares no code with the `mavnav` estimator, so a
//! bug cannot hide in both: its own geodesy, gravity, sensor models and unit
//! conversions.
//!
//! # API
//! - [`Scenario::load`]`(name_or_path)`, [`list_scenarios`]`()` — shipped
//!   scenarios (`survey`, `figure8`, `cruise`, `air_start`) or a TOML file.
//! - [`record`]`(&scenario, flavour, tlog_path, truth_csv_path) -> RecordSummary`
//!   — the flight as a tlog (`[u64 BE UNIX µs][MAVLink 2 frame]`, stamped at
//!   arrival after link faults) and the truth CSV ([`record::TRUTH_HEADER`]),
//!   as fast as possible, no network. [`record_to_writers`] for memory.
//! - [`run_on_link`]`(&scenario, flavour, "udpout:127.0.0.1:14550", speed, duration)`
//!   `-> LiveScore` — live on UDP; [`LinkEndpoint`] + [`run_on_endpoint`] with
//!   [`RunOptions`] for a pre-bound socket (port 0) and a live status channel.
//! - [`score_csv`]`(estimates_csv, truth_csv) -> ScoreReport` (Display: a table).
//! - Lower level: [`Autopilot`] (step the simulation, feed datagrams),
//!   [`acceptance`] (PX4 / ArduPilot ODOMETRY rules), [`timesync::Px4Timesync`].
//!
//! # Frames and units
//! Truth is in the NED tangent frame at the scenario origin (earth-fixed), body
//! FRD, `q_nb` body → NED (Hamilton, w first). Accelerometers measure specific
//! force (at rest, level: z ≈ −9.8 m/s²); gyros measure the rate relative to
//! inertial space, earth rotation included (ω_ib = ω_nb + R_nbᵀ ω_ie).

pub mod acceptance;
pub mod autopilot;
pub mod faults;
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
pub mod wire;

pub use autopilot::Autopilot;
pub use live::{LinkEndpoint, LiveScore, RunOptions, run_on_endpoint, run_on_link};
pub use record::{RecordSummary, record, record_to_writers};
pub use scenario::{Scenario, list_scenarios};
pub use score::{ScoreOptions, ScoreReport, score_csv, score_csv_with};

use std::fmt;
use std::str::FromStr;

/// Which autopilot to imitate on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Flavour {
    /// PX4: HIGHRES_IMU, boot-time GPS stamps, TIMESYNC requests.
    Px4,
    /// ArduPilot: SCALED_IMU / SCALED_IMU2 / RAW_IMU, UNIX-time GPS stamps.
    ArduPilot,
}

impl FromStr for Flavour {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> anyhow::Result<Flavour> {
        match s.to_ascii_lowercase().as_str() {
            "px4" => Ok(Flavour::Px4),
            "ardupilot" | "apm" | "ardupilotmega" => Ok(Flavour::ArduPilot),
            _ => anyhow::bail!("unknown flavour `{s}` (use px4 or ardupilot)"),
        }
    }
}

impl fmt::Display for Flavour {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Flavour::Px4 => "px4",
            Flavour::ArduPilot => "ardupilot",
        })
    }
}
