//! Helpers shared by the integration tests: frame builders and tlog writers.

use std::path::PathBuf;

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion};
use mavnav::wire::frame::encode_frame;

/// The shared data folder: `$MAVNAV_DATA_DIR` or `../shared/data` from the repo root.
pub fn data_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("MAVNAV_DATA_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    dir.is_dir().then_some(dir)
}

/// [`data_dir`], or `None` after saying that the test skips and why.
pub fn data_dir_or_skip() -> Option<PathBuf> {
    let dir = data_dir();
    if dir.is_none() {
        println!(
            "SKIPPED: shared data folder not found (set MAVNAV_DATA_DIR or put it at ../shared/data)"
        );
    }
    dir
}

pub fn header(sysid: u8, seq: u8) -> MavHeader {
    MavHeader {
        system_id: sysid as u32,
        component_id: 1,
        sequence: seq,
    }
}

/// Appends tlog records `[u64 BE UNIX µs][frame]`.
#[derive(Default)]
pub struct TlogWriter {
    pub bytes: Vec<u8>,
    seq: u8,
}

impl TlogWriter {
    pub fn record(&mut self, unix_us: u64, sysid: u8, version: MavlinkVersion, msg: &MavMessage) {
        self.bytes.extend_from_slice(&unix_us.to_be_bytes());
        encode_frame(version, header(sysid, self.seq), msg, &mut self.bytes);
        self.seq = self.seq.wrapping_add(1);
    }

    pub fn v2(&mut self, unix_us: u64, msg: &MavMessage) {
        self.record(unix_us, 1, MavlinkVersion::V2, msg);
    }
}
