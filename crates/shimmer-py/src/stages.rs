//! The stages as free functions: flow, camera model, outlier frames, decomposition, detection,
//! scores, simulation and reading. Each binds the library function the command line calls.

use std::path::PathBuf;
use std::str::FromStr;

use ndarray::{Array3, Axis};
use numpy::PyArray3;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PySlice, PyString, PyTuple};
use serde_json::Value;
use shimmer::core::{FlowVolume, NoProgress};
use shimmer::decompose::{decompose_causal, decompose_volume, DecomposeParams};
use shimmer::detect::{DetectParams, Detector, MotionViews};
use shimmer::flow::{sequence_flow, DisParams, DisPreset, FlowMethod, FlowParams, FlowSolver};
use shimmer::io::mot::{format_mot, MotFile};
use shimmer::io::{Crop, FrameRange, ReadOptions, Sequence};
use shimmer::metrics::{evaluate as evaluate_rows, MotParams};
use shimmer::motion::{compensate_volume, repair_outlier_frames, CameraParams, OutlierParams};
use shimmer::pipeline::{DecomposeConfig, TransformChoice};

use crate::convert::{frame_arg, frames_arg, from_value, to_python, volume_arg, volume_out, with_kwargs, Layout};
use crate::errors::{arg_error, io_error, value_error};
use crate::heavy;
use crate::track::{detections_out, rows_arg, tracks_out};

/// Registers the functions of this file.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(flow, m)?)?;
    m.add_function(wrap_pyfunction!(flow_sequence, m)?)?;
    m.add_function(wrap_pyfunction!(camera_model, m)?)?;
    m.add_function(wrap_pyfunction!(repair_outliers, m)?)?;
    m.add_function(wrap_pyfunction!(decompose, m)?)?;
    m.add_function(wrap_pyfunction!(detect, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(to_mot, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_scene, m)?)?;
    m.add_function(wrap_pyfunction!(read_frames, m)?)?;
    Ok(())
}

/// An enum from its serde name (`what` names it in errors).
fn named<T: serde::de::DeserializeOwned>(what: &str, name: &str) -> PyResult<T> {
    from_value(what, Value::String(name.to_string()))
}

// ------------------------------------------------------------------------------ flow

/// The flow parameters for `method` (`tvl1`, `hs` / `horn_schunck`, `dis`) with `params` set
/// on that method's defaults, as `shimmer flow --method` does; validated.
pub(crate) fn flow_params(method: &str, params: Option<&Bound<'_, PyDict>>) -> PyResult<FlowParams> {
    let mut p = FlowParams::default();
    match method {
        "tvl1" => {
            p.method = FlowMethod::TvL1;
            p.tvl1 = with_kwargs("flow (tvl1)", &p.tvl1, params, &[("lam", "lambda")])?;
        }
        "hs" | "horn_schunck" => {
            p.method = FlowMethod::HornSchunck;
            p.horn_schunck = with_kwargs("flow (horn_schunck)", &p.horn_schunck, params, &[])?;
        }
        "dis" => {
            p.method = FlowMethod::Dis;
            // `preset` picks the base (OpenCV's presets; `fast` when not given, as the CLI).
            let rest = params.map(|d| d.copy()).transpose()?;
            let preset = match &rest {
                Some(d) => match d.get_item("preset")? {
                    Some(v) => {
                        d.del_item("preset")?;
                        Some(named::<DisPreset>("flow (dis) preset", &v.extract::<String>()?)?)
                    }
                    None => None,
                },
                None => None,
            };
            let base = DisParams::preset(preset.unwrap_or(DisPreset::Fast));
            p.dis = with_kwargs("flow (dis)", &base, rest.as_ref(), &[])?;
        }
        other => {
            return Err(PyValueError::new_err(format!(
                "flow: method {other:?} is not one of \"tvl1\", \"hs\", \"dis\""
            )))
        }
    }
    FlowSolver::new(&p).map_err(value_error)?;
    Ok(p)
}

/// Dense optical flow V from ``frame0`` to ``frame1`` (stage 1 of the paper, as ``shimmer flow``).
///
/// Parameters
/// ----------
/// frame0, frame1 : ndarray
///     ``uint8``, ``uint16`` or ``float32``, ``(H, W)`` grey or ``(H, W, 3)`` RGB (Rec. 601
///     luma; 16-bit samples are divided by 257, float32 samples are grey levels in [0, 255]).
///     OpenCV's frames are BGR: pass ``frame[..., ::-1]`` or a grey conversion.
/// method : {"tvl1", "hs", "dis"}
///     TV-L1 (Zach et al. 2007, IPOL 2013, the paper's flow), Horn–Schunck, or DIS.
/// **params
///     The method's parameters, the keys of ``[flow.tvl1]``, ``[flow.horn_schunck]`` or
///     ``[flow.dis]`` in ``shimmer detect --print-config``: TV-L1 ``tau`` (τ), ``lam`` or
///     ``lambda`` (λ, data weight), ``theta`` (θ), ``epsilon`` (ε), ``scales``, ``zoom``,
///     ``warps``, ``max_iterations``; Horn–Schunck ``alpha`` (α), ``tolerance``, ...; DIS
///     ``preset`` ("ultrafast", "fast", "medium") and OpenCV's DIS parameters.
///
/// Returns
/// -------
/// ndarray
///     ``float32 (H, W, 2)``: ``u`` along +x (columns), ``v`` along +y (rows), pixels, with
///     ``I1(x + u) ≈ I0(x)``. Equal bit for bit to the ``.flo`` of ``shimmer flow``.
///
/// Raises
/// ------
/// ValueError
///     Frames of different sizes, smaller than 16 × 16, non-finite, of another dtype; an
///     unknown method or parameter, or one out of range.
#[pyfunction]
#[pyo3(signature = (frame0, frame1, method = "tvl1", **params))]
fn flow<'py>(
    py: Python<'py>,
    frame0: &Bound<'py, PyAny>,
    frame1: &Bound<'py, PyAny>,
    method: &str,
    params: Option<&Bound<'py, PyDict>>,
) -> PyResult<Py<PyAny>> {
    let p = flow_params(method, params)?;
    let frames = [frame_arg("frame0", frame0)?, frame_arg("frame1", frame1)?];
    let fields = heavy(py, || sequence_flow(&frames, &p, &NoProgress)).map_err(value_error)?;
    crate::convert::flow_out(py, &fields[0])
}

/// The flows V between consecutive frames (field k maps frame k to frame k + 1).
///
/// Parameters
/// ----------
/// frames : ndarray or sequence of ndarray
///     ``(T, H, W)`` or ``(T, H, W, 3)`` (or a list of frames), as for :func:`flow`.
/// method, **params
///     As for :func:`flow`.
///
/// Returns
/// -------
/// ndarray
///     ``float32 (T − 1, H, W, 2)``. Pairs run in parallel; results do not depend on the
///     number of threads.
#[pyfunction]
#[pyo3(signature = (frames, method = "tvl1", **params))]
fn flow_sequence<'py>(
    py: Python<'py>,
    frames: &Bound<'py, PyAny>,
    method: &str,
    params: Option<&Bound<'py, PyDict>>,
) -> PyResult<Py<PyAny>> {
    let p = flow_params(method, params)?;
    let input = frames_arg("frames", frames)?;
    let views = input.views();
    let volume = heavy(py, || {
        let images = views.images();
        sequence_flow(&images, &p, &NoProgress).map(|f| FlowVolume::from_fields(&f))
    })
    .map_err(value_error)?;
    volume_out(
        py,
        volume,
        Layout {
            pairs: true,
            single: false,
        },
    )
}

// ------------------------------------------------------------------------------ motion

/// The camera-motion flow M of every field and the compensated flow V_c = V − M (Section 2).
///
/// Parameters
/// ----------
/// flow : ndarray
///     The optical flow V: ``complex64 (T, H, W)`` (V_x + i·V_y) or ``float32 (T, H, W, 2)``,
///     or one field without T. Not modified.
/// model : {"gaussian", "analytic", "polynomial", "segmented", "none"}
///     The paper's empirical Gaussian low-pass (default), Algorithm 1's rigid motion of eq. 1
///     fitted in closed form, a quadratic fit, the Gaussian fitted per depth segment, or no
///     camera motion.
/// **params
///     The keys of ``[camera]``: ``smoothing`` (a dict: σ as a fraction of each side,
///     truncation), ``region``, ``fence``, ``segments`` (a dict: ``step``, ``min_area``,
///     ``refinements``, ``presmooth_px``).
///
/// Returns
/// -------
/// (camera, compensated) : tuple of ndarray
///     M and V_c, in the layout of ``flow`` (``shimmer decompose``'s camera/ and compensated/).
#[pyfunction]
#[pyo3(signature = (flow, model = "gaussian", **params))]
fn camera_model<'py>(
    py: Python<'py>,
    flow: &Bound<'py, PyAny>,
    model: &str,
    params: Option<&Bound<'py, PyDict>>,
) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
    let base = CameraParams {
        model: named("camera_model: model", model)?,
        ..CameraParams::default()
    };
    let p: CameraParams = with_kwargs("camera_model", &base, params, &[])?;
    let input = volume_arg("flow", flow)?;
    let view = input.view();
    let (camera, compensated) = heavy(py, || {
        let mut v = FlowVolume::from_complex(view.into_owned());
        compensate_volume(&mut v, &p).map(|c| (c.camera, v))
    })
    .map_err(value_error)?;
    Ok((
        volume_out(py, camera, input.layout)?,
        volume_out(py, compensated, input.layout)?,
    ))
}

/// Algorithm 3: flags the outlier fields of V_c and replaces them by interpolation in time.
///
/// A field i is flagged when |M_i − M̃| > κ·S̃, M_i being the leave-one-out means of the
/// per-field maxima ‖F_k‖, M̃ their mean and S̃ their standard deviation. With κ = 5 nothing
/// can be flagged in fewer than 27 fields.
///
/// Parameters
/// ----------
/// flow : ndarray
///     ``complex64 (T, H, W)`` or ``float32 (T, H, W, 2)``. Not modified.
/// kappa : float
///     κ, in standard deviations (> 0; the paper's 5).
///
/// Returns
/// -------
/// (repaired, report) : (ndarray, dict)
///     The volume with flagged fields interpolated, in the layout of ``flow``, and the report
///     (``kappa``, ``frame_max`` ‖F_k‖, ``leave_one_out_mean`` M_i, ``mean`` M̃, ``std`` S̃,
///     ``flagged``), as ``shimmer decompose`` writes outliers.json.
#[pyfunction]
#[pyo3(signature = (flow, kappa = 5.0))]
fn repair_outliers<'py>(py: Python<'py>, flow: &Bound<'py, PyAny>, kappa: f64) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
    let p = OutlierParams { kappa };
    let input = volume_arg("flow", flow)?;
    let view = input.view();
    let (repaired, report) = heavy(py, || {
        let mut v = FlowVolume::from_complex(view.into_owned());
        repair_outlier_frames(&mut v, &p).map(|r| (v, r))
    })
    .map_err(value_error)?;
    Ok((
        volume_out(py, repaired, input.layout)?,
        to_python(py, &report)?.unbind(),
    ))
}

// ------------------------------------------------------------------------------ decomposition

/// Algorithm 2: the cartoon u and the texture v of a flow volume Ṽ = V_cx + i·V_cy (Section 3).
///
/// From u⁰ = v⁰ = 0: v ← Ṽ − u − 𝒞⁻¹(CShrink(𝒞(Ṽ − u), 2μ)), then u ← 𝒞⁻¹(CShrink(𝒞(Ṽ − v),
/// 2λ)), on Ṽ normalised to a unit range, at most N_max iterations, 𝒞 the chosen frame (as
/// ``shimmer decompose``).
///
/// Parameters
/// ----------
/// volume : ndarray
///     ``complex64 (T, H, W)`` or ``float32 (T, H, W, 2)``. Not modified (copied once: the
///     library turns that copy into the cartoon).
/// transform : {"curvelet3d", "curvelet2d", "wavelet3d", "wavelet2d1d", "causal"}
///     𝒞. ``curvelet3d`` (the paper's best) takes as many scales as the shape allows;
///     ``causal`` decomposes field by field, each with the ``history − 1`` before it (the
///     real-time preset's; ``tolerance`` is not used).
/// lam, mu : float
///     λ (cartoon weight) and μ (texture weight), > 0; the paper's 1 and 1.
/// iterations : int
///     N_max, ≥ 1 (the paper's 5).
/// tolerance : float
///     Stop when max(‖Δu‖₂, ‖Δv‖₂) falls below it (normalised units).
/// **params
///     The transform's keys in ``[decompose.<transform>]``: ``wavelet`` ("haar", "db2",
///     "db4", "db6", "sym4"), ``levels`` (wavelet3d), ``spatial_levels``,
///     ``temporal_levels`` (wavelet2d1d), ``spatial_levels``, ``history`` (causal),
///     ``nbscales``, ``nbdstz_coarse``, ``finest`` (curvelets).
///
/// Returns
/// -------
/// (cartoon, texture) : tuple of ndarray
///     u and v, in the layout of ``volume``.
#[pyfunction]
#[pyo3(signature = (volume, transform = "curvelet3d", lam = 1.0, mu = 1.0, iterations = 5, tolerance = 1e-4, **params))]
#[allow(clippy::too_many_arguments)]
fn decompose<'py>(
    py: Python<'py>,
    volume: &Bound<'py, PyAny>,
    transform: &str,
    lam: f32,
    mu: f32,
    iterations: usize,
    tolerance: f64,
    params: Option<&Bound<'py, PyDict>>,
) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
    let choice: TransformChoice = named("decompose: transform", transform)?;
    let mut cfg = DecomposeConfig {
        transform: choice,
        params: DecomposeParams {
            lambda: lam,
            mu,
            max_iterations: iterations,
            tolerance,
        },
        ..DecomposeConfig::default()
    };
    let what = format!("decompose ({transform})");
    match choice {
        TransformChoice::None => {
            return Err(PyValueError::new_err(
                "decompose: transform \"none\" has nothing to decompose; choose curvelet3d, curvelet2d, wavelet3d, wavelet2d1d or causal",
            ))
        }
        TransformChoice::Wavelet3d => cfg.wavelet3d = with_kwargs(&what, &cfg.wavelet3d, params, &[])?,
        TransformChoice::Wavelet2d1d => cfg.wavelet2d1d = with_kwargs(&what, &cfg.wavelet2d1d, params, &[])?,
        TransformChoice::Curvelet2d => cfg.curvelet2d = with_kwargs(&what, &cfg.curvelet2d, params, &[])?,
        TransformChoice::Curvelet3d => cfg.curvelet3d = with_kwargs(&what, &cfg.curvelet3d, params, &[])?,
        TransformChoice::Causal => cfg.causal = with_kwargs(&what, &cfg.causal, params, &[])?,
    }
    cfg.params.validate().map_err(value_error)?;
    let input = volume_arg("volume", volume)?;
    if cfg.is_causal() {
        // Field by field, each with the history before it, as a stream runs it.
        let view = input.view();
        let d = heavy(py, || {
            decompose_causal(&FlowVolume::from_complex(view.into_owned()), cfg.causal, &cfg.params)
        })
        .map_err(value_error)?;
        return Ok((
            volume_out(py, d.cartoon, input.layout)?,
            volume_out(py, d.texture, input.layout)?,
        ));
    }
    // The pipeline's choice of frame for this shape, as `shimmer decompose` and `shimmer detect`.
    let kind = cfg.kind_for(input.dim).expect("a transform was chosen");
    let view = input.view();
    let d = heavy(py, || {
        decompose_volume(
            FlowVolume::from_complex(view.into_owned()),
            &kind,
            &cfg.params,
            &NoProgress,
        )
    })
    .map_err(value_error)?;
    Ok((
        volume_out(py, d.cartoon, input.layout)?,
        volume_out(py, d.texture, input.layout)?,
    ))
}

// ------------------------------------------------------------------------------ detection

/// Detections on a flow volume F (the cartoon u, or V_c), §4.1, read in place (no copy).
///
/// Field i is thresholded at T_i = 𝔐_i + k·σ_i, 𝔐_i and σ_i pooled over the w fields up to i
/// (robust median / 1.4826·MAD by default, ``statistics="paper"`` for the mean and standard
/// deviation), opened, closed, grown to 𝔐_i + grow_k·σ_i, and cut into 8-connected regions.
///
/// Parameters
/// ----------
/// volume : ndarray
///     ``complex64 (T, H, W)`` or ``float32 (T, H, W, 2)``.
/// image_flow, camera_flow : ndarray, optional
///     The optical flow V and the camera flow M of the same shape: each detection then carries
///     their means over its region (``flow``), which the tracker's motion check needs.
/// as_array : bool
///     Return a numpy structured array (fields ``frame, x, y, left, top, width, height, area,
///     score, image_vx, image_vy, camera_vx, camera_vy``) instead of a list of dicts.
/// **params
///     The keys of ``[detect]``: ``k``, ``window`` (w), ``open_radius``, ``close_radius``,
///     ``min_area``, ``grow_k``, ``statistics``, ``integrate``, ``integration``
///     (``"centred"`` or ``"trailing"``), and the rest of ``[detect]``.
///
/// Returns
/// -------
/// list of dict or ndarray
///     ``{"frame", "centroid": [x, y], "bbox": {"left", "top", "width", "height"}, "area",
///     "score", "flow": {"image": [vx, vy], "camera": [vx, vy]} or None}``, by frame.
#[pyfunction]
#[pyo3(signature = (volume, *, image_flow = None, camera_flow = None, as_array = false, **params))]
fn detect<'py>(
    py: Python<'py>,
    volume: &Bound<'py, PyAny>,
    image_flow: Option<&Bound<'py, PyAny>>,
    camera_flow: Option<&Bound<'py, PyAny>>,
    as_array: bool,
    params: Option<&Bound<'py, PyDict>>,
) -> PyResult<Py<PyAny>> {
    let p: DetectParams = with_kwargs("detect", &DetectParams::default(), params, &[])?;
    let detector = Detector::new(p).map_err(value_error)?;
    let input = volume_arg("volume", volume)?;
    let motion =
        match (image_flow, camera_flow) {
            (Some(i), Some(c)) => Some((volume_arg("image_flow", i)?, volume_arg("camera_flow", c)?)),
            (None, None) => None,
            _ => return Err(PyValueError::new_err(
                "detect: give both image_flow and camera_flow (the optical flow V and the camera flow M), or neither",
            )),
        };
    let view = input.view();
    let motion_views = motion.as_ref().map(|(i, c)| (i.view(), c.view()));
    let found = heavy(py, || {
        let m = motion_views.as_ref().map(|(i, c)| MotionViews {
            image: i.view(),
            camera: c.view(),
        });
        detector.detect_views(view.view(), m)
    })
    .map_err(value_error)?;
    detections_out(py, &found.detections, as_array)
}

// ------------------------------------------------------------------------------ scores

/// Every score of ``pred`` against ``truth``, as ``shimmer evaluate --json`` reports them.
///
/// Parameters
/// ----------
/// truth, pred
///     A MOTChallenge file (path), tracks or detections (lists of dicts, a structured array
///     of detections), or a numeric array of MOTChallenge rows ``(N, 7..10)``, 1-based frames.
/// min_iou : float
///     Smallest IoU of a CLEAR-MOT match, in (0, 1].
/// dont_care : {"ignore", "drop", "keep"}
///     What the CLEAR-MOT scores do with ground-truth rows of conf = 0.
///
/// Returns
/// -------
/// dict
///     ``paper`` (F1, PPV, FDR, FNR, ACC pooled, per-frame means and counts), ``mot``
///     (MOTA, MOTP, IDF1, ...) and ``hota``; 0/0 ratios are None.
#[pyfunction]
#[pyo3(signature = (truth, pred, *, min_iou = 0.5, dont_care = "ignore"))]
fn evaluate<'py>(
    py: Python<'py>,
    truth: &Bound<'py, PyAny>,
    pred: &Bound<'py, PyAny>,
    min_iou: f64,
    dont_care: &str,
) -> PyResult<Py<PyAny>> {
    let params = MotParams {
        min_iou,
        dont_care: named("evaluate: dont_care", dont_care)?,
    };
    params.validate().map_err(value_error)?;
    let truth = rows_arg("truth", truth)?;
    let pred = rows_arg("pred", pred)?;
    let e = heavy(py, || evaluate_rows(&truth, &pred, &params)).map_err(value_error)?;
    Ok(to_python(py, &e)?.unbind())
}

/// MOTChallenge text of tracks, detections or rows, as ``shimmer detect`` writes
/// tracks.txt and detections.txt (frames 1-based, detections with id −1).
#[pyfunction]
fn to_mot(rows: &Bound<'_, PyAny>) -> PyResult<String> {
    Ok(format_mot(&MotFile::new(rows_arg("rows", rows)?)))
}

// ------------------------------------------------------------------------------ simulation

/// A simulated sequence with ground truth, as ``shimmer simulate scene`` renders it.
///
/// Parameters
/// ----------
/// preset : str
///     A scene of the paper's Table 1 (``courtyard1``, ...), ``tiny`` (96² × 24) or a failure
///     class (``approach``, ``follow``, ``poles``, ``dust``, ``crossing``).
/// seed, frames, width, height, objects, object_speed, camera, camera_speed
///     The overrides of ``--seed``, ``--frames``, ``--size``, ``--objects``,
///     ``--object-speed``, ``--camera``, ``--camera-speed``.
/// turbulence : bool
///     False renders the clean scene (``--no-turbulence``).
///
/// Returns
/// -------
/// (frames, truth) : (ndarray, list of dict)
///     The degraded frames, ``float32 (T, H, W)`` grey levels in [0, 255] (the command writes
///     them rounded to 8 bits), and the ground-truth tracks (gt.txt: ``to_mot(truth)``).
#[pyfunction]
#[pyo3(signature = (preset = "tiny", *, seed = None, frames = None, width = None, height = None, objects = None,
                    object_speed = None, camera = None, camera_speed = None, turbulence = true))]
#[allow(clippy::too_many_arguments)]
fn simulate_scene<'py>(
    py: Python<'py>,
    preset: &str,
    seed: Option<u64>,
    frames: Option<usize>,
    width: Option<usize>,
    height: Option<usize>,
    objects: Option<usize>,
    object_speed: Option<f64>,
    camera: Option<&str>,
    camera_speed: Option<f64>,
    turbulence: bool,
) -> PyResult<(Py<PyAny>, Py<PyAny>)> {
    // The overrides of `shimmer simulate scene --preset … --seed … --frames … --size WxH …`.
    let mut p = shimmer::simulate::preset(preset).map_err(|e| arg_error("simulate_scene: preset", e))?;
    if let Some(s) = seed {
        p.seed = s;
    }
    if let Some(n) = frames {
        p.frames = n;
    }
    if let Some(w) = width {
        p.width = w;
    }
    if let Some(h) = height {
        p.height = h;
    }
    if let Some(n) = objects {
        p.objects.count = n;
    }
    if let Some(v) = object_speed {
        p.objects.speed_px = v;
    }
    if let Some(c) = camera {
        p.camera.mode = named("simulate_scene: camera", c)?;
    }
    if let Some(v) = camera_speed {
        p.camera.speed_px = v;
    }
    if !turbulence {
        p.turbulence = None;
    }
    p.validate().map_err(|e| arg_error("simulate_scene", e))?;
    let seq =
        heavy(py, || shimmer::simulate::render_scene(&p, &NoProgress)).map_err(|e| arg_error("simulate_scene", e))?;
    let mut volume = Array3::<f32>::zeros((seq.frames.len(), p.height, p.width));
    for (mut plane, f) in volume.axis_iter_mut(Axis(0)).zip(&seq.frames) {
        plane.assign(f);
    }
    Ok((
        PyArray3::from_owned_array(py, volume).into_any().unbind(),
        tracks_out(py, &seq.tracks)?,
    ))
}

// ------------------------------------------------------------------------------ reading

/// `frames=` as a range: `"START:END"`, `(start, end)` (either may be `None`) or a slice.
fn frame_range(obj: &Bound<'_, PyAny>) -> PyResult<FrameRange> {
    let text = if let Ok(s) = obj.cast::<PyString>() {
        s.extract::<String>()?
    } else {
        let (start, end, step): (Option<usize>, Option<usize>, Option<isize>) = if let Ok(s) = obj.cast::<PySlice>() {
            (
                s.getattr("start")?.extract()?,
                s.getattr("stop")?.extract()?,
                s.getattr("step")?.extract()?,
            )
        } else if let Ok(t) = obj.cast::<PyTuple>() {
            let (a, b): (Option<usize>, Option<usize>) = t
                .extract()
                .map_err(|_| arg_error("read_frames: frames", format!("{t} is not (start, end)")))?;
            (a, b, None)
        } else {
            return Err(arg_error(
                "read_frames: frames",
                "expected \"START:END\", (start, end) or a slice",
            ));
        };
        if step.is_some_and(|s| s != 1) {
            return Err(arg_error("read_frames: frames", "a slice with a step is not supported"));
        }
        let opt = |v: Option<usize>| v.map_or(String::new(), |v| v.to_string());
        format!("{}:{}", opt(start), opt(end))
    };
    FrameRange::from_str(&text).map_err(|e| arg_error("read_frames: frames", e))
}

/// `crop=` as `(x, y, w, h)` or `"X,Y,W,H"`.
fn crop_arg(obj: &Bound<'_, PyAny>) -> PyResult<Crop> {
    let text = match obj.cast::<PyString>() {
        Ok(s) => s.extract::<String>()?,
        Err(_) => {
            let (x, y, w, h): (usize, usize, usize, usize) = obj.extract().map_err(|_| {
                arg_error(
                    "read_frames: crop",
                    format!("{obj} is not (x, y, w, h) in whole pixels"),
                )
            })?;
            format!("{x},{y},{w},{h}")
        }
    };
    Crop::from_str(&text).map_err(|e| arg_error("read_frames: crop", e))
}

/// Frames of a folder of images (PNG, TIFF, JPEG, in natural order) or a video (through the
/// ``ffmpeg`` program), as every command reads its input.
///
/// Parameters
/// ----------
/// path : str or os.PathLike
/// frames : str, (start, end) or slice, optional
///     0-based, end exclusive (``--frames START:END``).
/// crop : (x, y, w, h) or str, optional
///     In the file's pixels (``--crop``).
/// scale : float
///     Downscale factor in (0, 1] (``--scale``).
///
/// Returns
/// -------
/// ndarray
///     ``float32 (T, H, W)`` grey levels in [0, 255].
///
/// Raises
/// ------
/// FileNotFoundError, OSError
///     A missing, unreadable or undecodable input, naming the file.
/// ValueError
///     A crop or frame range that does not fit the input.
#[pyfunction]
#[pyo3(signature = (path, *, frames = None, crop = None, scale = 1.0))]
fn read_frames<'py>(
    py: Python<'py>,
    path: PathBuf,
    frames: Option<&Bound<'py, PyAny>>,
    crop: Option<&Bound<'py, PyAny>>,
    scale: f64,
) -> PyResult<Py<PyAny>> {
    let opts = ReadOptions {
        frames: frames.map(frame_range).transpose()?.unwrap_or_default(),
        crop: crop.map(crop_arg).transpose()?,
        scale,
    };
    let volume = heavy(py, || -> shimmer::io::Result<Array3<f32>> {
        let seq = Sequence::open(&path, &opts)?;
        let (h, w) = seq.dim();
        let mut volume = Array3::<f32>::zeros((seq.len(), h, w));
        for (mut plane, f) in volume.axis_iter_mut(Axis(0)).zip(seq.frames()) {
            plane.assign(&f?);
        }
        Ok(volume)
    })
    .map_err(io_error)?;
    Ok(PyArray3::from_owned_array(py, volume).into_any().unbind())
}
