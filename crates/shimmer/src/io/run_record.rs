//! The JSON run record (`run.json`) that every command that writes leaves in its output
//! folder: what was run, with which parameters and versions, on which input, how long each
//! stage took, which shard of a larger job it was, and whether it finished.
//!
//! `finished` is written last: a run sets it in its final, atomic write of `run.json`
//! ([`RunRecord::finish`]), after every other output, so a folder whose record says finished
//! holds the run's complete outputs. A record read from an older run has `finished = false`.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::{write_bytes_atomic, Error, Result};

/// What identifies an input: its files, their total size and a SHA-256 over their names and
/// contents (in order), so two runs can be told to have read the same data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputFingerprint {
    /// The input path as given.
    pub path: PathBuf,
    /// Number of files read.
    pub files: usize,
    /// Total bytes.
    pub bytes: u64,
    /// Hex SHA-256 of each file's name (without folder) and content, in order.
    pub sha256: String,
}

impl InputFingerprint {
    /// Fingerprints `files` (the frames of a folder, or a single video), named as `path`.
    pub fn of_files(path: &Path, files: &[PathBuf]) -> Result<Self> {
        let mut hasher = Sha256::new();
        let mut bytes = 0u64;
        let mut buf = vec![0u8; 1 << 16];
        for f in files {
            let name = f
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            hasher.update((name.len() as u64).to_le_bytes());
            hasher.update(name.as_bytes());
            let mut file = std::fs::File::open(f).map_err(|e| Error::io(f, e))?;
            loop {
                let n = file.read(&mut buf).map_err(|e| Error::io(f, e))?;
                if n == 0 {
                    break;
                }
                bytes += n as u64;
                hasher.update(&buf[..n]);
            }
        }
        let digest = hasher.finalize();
        Ok(InputFingerprint {
            path: path.to_path_buf(),
            files: files.len(),
            bytes,
            sha256: hex(&digest),
        })
    }
}

/// Wall time of one stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageTime {
    /// Stage name (`read`, `flow`, `camera`, …).
    pub stage: String,
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// What a shard is made of: frames of one input (`shimmer detect --shard`) or cases of a
/// manifest (`shimmer batch --shard`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShardUnit {
    /// Frames of one video or folder.
    Frames,
    /// Cases of a manifest.
    Cases,
}

/// Which share of a larger job a run was (frames 0-based, ranges `[start, end)`; see
/// `shimmer::pipeline::shard`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardRecord {
    /// What was shared out.
    pub unit: ShardUnit,
    /// `I`, 0-based.
    pub index: usize,
    /// `N`.
    pub count: usize,
    /// Frames (or cases) of the whole job.
    pub total: usize,
    /// Frames read beyond the owned ones on each side (0 for cases).
    pub overlap: usize,
    /// The frames (or cases) this run owns, `[start, end)`.
    pub own: [usize; 2],
    /// The frames it read, `[start, end)` (for cases, the owned ones).
    pub read: [usize; 2],
    /// What the shards of one job share besides the input and the parameters: how the input
    /// was read (crop, scale) for frames, the manifest's fingerprint for cases.
    #[serde(default)]
    pub options: serde_json::Value,
}

/// The run record written as `run.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The command line, one argument per entry.
    pub command_line: Vec<String>,
    /// The parameters in force (each command's own structure).
    pub parameters: serde_json::Value,
    /// Versions of shimmer and of the external programs used.
    pub versions: BTreeMap<String, String>,
    /// The input(s) read.
    pub inputs: Vec<InputFingerprint>,
    /// Per-stage wall time, in the order the stages ran.
    pub stages: Vec<StageTime>,
    /// Seconds since the Unix epoch when the run started.
    pub started_unix: f64,
    /// Total wall-clock seconds.
    pub total_seconds: f64,
    /// Free-form results worth keeping (counts, flagged frames, scores).
    #[serde(default)]
    pub results: serde_json::Map<String, serde_json::Value>,
    /// The share of a larger job this run was, if it was one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<ShardRecord>,
    /// Whether the run finished: set by [`RunRecord::finish`], in the last write of the run
    /// (module docs).
    #[serde(default)]
    pub finished: bool,
    /// Frames processed (set by [`RunRecord::finish`]; `None` while running or when the
    /// command does not count frames).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frames_done: Option<usize>,
}

impl RunRecord {
    /// A new record for the current process's command line, with shimmer's version filled in.
    pub fn start(parameters: serde_json::Value) -> Self {
        let mut versions = BTreeMap::new();
        versions.insert("shimmer".to_string(), env!("CARGO_PKG_VERSION").to_string());
        RunRecord {
            command_line: std::env::args().collect(),
            parameters,
            versions,
            inputs: Vec::new(),
            stages: Vec::new(),
            started_unix: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .unwrap_or(Duration::ZERO)
                .as_secs_f64(),
            total_seconds: 0.0,
            results: serde_json::Map::new(),
            shard: None,
            finished: false,
            frames_done: None,
        }
    }

    /// Runs `f` as the stage `name` and records its wall time.
    pub fn time<T>(&mut self, name: &str, f: impl FnOnce() -> T) -> T {
        let t = Instant::now();
        let out = f();
        self.stages.push(StageTime {
            stage: name.to_string(),
            seconds: t.elapsed().as_secs_f64(),
        });
        out
    }

    /// Writes the record as pretty JSON, atomically, with `total_seconds` set from the start.
    pub fn write(&mut self, path: &Path) -> Result<()> {
        let now = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or(Duration::ZERO)
            .as_secs_f64();
        self.total_seconds = (now - self.started_unix).max(0.0);
        let mut text = serde_json::to_string_pretty(self).expect("a run record is plain data");
        text.push('\n');
        write_bytes_atomic(path, text.as_bytes())
    }

    /// The run's last write: marks the record finished, with `frames_done` frames processed,
    /// and writes it as [`RunRecord::write`] does. Call it after every other output is written.
    pub fn finish(&mut self, path: &Path, frames_done: Option<usize>) -> Result<()> {
        self.finished = true;
        self.frames_done = frames_done;
        self.write(path)
    }

    /// Whether this (existing) record is a finished run of the same work as `planned`: the
    /// same inputs (files, sizes and SHA-256; the paths they were named by may differ), the
    /// same parameters and the same shard. A shard that finds such a record in its output
    /// folder skips its work.
    pub fn finished_same_work(&self, planned: &RunRecord) -> bool {
        self.finished
            && self.same_inputs(planned)
            && self.parameters == planned.parameters
            && self.shard == planned.shard
    }

    /// Whether this record read the same inputs as `other`: files, sizes and SHA-256 (the
    /// paths they were named by may differ).
    pub fn same_inputs(&self, other: &RunRecord) -> bool {
        self.inputs.len() == other.inputs.len()
            && self
                .inputs
                .iter()
                .zip(&other.inputs)
                .all(|(a, b)| (a.files, a.bytes, &a.sha256) == (b.files, b.bytes, &b.sha256))
    }

    /// Reads a record written by [`RunRecord::write`].
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| Error::BadOption {
            path: path.to_path_buf(),
            reason: format!("not a shimmer run record: {e}"),
        })
    }
}

/// `bytes` as lowercase hex.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The hex SHA-256 of `data` (run identities, cache keys, manifest fingerprints).
pub fn sha256_hex(data: &[u8]) -> String {
    hex(&Sha256::digest(data))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fingerprint_depends_on_content_and_record_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.png");
        std::fs::write(&a, b"abc").unwrap();
        let f1 = InputFingerprint::of_files(dir.path(), std::slice::from_ref(&a)).unwrap();
        std::fs::write(&a, b"abd").unwrap();
        let f2 = InputFingerprint::of_files(dir.path(), std::slice::from_ref(&a)).unwrap();
        assert_eq!((f1.files, f1.bytes), (1, 3));
        assert_ne!(f1.sha256, f2.sha256);

        let mut r = RunRecord::start(serde_json::json!({"k": 5}));
        r.inputs.push(f1);
        let x = r.time("flow", || 2 + 2);
        assert_eq!(x, 4);
        let p = dir.path().join("run.json");
        r.write(&p).unwrap();
        assert_eq!(RunRecord::read(&p).unwrap(), r);
        assert!(!r.finished);
    }

    #[test]
    fn a_finished_record_of_the_same_work_is_recognised() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.png");
        std::fs::write(&a, b"abc").unwrap();
        let fp = InputFingerprint::of_files(dir.path(), std::slice::from_ref(&a)).unwrap();
        let shard = ShardRecord {
            unit: ShardUnit::Frames,
            index: 1,
            count: 4,
            total: 100,
            overlap: 8,
            own: [25, 50],
            read: [17, 58],
            options: serde_json::json!({"scale": 0.5}),
        };
        let mut planned = RunRecord::start(serde_json::json!({"k": 5}));
        planned.inputs.push(fp.clone());
        planned.shard = Some(shard.clone());
        let p = dir.path().join("run.json");
        // Written but not finished (a killed run): not the same work done.
        let mut done = planned.clone();
        done.write(&p).unwrap();
        assert!(!RunRecord::read(&p).unwrap().finished_same_work(&planned));
        done.finish(&p, Some(41)).unwrap();
        let read = RunRecord::read(&p).unwrap();
        assert_eq!((read.finished, read.frames_done), (true, Some(41)));
        assert!(read.finished_same_work(&planned));
        // The same files named by another path are the same input.
        let mut moved = planned.clone();
        moved.inputs[0].path = PathBuf::from("elsewhere");
        assert!(read.finished_same_work(&moved));
        // Other parameters, another shard, other content: not the same work.
        let mut other = planned.clone();
        other.parameters = serde_json::json!({"k": 6});
        assert!(!read.finished_same_work(&other));
        let mut other = planned.clone();
        other.shard.as_mut().unwrap().index = 2;
        assert!(!read.finished_same_work(&other));
        let mut other = planned.clone();
        other.shard.as_mut().unwrap().options = serde_json::json!({"scale": 1.0});
        assert!(!read.finished_same_work(&other));
        let mut other = planned.clone();
        other.inputs[0].sha256.replace_range(0..1, "x");
        assert!(!read.finished_same_work(&other));
        // A record of an older run (no `finished`, no `shard`) reads as unfinished.
        let old = r#"{"command_line":[],"parameters":{},"versions":{},"inputs":[],"stages":[],
            "started_unix":0.0,"total_seconds":1.0}"#;
        std::fs::write(&p, old).unwrap();
        let r = RunRecord::read(&p).unwrap();
        assert!(!r.finished && r.shard.is_none() && r.frames_done.is_none());
    }
}
