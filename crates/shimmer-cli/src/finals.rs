//! What a streamed `detect` run keeps of its results between the stream and its final files,
//! bounded so that a run's memory does not grow with the clip (issue 15):
//!
//! - [`Kept`]: the kept tracks' states (the run's result: `tracks.txt`, `tracks.json`, the
//!   scores and the figures are made from them), the fields' count, detections' count and
//!   outlier fields, and the whole results and stage data of the report's sample fields only
//!   (the first window). Detections are not held: `detections.txt` grows in its final order
//!   and [`finish_detections`] streams it into its final form.
//! - [`Latency`]: running mean and maximum, and the 95th percentile from a fixed histogram.

use std::io::{BufRead, BufWriter, Write};
use std::path::Path;

use anyhow::Context as _;
use shimmer::pipeline::{FieldStages, Gathered, PipelineOutput, StreamUpdate};

/// A streamed run's results as the end of the run needs them (module docs).
pub struct Kept {
    /// Fields (from the stream's first) whose whole results and stage data are kept.
    sample: usize,
    /// Stage data is kept for frames below this.
    stages_below: usize,
    /// The sample's results and stage data, and every kept track's states.
    gathered: Gathered,
    /// Fields made final.
    fields: usize,
    /// Detections made final.
    detections: usize,
    /// Fields the outlier test flagged (a few: the outliers of the whole run).
    outliers: Vec<usize>,
}

impl Kept {
    /// Keeps the whole results of fields `0 .. sample` and the stage data of frames below
    /// `stages_below`.
    pub fn new(sample: usize, stages_below: usize) -> Self {
        Kept {
            sample,
            stages_below,
            gathered: Gathered::default(),
            fields: 0,
            detections: 0,
            outliers: Vec::new(),
        }
    }

    /// Takes what an update made final.
    pub fn add(&mut self, mut u: StreamUpdate) {
        self.fields += u.fields.len();
        self.detections += u.fields.iter().map(|f| f.detections.len()).sum::<usize>();
        self.outliers
            .extend(u.fields.iter().filter(|f| f.outlier).map(|f| f.frame));
        let sample = self.sample;
        u.fields.retain(|f| f.frame < sample);
        let below = self.stages_below;
        u.stages.retain(|s| s.frame < below);
        self.gathered.add(u);
    }

    /// The sample's stage data made again (a resumed run's report), as they are.
    pub fn add_stages(&mut self, stages: Vec<FieldStages>) {
        self.gathered.add(StreamUpdate {
            stages,
            ..StreamUpdate::default()
        });
    }

    /// Fields made final.
    pub fn fields(&self) -> usize {
        self.fields
    }

    /// Detections made final.
    pub fn detections(&self) -> usize {
        self.detections
    }

    /// The output the end of the run works on: every track; the thresholds, peaks,
    /// detections and stage volumes of the sample fields only; every outlier field.
    pub fn output(self, timings: Vec<(String, f64)>) -> PipelineOutput {
        let mut out = self.gathered.output(timings);
        out.outliers = self.outliers;
        out
    }
}

/// Replaces `dir/detections.txt`, grown in frame order, by its final form: the same rows
/// with `frame_offset` added to their frames (a shard's first frame; none otherwise),
/// streamed line by line into a temporary file that is renamed over it. The rest of each
/// line is kept as written, so the file is byte for byte what formatting every detection at
/// the end would give.
pub fn finish_detections(dir: &Path, frame_offset: usize) -> anyhow::Result<()> {
    if frame_offset == 0 {
        // Already final: appended in frame order, each update's rows in one flushed write.
        return Ok(());
    }
    let path = dir.join("detections.txt");
    let tmp = dir.join(".detections.txt.tmp-shimmer");
    let input = std::fs::File::open(&path).with_context(|| format!("{}: cannot read", path.display()))?;
    let output = std::fs::File::create(&tmp).with_context(|| format!("{}: cannot write", tmp.display()))?;
    let mut w = BufWriter::new(output);
    for line in std::io::BufReader::new(input).lines() {
        let line = line.with_context(|| format!("{}: cannot read", path.display()))?;
        let (frame, rest) = line
            .split_once(',')
            .and_then(|(f, r)| Some((f.parse::<usize>().ok()?, r)))
            .with_context(|| format!("{}: a row this run wrote does not parse: {line}", path.display()))?;
        writeln!(w, "{},{rest}", frame + frame_offset).with_context(|| format!("{}: cannot write", tmp.display()))?;
    }
    let file = w.into_inner().map_err(|e| e.into_error())?;
    file.sync_all()
        .and_then(|()| std::fs::rename(&tmp, &path))
        .with_context(|| format!("{}: cannot write", path.display()))
}

/// Bins of [`Latency`]'s histogram per factor of 10 in seconds.
const BINS_PER_DECADE: f64 = 200.0;
/// The histogram's range: 1 µs to 10⁶ s (12 decades, 2,400 bins).
const LOG10_MIN: f64 = -6.0;
const BINS: usize = 12 * BINS_PER_DECADE as usize;

/// The delay from a frame's arrival (read from the input) to its field's detections being
/// written and flushed, over the fields made final while frames still arrive (those the end of
/// the input flushes wait for no later frame, and are left out).
///
/// Bounded: counts, sums and maxima, and the seconds in a histogram of [`BINS`] bins spaced
/// evenly in `log10` (200 a decade, so a bin spans a factor 10^(1/200) = 1.0116); the 95th
/// percentile is the geometric centre of the bin that holds the ⌈0.95 n⌉-th smallest delay,
/// within 0.6 % of it (delays below 1 µs count in the first bin, above 10⁶ s in the last).
pub struct Latency {
    fields: usize,
    frames_sum: usize,
    frames_max: usize,
    seconds_sum: f64,
    seconds_max: f64,
    histogram: Vec<u64>,
}

impl Default for Latency {
    fn default() -> Self {
        Latency {
            fields: 0,
            frames_sum: 0,
            frames_max: 0,
            seconds_sum: 0.0,
            seconds_max: 0.0,
            histogram: vec![0; BINS],
        }
    }
}

impl Latency {
    /// Fields `finals` were just written, `arrived` frames having been read.
    pub fn written(
        &mut self,
        finals: &[usize],
        arrivals: &mut std::collections::VecDeque<(usize, std::time::Instant)>,
        arrived: usize,
    ) {
        for &f in finals {
            while arrivals.front().is_some_and(|&(k, _)| k < f) {
                arrivals.pop_front();
            }
            if let Some(&(k, t)) = arrivals.front().filter(|(k, _)| *k == f) {
                self.add(arrived - 1 - k, t.elapsed().as_secs_f64());
            }
        }
    }

    /// One field's delay: `frames` frames read after its own, `seconds` since it was read.
    pub fn add(&mut self, frames: usize, seconds: f64) {
        self.fields += 1;
        self.frames_sum += frames;
        self.frames_max = self.frames_max.max(frames);
        self.seconds_sum += seconds;
        self.seconds_max = self.seconds_max.max(seconds);
        self.histogram[bin_of(seconds)] += 1;
    }

    /// The 95th percentile of the seconds (type docs), `None` without fields.
    pub fn p95(&self) -> Option<f64> {
        let rank = ((0.95 * self.fields as f64).ceil() as u64).max(1);
        let mut seen = 0;
        let bin = self.histogram.iter().position(|&c| {
            seen += c;
            seen >= rank
        })?;
        Some(10f64.powf(LOG10_MIN + (bin as f64 + 0.5) / BINS_PER_DECADE))
    }

    /// `{"fields", "frames": {mean, max}, "seconds": {mean, p95, max}}`, or null without fields.
    pub fn summary(&self) -> serde_json::Value {
        let Some(p95) = self.p95() else {
            return serde_json::Value::Null;
        };
        let n = self.fields as f64;
        serde_json::json!({
            "fields": self.fields,
            "frames": {
                "mean": self.frames_sum as f64 / n,
                "max": self.frames_max,
            },
            "seconds": {
                "mean": self.seconds_sum / n,
                // No more than the largest delay: the bin's centre can lie above it.
                "p95": p95.min(self.seconds_max),
                "max": self.seconds_max,
            },
        })
    }
}

/// The histogram bin of a delay of `seconds`.
fn bin_of(seconds: f64) -> usize {
    let x = (seconds.max(1e-300).log10() - LOG10_MIN) * BINS_PER_DECADE;
    if x.is_nan() || x < 0.0 {
        0
    } else {
        (x as usize).min(BINS - 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shimmer::core::{BBox, Detection};
    use shimmer::detect::Threshold;
    use shimmer::pipeline::FieldResult;

    fn field(frame: usize, detections: usize, outlier: bool) -> FieldResult {
        let d = Detection {
            frame,
            centroid: (1.0, 2.0),
            bbox: BBox {
                left: 0.0,
                top: 0.0,
                width: 3.0,
                height: 3.0,
            },
            area: 9,
            score: 2.0,
            flow: None,
        };
        FieldResult {
            frame,
            detections: vec![d; detections],
            threshold: Threshold {
                mean: 0.1,
                std: 0.2,
                value: 0.7,
            },
            peak: 1.0,
            outlier,
        }
    }

    /// The kept results do not grow with the run past the sample: after 100 or 10,000 fields
    /// of 50 detections each, the same 8 fields' results are held (a per-field accumulation
    /// brought back would hold 100 or 10,000), while the counts cover every field.
    #[test]
    fn kept_results_hold_the_sample_only() {
        let held = |n: usize| {
            let mut k = Kept::new(8, 8);
            for f in 0..n {
                k.add(StreamUpdate {
                    fields: vec![field(f, 50, f % 1000 == 3)],
                    ..StreamUpdate::default()
                });
            }
            assert_eq!(k.fields(), n);
            assert_eq!(k.detections(), 50 * n);
            let out = k.output(Vec::new());
            (out.thresholds.len(), out.detections.len(), out.outliers)
        };
        assert_eq!(held(100), (8, 400, vec![3]));
        assert_eq!(
            held(10_000),
            (8, 400, (0..10).map(|k| 1000 * k + 3).collect::<Vec<_>>())
        );
    }

    /// Exact mean and maximum; the p95 within the histogram's resolution: one bin, a factor
    /// 10^(1/200), so half a bin (0.6 %) from the exact order statistic.
    #[test]
    fn latency_summary_is_bounded_and_close_to_exact() {
        let mut l = Latency::default();
        assert!(l.summary().is_null());
        // Delays 0.01 … 10 s, spread over three decades, in a scrambled order.
        let values: Vec<f64> = (0..1000)
            .map(|i| 0.01 * 1000f64.powf(((i * 7919) % 1000) as f64 / 999.0))
            .collect();
        for (i, &s) in values.iter().enumerate() {
            l.add(i % 9, s);
        }
        let mut sorted = values.clone();
        sorted.sort_by(f64::total_cmp);
        let exact = sorted[950 - 1];
        let s = l.summary();
        let p95 = s["seconds"]["p95"].as_f64().unwrap();
        assert!((p95 / exact - 1.0).abs() < 0.006, "p95 {p95} against {exact}");
        assert_eq!(s["seconds"]["max"].as_f64().unwrap(), sorted[999]);
        let mean = values.iter().sum::<f64>() / 1000.0;
        assert!((s["seconds"]["mean"].as_f64().unwrap() - mean).abs() < 1e-12);
        assert_eq!(s["frames"]["max"], 8);
        assert_eq!(l.histogram.len(), BINS);
    }
}
