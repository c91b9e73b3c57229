//! The library's errors as Python exceptions: `OSError` (or its `FileNotFoundError`) for what
//! concerns a file, `ValueError` for bad arguments and bad data, each with the library's
//! one-line message, which names what is wrong.

use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyValueError};
use pyo3::PyErr;

/// A `ValueError` with the error's message.
pub fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// An `io` error: `FileNotFoundError` for a missing path, `ValueError` for a reading option that
/// does not fit the input (a crop outside the frame, frames past the end), `OSError` otherwise
/// (unreadable, undecodable or malformed files).
pub fn io_error(e: shimmer::io::Error) -> PyErr {
    use shimmer::io::Error as E;
    let missing = match &e {
        E::NotFound { .. } => true,
        E::Io { source, .. } => source.kind() == std::io::ErrorKind::NotFound,
        _ => false,
    };
    if missing {
        return PyFileNotFoundError::new_err(e.to_string());
    }
    match e {
        E::BadOption { .. } | E::TooFewFrames { .. } => value_error(e),
        other => PyOSError::new_err(other.to_string()),
    }
}

/// `ValueError` naming the argument: `"{what}: {e}"`.
pub fn arg_error(what: &str, e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("{what}: {e}"))
}
