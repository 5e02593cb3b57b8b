//! Which autopilot the mock imitates, as named on the command line
//! (`px4` | `ardupilot`). What each one does differently lives beside its
//! encoders, in [`crate::wire::px4`] and [`crate::wire::ardupilot`].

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
