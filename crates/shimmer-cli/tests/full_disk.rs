//! A full disk while writing outputs: `shimmer simulate scene` into a small tmpfs. The run ends
//! with exit code 1 and one line naming the file it could not write, and leaves no torn file:
//! the file named keeps its old content (or stays absent), no temporary file is left, and
//! every file present is whole.
//!
//! Mounting needs root (or CAP_SYS_ADMIN); where `mount -t tmpfs` is refused the test says so
//! and passes without checking. The same failure is checked everywhere, at the level of one
//! file, by `io::atomic`'s unit tests with a fault-injecting writer.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A tmpfs mounted on a folder, unmounted on drop.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, size: &str) -> Option<Tmpfs> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| Tmpfs(dir.to_path_buf()))
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// Every file under `dir` with its content.
fn files(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// Whether a file is whole, by reading it the way shimmer reads that kind of file.
fn parses(p: &Path) -> Result<(), String> {
    let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
    match ext {
        "png" => shimmer::io::read_image(p).map(drop).map_err(|e| e.to_string()),
        "flo" => shimmer::io::flo::read_flo(p).map(drop).map_err(|e| e.to_string()),
        "txt" => shimmer::io::mot::read_mot(p).map(drop).map_err(|e| e.to_string()),
        "json" => serde_json::from_slice::<serde_json::Value>(&std::fs::read(p).unwrap())
            .map(drop)
            .map_err(|e| e.to_string()),
        _ => Err(format!("unexpected file {}", p.display())),
    }
}

fn simulate(out: &Path, seed: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_shimmer"))
        .args(["simulate", "scene", "--preset", "tiny", "--seed", seed, "-q", "--out"])
        .arg(out)
        .output()
        .unwrap()
}

/// Fills the disk, then frees `room` bytes of the filler.
fn leave_free(disk: &Path, room: u64) {
    use std::io::Write;
    let filler = disk.join("filler");
    let _ = std::fs::remove_file(&filler);
    let mut f = std::fs::File::create(&filler).unwrap();
    let chunk = vec![0u8; 1 << 12];
    while f.write_all(&chunk).is_ok() {}
    let len = f.metadata().unwrap().len();
    f.set_len(len.saturating_sub(room)).unwrap();
}

#[test]
fn a_full_disk_ends_with_exit_1_naming_the_file_and_leaves_no_torn_file() {
    let tmp = tempfile::tempdir().unwrap();
    // 16 MiB: room for one tiny scene (about 6 MB in 4 KiB pages), then filled up below.
    let Some(disk) = Tmpfs::mount(&tmp.path().join("disk"), "16m") else {
        eprintln!("full_disk: cannot mount a tmpfs here (not root?): skipped; io::atomic's unit tests cover the fault");
        return;
    };
    let first = simulate(&disk.0.join("sim"), "1");
    assert_eq!(
        first.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );

    // Rewriting the scene in place (another seed, so every file changes) with 8 KiB free:
    // each file is written beside the old one before it replaces it, so the first file
    // over 8 KiB (a 64 × 64 .flo is 32 KiB) finds the disk full, and must leave the old
    // file as it was. Writing a second scene beside the first with 256 KiB free: a few
    // files go in, then one is refused, and must not be left half-written.
    for (out, room) in [(disk.0.join("sim"), 8 << 10), (disk.0.join("sim2"), 256 << 10)] {
        let before = if out.exists() { files(&out) } else { BTreeMap::new() };
        leave_free(&disk.0, room);
        let second = simulate(&out, "2");
        let err = String::from_utf8_lossy(&second.stderr).into_owned();
        assert_eq!(second.status.code(), Some(1), "a failure while working: {err}");
        assert!(
            err.starts_with("error: ") && err.trim_end().lines().count() == 1,
            "one line: {err}"
        );
        assert!(err.contains("No space left on device"), "{err}");
        // The file named: the path in the message, ending where the OS error begins.
        let named = err
            .find(out.to_str().unwrap())
            .map(|i| &err[i..])
            .and_then(|s| s.split(": ").next())
            .map(PathBuf::from)
            .unwrap_or_else(|| panic!("no output file named: {err}"));
        assert!(named.extension().is_some(), "names a file, not the folder: {err}");
        match before.get(&named) {
            Some(old) => assert_eq!(&std::fs::read(&named).unwrap(), old, "{} was changed", named.display()),
            None => assert!(!named.exists(), "{} was left behind", named.display()),
        }
        // No temporary file is left, and every file is whole: the old one, or a new one
        // that reads as its kind of file.
        let after = files(&out);
        for (p, bytes) in &after {
            let name = p.file_name().unwrap().to_string_lossy();
            assert!(!name.contains("tmp-shimmer"), "temporary file left: {}", p.display());
            if before.get(p) != Some(bytes) {
                parses(p).unwrap_or_else(|e| panic!("torn file {}: {e}", p.display()));
            }
        }
        let changed = after.iter().filter(|(p, b)| before.get(*p) != Some(b)).count();
        eprintln!(
            "full_disk: {room} B free: {changed} of {} files written before the disk was full; stopped at {}",
            after.len(),
            named.display()
        );
    }
}
