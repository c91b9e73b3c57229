//! `shimmer` for Python (issue 17): numpy in, numpy out, every stage of the library and the
//! whole pipeline, built with PyO3 and rust-numpy into an abi3 wheel (CPython ≥ 3.9) by maturin.
//!
//! Each function binds the library's own entry point, the one the command line calls, so that
//! results equal the command's on the same input:
//!
//! | Python | library | command |
//! | --- | --- | --- |
//! | `flow`, `flow_sequence` | [`shimmer::flow::sequence_flow`] | `shimmer flow` |
//! | `camera_model` | [`shimmer::motion::compensate_volume`] | `shimmer decompose` (camera/, compensated/) |
//! | `repair_outliers` | [`shimmer::motion::repair_outlier_frames`] | `shimmer decompose` (outliers.json) |
//! | `decompose` | [`shimmer::decompose::decompose_volume`] with [`shimmer::pipeline::DecomposeConfig::kind_for`] | `shimmer decompose` (cartoon/, texture/) |
//! | `detect` | [`shimmer::detect::Detector::detect_views`] | the detection stage of `shimmer detect` |
//! | `Tracker` | [`shimmer::track::Tracker`] | the tracking stage of `shimmer detect` |
//! | `motion_check` | [`shimmer::track::motion_check`] | the `[filter]` stage of `shimmer detect` |
//! | `evaluate` | [`shimmer::metrics::evaluate`] | `shimmer evaluate --json` |
//! | `Pipeline` | [`shimmer::pipeline::Pipeline`] | `shimmer detect` (`--config`, `--print-config`) |
//! | `simulate_scene` | [`shimmer::simulate::render_scene`] | `shimmer simulate scene` |
//! | `read_frames` | [`shimmer::io::Sequence`] | `--frames`, `--crop`, `--scale` of every command |
//!
//! Heavy calls run without the GIL (`Python::detach`), on shimmer's rayon threads
//! (`set_num_threads`). Errors are `ValueError` (bad arguments or data) or `OSError` (files),
//! with the library's one-line message.

mod convert;
mod errors;
mod pipeline;
mod stages;
mod track;

use std::sync::{Arc, Mutex};

use pyo3::prelude::*;

/// The thread pool set by `set_num_threads` (`None`: rayon's global pool, sized by
/// `RAYON_NUM_THREADS` or the number of cores).
static POOL: Mutex<Option<Arc<rayon::ThreadPool>>> = Mutex::new(None);

/// Runs `f` without the GIL, on shimmer's threads.
pub(crate) fn heavy<T: Send>(py: Python<'_>, f: impl FnOnce() -> T + Send) -> T {
    let pool = POOL.lock().unwrap_or_else(|p| p.into_inner()).clone();
    py.detach(move || match pool {
        Some(p) => p.install(f),
        None => f(),
    })
}

/// Sets the number of threads shimmer's heavy calls use (rayon threads; the default is
/// ``RAYON_NUM_THREADS`` or the number of cores). Results do not depend on it.
#[pyfunction]
fn set_num_threads(n: usize) -> PyResult<()> {
    if n == 0 {
        return Err(pyo3::exceptions::PyValueError::new_err(
            "set_num_threads: n must be at least 1",
        ));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(errors::value_error)?;
    *POOL.lock().unwrap_or_else(|p| p.into_inner()) = Some(Arc::new(pool));
    Ok(())
}

/// The number of threads shimmer's heavy calls use.
#[pyfunction]
fn get_num_threads() -> usize {
    match &*POOL.lock().unwrap_or_else(|p| p.into_inner()) {
        Some(p) => p.current_num_threads(),
        None => rayon::current_num_threads(),
    }
}

/// The Python module.
#[pymodule]
#[pyo3(name = "shimmer")]
fn shimmer_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    // As the command does: freed planes go back to the system, so that a stream's peak is
    // its window's (`shimmer::pipeline::return_large_blocks`; opt out with
    // `MALLOC_MMAP_THRESHOLD_`). Whether it was set is `shimmer.LARGE_BLOCKS_RETURNED`.
    m.add("LARGE_BLOCKS_RETURNED", shimmer::pipeline::return_large_blocks())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MIN_FRAMES", shimmer::pipeline::MIN_FRAMES)?;
    m.add_function(wrap_pyfunction!(set_num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(get_num_threads, m)?)?;
    stages::register(m)?;
    track::register(m)?;
    pipeline::register(m)?;
    Ok(())
}
