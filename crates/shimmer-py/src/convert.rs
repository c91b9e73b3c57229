//! Python and numpy values to and from the library's types.
//!
//! - Frames: `uint8`, `uint16` or `float32` arrays, `(H, W)` grey or `(H, W, 3|4)` RGB(A) for one
//!   frame, `(T, H, W)` or `(T, H, W, 3|4)` (or a sequence of frames) for many, turned into the
//!   library's grey levels by [`shimmer::io::grey_levels`], as files are read.
//! - Flow volumes: `complex64 (T, H, W)` (`Vx + i·Vy`, the library's own layout) or `float32
//!   (T, H, W, 2)`, each also as a single field without `T`. A C-contiguous array of either
//!   kind is read in place (the `float32` pairs are the same bytes as the complex samples);
//!   results are numpy arrays over the library's own buffers, in the layout of the input.
//! - Everything else (parameters, detections, tracks, scores) goes through the library's serde
//!   types: Python dicts, lists and numbers are read as JSON values, so parameter names, enum
//!   names and unknown-key errors are those of the TOML configuration.

use ndarray::{Array2, Array3, ArrayView3, ArrayViewD, Axis, CowArray, Ix3, Ix4};
use numpy::{
    dtype, Complex32, PyArray3, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use serde_json::Value;
use shimmer::core::{Complex, Flow, FlowVolume, Image};
use shimmer::io::{grey_levels, Samples};

use crate::errors::arg_error;

// ------------------------------------------------------------------------------ frames

/// The sample type of a frame array.
enum FrameArray<'py> {
    U8(PyReadonlyArrayDyn<'py, u8>),
    U16(PyReadonlyArrayDyn<'py, u16>),
    F32(PyReadonlyArrayDyn<'py, f32>),
}

/// A borrowed frame array: its samples, without copying them.
enum FrameView<'a> {
    U8(ArrayViewD<'a, u8>),
    U16(ArrayViewD<'a, u16>),
    F32(ArrayViewD<'a, f32>),
}

impl FrameArray<'_> {
    fn view(&self) -> FrameView<'_> {
        match self {
            FrameArray::U8(a) => FrameView::U8(a.as_array()),
            FrameArray::U16(a) => FrameView::U16(a.as_array()),
            FrameArray::F32(a) => FrameView::F32(a.as_array()),
        }
    }
}

/// One frame of a view (`(H, W)` or `(H, W, C)`) as grey levels (a copy in the library's
/// `Image`, which the solvers need).
fn grey_of(view: FrameView<'_>) -> Image {
    fn one<T: Sample>(v: ArrayViewD<'_, T>) -> Image {
        let (h, w) = (v.shape()[0], v.shape()[1]);
        let channels = if v.ndim() == 3 { v.shape()[2] } else { 1 };
        let contiguous = v.as_standard_layout();
        let raw = contiguous.as_slice().expect("standard layout");
        Array2::from_shape_vec((h, w), grey_levels(T::samples(raw), channels)).expect("h × w grey levels")
    }
    match view {
        FrameView::U8(v) => one(v),
        FrameView::U16(v) => one(v),
        FrameView::F32(v) => one(v),
    }
}

/// The sample types of frames.
trait Sample: Copy {
    fn samples(raw: &[Self]) -> Samples<'_>;
}

impl Sample for u8 {
    fn samples(raw: &[u8]) -> Samples<'_> {
        Samples::Eight(raw)
    }
}

impl Sample for u16 {
    fn samples(raw: &[u16]) -> Samples<'_> {
        Samples::Sixteen(raw)
    }
}

impl Sample for f32 {
    fn samples(raw: &[f32]) -> Samples<'_> {
        Samples::Levels(raw)
    }
}

impl<'a> FrameView<'a> {
    fn len(&self) -> usize {
        match self {
            FrameView::U8(v) => v.len_of(Axis(0)),
            FrameView::U16(v) => v.len_of(Axis(0)),
            FrameView::F32(v) => v.len_of(Axis(0)),
        }
    }

    fn shape(&self) -> &[usize] {
        match self {
            FrameView::U8(v) => v.shape(),
            FrameView::U16(v) => v.shape(),
            FrameView::F32(v) => v.shape(),
        }
    }

    fn reborrow(&self) -> FrameView<'_> {
        match self {
            FrameView::U8(v) => FrameView::U8(v.view()),
            FrameView::U16(v) => FrameView::U16(v.view()),
            FrameView::F32(v) => FrameView::F32(v.view()),
        }
    }

    fn frame(&self, k: usize) -> FrameView<'_> {
        match self {
            FrameView::U8(v) => FrameView::U8(v.index_axis(Axis(0), k)),
            FrameView::U16(v) => FrameView::U16(v.index_axis(Axis(0), k)),
            FrameView::F32(v) => FrameView::F32(v.index_axis(Axis(0), k)),
        }
    }
}

fn frame_array<'py>(what: &str, obj: &Bound<'py, PyAny>) -> PyResult<(FrameArray<'py>, Vec<usize>)> {
    let arr = numpy_array(what, obj)?;
    let shape = arr.shape().to_vec();
    let dt = arr.dtype();
    let py = obj.py();
    let a = if dt.is_equiv_to(&dtype::<u8>(py)) {
        FrameArray::U8(arr.cast::<PyArrayDyn<u8>>()?.readonly())
    } else if dt.is_equiv_to(&dtype::<u16>(py)) {
        FrameArray::U16(arr.cast::<PyArrayDyn<u16>>()?.readonly())
    } else if dt.is_equiv_to(&dtype::<f32>(py)) {
        FrameArray::F32(arr.cast::<PyArrayDyn<f32>>()?.readonly())
    } else {
        return Err(PyValueError::new_err(format!(
            "{what}: frames must be uint8, uint16 or float32 (grey levels 0–255), not {dt}; convert with .astype(numpy.float32)"
        )));
    };
    Ok((a, shape))
}

/// `obj` as a numpy array (without converting it).
fn numpy_array<'py>(what: &str, obj: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyUntypedArray>> {
    obj.cast::<PyUntypedArray>().cloned().map_err(|_| {
        PyValueError::new_err(format!(
            "{what}: expected a numpy array, got {}",
            obj.get_type().name().map_or("?".into(), |n| n.to_string())
        ))
    })
}

/// Whether a frame of `shape` (no time axis) is grey `(H, W)` or colour `(H, W, 3|4)`.
fn check_frame_shape(what: &str, shape: &[usize]) -> PyResult<()> {
    match shape {
        [_, _] | [_, _, 3 | 4] => Ok(()),
        _ => Err(PyValueError::new_err(format!(
            "{what}: a frame must be (H, W) grey or (H, W, 3) RGB, not of shape {shape:?}"
        ))),
    }
}

/// Frames to convert: a whole `(T, H, W[, C])` array, or a sequence of frame arrays.
pub struct FramesIn<'py> {
    arrays: Vec<FrameArray<'py>>,
    /// Whether `arrays` is one array with a time axis (else one array per frame).
    stacked: bool,
}

impl FramesIn<'_> {
    /// Borrowed views of the frames, which can cross to a thread without the GIL.
    pub fn views(&self) -> FramesView<'_> {
        FramesView {
            views: self.arrays.iter().map(FrameArray::view).collect(),
            stacked: self.stacked,
        }
    }
}

/// Frames borrowed from numpy arrays.
pub struct FramesView<'a> {
    views: Vec<FrameView<'a>>,
    stacked: bool,
}

impl FramesView<'_> {
    /// The number of frames and their `(height, width)`, without a copy.
    pub fn shape(&self) -> (usize, (usize, usize)) {
        match (self.stacked, self.views.first()) {
            (_, None) => (0, (0, 0)),
            (true, Some(v)) => (v.len(), (v.shape()[1], v.shape()[2])),
            (false, Some(v)) => (self.views.len(), (v.shape()[0], v.shape()[1])),
        }
    }

    /// The frames as the library's grey images (one copy, in the library's `f32` grey levels).
    pub fn images(&self) -> Vec<Image> {
        if self.stacked {
            let v = &self.views[0];
            (0..v.len()).map(|k| grey_of(v.frame(k))).collect()
        } else {
            self.views.iter().map(|v| grey_of(v.reborrow())).collect()
        }
    }
}

/// Reads `obj` as frames: a `(T, H, W)` / `(T, H, W, 3)` array, or a sequence (list, tuple,
/// iterable) of `(H, W)` / `(H, W, 3)` arrays.
pub fn frames_arg<'py>(what: &str, obj: &Bound<'py, PyAny>) -> PyResult<FramesIn<'py>> {
    if obj.cast::<PyUntypedArray>().is_ok() {
        let (a, shape) = frame_array(what, obj)?;
        if shape.is_empty() {
            return Err(PyValueError::new_err(format!("{what}: expected frames, got a scalar")));
        }
        check_frame_shape(what, &shape[1..]).map_err(|_| {
            PyValueError::new_err(format!(
                "{what}: frames must be (T, H, W) grey or (T, H, W, 3) RGB, not of shape {shape:?}"
            ))
        })?;
        return Ok(FramesIn {
            arrays: vec![a],
            stacked: true,
        });
    }
    let mut arrays = Vec::new();
    for (k, item) in obj.try_iter()?.enumerate() {
        let item = item?;
        let name = format!("{what}[{k}]");
        let (a, shape) = frame_array(&name, &item)?;
        check_frame_shape(&name, &shape)?;
        arrays.push(a);
    }
    Ok(FramesIn { arrays, stacked: false })
}

/// One frame as a grey image.
pub fn frame_arg(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<Image> {
    let (a, shape) = frame_array(what, obj)?;
    check_frame_shape(what, &shape)?;
    Ok(grey_of(a.view()))
}

// ------------------------------------------------------------------------------ flow volumes

/// How a flow volume was given, and so how results are given back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// `float32 (…, 2)` pairs rather than `complex64`.
    pub pairs: bool,
    /// One field, without the time axis.
    pub single: bool,
}

enum VolumeArray<'py> {
    Complex(PyReadonlyArrayDyn<'py, Complex32>),
    Pairs(PyReadonlyArrayDyn<'py, f32>),
}

/// A flow volume given from Python, borrowed.
pub struct VolumeIn<'py> {
    array: VolumeArray<'py>,
    /// Its layout.
    pub layout: Layout,
    /// `(T, H, W)`.
    pub dim: (usize, usize, usize),
}

impl VolumeIn<'_> {
    /// The samples as `Vx + i·Vy`: a view of the numpy memory when it is C-contiguous (or, for
    /// `complex64`, of any strides), a copy otherwise.
    pub fn view(&self) -> CowArray<'_, Complex, Ix3> {
        match &self.array {
            VolumeArray::Complex(a) => {
                let v = self.with_time_axis(a.as_array());
                CowArray::from(v.into_dimensionality::<Ix3>().expect("checked (T, H, W)"))
            }
            VolumeArray::Pairs(a) => {
                let v = a.as_array();
                match v.as_slice() {
                    Some(s) => {
                        // SAFETY: `Complex<f32>` is `#[repr(C)] { re: f32, im: f32 }`: a
                        // C-contiguous run of 2n f32 (the last axis of length 2) is n complex
                        // samples, with the same alignment; the view borrows `a`.
                        let c: &[Complex] = unsafe { std::slice::from_raw_parts(s.as_ptr().cast(), s.len() / 2) };
                        CowArray::from(ArrayView3::from_shape(self.dim, c).expect("T·H·W samples"))
                    }
                    None => {
                        let v = self
                            .with_time_axis(v)
                            .into_dimensionality::<Ix4>()
                            .expect("checked (T, H, W, 2)");
                        CowArray::from(Array3::from_shape_fn(self.dim, |(k, r, c)| {
                            Complex::new(v[[k, r, c, 0]], v[[k, r, c, 1]])
                        }))
                    }
                }
            }
        }
    }

    /// `v` with a time axis of length 1 added for a single field.
    fn with_time_axis<'a, T>(&self, v: ArrayViewD<'a, T>) -> ArrayViewD<'a, T> {
        if self.layout.single {
            v.insert_axis(Axis(0))
        } else {
            v
        }
    }

    /// The samples copied into a [`FlowVolume`] that the library may take and change (the
    /// input itself is never changed).
    pub fn to_volume(&self) -> FlowVolume {
        FlowVolume::from_complex(self.view().into_owned())
    }
}

/// Reads `obj` as a flow volume: `complex64 (T, H, W)` or `float32 (T, H, W, 2)`, or one field
/// `complex64 (H, W)` / `float32 (H, W, 2)`.
pub fn volume_arg<'py>(what: &str, obj: &Bound<'py, PyAny>) -> PyResult<VolumeIn<'py>> {
    let arr = numpy_array(what, obj)?;
    let py = obj.py();
    let shape = arr.shape().to_vec();
    let dt = arr.dtype();
    let bad = || {
        PyValueError::new_err(format!(
            "{what}: a flow volume is complex64 (T, H, W) or float32 (T, H, W, 2) (one field: (H, W) or (H, W, 2)), \
             not {dt} of shape {shape:?}"
        ))
    };
    let (array, layout, dim) = if dt.is_equiv_to(&dtype::<Complex32>(py)) {
        let (single, dim) = match shape[..] {
            [t, h, w] => (false, (t, h, w)),
            [h, w] => (true, (1, h, w)),
            _ => return Err(bad()),
        };
        (
            VolumeArray::Complex(arr.cast::<PyArrayDyn<Complex32>>()?.readonly()),
            Layout { pairs: false, single },
            dim,
        )
    } else if dt.is_equiv_to(&dtype::<f32>(py)) {
        let (single, dim) = match shape[..] {
            [t, h, w, 2] => (false, (t, h, w)),
            [h, w, 2] => (true, (1, h, w)),
            _ => return Err(bad()),
        };
        (
            VolumeArray::Pairs(arr.cast::<PyArrayDyn<f32>>()?.readonly()),
            Layout { pairs: true, single },
            dim,
        )
    } else {
        return Err(bad());
    };
    Ok(VolumeIn { array, layout, dim })
}

/// A volume back to numpy without copying it: `complex64 (T, H, W)`, or with `layout.pairs` a
/// `float32 (T, H, W, 2)` view of the same memory; without `T` for a single field.
pub fn volume_out(py: Python<'_>, volume: FlowVolume, layout: Layout) -> PyResult<Py<PyAny>> {
    let (t, h, w) = volume.dim();
    let arr = PyArray3::from_owned_array(py, volume.into_complex());
    let arr = if arr.is_c_contiguous() {
        arr.into_any()
    } else {
        // A view (`.view(float32)`) needs C order; no library volume is otherwise, but be safe.
        py.import("numpy")?.call_method1("ascontiguousarray", (arr,))?
    };
    let out = if layout.pairs {
        let f = arr.call_method1("view", (dtype::<f32>(py),))?;
        if layout.single {
            f.call_method1("reshape", ((h, w, 2),))?
        } else {
            f.call_method1("reshape", ((t, h, w, 2),))?
        }
    } else if layout.single {
        arr.call_method1("reshape", ((h, w),))?
    } else {
        arr
    };
    Ok(out.unbind())
}

/// One flow field as `float32 (H, W, 2)` (`u`, `v`).
pub fn flow_out(py: Python<'_>, flow: &Flow) -> PyResult<Py<PyAny>> {
    volume_out(
        py,
        FlowVolume::from_fields(std::slice::from_ref(flow)),
        Layout {
            pairs: true,
            single: true,
        },
    )
}

// ------------------------------------------------------------------------------ JSON values

/// A Python value as a JSON value: dicts (string keys), lists, tuples, numpy arrays and
/// scalars, numbers, strings, booleans and `None`.
pub fn to_json(what: &str, obj: &Bound<'_, PyAny>) -> PyResult<Value> {
    if obj.is_none() {
        return Ok(Value::Null);
    }
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(Value::Bool(b.is_true()));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Value::String(s.extract::<String>()?));
    }
    if obj.cast::<PyInt>().is_ok() {
        if let Ok(i) = obj.extract::<i64>() {
            return Ok(Value::from(i));
        }
        if let Ok(u) = obj.extract::<u64>() {
            return Ok(Value::from(u));
        }
        return Err(arg_error(what, format!("{obj} is out of range")));
    }
    if obj.cast::<PyFloat>().is_ok() {
        let x: f64 = obj.extract()?;
        return serde_json::Number::from_f64(x)
            .map(Value::Number)
            .ok_or_else(|| arg_error(what, format!("{x} is not a finite number")));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut map = serde_json::Map::new();
        for (k, v) in d.iter() {
            let key: String = k
                .extract()
                .map_err(|_| arg_error(what, format!("keys must be strings, not {k}")))?;
            let value = to_json(&format!("{what}.{key}"), &v)?;
            map.insert(key, value);
        }
        return Ok(Value::Object(map));
    }
    if obj.cast::<PyList>().is_ok() || obj.cast::<PyTuple>().is_ok() {
        let items = obj
            .try_iter()?
            .enumerate()
            .map(|(k, v)| to_json(&format!("{what}[{k}]"), &v?))
            .collect::<PyResult<Vec<_>>>()?;
        return Ok(Value::Array(items));
    }
    // numpy arrays and scalars (and anything else with `tolist`) as their Python values.
    if obj.hasattr("tolist")? {
        return to_json(what, &obj.call_method0("tolist")?);
    }
    Err(arg_error(
        what,
        format!(
            "cannot use a {} here",
            obj.get_type().name().map_or("?".into(), |n| n.to_string())
        ),
    ))
}

/// A JSON value as Python: objects as dicts, arrays as lists, `null` as `None`.
pub fn from_json<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => PyBool::new(py, *b).to_owned().into_any(),
        Value::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any(),
            (None, Some(u)) => u.into_pyobject(py)?.into_any(),
            _ => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        Value::String(s) => PyString::new(py, s).into_any(),
        Value::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(from_json(py, item)?)?;
            }
            list.into_any()
        }
        Value::Object(map) => {
            let d = PyDict::new(py);
            for (k, item) in map {
                d.set_item(k, from_json(py, item)?)?;
            }
            d.into_any()
        }
    })
}

/// A library value as Python, through its serde form.
pub fn to_python<'py, T: serde::Serialize>(py: Python<'py>, value: &T) -> PyResult<Bound<'py, PyAny>> {
    let v = serde_json::to_value(value).map_err(|e| PyValueError::new_err(e.to_string()))?;
    from_json(py, &v)
}

/// A library value from its serde form (`what` names it in errors).
pub fn from_value<T: serde::de::DeserializeOwned>(what: &str, v: Value) -> PyResult<T> {
    serde_json::from_value(v).map_err(|e| arg_error(what, e))
}

/// `base` (a library value's serde form) with the keyword arguments `kwargs` set on it, read
/// back as `T`: unknown names are errors naming the known ones.
pub fn with_kwargs<T>(what: &str, base: &T, kwargs: Option<&Bound<'_, PyDict>>, aliases: &[(&str, &str)]) -> PyResult<T>
where
    T: serde::Serialize + serde::de::DeserializeOwned,
{
    let mut v = serde_json::to_value(base).map_err(|e| PyValueError::new_err(e.to_string()))?;
    if let Some(kw) = kwargs {
        let Value::Object(given) = to_json(what, kw.as_any())? else {
            unreachable!("a dict reads as an object")
        };
        let Value::Object(map) = &mut v else {
            return Err(arg_error(what, "takes no parameters"));
        };
        for (key, value) in given {
            let key = aliases
                .iter()
                .find(|(alias, _)| *alias == key)
                .map_or(key.clone(), |(_, name)| name.to_string());
            map.insert(key, value);
        }
    }
    from_value(what, v)
}
