//! Writing simulations: the folder layout, a pool of writer threads, and `scene.json`.

use std::path::Path;
use std::sync::mpsc;

use anyhow::Context as _;
use serde_json::json;
use shimmer::core::{Flow, Image};
use shimmer::io::mot::{track_rows, write_mot, MotFile};
use shimmer::io::{flo::write_flo, write_bytes_atomic, write_png, BitDepth};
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

/// The content of `scene.json`: every parameter, the seed, the version, the camera motions
/// and the objects' paths.
pub fn scene_description(
    params: &SceneParams,
    preset: Option<&str>,
    background: Option<&Path>,
    turbulence: Option<serde_json::Value>,
    camera: &[RigidMotion],
    objects: &[simulate::ObjectPath],
) -> serde_json::Value {
    json!({
        "kind": "scene",
        "shimmer_version": env!("CARGO_PKG_VERSION"),
        "preset": preset,
        "seed": params.seed,
        "width": params.width,
        "height": params.height,
        "frames": params.frames,
        "background_file": background,
        "params": params,
        "turbulence_px": turbulence,
        "camera_motion": camera,
        "objects": objects,
        "conventions": {
            "flow": "truth/flow/k and truth/camera/k map frame k to k+1 on frame k's grid: I1(x + u) = I0(x)",
            "camera": "RigidMotion per frame pair: omega rad/frame, t_over_z per frame, paper eq. 1 with N = max(H, W)/2",
            "tilt": "truth/tilt/k: degraded frame k (before blur and noise) at y shows clean frame k at y + tilt(y)",
            "gt": "MOTChallenge, 1-based frames, box = in-frame pixels the sprite touches; only frames where >= half the sprite is visible",
            "files": "000001 is frame 0",
        },
    })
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
    let desc = scene_description(
        &sim.params,
        preset,
        None,
        sim.turbulence.map(|t| serde_json::to_value(t).expect("plain data")),
        &sim.camera,
        &sim.objects,
    );
    write_json(&out.join("scene.json"), &desc)
}
