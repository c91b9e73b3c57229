//! `Pipeline`: the whole pipeline behind one configuration (the TOML keys of `shimmer detect
//! --print-config`), and its result.
//!
//! `Pipeline` holds a validated [`shimmer::pipeline::Pipeline`]; `Pipeline.stream()` wraps
//! the library's [`shimmer::pipeline::Stream`], fed frames by [`crate::convert::frame_arg`]
//! and answering with [`crate::track::tracks_out`].

use std::path::PathBuf;

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};
use shimmer::core::NoProgress;
use shimmer::pipeline::{Pipeline, PipelineConfig, PipelineOutput, WINDOW_BUDGET};

use crate::convert::{frames_arg, from_value, to_json, to_python, volume_out, Layout};
use crate::errors::{arg_error, io_error, value_error};
use crate::heavy;
use crate::track::{detections_out, tracks_out};

/// Registers the classes of this file.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyPipeline>()?;
    m.add_class::<PipelineResult>()?;
    m.add_class::<PyStream>()?;
    Ok(())
}

/// A configuration from a dict, or from a TOML file as `shimmer detect --config` reads it,
/// and whether it sets `[stream] window` or `overlap` (else the windows are fitted to the
/// frame size, [`fitted`]).
fn config_arg(obj: &Bound<'_, PyAny>) -> PyResult<(PipelineConfig, bool)> {
    let sets_windows = |value: &serde_json::Value| {
        value
            .get("stream")
            .and_then(|s| s.as_object())
            .is_some_and(|s| s.contains_key("window") || s.contains_key("overlap"))
    };
    // A top-level `preset` key starts the configuration from that preset, as in a file that
    // `shimmer detect --config` reads.
    let with_preset = |what: &str, value: serde_json::Value| {
        PipelineConfig::with_preset(value, None).map_err(|e| arg_error(what, e.replace('\n', " ")))
    };
    if obj.cast::<PyDict>().is_ok() {
        let value = to_json("config", obj)?;
        let set = sets_windows(&value);
        if value.get("preset").is_some() {
            return Ok((with_preset("config", value)?, set));
        }
        return Ok((from_value("config", value)?, set));
    }
    if obj.cast::<PyString>().is_ok() || obj.hasattr("__fspath__")? {
        let path: PathBuf = obj.extract()?;
        let text = std::fs::read_to_string(&path).map_err(|e| {
            io_error(shimmer::io::Error::Io {
                path: path.clone(),
                source: e,
            })
        })?;
        let bad = |e: toml::de::Error| arg_error(&path.display().to_string(), e.to_string().replace('\n', " "));
        let table: toml::Table = toml::from_str(&text).map_err(bad)?;
        let value = serde_json::to_value(table).map_err(value_error)?;
        let set = sets_windows(&value);
        if value.get("preset").is_some() {
            return Ok((with_preset(&path.display().to_string(), value)?, set));
        }
        return Ok((toml::from_str(&text).map_err(bad)?, set));
    }
    Err(arg_error(
        "config",
        "expected a dict or the path of a TOML file (the keys of `shimmer detect --print-config`)",
    ))
}

/// `pipeline` with its default windows fitted to frames of `dim` within `memory_limit` bytes
/// (default [`WINDOW_BUDGET`]) as `shimmer detect --no-report` fits them
/// ([`shimmer::pipeline::fit_window`]), unless the configuration set the windows.
fn fitted(
    pipeline: &Pipeline,
    windows_set: bool,
    frames: Option<usize>,
    dim: (usize, usize),
    memory_limit: Option<u64>,
) -> PyResult<Pipeline> {
    if windows_set {
        return Ok(pipeline.clone());
    }
    let budget = memory_limit.unwrap_or(WINDOW_BUDGET);
    match shimmer::pipeline::fit_window(pipeline.config(), frames, dim, budget, &|_| 0).map_err(value_error)? {
        Some(cfg) => Pipeline::new(cfg).map_err(|e| arg_error("configuration", e)),
        None => Ok(pipeline.clone()),
    }
}

/// The whole pipeline, as ``shimmer detect`` runs it: optical flow V, camera model M,
/// V_c = V − M, outlier fields (Algorithm 3), the cartoon + texture decomposition
/// (Algorithm 2), detection (T_i = 𝔐_i + k·σ_i), Kalman tracking and the motion check.
///
/// ``Pipeline(config=None)``: ``config`` is a dict or the path of a TOML file with any of the
/// keys ``shimmer detect --print-config`` prints (``[flow]``, ``[camera]``, ``[outliers]``,
/// ``[decompose]``, ``[detect]``, ``[track]``, ``[filter]``); the rest take their defaults.
/// Every parameter is validated at once (``ValueError`` naming it).
///
/// Unless the configuration sets ``[stream] window`` or ``overlap``, ``run`` and ``stream``
/// fit the default windows to the frame size as ``shimmer detect --no-report`` does: shorter
/// windows for frames too large for 64 fields within ``memory_limit`` bytes (3.5 GiB by
/// default; W = 16, overlap 4 at 1080p).
#[pyclass(name = "Pipeline", module = "shimmer", frozen)]
pub struct PyPipeline {
    inner: Pipeline,
    /// Whether the configuration set the windows (then they are not fitted).
    windows_set: bool,
}

#[pymethods]
impl PyPipeline {
    #[new]
    #[pyo3(signature = (config = None))]
    fn new(config: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let (cfg, windows_set) = config.map(config_arg).transpose()?.unwrap_or_default();
        let inner = Pipeline::new(cfg).map_err(|e| arg_error("configuration", e))?;
        Ok(PyPipeline { inner, windows_set })
    }

    /// The configuration, as a dict (every key, defaults included). ``run`` and ``stream``
    /// fit its default windows to the frame size; a configuration made from this dict (or
    /// from ``to_toml``) sets ``[stream] window``, so its windows are taken as given.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, self.inner.config())
    }

    /// The configuration as TOML, as `shimmer detect --print-config` prints it.
    fn to_toml(&self) -> PyResult<String> {
        toml::to_string_pretty(self.inner.config()).map_err(value_error)
    }

    /// Checks that every stage can run on `frames` frames of `height × width` pixels.
    fn check(&self, frames: usize, height: usize, width: usize) -> PyResult<()> {
        self.inner.check(frames, (height, width)).map_err(value_error)
    }

    /// Runs every stage on ``frames`` (at least 3, ``(T, H, W)`` or ``(T, H, W, 3)`` uint8,
    /// uint16 or float32, or a list of frames) and returns a :class:`PipelineResult`; with
    /// ``stages=True`` it also holds each stage's volume. The default windows are fitted to
    /// the frames within ``memory_limit`` bytes (see :class:`Pipeline`; the limit is the
    /// pipeline's, besides the frames given and their grey copy, and besides the volumes of
    /// ``stages=True``). Runs without the GIL.
    #[pyo3(signature = (frames, *, stages = false, memory_limit = None))]
    fn run(
        &self,
        py: Python<'_>,
        frames: &Bound<'_, PyAny>,
        stages: bool,
        memory_limit: Option<u64>,
    ) -> PyResult<PipelineResult> {
        let input = frames_arg("frames", frames)?;
        let views = input.views();
        let (n, dim) = views.shape();
        let pipeline = fitted(&self.inner, self.windows_set, Some(n), dim, memory_limit)?;
        let collect = match stages {
            true => shimmer::pipeline::Collect::all_stages(),
            false => shimmer::pipeline::Collect::default(),
        };
        let out = heavy(py, || {
            let images = views.images();
            pipeline.run_collecting(&images, collect, &NoProgress)
        })
        .map_err(value_error)?;
        PipelineResult::of(py, out, stages)
    }

    /// A stream (issue 15): ``push(frame)`` frames one at a time and get back what became
    /// final, ``finish()`` at the end. ``first_frame`` numbers the results as frames of a
    /// longer video. Windows of ``stream.window`` fields bound its memory; unless the
    /// configuration set them, they are fitted to the first frame's size within
    /// ``memory_limit`` bytes (see :class:`Pipeline`; ``Stream.window`` tells which).
    #[pyo3(signature = (first_frame = 0, *, memory_limit = None))]
    fn stream(&self, first_frame: usize, memory_limit: Option<u64>) -> PyResult<PyStream> {
        // Checked now, so that a configuration the stream refuses fails here, not at the
        // first frame.
        self.inner
            .stream(first_frame, shimmer::pipeline::Collect::default())
            .map_err(value_error)?;
        Ok(PyStream {
            state: StreamState::Waiting {
                pipeline: Box::new(self.inner.clone()),
                windows_set: self.windows_set,
                first_frame,
                memory_limit,
            },
        })
    }

    fn __repr__(&self) -> String {
        let c = self.inner.config();
        format!(
            "Pipeline(flow={:?}, camera={}, transform={:?})",
            c.flow.method,
            c.camera.model.name(),
            c.decompose.transform
        )
    }
}

/// What a pipeline run produced: ``tracks``, ``detections``, ``outliers``, ``thresholds``
/// (T_i with 𝔐_i and σ_i per field), ``peaks``, ``timings`` and, on request, ``volumes``.
#[pyclass(name = "PipelineResult", module = "shimmer", frozen)]
pub struct PipelineResult {
    /// Confirmed tracks after the motion check (list of dicts).
    #[pyo3(get)]
    tracks: Py<PyAny>,
    /// Detections before tracking (list of dicts).
    #[pyo3(get)]
    detections: Py<PyAny>,
    /// Flow fields flagged as outliers and interpolated (0-based).
    #[pyo3(get)]
    outliers: Py<PyAny>,
    /// Each field's threshold `T_i` with its statistics `𝔐_i`, `σ_i` (list of dicts).
    #[pyo3(get)]
    thresholds: Py<PyAny>,
    /// The largest magnitude of each field detection ran on (px / frame).
    #[pyo3(get)]
    peaks: Py<PyAny>,
    /// Wall time per stage, seconds, in the order the stages ran.
    #[pyo3(get)]
    timings: Py<PyAny>,
    /// With `run(..., stages=True)`: `flow`, `camera`, `compensated`, `cartoon`, `texture`
    /// (complex64 `(T, H, W)`; the last two `None` without a decomposition); else `None`.
    #[pyo3(get)]
    volumes: Py<PyAny>,
}

impl PipelineResult {
    fn of(py: Python<'_>, out: PipelineOutput, stages: bool) -> PyResult<Self> {
        let timings = PyDict::new(py);
        for (stage, seconds) in &out.timings {
            timings.set_item(stage, seconds)?;
        }
        let volumes = if stages {
            let complex = Layout {
                pairs: false,
                single: false,
            };
            let d = PyDict::new(py);
            let v = out.volumes;
            d.set_item("flow", volume_out(py, v.flow, complex)?)?;
            d.set_item("camera", volume_out(py, v.camera, complex)?)?;
            d.set_item("compensated", volume_out(py, v.compensated, complex)?)?;
            for (name, vol) in [("cartoon", v.cartoon), ("texture", v.texture)] {
                match vol {
                    Some(vol) => d.set_item(name, volume_out(py, vol, complex)?)?,
                    None => d.set_item(name, py.None())?,
                }
            }
            d.into_any().unbind()
        } else {
            py.None()
        };
        Ok(PipelineResult {
            tracks: tracks_out(py, &out.tracks)?,
            detections: detections_out(py, &out.detections, false)?,
            outliers: to_python(py, &out.outliers)?.unbind(),
            thresholds: to_python(py, &out.threshold_stats)?.unbind(),
            peaks: to_python(py, &out.peaks)?.unbind(),
            timings: timings.into_any().unbind(),
            volumes,
        })
    }
}

#[pymethods]
impl PipelineResult {
    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let n = |o: &Py<PyAny>| o.bind(py).len();
        Ok(format!(
            "PipelineResult({} track(s), {} detection(s), {} outlier field(s))",
            n(&self.tracks)?,
            n(&self.detections)?,
            n(&self.outliers)?
        ))
    }
}

/// A pipeline on a stream of frames (``Pipeline.stream()``). Each ``push`` and ``finish``
/// returns a dict of what became final: ``frames`` (0-based frames whose detections are
/// final), ``detections`` (list of dicts) and ``tracks`` (the kept tracks' states that became
/// final, one dict per state, as ``Pipeline.run``'s tracks with one state each). A stream may
/// be used from any thread (a capture thread, a worker), one call at a time: a second call
/// (``window`` too) while ``push`` or ``finish`` runs raises ``RuntimeError`` (the object is
/// borrowed), since each runs without the GIL.
#[pyclass(name = "Stream", module = "shimmer")]
pub struct PyStream {
    state: StreamState,
}

/// Where a stream is: its windows are fitted when the first frame shows their size.
enum StreamState {
    /// No frame yet.
    Waiting {
        pipeline: Box<Pipeline>,
        windows_set: bool,
        first_frame: usize,
        memory_limit: Option<u64>,
    },
    /// Running, with its windows (W, overlap).
    Running(Box<shimmer::pipeline::Stream>, (usize, usize)),
    /// Finished, with the windows it ran with (`None`: no frame came).
    Done(Option<(usize, usize)>),
}

impl StreamState {
    /// A stream for frames of `dim`, with its windows, when it has none yet (`None`: it runs).
    fn fresh(&self, dim: (usize, usize)) -> PyResult<Option<(shimmer::pipeline::Stream, (usize, usize))>> {
        match self {
            StreamState::Waiting {
                pipeline,
                windows_set,
                first_frame,
                memory_limit,
            } => {
                let p = fitted(pipeline, *windows_set, None, dim, *memory_limit)?;
                let windows = (p.config().stream.window, p.config().stream.overlap);
                let stream = p
                    .stream(*first_frame, shimmer::pipeline::Collect::default())
                    .map_err(value_error)?;
                Ok(Some((stream, windows)))
            }
            StreamState::Running(..) => Ok(None),
            StreamState::Done(_) => Err(value_error("the stream has finished")),
        }
    }
}

fn update_out<'py>(py: Python<'py>, u: shimmer::pipeline::StreamUpdate) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let frames: Vec<usize> = u.fields.iter().map(|f| f.frame).collect();
    let dets: Vec<shimmer::core::Detection> = u.fields.into_iter().flat_map(|f| f.detections).collect();
    let tracks: Vec<shimmer::core::Track> = u
        .states
        .into_iter()
        .map(|(id, s)| shimmer::core::Track { id, states: vec![s] })
        .collect();
    d.set_item("frames", frames)?;
    d.set_item("detections", detections_out(py, &dets, false)?)?;
    d.set_item("tracks", tracks_out(py, &tracks)?)?;
    Ok(d)
}

#[pymethods]
impl PyStream {
    /// Adds the next frame (``(H, W)`` or ``(H, W, 3)`` uint8, uint16 or float32). Runs
    /// without the GIL (a window's work runs in the push that completes it).
    fn push<'py>(&mut self, py: Python<'py>, frame: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        let image = crate::convert::frame_arg("frame", frame)?;
        // The first frame fits the windows; the stream runs only once that frame is taken,
        // so that a frame refused (too small, say) leaves it waiting for a first frame.
        if let Some((mut stream, windows)) = self.state.fresh(image.dim())? {
            let u = heavy(py, || stream.push_frame(image)).map_err(value_error)?;
            self.state = StreamState::Running(Box::new(stream), windows);
            return update_out(py, u);
        }
        let StreamState::Running(s, _) = &mut self.state else {
            return Err(value_error("the stream has finished"));
        };
        let u = heavy(py, || s.push_frame(image)).map_err(value_error)?;
        update_out(py, u)
    }

    /// The windows in force, ``(window, overlap)`` in fields (fitted to the frame size unless
    /// the configuration set them); ``None`` before the first frame (and after a ``finish``
    /// with none).
    #[getter]
    fn window(&self) -> Option<(usize, usize)> {
        match &self.state {
            StreamState::Running(_, w) | StreamState::Done(Some(w)) => Some(*w),
            _ => None,
        }
    }

    /// Ends the stream: flushes every stage and returns what became final. Runs without the
    /// GIL.
    fn finish<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = match std::mem::replace(&mut self.state, StreamState::Done(None)) {
            StreamState::Running(s, w) => {
                self.state = StreamState::Done(Some(w));
                *s
            }
            StreamState::Waiting {
                pipeline, first_frame, ..
            } => pipeline
                .stream(first_frame, shimmer::pipeline::Collect::default())
                .map_err(value_error)?,
            StreamState::Done(w) => {
                self.state = StreamState::Done(w);
                return Err(value_error("the stream has finished"));
            }
        };
        let (u, _) = heavy(py, || s.finish()).map_err(value_error)?;
        update_out(py, u)
    }
}
