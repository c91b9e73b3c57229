//! Writing simulations: the folder layout, a pool of writer threads, and `scene.json`.

use std::path::Path;
use std::sync::mpsc;

use anyhow::Context as _;
use serde_json::json;
use shimmer::core::{Flow, Image};
use shimmer::io::mot::{track_rows, write_mot, MotFile, MotRow};
use shimmer::io::{flo::write_flo, write_atomic, write_bytes_atomic, write_png, BitDepth};
use shimmer::motion::RigidMotion;
use shimmer::simulate::{self, NearStyle, SceneParams, SimulatedFrame, SimulatedSequence};

/// A file to write, with the data it needs.
pub(super) type Job = Box<dyn FnOnce() -> anyhow::Result<()> + Send>;

/// Writes files on a few threads: the atomic writes end with an fsync each, which would
/// otherwise leave the CPU idle while the disk works (a 2 MB `.flo` file takes ~15 ms to
/// reach the disk here; several in flight take about half as long each).
pub(super) struct WriterPool {
    tx: Option<mpsc::SyncSender<Job>>,
    threads: Vec<std::thread::JoinHandle<()>>,
    error: std::sync::Arc<std::sync::Mutex<Option<anyhow::Error>>>,
}

impl WriterPool {
    const THREADS: usize = 4;

    pub(super) fn new() -> Self {
        // Room for two frames' files: memory stays bounded while the disk catches up.
        let (tx, rx) = mpsc::sync_channel::<Job>(12);
        let rx = std::sync::Arc::new(std::sync::Mutex::new(rx));
        let error = std::sync::Arc::new(std::sync::Mutex::new(None));
        let threads = (0..Self::THREADS)
            .map(|_| {
                let (rx, error) = (rx.clone(), error.clone());
                std::thread::spawn(move || loop {
                    let job = rx.lock().expect("queue lock").recv();
                    let Ok(job) = job else { break };
                    if error.lock().expect("error lock").is_some() {
                        continue; // drain without writing after a failure
                    }
                    if let Err(e) = job() {
                        error.lock().expect("error lock").get_or_insert(e);
                    }
                })
            })
            .collect();
        WriterPool {
            tx: Some(tx),
            threads,
            error,
        }
    }

    /// Queues a write; false once a write has failed.
    pub(super) fn submit(&self, job: Job) -> bool {
        if self.error.lock().expect("error lock").is_some() {
            return false;
        }
        self.tx.as_ref().expect("open pool").send(job).is_ok()
    }

    /// Waits for every queued write; the first failure, if any.
    pub(super) fn finish(mut self) -> anyhow::Result<()> {
        drop(self.tx.take());
        for t in self.threads.drain(..) {
            t.join().expect("writer thread panicked");
        }
        match self.error.lock().expect("error lock").take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// Where the layered camera flow goes (written for poles and billboards only: see
/// [`writes_layered`]).
pub(super) const LAYERED: &str = "truth/camera_layered";

/// The near layer's depth ratio when a scene writes `truth/camera_layered/`: with a near layer
/// of poles or billboards. Scenes with the fence keep the layout they had before the other
/// styles existed (their files stay byte-identical); the library gives their layered flow all
/// the same (`simulate::layered_camera_flow`).
pub(super) fn writes_layered(params: &SceneParams) -> Option<f64> {
    params
        .near_layer
        .filter(|n| n.style != NearStyle::Fence)
        .map(|n| n.depth_ratio)
}

/// The writes of one simulated frame, as jobs (`layered`: [`writes_layered`]).
pub(super) fn frame_jobs(out: &Path, f: SimulatedFrame, depth: BitDepth, layered: Option<f64>) -> Vec<Job> {
    let k = f.index;
    let path = |dir: &str, ext: &str| out.join(dir).join(name(k, ext));
    let mut jobs: Vec<Job> = Vec::with_capacity(6);
    let (p, img) = (path("frames", "png"), f.frame);
    jobs.push(Box::new(move || Ok(write_png(&p, &img, depth)?)));
    let (p, img) = (path("clean", "png"), f.clean);
    jobs.push(Box::new(move || Ok(write_png(&p, &img, depth)?)));
    let (p, t) = (path("truth/tilt", "flo"), f.tilt);
    jobs.push(Box::new(move || Ok(write_flo(&p, &t)?)));
    if let Some(flow) = f.flow {
        let p = path("truth/flow", "flo");
        jobs.push(Box::new(move || Ok(write_flo(&p, &flow)?)));
    }
    if let Some(m) = f.camera {
        let (p, (h, w)) = (path("truth/camera", "flo"), f.labels.dim());
        jobs.push(Box::new(move || Ok(write_flo(&p, &m.flow(h, w))?)));
    }
    if let (Some(d), Some(m)) = (layered, f.camera) {
        let (p, labels) = (path(LAYERED, "flo"), f.labels.clone());
        jobs.push(Box::new(move || {
            Ok(write_flo(&p, &simulate::layered_camera_flow(&m, &labels, d))?)
        }));
    }
    if let Some(o) = f.occlusion {
        let p = path("truth/occlusion", "png");
        jobs.push(Box::new(move || {
            Ok(write_png(
                &p,
                &o.mapv(|x| if x { 255.0 } else { 0.0 }),
                BitDepth::Eight,
            )?)
        }));
    }
    jobs
}

const LAYOUT: [(&str, &str); 6] = [
    ("frames", "png"),
    ("clean", "png"),
    ("truth/tilt", "flo"),
    ("truth/camera", "flo"),
    ("truth/flow", "flo"),
    ("truth/occlusion", "png"),
];

/// Creates the layout's folders (and `truth/camera_layered/` when `layered`).
pub(super) fn create_layout(out: &Path, layered: bool) -> anyhow::Result<()> {
    let extra = layered.then_some(LAYERED);
    for dir in LAYOUT.iter().map(|(d, _)| *d).chain(extra) {
        let d = out.join(dir);
        std::fs::create_dir_all(&d).with_context(|| format!("{}: cannot create folder", d.display()))?;
    }
    Ok(())
}

/// The 1-based file name of frame `k`.
pub(super) fn name(k: usize, ext: &str) -> String {
    format!("{:06}.{ext}", k + 1)
}

/// Writes the files of frame `k` (those given), in the layout of [`write_simulation`].
#[allow(clippy::too_many_arguments)]
pub fn write_frame(
    out: &Path,
    k: usize,
    frame: &Image,
    clean: Option<&Image>,
    tilt: &Flow,
    flow: Option<&Flow>,
    camera: Option<&RigidMotion>,
    occlusion: Option<&ndarray::Array2<bool>>,
    depth: BitDepth,
) -> anyhow::Result<()> {
    write_png(&out.join("frames").join(name(k, "png")), frame, depth)?;
    if let Some(c) = clean {
        write_png(&out.join("clean").join(name(k, "png")), c, depth)?;
    }
    write_flo(&out.join("truth/tilt").join(name(k, "flo")), tilt)?;
    if let Some(f) = flow {
        write_flo(&out.join("truth/flow").join(name(k, "flo")), f)?;
    }
    if let Some(m) = camera {
        let (h, w) = frame.dim();
        write_flo(&out.join("truth/camera").join(name(k, "flo")), &m.flow(h, w))?;
    }
    if let Some(o) = occlusion {
        let img = o.mapv(|x| if x { 255.0 } else { 0.0 });
        write_png(&out.join("truth/occlusion").join(name(k, "png")), &img, BitDepth::Eight)?;
    }
    Ok(())
}

/// Removes numbered files a previous, longer run left in the layout's folders (only names
/// this command writes: `NNNNNN.png` / `NNNNNN.flo` past the frames written now; in
/// `truth/camera_layered/`, every one when this run does not write it).
pub(super) fn remove_stale(out: &Path, frames: usize, layered: bool) -> anyhow::Result<()> {
    let extra = (LAYERED, "flo");
    for (dir, ext) in LAYOUT.iter().copied().chain(std::iter::once(extra)) {
        let d = out.join(dir);
        let Ok(entries) = std::fs::read_dir(&d) else { continue };
        for e in entries.flatten() {
            let n = e.file_name();
            let n = n.to_string_lossy();
            let Some(stem) = n.strip_suffix(&format!(".{ext}")) else {
                continue;
            };
            if stem.len() == 6 && stem.bytes().all(|b| b.is_ascii_digit()) {
                let idx: usize = stem.parse().unwrap_or(0);
                let limit = if dir == "frames" || dir == "clean" || dir == "truth/tilt" {
                    frames
                } else if dir == LAYERED && !layered {
                    0
                } else {
                    frames.saturating_sub(1)
                };
                if idx > limit {
                    std::fs::remove_file(e.path())
                        .with_context(|| format!("{}: cannot remove stale file", e.path().display()))?;
                }
            }
        }
    }
    Ok(())
}

pub(super) fn write_json(path: &Path, v: &serde_json::Value) -> anyhow::Result<()> {
    let mut text = serde_json::to_string_pretty(v)?;
    text.push('\n');
    write_bytes_atomic(path, text.as_bytes())?;
    Ok(())
}

/// What `scene.json` describes.
pub struct SceneDescription<'a> {
    /// The parameters.
    pub params: &'a SceneParams,
    /// The preset named, if any.
    pub preset: Option<&'a str>,
    /// The background image file, if any.
    pub background: Option<&'a Path>,
    /// The turbulence in pixels (`Turbulence` as JSON), if any.
    pub turbulence: Option<serde_json::Value>,
    /// The camera motions.
    pub camera: &'a [RigidMotion],
    /// The objects' paths.
    pub objects: &'a [simulate::ObjectPath],
}

/// The conventions `scene.json` states.
fn conventions() -> serde_json::Value {
    json!({
        "flow": "truth/flow/k and truth/camera/k map frame k to k+1 on frame k's grid: I1(x + u) = I0(x)",
        "camera": "RigidMotion per frame pair: omega rad/frame, t_over_z per frame, paper eq. 1 with N = max(H, W)/2",
        "tilt": "truth/tilt/k: degraded frame k (before blur and noise) at y shows clean frame k at y + tilt(y)",
        "gt": "MOTChallenge, 1-based frames, box = in-frame pixels the sprite touches; only frames where >= half the sprite is visible",
        "files": "000001 is frame 0",
    })
}

/// The content of `scene.json` as a JSON value: every parameter, the seed, the version, the
/// camera motions and the objects' paths (the reference [`write_scene_json`] streams).
#[cfg(test)]
pub fn scene_description(d: &SceneDescription) -> serde_json::Value {
    let params = d.params;
    json!({
        "kind": "scene",
        "shimmer_version": env!("CARGO_PKG_VERSION"),
        "preset": d.preset,
        "seed": params.seed,
        "width": params.width,
        "height": params.height,
        "frames": params.frames,
        "background_file": d.background,
        "params": params,
        "turbulence_px": d.turbulence,
        "camera_motion": d.camera,
        "objects": d.objects,
        "conventions": conventions(),
    })
}

/// One object as `scene.json` writes it: the keys in the order of a JSON value's map (sorted),
/// `f32` grey levels as the `f64` a JSON value holds, the keys a path leaves out when they
/// have their default left out; its states streamed, not built into a value.
struct ObjectJson<'a>(&'a simulate::ObjectPath);

impl serde::Serialize for ObjectJson<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let o = self.0;
        let mut m = s.serialize_map(None)?;
        m.serialize_entry("body", &f64::from(o.body))?;
        m.serialize_entry("detail", &f64::from(o.detail))?;
        if o.first_frame != 0 {
            m.serialize_entry("first_frame", &o.first_frame)?;
        }
        m.serialize_entry("id", &o.id)?;
        if let Some(v) = &o.in_view {
            m.serialize_entry("in_view", v)?;
        }
        if let Some(v) = &o.left_at {
            m.serialize_entry("left_at", v)?;
        }
        m.serialize_entry("length_px", &o.length_px)?;
        if let Some(v) = &o.slot {
            m.serialize_entry("slot", v)?;
        }
        m.serialize_entry("states", &o.states)?;
        m.serialize_entry("width_px", &o.width_px)?;
        m.end()
    }
}

/// A sequence serialised item by item.
struct Seq<I>(std::cell::RefCell<Option<I>>);

impl<I: Iterator<Item = T>, T: serde::Serialize> serde::Serialize for Seq<I> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.borrow_mut().take().expect("serialised once"))
    }
}

/// Writes `scene.json` (atomically): the bytes of [`scene_description`] pretty-printed, but
/// streamed, so that a long sequence's camera motions and object states are never held as a
/// JSON value as well.
pub fn write_scene_json(path: &Path, d: &SceneDescription) -> anyhow::Result<()> {
    use serde::ser::SerializeMap;
    use serde::Serializer as _;
    let params = serde_json::to_value(d.params)?;
    write_atomic(path, |w| {
        let mut ser = serde_json::Serializer::pretty(&mut *w);
        let objects = Seq(std::cell::RefCell::new(Some(d.objects.iter().map(ObjectJson))));
        (|| {
            // The keys in sorted order, as a JSON value's map has them.
            let mut m = ser.serialize_map(None)?;
            m.serialize_entry("background_file", &d.background)?;
            m.serialize_entry("camera_motion", d.camera)?;
            m.serialize_entry("conventions", &conventions())?;
            m.serialize_entry("frames", &d.params.frames)?;
            m.serialize_entry("height", &d.params.height)?;
            m.serialize_entry("kind", "scene")?;
            m.serialize_entry("objects", &objects)?;
            m.serialize_entry("params", &params)?;
            m.serialize_entry("preset", &d.preset)?;
            m.serialize_entry("seed", &d.params.seed)?;
            m.serialize_entry("shimmer_version", env!("CARGO_PKG_VERSION"))?;
            m.serialize_entry("turbulence_px", &d.turbulence)?;
            m.serialize_entry("width", &d.params.width)?;
            m.end()
        })()
        .map_err(std::io::Error::other)?;
        w.write_all(b"\n")
    })?;
    Ok(())
}

/// The MOTChallenge rows of one frame's truth boxes (`conf = 1`, no world coordinates), in
/// the order of the boxes.
pub(super) fn truth_rows(boxes: &[simulate::ObjectBox], frame: usize) -> Vec<MotRow> {
    boxes
        .iter()
        .map(|b| MotRow {
            frame,
            id: b.id as i64,
            bbox: b.bbox,
            conf: 1.0,
            world: [-1.0; 3],
        })
        .collect()
}

/// Writes a simulated sequence held in memory in the layout of `shimmer simulate scene`:
/// `frames/`, `clean/`, `truth/{tilt,camera,flow,occlusion}/`, `gt.txt` and `scene.json`
/// (without `run.json`, which the calling command writes).
#[allow(dead_code)] // the `demo` command (issue 7) writes its simulated sequence with this
pub fn write_simulation(
    out: &Path,
    sim: &SimulatedSequence,
    depth: BitDepth,
    preset: Option<&str>,
) -> anyhow::Result<()> {
    let layered = writes_layered(&sim.params).is_some();
    create_layout(out, layered)?;
    for k in 0..sim.frames.len() {
        write_frame(
            out,
            k,
            &sim.frames[k],
            Some(&sim.clean[k]),
            &sim.tilt[k],
            sim.flows.get(k),
            sim.camera.get(k),
            sim.occlusion.get(k),
            depth,
        )?;
        if layered && k < sim.camera.len() {
            write_flo(&out.join(LAYERED).join(name(k, "flo")), &sim.camera_flow_layered(k))?;
        }
    }
    remove_stale(out, sim.frames.len(), layered)?;
    write_mot(&out.join("gt.txt"), &MotFile::new(track_rows(&sim.tracks)))?;
    write_scene_json(
        &out.join("scene.json"),
        &SceneDescription {
            params: &sim.params,
            preset,
            background: None,
            turbulence: sim.turbulence.map(|t| serde_json::to_value(t).expect("plain data")),
            camera: &sim.camera,
            objects: &sim.objects,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use shimmer::simulate::{preset, SceneRenderer};

    #[test]
    fn streamed_scene_json_is_the_json_value_pretty_printed() {
        // A short scene (as before issue 15) and a long one whose objects leave and are
        // replaced (the optional keys of a path), with and without turbulence.
        let mut long = preset("tiny").unwrap();
        (long.width, long.height, long.frames) = (48, 48, 400);
        long.turbulence = None;
        for p in [preset("dust").unwrap(), long] {
            let r = SceneRenderer::new(&p).unwrap();
            let d = SceneDescription {
                params: &p,
                preset: Some("tiny"),
                background: None,
                turbulence: r.turbulence().map(|t| serde_json::to_value(t).unwrap()),
                camera: r.camera_motion(),
                objects: r.objects(),
            };
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("scene.json");
            write_scene_json(&path, &d).unwrap();
            let mut want = serde_json::to_string_pretty(&scene_description(&d)).unwrap();
            want.push('\n');
            // Byte for byte: `scene.json` of every earlier scene stays as it was.
            assert_eq!(std::fs::read_to_string(&path).unwrap(), want);
        }
    }
}
