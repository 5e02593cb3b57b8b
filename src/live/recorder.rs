//! `mavnav run --record FILE`: every frame received, as a standard tlog
//! (`[u64 big-endian UNIX µs of arrival][frame]`, what QGroundControl and
//! pymavlink write), so a flight can be replayed with `mavnav replay FILE`
//! and read by any MAVLink tool. Frames are written unsigned with their CRC
//! computed anew; ids outside the common dialect (ArduPilot's
//! EKF_STATUS_REPORT) are left out and counted. Buffered, flushed once a
//! second and at the end; a write error is logged once and ends the
//! recording, never the run.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use tracing::{info, warn};

use crate::link::Received;
use crate::wire::frame::MAX_FRAME_LEN;

/// A tlog being written.
pub(super) struct Recorder {
    path: PathBuf,
    out: Option<BufWriter<File>>,
    buf: [u8; MAX_FRAME_LEN],
    /// Frames written.
    pub(super) frames: u64,
    /// Frames left out (ids outside the common dialect).
    pub(super) left_out: u64,
}

impl Recorder {
    /// Create (or truncate) `path`; the error names the file.
    pub(super) fn create(path: &Path) -> anyhow::Result<Recorder> {
        let file = File::create(path).map_err(|e| {
            anyhow::anyhow!(
                "cannot create the recording {}: {e} (check the directory exists and is writable)",
                path.display()
            )
        })?;
        info!(path = %path.display(), "recording every received frame (tlog)");
        Ok(Recorder {
            path: path.to_path_buf(),
            out: Some(BufWriter::with_capacity(64 * 1024, file)),
            buf: [0; MAX_FRAME_LEN],
            frames: 0,
            left_out: 0,
        })
    }

    /// Append one received frame.
    pub(super) fn write(&mut self, r: &Received) {
        let Some(out) = self.out.as_mut() else { return };
        let Some(n) = r.frame.write_wire(&mut self.buf) else {
            self.left_out += 1;
            return;
        };
        let ok = out
            .write_all(&r.arrival_unix_us.to_be_bytes())
            .and_then(|_| out.write_all(&self.buf[..n]));
        match ok {
            Ok(()) => self.frames += 1,
            Err(e) => self.fail(e),
        }
    }

    /// Push what is buffered to the file.
    pub(super) fn flush(&mut self) {
        if let Some(out) = self.out.as_mut()
            && let Err(e) = out.flush()
        {
            self.fail(e);
        }
    }

    fn fail(&mut self, e: std::io::Error) {
        warn!(path = %self.path.display(), frames = self.frames, "recording stopped: {e}");
        self.out = None;
    }

    /// Flush and close; logs what was written.
    pub(super) fn finish(mut self) {
        self.flush();
        info!(
            path = %self.path.display(),
            frames = self.frames,
            left_out = self.left_out,
            "recording closed (ids outside the common dialect left out)"
        );
    }
}
