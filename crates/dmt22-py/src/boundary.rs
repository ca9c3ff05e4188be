//! The one seam between Python and dmt22-core: events in ([`PyEvents`]), events out
//! ([`events_out`], or columns numpy allocates for the core to write into: [`NewColumns`]), and
//! every core call through [`call`] / [`call_locked`], which release the GIL and map core errors
//! to the named exceptions of `dmt22.errors` ([`to_py_err`]).

use std::sync::{Mutex, MutexGuard};

use dmt22_core::OwnedEvents;
use dmt22_core::events::Columns;
use dmt22_core::filters::ColumnsOut;
use numpy::{Element, IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::{
    PyFileNotFoundError, PyIsADirectoryError, PyOSError, PyPermissionError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

/// This is a fn and not `impl From<Error> for PyErr`: both types are foreign here (orphan rule).
/// I/O errors become the matching OSError subclass; every other error is about a value the
/// caller passed and becomes one of the named exceptions of `dmt22.errors` (each a ValueError):
/// `BadFileError(path, offset)`, `BadEventsError(column, index)`, `LimitError(what, size,
/// limit)`, or their base `Dmt22Error`.
pub(crate) fn to_py_err(err: dmt22_core::Error) -> PyErr {
    use dmt22_core::Error as E;
    use std::io::ErrorKind;
    let msg = err.to_string();
    if let E::Io { kind, .. } = &err {
        return match kind {
            ErrorKind::NotFound => PyFileNotFoundError::new_err(msg),
            ErrorKind::PermissionDenied => PyPermissionError::new_err(msg),
            ErrorKind::IsADirectory => PyIsADirectoryError::new_err(msg),
            _ => PyOSError::new_err(msg),
        };
    }
    Python::attach(|py| {
        let named = |class: &str, args: Bound<'_, PyTuple>| -> PyResult<PyErr> {
            let class = py.import("dmt22.errors")?.getattr(class)?;
            Ok(PyErr::from_value(class.call1(args)?))
        };
        let none = py.None();
        match &err {
            E::BadFile { path, offset, .. } => named("BadFileError", (&msg, path, offset).into_pyobject(py)?),
            E::OutOfBounds { column, index, .. } => {
                named("BadEventsError", (&msg, column, index).into_pyobject(py)?)
            }
            E::Unsorted { index, .. } => named("BadEventsError", (&msg, "t", index).into_pyobject(py)?),
            E::NotWritable { column, index, .. } => {
                named("BadEventsError", (&msg, column, index).into_pyobject(py)?)
            }
            E::UnsortedAcrossCalls { .. } => named("BadEventsError", (&msg, "t", 0).into_pyobject(py)?),
            E::LengthMismatch { .. } => named("BadEventsError", (&msg, &none, &none).into_pyobject(py)?),
            E::Limit { what, size, limit, .. } => {
                named("LimitError", (&msg, what, size, limit).into_pyobject(py)?)
            }
            E::OutOfMemory { what, size } => {
                named("LimitError", (&msg, what, size, &none).into_pyobject(py)?)
            }
            _ => named("Dmt22Error", (&msg,).into_pyobject(py)?),
        }
    })
    // the named class could not be made (dmt22.errors missing): still a ValueError
    .unwrap_or_else(|_: PyErr| PyValueError::new_err(msg.clone()))
}

/// Run `work` (a core call) with the GIL released; its error becomes the named Python exception.
pub(crate) fn call<R: Send>(
    py: Python<'_>,
    work: impl FnOnce() -> dmt22_core::Result<R> + Send,
) -> PyResult<R> {
    py.detach(work).map_err(to_py_err)
}

/// [`call`] on an object shared between Python threads. The lock is taken only once detached:
/// a thread waiting for it must not hold the GIL that the holder needs to finish.
pub(crate) fn call_locked<T: Send, R: Send>(
    py: Python<'_>,
    shared: &Mutex<T>,
    work: impl FnOnce(&mut T) -> dmt22_core::Result<R> + Send,
) -> PyResult<R> {
    call(py, || work(&mut *lock(shared)?))
}

/// Lock an object shared between Python threads. A poisoned lock (a previous call panicked,
/// which the core never should) is reported, not propagated as a panic.
pub(crate) fn lock<T>(m: &Mutex<T>) -> dmt22_core::Result<MutexGuard<'_, T>> {
    m.lock().map_err(|_| dmt22_core::Error::InvalidConfig {
        name: "object",
        reason: "a previous call on it panicked; make a new one".into(),
    })
}

/// [`lock`] for the short calls that hold the GIL (getters, counts).
pub(crate) fn lock_py<T>(m: &Mutex<T>) -> PyResult<MutexGuard<'_, T>> {
    lock(m).map_err(to_py_err)
}

/// Events as Python holds them: a `dmt22.Events` (or any object with these attributes), read
/// by attribute. The columns are borrowed, not copied; `as_slice` fails (TypeError) on a
/// non-contiguous array, which `dmt22.Events` never holds. The core validates the values.
#[derive(FromPyObject)]
pub(crate) struct PyEvents<'py> {
    x: PyReadonlyArray1<'py, u16>,
    y: PyReadonlyArray1<'py, u16>,
    t: PyReadonlyArray1<'py, i64>,
    p: PyReadonlyArray1<'py, bool>,
    width: u32,
    height: u32,
}

/// The borrowed columns of [`PyEvents`] and the sensor they claim: `Send`, so they can enter a
/// detached closure.
#[derive(Clone, Copy)]
pub(crate) struct Slices<'a> {
    cols: Columns<'a>,
    sensor: (u32, u32),
}

impl PyEvents<'_> {
    /// Borrow the columns as slices (TypeError when one is not contiguous).
    pub(crate) fn slices(&self) -> PyResult<Slices<'_>> {
        let cols =
            Columns::new(self.x.as_slice()?, self.y.as_slice()?, self.t.as_slice()?, self.p.as_slice()?);
        Ok(Slices { cols, sensor: (self.width, self.height) })
    }
}

impl<'a> Slices<'a> {
    /// Number of events (the length of x; the core checks that the columns agree).
    pub(crate) fn len(self) -> usize {
        self.cols.len()
    }

    /// The events, validated by the core against their own sensor.
    pub(crate) fn events(self) -> dmt22_core::Result<dmt22_core::Events<'a>> {
        let Columns { x, y, t, p, .. } = self.cols;
        dmt22_core::Events::new(x, y, t, p, self.sensor.0, self.sensor.1)
    }

    /// The columns, not yet validated, with their sensor claim; a stateful core object checks
    /// them against its own sensor as it reads them.
    pub(crate) fn columns(self) -> Columns<'a> {
        let side = |v: u32| u16::try_from(v).unwrap_or(u16::MAX); // too big: never the object's
        Columns { sensor: Some((side(self.sensor.0), side(self.sensor.1))), ..self.cols }
    }

    /// The same columns on another sensor (one whose size a chip fixes).
    pub(crate) fn on_sensor(self, width: u16, height: u16) -> Slices<'a> {
        Slices { sensor: (width.into(), height.into()), ..self }
    }
}

/// Events leaving the core, in the one layout that `dmt22.Events._from_core` wraps: a dict of
/// the columns x, y, t, p (moved into numpy, not copied), the sensor `width`, `height`, and for
/// labelled events the per-event `origin` codes.
pub(crate) fn events_out<'py>(
    py: Python<'py>,
    ev: OwnedEvents,
    sensor: (u16, u16),
    origin: Option<Vec<u8>>,
) -> PyResult<Bound<'py, PyDict>> {
    let cols = [
        ev.x.into_pyarray(py).into_any(),
        ev.y.into_pyarray(py).into_any(),
        ev.t.into_pyarray(py).into_any(),
        ev.p.into_pyarray(py).into_any(),
    ];
    let d = columns_out(py, cols, sensor)?;
    if let Some(origin) = origin {
        d.set_item("origin", origin.into_pyarray(py))?;
    }
    Ok(d)
}

/// The layout of [`events_out`] around columns already in numpy (x, y, t, p in that order).
pub(crate) fn columns_out<'py>(
    py: Python<'py>,
    cols: [Bound<'py, PyAny>; 4],
    sensor: (u16, u16),
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, col) in ["x", "y", "t", "p"].into_iter().zip(cols) {
        d.set_item(name, col)?;
    }
    d.set_item("width", sensor.0)?;
    d.set_item("height", sensor.1)?;
    Ok(d)
}

/// A dict of named counts, in the order given (readers' and decoders' `counts`).
pub(crate) fn counts_dict<'py>(py: Python<'py>, counts: &[(&str, u64)]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in counts {
        d.set_item(k, v)?;
    }
    Ok(d)
}

/// Resize a fresh, unshared 1-D array to `n` elements in place (numpy's `resize`: a `realloc`,
/// which for a large buffer remaps its pages instead of copying them). Out of memory becomes a
/// `LimitError` naming `what`.
pub(crate) fn resize(py: Python<'_>, array: &Bound<'_, PyAny>, n: usize, what: &str) -> PyResult<()> {
    let kwargs = PyDict::new(py);
    kwargs.set_item("refcheck", false)?;
    let bytes = (n as u64).saturating_mul(EVENT_BYTES);
    array.call_method("resize", (n,), Some(&kwargs)).map_err(|e| out_of_memory(py, e, bytes, what))?;
    Ok(())
}

/// A numpy MemoryError for `bytes` of `what` as the core's `OutOfMemory` (a `LimitError`);
/// any other error as it is.
fn out_of_memory(py: Python<'_>, err: PyErr, bytes: u64, what: &str) -> PyErr {
    if !err.is_instance_of::<pyo3::exceptions::PyMemoryError>(py) {
        return err;
    }
    to_py_err(dmt22_core::Error::OutOfMemory { what: what.to_string(), size: bytes })
}

/// Bytes of one event in the four columns (u16, u16, i64, bool).
const EVENT_BYTES: u64 = 13;

/// One uninitialised numpy column of `n` elements (`numpy.empty`: no zeroing pass; numpy asks
/// the kernel for huge pages on large arrays, where a `Vec` gets 4 KiB pages whose faults cost
/// a quarter to a half of a read). Fallible: a MemoryError is returned, not a panic.
pub(crate) fn empty<'py, T: Element>(
    py: Python<'py>,
    n: usize,
    what: &str,
) -> PyResult<Bound<'py, PyArray1<T>>> {
    new_array(py, "empty", n, (n as u64).saturating_mul(EVENT_BYTES), what)
}

/// One zeroed numpy array of `n` elements (`numpy.zeros`: fresh pages, on huge pages where
/// large) for results a core call writes into. Fallible, unlike `PyArray1::zeros`, which
/// panics ("PyObject pointer is null") when numpy cannot allocate: a MemoryError becomes a
/// `LimitError` naming `what`.
pub(crate) fn zeros<'py, T: Element>(
    py: Python<'py>,
    n: usize,
    what: &str,
) -> PyResult<Bound<'py, PyArray1<T>>> {
    new_array(py, "zeros", n, (n as u64).saturating_mul(std::mem::size_of::<T>() as u64), what)
}

/// `numpy.<how>(n, dtype)` (`empty` or `zeros`), out of memory as a `LimitError` for `bytes`.
fn new_array<'py, T: Element>(
    py: Python<'py>,
    how: &str,
    n: usize,
    bytes: u64,
    what: &str,
) -> PyResult<Bound<'py, PyArray1<T>>> {
    let np = py.import("numpy")?;
    let array =
        np.call_method1(how, (n, numpy::dtype::<T>(py))).map_err(|e| out_of_memory(py, e, bytes, what))?;
    Ok(array.cast_into::<PyArray1<T>>()?)
}

/// Columns x, y, t, p that numpy allocates and a core reader writes into ([`NewColumns::fill`]),
/// grown or shrunk in place, then handed to Python in the layout of [`events_out`].
pub(crate) struct NewColumns<'py> {
    x: Bound<'py, PyArray1<u16>>,
    y: Bound<'py, PyArray1<u16>>,
    t: Bound<'py, PyArray1<i64>>,
    p: Bound<'py, PyArray1<bool>>,
    /// For a MemoryError: what the columns are (the file).
    what: String,
}

impl<'py> NewColumns<'py> {
    /// Room for `n` events; out of memory is a `LimitError` naming `what`.
    pub(crate) fn new(py: Python<'py>, n: usize, what: String) -> PyResult<Self> {
        Ok(Self {
            x: empty(py, n, &what)?,
            y: empty(py, n, &what)?,
            t: empty(py, n, &what)?,
            p: empty(py, n, &what)?,
            what,
        })
    }

    /// Events of room.
    pub(crate) fn len(&self) -> usize {
        numpy::PyUntypedArrayMethods::len(&self.x)
    }

    /// Grow or shrink to `n` events, keeping the first ones (no copy for large columns).
    pub(crate) fn resize(&self, py: Python<'py>, n: usize) -> PyResult<()> {
        for c in [self.x.as_any(), self.y.as_any(), self.t.as_any(), self.p.as_any()] {
            resize(py, c, n, &self.what)?;
        }
        Ok(())
    }

    /// Run `work` on the columns from index `from` on, with the GIL released ([`call`]).
    pub(crate) fn fill<R: Send>(
        &self,
        py: Python<'py>,
        from: usize,
        work: impl FnOnce(ColumnsOut<'_>) -> dmt22_core::Result<R> + Send,
    ) -> PyResult<R> {
        let (mut x, mut y, mut t, mut p) =
            (self.x.readwrite(), self.y.readwrite(), self.t.readwrite(), self.p.readwrite());
        let out = ColumnsOut {
            x: &mut x.as_slice_mut()?[from..],
            y: &mut y.as_slice_mut()?[from..],
            t: &mut t.as_slice_mut()?[from..],
            p: &mut p.as_slice_mut()?[from..],
        };
        call(py, || work(out))
    }

    /// The first `n` events (the rest of the room given back) in the layout of [`events_out`].
    pub(crate) fn into_events(
        self,
        py: Python<'py>,
        n: usize,
        sensor: (u16, u16),
    ) -> PyResult<Bound<'py, PyDict>> {
        self.resize(py, n)?;
        columns_out(py, [self.x.into_any(), self.y.into_any(), self.t.into_any(), self.p.into_any()], sensor)
    }
}
