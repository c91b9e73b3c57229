use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use super::{Error, Result};

/// Writes a file atomically: the content goes to a temporary file in the same folder, which
/// is flushed to disk and then renamed over `path`. An interrupted run leaves either the old
/// file or the new one, never a torn one (at worst a stray `.*.tmp-shimmer` file). A failure
/// (a full disk, say) is an [`Error::Io`] naming `path`; the temporary file is removed and
/// `path` is left as it was.
pub fn write_atomic(path: &Path, write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    write_atomic_to(path, |p| File::create(p), write)
}

/// What [`write_atomic`] writes into: a file, or in tests a file that fails as a full disk
/// does.
trait Sink: Write {
    /// Flushes the content to the disk (`fsync`).
    fn sync(&self) -> std::io::Result<()>;
}

impl Sink for File {
    fn sync(&self) -> std::io::Result<()> {
        self.sync_all()
    }
}

/// [`write_atomic`] with the temporary file made by `create`.
fn write_atomic_to<S: Sink>(
    path: &Path,
    create: impl FnOnce(&Path) -> std::io::Result<S>,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    let tmp = temporary_path(path);
    let result = (|| {
        let mut w = BufWriter::new(create(&tmp)?);
        write(&mut w)?;
        // `into_inner` flushes the buffer: a full disk often shows only here.
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync()?;
        drop(file);
        fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = fs::remove_file(&tmp);
        Error::io(path, e)
    })
}

/// Writes `bytes` to `path` atomically (see [`write_atomic`]).
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |w| w.write_all(bytes))
}

/// A temporary name beside `path`, unique to this process and this call, so that two threads
/// writing the same file at once cannot write into one temporary file.
fn temporary_path(path: &Path) -> PathBuf {
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.{}-{n}.tmp-shimmer", std::process::id()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_content_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_bytes_atomic(&p, b"one").unwrap();
        write_bytes_atomic(&p, b"two").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn failed_write_keeps_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.txt");
        write_bytes_atomic(&p, b"old").unwrap();
        let err = write_atomic(&p, |w| {
            w.write_all(b"partial")?;
            Err(std::io::Error::other("interrupted"))
        });
        assert!(err.is_err());
        assert_eq!(fs::read(&p).unwrap(), b"old");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    /// A file on a disk with `room` bytes left: writes fail with ENOSPC once it is full, as
    /// `write(2)` does (a short write first, then the error).
    struct FullDisk {
        file: File,
        room: usize,
    }

    impl Write for FullDisk {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if self.room == 0 {
                return Err(std::io::Error::from_raw_os_error(28)); // ENOSPC
            }
            let n = self.file.write(&buf[..buf.len().min(self.room)])?;
            self.room -= n;
            Ok(n)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            self.file.flush()
        }
    }

    impl Sink for FullDisk {
        fn sync(&self) -> std::io::Result<()> {
            self.file.sync_all()
        }
    }

    #[test]
    fn a_full_disk_names_the_file_and_leaves_no_torn_file() {
        let dir = tempfile::tempdir().unwrap();
        let old = dir.path().join("old.flo");
        write_bytes_atomic(&old, b"the old content").unwrap();
        let new = dir.path().join("new.flo");
        // The disk is full from the first byte; it fills up in the middle of writes that go
        // straight through (100 kB, larger than BufWriter's 8 KiB buffer); and it fills up
        // only when the buffer is flushed at the end (4 kB, all of it buffered: no write call
        // fails, `into_inner` does).
        for (len, room) in [(100_000, 0), (100_000, 1_000), (4_000, 3_999)] {
            let content = vec![7u8; len];
            for dest in [&old, &new] {
                let err = write_atomic_to(
                    dest,
                    |p| {
                        Ok(FullDisk {
                            file: File::create(p)?,
                            room,
                        })
                    },
                    |w| w.write_all(&content),
                )
                .unwrap_err();
                let msg = err.to_string();
                assert!(matches!(&err, Error::Io { path, .. } if path == dest), "{err:?}");
                assert!(
                    msg.starts_with(&dest.display().to_string()) && msg.contains("os error 28"),
                    "room {room}: {msg}"
                );
                assert!(!msg.contains('\n'), "one line: {msg}");
            }
            // The old file is untouched, the new one never appears, no temporary is left.
            assert_eq!(fs::read(&old).unwrap(), b"the old content");
            assert!(!new.exists());
            let names: Vec<_> = fs::read_dir(dir.path())
                .unwrap()
                .map(|e| e.unwrap().file_name())
                .collect();
            assert_eq!(names, vec![std::ffi::OsString::from("old.flo")], "room {room}");
        }
        // With room enough, the same path writes the whole content.
        let content = vec![7u8; 100_000];
        write_atomic_to(
            &new,
            |p| {
                Ok(FullDisk {
                    file: File::create(p)?,
                    room: content.len(),
                })
            },
            |w| w.write_all(&content),
        )
        .unwrap();
        assert_eq!(fs::read(&new).unwrap(), content);
    }

    #[test]
    fn concurrent_writers_of_one_file_never_tear_it() {
        // Each thread writes the file whole, 64 KiB of its own byte; whatever the order, the
        // file ends as one writer's content, never a mixture (with one temporary name per
        // process, two writers would write into the same temporary file).
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("shared.txt");
        std::thread::scope(|s| {
            for t in 0..8u8 {
                let p = &p;
                s.spawn(move || {
                    for _ in 0..10 {
                        write_bytes_atomic(p, &vec![b'a' + t; 1 << 16]).unwrap();
                    }
                });
            }
        });
        let bytes = fs::read(&p).unwrap();
        assert_eq!(bytes.len(), 1 << 16);
        assert!(bytes.iter().all(|&b| b == bytes[0]), "torn: mixed content");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
