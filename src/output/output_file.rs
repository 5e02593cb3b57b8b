//! An output file (`replay --out`, `decode --out`) written beside its
//! destination and moved into place once complete:
//! - a run that fails part-way (an unreadable input, a full disk) leaves the
//!   previous file as it was, and no partial one;
//! - an existing file is removed before the move instead of being truncated
//!   or renamed over: ext4 (`auto_da_alloc`) writes a file that replaces
//!   another back to disk as it is closed or moved, which cost a 17 MB
//!   estimates CSV about 10 ms (`cargo bench --bench replay`, the
//!   `overwrite` case).
//!
//! A destination that exists and is not a plain regular file — `/dev/null`,
//! `/dev/stdout`, a FIFO, a symlink, a read-only file (which then fails to
//! open, as before) or a file with other hard links (which must see the new
//! content) — is written in place, as before.

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use tempfile::NamedTempFile;

/// See the module documentation. Dropped without [`OutputFile::commit`],
/// the staged file is deleted.
pub struct OutputFile {
    inner: Inner,
    dest: PathBuf,
}

enum Inner {
    InPlace(File),
    Staged(NamedTempFile),
}

impl OutputFile {
    /// Open `dest` for writing (staged beside it when it is a regular file
    /// or does not exist yet).
    pub fn create(dest: &Path) -> io::Result<OutputFile> {
        let in_place = fs::symlink_metadata(dest).is_ok_and(|m| !replaceable(&m));
        let inner = if in_place {
            Inner::InPlace(File::create(dest)?)
        } else {
            Inner::Staged(stage_beside(dest)?)
        };
        Ok(OutputFile {
            inner,
            dest: dest.to_path_buf(),
        })
    }

    /// Move the finished file into place (after everything was written and
    /// flushed).
    pub fn commit(self) -> io::Result<()> {
        match self.inner {
            Inner::InPlace(_) => Ok(()),
            Inner::Staged(tmp) => {
                // Removed first, so that the move replaces nothing (see the
                // module documentation); a destination that appeared as
                // something else in the meantime is not removed.
                if fs::symlink_metadata(&self.dest).is_ok_and(|m| replaceable(&m)) {
                    fs::remove_file(&self.dest)?;
                }
                tmp.persist(&self.dest).map(|_| ()).map_err(|e| e.error)
            }
        }
    }
}

/// Whether an existing destination may be replaced by a new file (see the
/// module documentation).
fn replaceable(m: &fs::Metadata) -> bool {
    #[cfg(unix)]
    let single_link = {
        use std::os::unix::fs::MetadataExt;
        m.nlink() <= 1
    };
    #[cfg(not(unix))]
    let single_link = true;
    m.file_type().is_file() && !m.permissions().readonly() && single_link
}

/// A new file in `dest`'s directory, named after it (`.NAME.XXXXXX.partial`),
/// with the permissions `File::create` would give (0666 less the umask).
fn stage_beside(dest: &Path) -> io::Result<NamedTempFile> {
    let dir = match dest.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = dest
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let prefix = format!(".{name}.");
    let mut b = tempfile::Builder::new();
    b.prefix(&prefix).suffix(".partial");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        b.permissions(fs::Permissions::from_mode(0o666));
    }
    b.tempfile_in(dir)
}

impl OutputFile {
    /// The file being written (the staged one, or the destination itself).
    fn file(&mut self) -> &mut File {
        match &mut self.inner {
            Inner::InPlace(f) => f,
            Inner::Staged(t) => t.as_file_mut(),
        }
    }
}

impl Write for OutputFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.file().write(buf)
    }

    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.file().write_all(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file().flush()
    }
}

/// `dest` opened as an [`OutputFile`] behind a `BufWriter`, the error naming
/// the file and the likely fix (what `replay --out` and `decode --out` open).
pub fn create_buffered(dest: &Path) -> anyhow::Result<BufWriter<OutputFile>> {
    OutputFile::create(dest)
        .map(BufWriter::new)
        .with_context(|| {
            format!(
                "cannot create {} (check the directory exists and is writable)",
                dest.display()
            )
        })
}

/// Flush `w` and move its finished file into place (see [`OutputFile::commit`]).
pub fn commit_buffered(w: BufWriter<OutputFile>) -> anyhow::Result<()> {
    let dest = w.get_ref().dest.clone();
    let file = w
        .into_inner()
        .map_err(|e| e.into_error())
        .with_context(|| format!("cannot write {}", dest.display()))?;
    file.commit()
        .with_context(|| format!("cannot move the finished file to {}", dest.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leftovers(dir: &Path) -> Vec<String> {
        fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".partial"))
            .collect()
    }

    #[test]
    fn a_committed_file_replaces_the_old_one_and_an_abandoned_one_leaves_it() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("est.csv");
        fs::write(&dest, "old\n").unwrap();
        {
            let mut f = OutputFile::create(&dest).unwrap();
            f.write_all(b"half a run").unwrap();
            // Dropped: the run failed.
        }
        assert_eq!(fs::read_to_string(&dest).unwrap(), "old\n");
        assert!(leftovers(dir.path()).is_empty());
        let mut f = OutputFile::create(&dest).unwrap();
        f.write_all(b"new\n").unwrap();
        // Until the commit the old file is still there.
        assert_eq!(fs::read_to_string(&dest).unwrap(), "old\n");
        f.commit().unwrap();
        assert_eq!(fs::read_to_string(&dest).unwrap(), "new\n");
        assert!(leftovers(dir.path()).is_empty());
    }

    #[test]
    fn a_new_file_gets_the_permissions_file_create_gives() {
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("plain.csv");
        File::create(&plain).unwrap();
        let dest = dir.path().join("new.csv");
        let mut f = OutputFile::create(&dest).unwrap();
        f.write_all(b"x").unwrap();
        f.commit().unwrap();
        let mode = |p: &Path| fs::metadata(p).unwrap().permissions();
        assert_eq!(mode(&dest), mode(&plain));
        assert_eq!(fs::read(&dest).unwrap(), b"x");
    }

    #[cfg(unix)]
    #[test]
    fn a_symlink_or_a_device_is_written_in_place() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("target.csv");
        fs::write(&target, "old").unwrap();
        let link = dir.path().join("link.csv");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        let mut f = OutputFile::create(&link).unwrap();
        f.write_all(b"through the link").unwrap();
        f.commit().unwrap();
        assert!(
            fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(fs::read_to_string(&target).unwrap(), "through the link");
        let mut null = OutputFile::create(Path::new("/dev/null")).unwrap();
        null.write_all(b"gone").unwrap();
        null.commit().unwrap();
        use std::os::unix::fs::FileTypeExt;
        assert!(
            fs::metadata("/dev/null")
                .unwrap()
                .file_type()
                .is_char_device()
        );
    }

    #[cfg(unix)]
    #[test]
    fn a_hard_linked_file_is_written_in_place_so_every_name_sees_it() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("est.csv");
        fs::write(&dest, "old").unwrap();
        let other = dir.path().join("other-name.csv");
        fs::hard_link(&dest, &other).unwrap();
        let mut f = OutputFile::create(&dest).unwrap();
        f.write_all(b"new").unwrap();
        f.commit().unwrap();
        assert_eq!(fs::read_to_string(&other).unwrap(), "new");
        assert!(leftovers(dir.path()).is_empty());
    }
}
