//! Detections, tracks and MOTChallenge rows from and to Python; the online `Tracker` and the
//! motion check.
//!
//! Detections and tracks are the library's types in their serde form (the JSON the library
//! writes): a detection is `{"frame", "centroid": [x, y], "bbox": {"left", "top", "width",
//! "height"}, "area", "score", "flow": {"image": [vx, vy], "camera": [vx, vy]} | None}`, a
//! track `{"id", "states": [{"frame", "bbox", "position", "velocity", "matched",
//! "measurement"}, …]}`. Detections also come as a structured numpy array (one row each).

use std::path::{Path, PathBuf};

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString};
use shimmer::core::{BBox, Detection, FlowVolume, RegionFlow, Track};
use shimmer::io::mot::{detection_rows, parse_mot, read_mot, track_rows, MotRow};
use shimmer::track::{motion_check as check_motion, CameraMotion, FilterParams, Tracker, TrackerParams};

use crate::convert::{from_json, from_value, to_json, to_python, volume_arg, with_kwargs};
use crate::errors::{arg_error, io_error, value_error};

/// Registers the class and functions of this file.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyTracker>()?;
    m.add_function(wrap_pyfunction!(motion_check, m)?)?;
    Ok(())
}

/// The fields of the structured array of detections, in order (NaN flows when not measured).
const DETECTION_FIELDS: [(&str, &str); 13] = [
    ("frame", "i8"),
    ("x", "f8"),
    ("y", "f8"),
    ("left", "f8"),
    ("top", "f8"),
    ("width", "f8"),
    ("height", "f8"),
    ("area", "i8"),
    ("score", "f8"),
    ("image_vx", "f8"),
    ("image_vy", "f8"),
    ("camera_vx", "f8"),
    ("camera_vy", "f8"),
];

/// The serde form of `value` with every key of `keys` present in each object of the list
/// (`null` where serde leaves an absent `Option` out), so that Python code can index them.
fn with_keys<T: serde::Serialize>(value: &T, keys: &[&str], nested: Option<&str>) -> PyResult<serde_json::Value> {
    let mut v = serde_json::to_value(value).map_err(value_error)?;
    let fill = |o: &mut serde_json::Value| {
        if let Some(map) = o.as_object_mut() {
            for k in keys {
                map.entry(k.to_string()).or_insert(serde_json::Value::Null);
            }
        }
    };
    for item in v.as_array_mut().into_iter().flatten() {
        match nested {
            None => fill(item),
            Some(field) => {
                for inner in item.get_mut(field).and_then(|s| s.as_array_mut()).into_iter().flatten() {
                    fill(inner);
                }
            }
        }
    }
    Ok(v)
}

/// Detections as a list of dicts, or with `as_array` a structured numpy array.
pub fn detections_out(py: Python<'_>, detections: &[Detection], as_array: bool) -> PyResult<Py<PyAny>> {
    if !as_array {
        return Ok(from_json(py, &with_keys(&detections, &["flow"], None)?)?.unbind());
    }
    let np = py.import("numpy")?;
    let dtype = PyList::empty(py);
    for (name, t) in DETECTION_FIELDS {
        dtype.append((name, t))?;
    }
    let arr = np.call_method1("zeros", (detections.len(), dtype))?;
    let nan = f64::NAN;
    let value = |d: &Detection, name: &str| -> f64 {
        let flow = |f: fn(&RegionFlow) -> f64| d.flow.as_ref().map_or(nan, f);
        match name {
            "x" => d.centroid.0,
            "y" => d.centroid.1,
            "left" => d.bbox.left,
            "top" => d.bbox.top,
            "width" => d.bbox.width,
            "height" => d.bbox.height,
            "score" => d.score,
            "image_vx" => flow(|f| f.image.0),
            "image_vy" => flow(|f| f.image.1),
            "camera_vx" => flow(|f| f.camera.0),
            "camera_vy" => flow(|f| f.camera.1),
            _ => unreachable!("a float field of DETECTION_FIELDS"),
        }
    };
    for (name, t) in DETECTION_FIELDS {
        match name {
            "frame" => arr.set_item(name, detections.iter().map(|d| d.frame as i64).collect::<Vec<_>>())?,
            "area" => arr.set_item(name, detections.iter().map(|d| d.area as i64).collect::<Vec<_>>())?,
            _ => {
                debug_assert_eq!(t, "f8");
                arr.set_item(name, detections.iter().map(|d| value(d, name)).collect::<Vec<_>>())?
            }
        }
    }
    Ok(arr.unbind())
}

/// Whether `obj` is a numpy structured array (its dtype has field names).
fn structured_names(obj: &Bound<'_, PyAny>) -> PyResult<Option<Vec<String>>> {
    if !obj.hasattr("dtype")? {
        return Ok(None);
    }
    let names = obj.getattr("dtype")?.getattr("names")?;
    if names.is_none() {
        return Ok(None);
    }
    Ok(Some(names.extract()?))
}

/// Detections from a list of dicts (the serde form) or a structured array (the fields of
/// [`detections_out`]; the four flow fields may be left out or NaN).
pub fn detections_arg(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<Detection>> {
    if let Some(names) = structured_names(obj)? {
        let col = |name: &str| names.iter().position(|n| n == name);
        let need = |name: &str| {
            col(name).ok_or_else(|| arg_error(what, format!("the structured array has no field {name:?}")))
        };
        let idx: Vec<usize> = ["frame", "x", "y", "left", "top", "width", "height", "area", "score"]
            .iter()
            .map(|n| need(n))
            .collect::<PyResult<_>>()?;
        let flows: Option<Vec<usize>> = ["image_vx", "image_vy", "camera_vx", "camera_vy"]
            .iter()
            .map(|n| col(n))
            .collect();
        let rows: Vec<Vec<f64>> = obj.call_method0("tolist")?.extract()?;
        return rows
            .iter()
            .map(|r| {
                let f = |k: usize| r[idx[k]];
                let whole = |x: f64, name: &str| {
                    if x >= 0.0 && x.fract() == 0.0 {
                        Ok(x as usize)
                    } else {
                        Err(arg_error(what, format!("{name} {x} is not a whole number ≥ 0")))
                    }
                };
                let flow = flows.as_ref().and_then(|c| {
                    let v: Vec<f64> = c.iter().map(|&k| r[k]).collect();
                    v.iter().all(|x| x.is_finite()).then_some(RegionFlow {
                        image: (v[0], v[1]),
                        camera: (v[2], v[3]),
                    })
                });
                Ok(Detection {
                    frame: whole(f(0), "frame")?,
                    centroid: (f(1), f(2)),
                    bbox: BBox::new(f(3), f(4), f(5), f(6)),
                    area: whole(f(7), "area")?,
                    score: f(8),
                    flow,
                })
            })
            .collect();
    }
    from_value(what, to_json(what, obj)?)
}

/// Tracks as a list of dicts.
pub fn tracks_out(py: Python<'_>, tracks: &[Track]) -> PyResult<Py<PyAny>> {
    Ok(from_json(py, &with_keys(&tracks, &["measurement"], Some("states"))?)?.unbind())
}

/// Tracks from a list of dicts.
pub fn tracks_arg(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<Track>> {
    from_value(what, to_json(what, obj)?)
}

/// MOTChallenge rows from a file path, a list of tracks or detections, a structured array of
/// detections, or a numeric array of rows `(N, 7 … 10)` as the file holds them (1-based
/// frames, `frame, id, left, top, width, height, conf[, x, y, z]`).
pub fn rows_arg(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<Vec<MotRow>> {
    if obj.cast::<PyString>().is_ok() || obj.hasattr("__fspath__")? {
        let path: PathBuf = obj.extract()?;
        return Ok(read_mot(&path).map_err(io_error)?.rows);
    }
    if structured_names(obj)?.is_some() {
        return Ok(detection_rows(&detections_arg(what, obj)?));
    }
    if obj.hasattr("ndim")? {
        // A numeric array: the lines of a MOTChallenge file, checked by the file's parser.
        let rows: Vec<Vec<f64>> = obj
            .call_method0("tolist")?
            .extract()
            .map_err(|_| arg_error(what, "expected a 2-D array of MOTChallenge rows (N, 7 to 10)"))?;
        let text: String = rows
            .iter()
            .map(|r| r.iter().map(f64::to_string).collect::<Vec<_>>().join(",") + "\n")
            .collect();
        return Ok(parse_mot(Path::new(what), &text).map_err(value_error)?.rows);
    }
    let items: Vec<Bound<'_, PyAny>> = obj.try_iter()?.collect::<PyResult<_>>()?;
    let Some(first) = items.first() else {
        return Ok(Vec::new());
    };
    let dict = first.cast::<PyDict>().map_err(|_| {
        arg_error(
            what,
            "expected a path, tracks, detections or an array of MOTChallenge rows",
        )
    })?;
    if dict.contains("states")? {
        Ok(track_rows(&tracks_arg(what, obj)?))
    } else {
        Ok(detection_rows(&detections_arg(what, obj)?))
    }
}

/// The camera flow of one field, for camera-aware prediction: field `frame` of a volume, or a
/// single field standing for the step's `frame`.
struct StepCamera {
    volume: FlowVolume,
    /// `Some(k)`: `volume` is the one field `k`.
    field: Option<usize>,
}

impl CameraMotion for StepCamera {
    fn displacement(&self, frame: usize, x: f64, y: f64) -> Option<(f64, f64)> {
        match self.field {
            Some(k) if k == frame => self.volume.displacement(0, x, y),
            Some(_) => None,
            None => self.volume.displacement(frame, x, y),
        }
    }
}

/// The multi-object tracker of §4.2, fed one frame of detections at a time.
///
/// Each frame every track is predicted by its Kalman filter (constant acceleration by
/// default), detections are assigned to predictions by the Hungarian algorithm on centroid
/// distance (gated), tracks are confirmed after ``min_hits`` matches and ended after
/// ``max_misses`` misses. ``Tracker(**params)`` takes the keys of ``[track]``: ``model``,
/// ``gate``, ``min_hits``, ``max_misses``, ``measurement_noise``, ``position_noise``,
/// ``velocity_noise``, ``acceleration_noise``, ``initial_velocity_std``,
/// ``initial_acceleration_std``, ``camera_aware``, ``report_coasting``, ``size_gate``,
/// ``size_noise``, ``merge_overlap``, ``reid_frames``.
#[pyclass(name = "Tracker", module = "shimmer")]
struct PyTracker {
    inner: Option<Tracker>,
    last: Option<usize>,
}

#[pymethods]
impl PyTracker {
    #[new]
    #[pyo3(signature = (**params))]
    fn new(params: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let p: TrackerParams = with_kwargs("Tracker", &TrackerParams::default(), params, &[])?;
        Ok(PyTracker {
            inner: Some(Tracker::new(p).map_err(value_error)?),
            last: None,
        })
    }

    /// Tracks the detections of one frame.
    ///
    /// ``detections``: a list of detection dicts or a structured array (as :func:`detect`
    /// gives), all of this frame. ``frame``: the frame, 0-based (default: the one after the
    /// last step's; frames must follow one another). ``camera``: with ``camera_aware``, the
    /// camera flow M from the previous frame to this one (one field), or the whole camera
    /// volume.
    #[pyo3(signature = (detections, frame = None, camera = None))]
    fn step(
        &mut self,
        detections: &Bound<'_, PyAny>,
        frame: Option<usize>,
        camera: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let tracker = self
            .inner
            .as_mut()
            .ok_or_else(|| PyValueError::new_err("Tracker.step: the tracker has finished"))?;
        let dets = detections_arg("detections", detections)?;
        let frame = frame.unwrap_or(self.last.map_or(0, |f| f + 1));
        let camera = camera
            .map(|c| -> PyResult<StepCamera> {
                let v = volume_arg("camera", c)?;
                Ok(StepCamera {
                    field: v.layout.single.then(|| frame.saturating_sub(1)),
                    volume: v.to_volume(),
                })
            })
            .transpose()?;
        tracker
            .step(frame, &dets, camera.as_ref().map(|c| c as &dyn CameraMotion))
            .map_err(value_error)?;
        self.last = Some(frame);
        Ok(())
    }

    /// Ends every track and returns the confirmed ones, by identifier.
    fn finish(&mut self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let tracker = self
            .inner
            .take()
            .ok_or_else(|| PyValueError::new_err("Tracker.finish: the tracker has finished"))?;
        tracks_out(py, &tracker.finish())
    }

    /// The last frame given to `step` (`None` before the first).
    #[getter]
    fn frame(&self) -> Option<usize> {
        self.last
    }

    /// The parameters in force, as a dict.
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        match &self.inner {
            Some(t) => to_python(py, t.params()),
            None => Err(PyValueError::new_err("Tracker.params: the tracker has finished")),
        }
    }

    fn __repr__(&self) -> String {
        match (&self.inner, self.last) {
            (None, _) => "Tracker(finished)".into(),
            (Some(_), None) => "Tracker(no frame yet)".into(),
            (Some(_), Some(f)) => format!("Tracker(last frame {f})"),
        }
    }
}

/// The motion check after the tracker (the pipeline's ``[filter]`` stage): keeps the tracks
/// whose detections moved with their optical flow V̄ rather than with the camera flow M̄.
///
/// ``tracks`` are those of :meth:`Tracker.finish` (their detections must carry region flows:
/// :func:`detect` with ``image_flow`` and ``camera_flow``). ``**params``: the keys of
/// ``[filter]``: ``motion_check``, ``travel``, ``progress``, ``straightness``. Identifiers of
/// the kept tracks are renumbered from 1.
#[pyfunction]
#[pyo3(signature = (tracks, **params))]
fn motion_check<'py>(
    py: Python<'py>,
    tracks: &Bound<'py, PyAny>,
    params: Option<&Bound<'py, PyDict>>,
) -> PyResult<Py<PyAny>> {
    let p: FilterParams = with_kwargs("motion_check", &FilterParams::default(), params, &[])?;
    p.validate().map_err(value_error)?;
    let tracks = tracks_arg("tracks", tracks)?;
    tracks_out(py, &check_motion(tracks, &p).map_err(value_error)?)
}
