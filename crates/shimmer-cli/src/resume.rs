//! `shimmer detect --resume`: the files that let an unfinished streamed run continue where it
//! stopped (`docs/formats.md`, "Checkpoints").
//!
//! A run writes, beside its outputs:
//! - [`JOURNAL`]: every update's results as they became final (detections, thresholds,
//!   track states; [`shimmer::pipeline::StreamUpdate::append_record`]), appended and flushed
//!   after `tracks.txt` and `detections.txt`;
//! - [`CHECKPOINT`]: after each window, atomically, the stream's state
//!   ([`shimmer::pipeline::StreamCheckpoint`]) with a note: the identity of the run's input and
//!   parameters, and how many bytes of the journal it covers.
//!
//! `--resume` checks that the folder's `run.json` is a run of the same input and parameters,
//! cuts the journal back to what the checkpoint covers (a run killed after its last
//! checkpoint wrote more), rebuilds `tracks.txt` and `detections.txt` from it, resumes the
//! stream and reads the input from the checkpoint's frame on. A finished run removes both
//! files after its final `run.json`.

use std::cell::Cell;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use shimmer::io::run_record::RunRecord;
use shimmer::pipeline::{StreamCheckpoint, StreamUpdate};

use crate::common::bad_input;

/// The stream's state after its last window (atomic).
pub const CHECKPOINT: &str = "checkpoint.bin";
/// The results made final so far (appended).
pub const JOURNAL: &str = "checkpoint.log";

/// What the command keeps in a checkpoint's note.
#[derive(Serialize, Deserialize)]
struct Note {
    /// [`identity`] of the run.
    identity: String,
    /// Bytes of [`JOURNAL`] the checkpoint covers.
    journal_bytes: u64,
}

/// The identity of a run's work: a SHA-256 over its inputs' contents, its parameters and how
/// the input is read (`read`, e.g. the crop and scale), hex.
pub fn identity(record: &RunRecord, read: &str) -> String {
    let inputs: Vec<(usize, u64, &str)> = record
        .inputs
        .iter()
        .map(|i| (i.files, i.bytes, i.sha256.as_str()))
        .collect();
    let text = serde_json::to_string(&(inputs, &record.parameters, read)).expect("plain data");
    shimmer::io::run_record::sha256_hex(text.as_bytes())
}

/// An unfinished run to continue.
pub struct Resume {
    /// The stream's state, until the stream is made from it ([`Resume::take_checkpoint`]).
    checkpoint: Cell<Option<StreamCheckpoint>>,
    /// The frame the checkpoint resumes at.
    pub frame: usize,
    /// The results made final up to the checkpoint, in order.
    pub replayed: Vec<StreamUpdate>,
    /// The journal's bytes that hold them.
    pub journal_bytes: u64,
}

impl Resume {
    /// The checkpoint, once: the stream made from it holds its state, so its bytes (as large
    /// as the window's carried fields: 0.9 GB at 1080p) are freed then rather than held
    /// beside the stream for the rest of the run (a resumed 1080p run's peak was 0.6 GiB
    /// higher than the first run's, `bench/README.md`, "1080p").
    pub fn take_checkpoint(&self) -> Option<StreamCheckpoint> {
        self.checkpoint.take()
    }
}

/// What `--resume` finds in a folder.
pub enum Plan {
    /// The finished run of the same work: nothing to do.
    Finished,
    /// An unfinished run, to continue.
    Continue(Resume),
}

/// Where two JSON values first differ, as `key.key = A there, B here`.
fn first_difference(there: &Value, here: &Value, at: &str) -> Option<String> {
    match (there, here) {
        (Value::Object(a), Value::Object(b)) => {
            let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let path = if at.is_empty() { k.clone() } else { format!("{at}.{k}") };
                first_difference(
                    a.get(k).unwrap_or(&Value::Null),
                    b.get(k).unwrap_or(&Value::Null),
                    &path,
                )
            })
        }
        (a, b) if a != b => Some(format!("{at} = {a} there, {b} here")),
        _ => None,
    }
}

/// Checks `dir` for a run of the work `planned` describes (identity `id`) and says whether
/// it finished or where it continues.
///
/// # Errors
/// Bad input (exit 2), one line naming the file: no run there, a run of another input or
/// other parameters, no checkpoint yet, or a checkpoint that does not fit its journal.
pub fn plan(dir: &Path, planned: &RunRecord, id: &str) -> anyhow::Result<Plan> {
    let run_json = dir.join("run.json");
    if !run_json.is_file() {
        return Err(bad_input(format!(
            "{}: no run to resume (no run.json); leave out --resume to start one",
            dir.display()
        )));
    }
    let there = RunRecord::read(&run_json)?;
    if !there.same_inputs(planned) {
        let show = |r: &RunRecord| {
            r.inputs
                .iter()
                .map(|i| format!("{} ({} file(s), {} bytes)", i.path.display(), i.files, i.bytes))
                .collect::<Vec<_>>()
                .join(", ")
        };
        return Err(bad_input(format!(
            "{}: the run there read another input: {} there, {} here",
            run_json.display(),
            show(&there),
            show(planned)
        )));
    }
    if let Some(d) = first_difference(&there.parameters, &planned.parameters, "") {
        return Err(bad_input(format!(
            "{}: the run there has other parameters: {d}",
            run_json.display()
        )));
    }
    if there.shard.is_some() {
        return Err(bad_input(format!(
            "{}: the run there is a shard; rerun it with --shard (a finished shard skips its work)",
            run_json.display()
        )));
    }
    if there.finished {
        return Ok(Plan::Finished);
    }
    let path = dir.join(CHECKPOINT);
    if !path.is_file() {
        return Err(bad_input(format!(
            "{}: the run there stopped before its first checkpoint (one is written after each window): run it \
             again without --resume",
            path.display()
        )));
    }
    let bytes = std::fs::read(&path).with_context(|| format!("{}: cannot read", path.display()))?;
    let checkpoint = StreamCheckpoint::from_bytes(bytes).map_err(|e| bad_input(format!("{}: {e}", path.display())))?;
    let note: Note = serde_json::from_str(checkpoint.note())
        .map_err(|e| bad_input(format!("{}: not a checkpoint of `shimmer detect`: {e}", path.display())))?;
    if note.identity != id {
        return Err(bad_input(format!(
            "{}: made by a run of another input, parameters or reading options than run.json's",
            path.display()
        )));
    }
    let journal = dir.join(JOURNAL);
    let bytes = std::fs::read(&journal).map_err(|e| bad_input(format!("{}: {e}", journal.display())))?;
    let covered = usize::try_from(note.journal_bytes)
        .ok()
        .filter(|&n| n <= bytes.len())
        .ok_or_else(|| {
            bad_input(format!(
                "{}: holds {} bytes, but the checkpoint covers {}",
                journal.display(),
                bytes.len(),
                note.journal_bytes
            ))
        })?;
    let (replayed, whole) =
        StreamUpdate::read_records(&bytes[..covered]).map_err(|e| bad_input(format!("{}: {e}", journal.display())))?;
    if whole != covered {
        return Err(bad_input(format!(
            "{}: its first {covered} bytes, which the checkpoint covers, end inside a record",
            journal.display()
        )));
    }
    Ok(Plan::Continue(Resume {
        frame: checkpoint.resume_frame(),
        checkpoint: Cell::new(Some(checkpoint)),
        replayed,
        journal_bytes: note.journal_bytes,
    }))
}

/// The journal being written.
pub struct Journal {
    path: PathBuf,
    file: File,
    /// Bytes in the file.
    bytes: u64,
}

impl Journal {
    /// Starts `dir`'s journal empty, or keeps its first `keep` bytes (a resumed run); a
    /// fresh run also removes an older run's checkpoint, which no longer fits.
    pub fn open(dir: &Path, keep: Option<u64>) -> anyhow::Result<Journal> {
        let path = dir.join(JOURNAL);
        let file = match keep {
            None => {
                let old = dir.join(CHECKPOINT);
                if old.exists() {
                    std::fs::remove_file(&old).with_context(|| format!("{}: cannot remove", old.display()))?;
                }
                File::create(&path)
            }
            Some(n) => OpenOptions::new()
                .append(true)
                .open(&path)
                .and_then(|f| f.set_len(n).map(|()| f)),
        }
        .with_context(|| format!("{}: cannot write", path.display()))?;
        Ok(Journal {
            path,
            file,
            bytes: keep.unwrap_or(0),
        })
    }

    /// Appends an update's results, flushed.
    pub fn append(&mut self, u: &StreamUpdate) -> anyhow::Result<()> {
        if u.fields.is_empty() && u.states.is_empty() {
            return Ok(());
        }
        let mut record = Vec::new();
        u.append_record(&mut record);
        self.file
            .write_all(&record)
            .and_then(|()| self.file.flush())
            .with_context(|| format!("{}: cannot write", self.path.display()))?;
        self.bytes += record.len() as u64;
        Ok(())
    }

    /// The note of a checkpoint taken now: it covers the journal as written.
    pub fn note(&self, identity: &str) -> String {
        serde_json::to_string(&Note {
            identity: identity.to_string(),
            journal_bytes: self.bytes,
        })
        .expect("plain data")
    }
}

/// Removes a finished run's checkpoint and journal (after its final `run.json`).
pub fn remove(dir: &Path) -> anyhow::Result<()> {
    for name in [CHECKPOINT, JOURNAL] {
        let p = dir.join(name);
        if p.exists() {
            std::fs::remove_file(&p).with_context(|| format!("{}: cannot remove", p.display()))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_difference_of_two_configurations_is_named() {
        let a = serde_json::json!({"stream": {"window": 8, "overlap": 2}, "flow": {"method": "tvl1"}});
        let b = serde_json::json!({"stream": {"window": 6, "overlap": 2}, "flow": {"method": "tvl1"}});
        assert_eq!(
            first_difference(&a, &b, "").as_deref(),
            Some("stream.window = 8 there, 6 here")
        );
        assert_eq!(first_difference(&a, &a, ""), None);
    }
}
