//! Recorded MAVLink files: standard tlogs (records of `[u64 big-endian UNIX
//! µs][one MAVLink v1 or v2 frame]`, as QGroundControl, Mission Planner,
//! MAVProxy and pymavlink write them) and raw MAVLink byte streams (no
//! timestamps). The file is read in fixed chunks through the streaming
//! [`Deframer`], so corrupt bytes, CRC failures and a truncated tail are
//! counted and skipped with their byte offsets while every valid frame is
//! still read.

use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};

use crate::wire::frame::{Deframer, FrameStats, Record};

/// How the file is laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileFormat {
    /// `[u64 BE UNIX µs][frame]` records.
    Tlog,
    /// A bare MAVLink byte stream.
    Raw,
}

/// A file that cannot be opened or read, or holds no MAVLink: one line
/// naming the file, what went wrong and what to do.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read {path}: {source} (check the path and permissions)")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Not one CRC-checked frame in the whole file (empty, not MAVLink, or
    /// read in the other layout): replaying it would "succeed" with nothing.
    #[error("{path}: no valid MAVLink frame found in {bytes} bytes read as {}; {}", format.describe(), format.other_hint())]
    NoFrames {
        path: PathBuf,
        bytes: u64,
        format: FileFormat,
    },
}

impl FileFormat {
    fn describe(self) -> &'static str {
        match self {
            FileFormat::Tlog => "a tlog ([u64 BE UNIX µs][frame] records)",
            FileFormat::Raw => "a bare MAVLink stream (--raw)",
        }
    }

    /// The fix when the file is in the other layout.
    fn other_hint(self) -> &'static str {
        match self {
            FileFormat::Tlog => {
                "is it a tlog? If it is a bare MAVLink byte stream (no timestamps), add --raw"
            }
            FileFormat::Raw => {
                "is it a bare MAVLink stream? If it is a tlog (timestamped records), drop --raw"
            }
        }
    }
}

const CHUNK: usize = 64 * 1024;

/// Reads one recorded file, record by record.
pub struct TlogReader {
    path: PathBuf,
    format: FileFormat,
    file: File,
    len: u64,
    deframer: Deframer,
}

impl TlogReader {
    /// Open `path`; fails with an error naming the file.
    pub fn open(path: &Path, format: FileFormat) -> Result<TlogReader, ReadError> {
        let err = |source| ReadError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::open(path).map_err(err)?;
        let meta = file.metadata().map_err(err)?;
        if meta.is_dir() {
            return Err(err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "is a directory",
            )));
        }
        let name = path.display().to_string();
        let deframer = match format {
            FileFormat::Tlog => Deframer::tlog(name),
            FileFormat::Raw => Deframer::raw(name),
        };
        Ok(TlogReader {
            path: path.to_path_buf(),
            format,
            file,
            len: meta.len(),
            deframer,
        })
    }

    /// File size, bytes (for progress).
    pub fn file_len(&self) -> u64 {
        self.len
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Read to the end, giving every record to `on_record` and the bytes read
    /// so far to `on_progress` after each chunk. A file without a single
    /// valid frame is an error ([`ReadError::NoFrames`]), not an empty run.
    pub fn read_all(
        &mut self,
        mut on_record: impl FnMut(&Record),
        mut on_progress: impl FnMut(u64),
    ) -> Result<(), ReadError> {
        let mut chunk = vec![0u8; CHUNK];
        let mut done = 0u64;
        loop {
            let n = match self.file.read(&mut chunk) {
                Ok(0) => break,
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(ReadError::Io {
                        path: self.path.clone(),
                        source,
                    });
                }
            };
            self.deframer.push(&chunk[..n], &mut on_record);
            done += n as u64;
            on_progress(done);
        }
        self.deframer.finish(&mut on_record);
        // Frames of ids outside the common dialect do not count: their CRC
        // cannot be checked, and random bytes make one now and then.
        if self.deframer.stats().frames == 0 {
            return Err(ReadError::NoFrames {
                path: self.path.clone(),
                bytes: done,
                format: self.format,
            });
        }
        Ok(())
    }

    /// What the deframer counted.
    pub fn stats(&self) -> &FrameStats {
        self.deframer.stats()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_file_error_names_the_file() {
        let e = TlogReader::open(Path::new("/nonexistent/dir/flight.tlog"), FileFormat::Tlog)
            .err()
            .expect("missing file is an error");
        let msg = e.to_string();
        assert!(msg.contains("/nonexistent/dir/flight.tlog"), "{msg}");
        assert!(!msg.contains('\n'), "one line: {msg}");
    }
}
