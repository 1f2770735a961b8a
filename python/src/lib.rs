//! `slidemap._slidemap`, the Python package's native module. Each function
//! takes the Python keywords, fills in the library study's configuration,
//! and runs the study on a worker thread with the GIL released, while the
//! calling thread checks for Ctrl-C and shows progress. It gives back numpy
//! arrays (moved, not copied, out of the library's columns) and plain
//! values; the Python layer (`slidemap/`) makes maps, Datasets and
//! DataFrames of them. No study logic lives here.

use numpy::PyArray1;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use slidemap::core::progress::Progress;
use slidemap::core::system::System;
use slidemap::study::model::{
    self, ModelBifurcationConfig, ModelBoundaryConfig, ModelMapConfig, ModelSetup, ModelTraceConfig,
};
use slidemap::{
    Axis, BackendChoice, BifurcationConfig, BoundaryConfig, Device, Ensemble, MapConfig, MapTable,
    Precision, SweepConfig, TraceConfig, ValidateConfig, Values,
};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How often the calling thread wakes to check for a signal and show progress.
const POLL: Duration = Duration::from_millis(50);

/// A study's watcher, shared by the worker that runs the study and the
/// Python thread that shows how far it is and may ask it to stop.
#[derive(Default)]
struct Watch {
    stop: AtomicBool,
    stage: Mutex<(String, u64)>,
    done: AtomicU64,
}

impl Progress for Watch {
    fn begin(&self, stage: &str, total: u64) {
        *self.stage.lock().expect("not poisoned") = (stage.to_string(), total);
        self.done.store(0, Ordering::Relaxed);
    }

    fn advance(&self, done: u64) {
        self.done.fetch_add(done, Ordering::Relaxed);
    }

    fn cancelled(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

impl Watch {
    /// The stage, units done and total now.
    fn now(&self) -> (String, u64, u64) {
        let stage = self.stage.lock().expect("not poisoned").clone();
        (stage.0, self.done.load(Ordering::Relaxed), stage.1)
    }
}

/// Runs `study` on a worker thread with the GIL released. Every [`POLL`]
/// the calling thread takes the GIL back for a moment: it runs Python's
/// signal handlers (a Ctrl-C asks the study to stop, and its
/// `KeyboardInterrupt` is raised once the study has stopped, which leaves
/// no half-written output) and calls `progress(stage, done, total)` when
/// the count has moved.
fn run<T: Send>(
    py: Python<'_>,
    progress: Option<&Bound<'_, PyAny>>,
    study: impl FnOnce(&Watch) -> slidemap::Result<T> + Send,
) -> PyResult<T> {
    let watch = Watch::default();
    std::thread::scope(|s| {
        let (tx, rx) = mpsc::channel();
        let w = &watch;
        s.spawn(move || {
            let _ = tx.send(study(w));
        });
        let mut rx = Some(rx);
        let mut shown = (String::new(), u64::MAX, 0);
        loop {
            let receiver = rx.take().expect("kept");
            let (got, receiver) = py.detach(move || (receiver.recv_timeout(POLL), receiver));
            rx = Some(receiver);
            match got {
                Ok(result) => {
                    if result.is_ok() {
                        tell(progress, &watch, &mut shown)?;
                    }
                    return result.map_err(|e| error(py, &e));
                }
                Err(RecvTimeoutError::Disconnected) => {
                    return Err(PyRuntimeError::new_err(
                        "slidemap: the study's thread panicked",
                    ))
                }
                Err(RecvTimeoutError::Timeout) => {}
            }
            let heard = py
                .check_signals()
                .and_then(|()| tell(progress, &watch, &mut shown));
            if let Err(e) = heard {
                watch.stop.store(true, Ordering::Relaxed);
                let receiver = rx.take().expect("kept");
                let _ = py.detach(move || receiver.recv());
                return Err(e);
            }
        }
    })
}

/// Calls `progress` with the watcher's count, if it moved since `shown`.
fn tell(
    progress: Option<&Bound<'_, PyAny>>,
    watch: &Watch,
    shown: &mut (String, u64, u64),
) -> PyResult<()> {
    let Some(progress) = progress else {
        return Ok(());
    };
    let now = watch.now();
    if now != *shown && !now.0.is_empty() {
        progress.call1((now.0.as_str(), now.1, now.2))?;
        *shown = now;
    }
    Ok(())
}

/// The library's error as one of `slidemap.errors`' classes, its message
/// in Python's words.
fn error(py: Python<'_>, e: &slidemap::Error) -> PyErr {
    use slidemap::Error as E;
    let class = match e {
        E::Model(_)
        | E::ModelFile(_)
        | E::Parse(_)
        | E::Size(_)
        | E::Grid(_)
        | E::Setting { .. }
        | E::Conflict(_) => "SettingError",
        E::Backend(_) => "BackendError",
        E::Reference(_) | E::ReferenceAt { .. } => "IntegrationError",
        _ => "DataError",
    };
    raise(py, class, &keywords(&e.to_string()))
}

/// An exception of class `class` of `slidemap.errors` with `message`.
fn raise(py: Python<'_>, class: &str, message: &str) -> PyErr {
    let made = py
        .import("slidemap.errors")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.call1((message,)));
    match made {
        Ok(e) => PyErr::from_value(e),
        Err(e) => e,
    }
}

/// A library message in Python's words: each setting the library names in
/// backticks (`window`, `set fs`) becomes the keyword (window, set['fs']).
fn keywords(message: &str) -> String {
    slidemap::error::respell(message, |name| {
        Some(match name.strip_prefix("set ") {
            Some(param) => format!("set['{param}']"),
            None => name.to_string(),
        })
    })
}

/// A bad keyword value, refused before any study starts.
fn bad(py: Python<'_>, message: String) -> PyErr {
    raise(py, "SettingError", &message)
}

/// An axis from the CLI's text `NAME=START:END:COUNT` or a tuple
/// `(name, start, end, count)`.
fn axis(py: Python<'_>, keyword: &str, value: &Bound<'_, PyAny>) -> PyResult<Axis> {
    let text = match value.extract::<String>() {
        Ok(text) => text,
        Err(_) => match value.extract::<(String, f64, f64, i64)>() {
            // Rust's shortest round-trip form, which the parser reads back exactly.
            Ok((name, start, end, count)) => format!("{name}={start:?}:{end:?}:{count}"),
            Err(_) => {
                return Err(bad(
                    py,
                    format!(
                        "{keyword} {} must be 'NAME=START:END:COUNT' or (name, start, end, count)",
                        value.repr()?
                    ),
                ))
            }
        },
    };
    Axis::parse(&text).map_err(|e| bad(py, format!("{keyword} '{text}': {e}")))
}

/// The `set` keyword's parameter settings, each name checked as the
/// command line checks `--set NAME=VALUE` (the values are checked by the
/// study, with the rest of the model).
fn settings(py: Python<'_>, set: Vec<(String, f64)>) -> PyResult<Vec<(String, f64)>> {
    for (name, value) in &set {
        if let Err(e) = slidemap::core::parse::assignment(&format!("{name}=0")) {
            return Err(bad(py, format!("set['{name}']={value}: {e}")));
        }
    }
    Ok(set)
}

fn backend_choice(py: Python<'_>, name: &str) -> PyResult<BackendChoice> {
    match name {
        "auto" => Ok(BackendChoice::Auto),
        "cpu" => Ok(BackendChoice::Cpu),
        "gpu" | "wgpu" => Ok(BackendChoice::Gpu),
        _ => Err(bad(
            py,
            format!("backend '{name}' is not one of 'auto', 'cpu', 'gpu'"),
        )),
    }
}

fn precision(py: Python<'_>, name: &str) -> PyResult<Precision> {
    match name {
        "f32" => Ok(Precision::F32),
        "f64" => Ok(Precision::F64),
        _ => Err(bad(
            py,
            format!("precision '{name}' is not one of 'f32', 'f64'"),
        )),
    }
}

/// The keywords every ensemble study takes, as the Python layer passes
/// them (a dict).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct Common {
    backend: String,
    precision: String,
    transient: f64,
    window: f64,
    steps_per_period: i64,
    set: Vec<(String, f64)>,
    lyapunov: bool,
    x0: [f64; 3],
    /// The paper's backlash law, "cubic" or "deadzone".
    backlash: String,
    /// Most events resolved inside one step.
    event_cap: i64,
    /// The reference integrator's tolerances (trace, boundary, validate).
    rtol: f64,
    atol: f64,
}

impl Common {
    /// The ensemble settings.
    fn ensemble(&self, py: Python<'_>) -> PyResult<Ensemble> {
        let mut e = Ensemble::default();
        e.model.set = settings(py, self.set.clone())?;
        e.model.backlash = match self.backlash.as_str() {
            "cubic" => slidemap::Backlash::Cubic,
            "deadzone" => slidemap::Backlash::Deadzone,
            other => {
                return Err(bad(
                    py,
                    format!("backlash '{other}' is not one of 'cubic', 'deadzone'"),
                ))
            }
        };
        e.times.transient = self.transient;
        e.times.window = self.window;
        e.scheme.steps_per_period = u32::try_from(self.steps_per_period).map_err(|_| {
            bad(
                py,
                format!(
                    "steps_per_period {} must be 4 to {}",
                    self.steps_per_period,
                    u32::MAX
                ),
            )
        })?;
        e.scheme.event_cap = u32::try_from(self.event_cap)
            .ok()
            .filter(|&c| c > 0)
            .ok_or_else(|| {
                bad(
                    py,
                    format!("event_cap {} must be 1 to {}", self.event_cap, u32::MAX),
                )
            })?;
        e.scheme.lyapunov = self.lyapunov;
        e.scheme.x0 = self.x0;
        Ok(e)
    }

    /// The backend and precision.
    fn device(&self, py: Python<'_>) -> PyResult<Device> {
        Ok(Device {
            backend: backend_choice(py, &self.backend)?,
            precision: precision(py, &self.precision)?,
            ..Default::default()
        })
    }
}

/// A study's report, as JSON for the Python layer.
fn json(report: &impl serde::Serialize) -> String {
    serde_json::to_string(report).expect("a report serialises")
}

/// Columns as numpy arrays into `out` (`columns`, in table order, each
/// categorical column's `categories`, and the `colours` its figure gives
/// them, where `colours` knows them).
fn columns_into<'py, N: AsRef<str>>(
    py: Python<'py>,
    out: &Bound<'py, PyDict>,
    table: Vec<(N, Values)>,
    colours: impl Fn(&str, &[String]) -> Option<Vec<String>>,
) -> PyResult<()> {
    let columns = PyList::empty(py);
    let categories = PyDict::new(py);
    let shades = PyDict::new(py);
    for (name, values) in table {
        let name = name.as_ref();
        let array = match values {
            Values::Real(v) => PyArray1::from_vec(py, v).into_any(),
            Values::Count(v) => PyArray1::from_vec(py, v).into_any(),
            Values::Flag(v) => PyArray1::from_vec(py, v).into_any(),
            Values::Text {
                codes,
                categories: c,
            } => {
                if let Some(hex) = colours(name, &c) {
                    shades.set_item(name, hex)?;
                }
                categories.set_item(name, c)?;
                PyArray1::from_vec(py, codes).into_any()
            }
        };
        columns.append((name, array))?;
    }
    out.set_item("columns", columns)?;
    out.set_item("categories", categories)?;
    out.set_item("colours", shades)?;
    Ok(())
}

/// The names of a map's columns and of its axes.
fn config_columns(config: &MapConfig) -> Vec<String> {
    let mut names: Vec<String> =
        slidemap::io::table::map_columns(config.lyapunov, config.basin.is_some())
            .into_iter()
            .map(|(n, _)| n.to_string())
            .collect();
    for axis in [&config.grid.x.name, &config.grid.y.name] {
        if !names.contains(axis) {
            names.push(axis.clone());
        }
    }
    names
}

/// A map's table for Python: its columns as numpy arrays (in table
/// order), each categorical column's categories, and the metadata.
fn map_dict<'py>(
    py: Python<'py>,
    config: &MapConfig,
    table: MapTable,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    columns_into(py, &out, table.columns, slidemap::study::map::class_colours)?;
    let metadata = PyDict::new(py);
    for (k, v) in table.metadata {
        metadata.set_item(k, v)?;
    }
    out.set_item("metadata", metadata)?;
    out.set_item("shape", (config.grid.y.count, config.grid.x.count))?;
    let attrs = PyDict::new(py);
    for name in &config_columns(config) {
        let (long_name, units) = slidemap::io::style::column_attrs(name);
        let a = PyDict::new(py);
        a.set_item("long_name", long_name)?;
        if let Some(u) = units {
            a.set_item("units", u)?;
        }
        attrs.set_item(name, a)?;
    }
    out.set_item("attrs", attrs)?;
    out.set_item(
        "axes",
        (config.grid.x.name.as_str(), config.grid.y.name.as_str()),
    )?;
    Ok(out)
}

/// A 2-D sweep in memory (`slidemap.sweep`).
#[pyfunction]
#[pyo3(signature = (x, y, common, attractor_tol=None, attractors=None, progress=None))]
fn sweep<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
    common: Common,
    attractor_tol: Option<f64>,
    attractors: Option<usize>,
    progress: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let config = SweepConfig {
        x: axis(py, "x", x)?,
        y: axis(py, "y", y)?,
        ensemble: common.ensemble(py)?,
        device: common.device(py)?,
        attractor_tol,
        attractors,
        ..Default::default()
    };
    let computed = run(py, progress.as_ref(), |w| {
        slidemap::sweep_in_memory(&config, w)
    })?;
    let out = map_dict(py, &computed.config, computed.table)?;
    out.set_item("backend", computed.backend)?;
    out.set_item("device", computed.device)?;
    out.set_item("seconds", computed.seconds)?;
    Ok(out)
}

/// The finished map of a folder written by the CLI (`slidemap.open_map`).
#[pyfunction]
fn open_map<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let (config, table) = run(py, None, |_| slidemap::open_map(&path))?;
    let out = map_dict(py, &config, table)?;
    out.set_item("backend", config.backend.as_str())?;
    out.set_item("device", py.None())?;
    out.set_item("seconds", py.None())?;
    Ok(out)
}

/// The layout of a folder's map (`slidemap.open_map(path, chunks=...)`):
/// what [`open_map`] gives, its columns without a row, and the values
/// along each axis; Python reads the rows a part at a time.
#[pyfunction]
fn open_map_layout<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let (config, metadata) = run(py, None, |_| slidemap::study::sweep::open_layout(&path))?;
    let mut table = MapTable::layout(config.lyapunov, config.basin.map(|b| b.max));
    table.metadata = metadata;
    let out = map_dict(py, &config, table)?;
    out.set_item("backend", config.backend.as_str())?;
    out.set_item("device", py.None())?;
    out.set_item("seconds", py.None())?;
    axis_values_into(py, &out, &config.grid.x, &config.grid.y)?;
    Ok(out)
}

/// The values along each axis, as `x_values` and `y_values`.
fn axis_values_into<'py>(
    py: Python<'py>,
    out: &Bound<'py, PyDict>,
    x: &slidemap::Axis,
    y: &slidemap::Axis,
) -> PyResult<()> {
    out.set_item("x_values", PyArray1::from_vec(py, x.values()))?;
    out.set_item("y_values", PyArray1::from_vec(py, y.values()))
}

/// The map of a folder written by `sweep --model` (`slidemap.open_map`,
/// and `slidemap.sweep(model=...)` after it ran): its columns with every
/// row at its cell, the model's text, and how it ran.
#[pyfunction]
fn open_model_map<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let map = run(py, None, |_| slidemap::study::model_map::open(&path))?;
    model_map_dict(py, &map)
}

/// The layout of a folder's model map (`slidemap.open_map(path,
/// chunks=...)`): what [`open_model_map`] gives, its columns without a
/// row, and the values along each axis.
#[pyfunction]
fn open_model_map_layout<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let map = run(py, None, |_| slidemap::study::model_map::open_layout(&path))?;
    let out = model_map_dict(py, &map)?;
    axis_values_into(py, &out, &map.config.x, &map.config.y)?;
    Ok(out)
}

/// A model map as Python's `ModelMap` takes it.
fn model_map_dict<'py>(
    py: Python<'py>,
    map: &slidemap::study::model_map::ModelMapped,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let sys = map.system();
    columns_into(py, &out, map.columns(), |name, categories| {
        (name == "regime")
            .then(|| slidemap::study::model::regime_colours(sys, categories))
            .flatten()
    })?;
    out.set_item("text", sys.text.as_str())?;
    out.set_item("id", sys.id.as_str())?;
    out.set_item("shape", (map.config.y.count, map.config.x.count))?;
    out.set_item("backend", map.backend.as_str())?;
    out.set_item("seconds", map.seconds)?;
    Ok(out)
}

/// One reference run into folder `out` (`slidemap.trace`); its report as
/// JSON. Of `common` it takes the model, the times, the spectrum and x0.
#[pyfunction]
#[pyo3(signature = (common, t_end, dt_out, periods, out, progress=None))]
#[allow(clippy::too_many_arguments)] // The Python signature's, with `py`.
fn trace(
    py: Python<'_>,
    common: Common,
    t_end: Option<f64>,
    dt_out: f64,
    periods: u32,
    out: PathBuf,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let ensemble = common.ensemble(py)?;
    let config = TraceConfig {
        model: ensemble.model,
        times: ensemble.times,
        t_end,
        dt_out,
        rtol: common.rtol,
        atol: common.atol,
        plot_periods: periods,
        lyapunov: common.lyapunov,
        x0: common.x0,
        out,
        ..Default::default()
    };
    run(py, progress.as_ref(), |w| slidemap::trace(&config, w)).map(|r| json(&r))
}

/// A one-parameter bifurcation diagram into folder `out`
/// (`slidemap.bifurcation`); its report as JSON.
#[pyfunction]
#[pyo3(signature = (param, ics, panels, common, out, progress=None))]
fn bifurcation(
    py: Python<'_>,
    param: &Bound<'_, PyAny>,
    ics: usize,
    panels: (String, String),
    common: Common,
    out: PathBuf,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let component = |keyword: &str, name: &str, of: &[&str]| {
        of.iter().position(|c| *c == name).ok_or_else(|| {
            bad(
                py,
                format!("{keyword} '{name}' is not one of {}", of.join(", ")),
            )
        })
    };
    let config = BifurcationConfig {
        param: axis(py, "param", param)?,
        ics,
        panels: slidemap::study::bifurcation::PanelChoice {
            strobe_var: component("var", &panels.0, &["x1", "x2", "x3"])?,
            section_var: component("section", &panels.1, &["x1", "x2"])?,
        },
        ensemble: common.ensemble(py)?,
        device: common.device(py)?,
        out,
        ..Default::default()
    };
    run(py, progress.as_ref(), |w| slidemap::bifurcation(&config, w)).map(|r| json(&r))
}

/// Regime boundaries along a parameter, or on a map when `y` is given,
/// into folder `out` (`slidemap.boundary`); its report as JSON.
#[pyfunction]
#[pyo3(signature = (param, y, tol, reference, common, out, progress=None))]
#[allow(clippy::too_many_arguments)] // The Python signature's, with `py`.
fn boundary(
    py: Python<'_>,
    param: &Bound<'_, PyAny>,
    y: Option<Bound<'_, PyAny>>,
    tol: Option<f64>,
    reference: String,
    common: Common,
    out: PathBuf,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let param = axis(py, "param", param)?;
    let along = match y {
        None => slidemap::Along::Param(param),
        Some(y) => slidemap::Along::Map {
            x: param,
            y: axis(py, "y", &y)?,
        },
    };
    let config = BoundaryConfig {
        along,
        tol,
        rtol: common.rtol,
        reference: match reference.as_str() {
            "taylor" => slidemap::reference::Method::Taylor,
            "dopri5" => slidemap::reference::Method::Dopri5,
            other => {
                return Err(bad(
                    py,
                    format!("reference '{other}' is not one of 'taylor', 'dopri5'"),
                ))
            }
        },
        ensemble: common.ensemble(py)?,
        device: common.device(py)?,
        out,
        ..Default::default()
    };
    run(py, progress.as_ref(), |w| slidemap::boundary(&config, w)).map(|r| json(&r))
}

/// The ensemble backends against the reference on a grid, into folder
/// `out` (`slidemap.validate`); its report as JSON.
#[pyfunction]
#[pyo3(signature = (x, y, paper_points, cpu_only, common, out, progress=None))]
#[allow(clippy::too_many_arguments)] // The Python signature's, with `py`.
fn validate(
    py: Python<'_>,
    x: &Bound<'_, PyAny>,
    y: &Bound<'_, PyAny>,
    paper_points: bool,
    cpu_only: bool,
    common: Common,
    out: PathBuf,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let config = ValidateConfig {
        x: axis(py, "x", x)?,
        y: axis(py, "y", y)?,
        paper_points,
        cpu_only,
        rtol: common.rtol,
        ensemble: common.ensemble(py)?,
        out,
        ..Default::default()
    };
    run(py, progress.as_ref(), |w| slidemap::validate(&config, w)).map(|r| json(&r))
}

/// The GPU adapters wgpu sees (`slidemap.devices`), as JSON.
#[pyfunction]
fn devices(py: Python<'_>) -> PyResult<String> {
    let list = py.detach(slidemap::ensemble::gpu::adapters);
    Ok(serde_json::to_string(&list).expect("a list serialises"))
}

/// The library's version.
/// A map on a local web page, served from this process until `stop`
/// (`slidemap.explore`).
#[pyclass(module = "slidemap._slidemap")]
struct Served {
    url: String,
    /// What to warn of: the page listens beyond this machine.
    exposure: Option<String>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

#[pymethods]
impl Served {
    #[getter]
    fn url(&self) -> &str {
        &self.url
    }

    #[getter]
    fn exposure(&self) -> Option<&str> {
        self.exposure.as_deref()
    }

    #[getter]
    fn running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Stops the server; its workers finish the requests they hold.
    fn stop(&mut self, py: Python<'_>) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            py.detach(move || {
                let _ = thread.join();
            });
        }
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// Serves a map folder (or, without one, the paper's map, computed first)
/// on a local web page (`slidemap.explore`).
#[pyfunction]
#[pyo3(signature = (path, boundary, host, port, backend, precision, progress=None))]
#[allow(clippy::too_many_arguments)]
fn explore(
    py: Python<'_>,
    path: Option<PathBuf>,
    boundary: Option<PathBuf>,
    host: String,
    port: Option<u16>,
    backend: String,
    precision: String,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<Served> {
    use slidemap::explore::{ExploreConfig, Explorer};
    let host = host
        .parse()
        .map_err(|_| bad(py, format!("host '{host}' is not an IP address")))?;
    let config = ExploreConfig {
        dir: path,
        boundary,
        host,
        port,
        sweep: SweepConfig {
            device: Device {
                backend: backend_choice(py, &backend)?,
                precision: self::precision(py, &precision)?,
                ..Device::default()
            },
            ..SweepConfig::default()
        },
        ..ExploreConfig::default()
    };
    let explorer = run(py, progress.as_ref(), |w| Explorer::open(&config, w))?;
    let url = explorer.url().to_string();
    let exposure = explorer.exposure();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let thread = std::thread::Builder::new()
        .name("slidemap explore".into())
        .spawn(move || explorer.serve(4, &flag))
        .map_err(|e| PyRuntimeError::new_err(format!("slidemap: no thread to serve on: {e}")))?;
    Ok(Served {
        url,
        exposure,
        stop,
        thread: Some(thread),
    })
}

/// A model file, read and checked (`slidemap.Model`).
#[pyclass(frozen)]
struct NativeModel {
    system: Arc<System>,
}

#[pymethods]
impl NativeModel {
    /// A model from its text; `name` names it in errors and records.
    #[staticmethod]
    fn parse(py: Python<'_>, text: &str, name: &str) -> PyResult<Self> {
        System::parse(name, &format!("<{name}>"), text.as_bytes())
            .map(|s| Self {
                system: Arc::new(s),
            })
            .map_err(|e| error(py, &e.into()))
    }

    /// A model file.
    #[staticmethod]
    fn read(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        System::from_file(&path)
            .map(|s| Self {
                system: Arc::new(s),
            })
            .map_err(|e| error(py, &e.into()))
    }

    /// A shipped model by name, or None.
    #[staticmethod]
    fn shipped(name: &str) -> Option<Self> {
        System::shipped(name).map(|s| Self {
            system: Arc::new(s),
        })
    }

    /// What the model declares, as JSON.
    fn describe(&self) -> String {
        let s = &self.system;
        let mut scratch = Vec::new();
        serde_json::json!({
            "id": s.id,
            "name": s.name,
            "source": s.source,
            "hash": s.hash,
            "text": s.text,
            "states": s.states,
            "start": s.start,
            "parameters": s.params,
            "regimes": s.regimes,
            "period": s.period(&s.defaults(), &mut scratch),
            "compiled": s.compiled().map(|b| b.to_string()),
        })
        .to_string()
    }
}

/// A model's axis from the text `NAME=START:END:COUNT` or a tuple.
fn model_axis(
    py: Python<'_>,
    setup: &ModelSetup,
    keyword: &str,
    value: &Bound<'_, PyAny>,
) -> PyResult<Axis> {
    let text = match value.extract::<String>() {
        Ok(t) => t,
        Err(_) => {
            let (name, start, end, count): (String, f64, f64, u64) =
                value.extract().map_err(|_| {
                    bad(
                        py,
                        format!(
                            "{keyword} must be 'NAME=START:END:COUNT' or (name, start, end, count)"
                        ),
                    )
                })?;
            format!("{name}={start:?}:{end:?}:{count}")
        }
    };
    setup.axis(&text).map_err(|e| {
        bad(
            py,
            format!("{keyword} '{text}': {}", keywords(&e.to_string())),
        )
    })
}

/// A model's map settings from what `slidemap.sweep(model=...)` and
/// `slidemap.validate(model=...)` pass.
fn model_map_config(
    py: Python<'_>,
    model: &NativeModel,
    (x, y): (&Bound<'_, PyAny>, &Bound<'_, PyAny>),
    common: ModelCommon,
    dt: f64,
    out: PathBuf,
) -> PyResult<ModelMapConfig> {
    let setup = ModelSetup {
        system: model.system.clone(),
        set: common.set.clone(),
    };
    let gpu = match backend_choice(py, &common.backend)? {
        BackendChoice::Gpu => {
            let opened =
                slidemap::ensemble::gpu::GpuContext::new().map_err(|e| error(py, &e.into()))?;
            Some(opened.ok_or_else(|| {
                raise(
                    py,
                    "BackendError",
                    "backend 'gpu': this machine has no GPU adapter",
                )
            })?)
        }
        _ => None,
    };
    Ok(ModelMapConfig {
        x: model_axis(py, &setup, "x", x)?,
        y: model_axis(py, &setup, "y", y)?,
        x0: common.x0.clone(),
        times: slidemap::Times {
            transient: common.transient,
            window: common.window,
        },
        steps_per_period: u32::try_from(common.steps_per_period).map_err(|_| {
            bad(
                py,
                format!(
                    "steps_per_period {} must be from 4 to 4294967295",
                    common.steps_per_period
                ),
            )
        })?,
        dt,
        event_cap: u32::try_from(common.event_cap).map_err(|_| {
            bad(
                py,
                format!(
                    "event_cap {} must be from 1 to 4294967295",
                    common.event_cap
                ),
            )
        })?,
        period_max: u32::try_from(common.period_max).map_err(|_| {
            bad(
                py,
                format!("period_max {} must be from 1 to 1024", common.period_max),
            )
        })?,
        lyapunov: common.lyapunov,
        precision: precision(py, &common.precision)?,
        gpu,
        figures: Default::default(),
        // Python's ModelMap reads map.csv.
        format: slidemap::io::table::TableFormat::Csv,
        overwrite: false,
        tile: None,
        shard: None,
        out,
        model: setup,
    })
}

/// A model's map into folder `out` (`slidemap.sweep(model=...)`); its
/// report as JSON.
#[pyfunction]
#[pyo3(signature = (model, x, y, common, dt, out, progress=None))]
#[allow(clippy::too_many_arguments)] // The Python signature's, with `py`.
fn model_sweep(
    py: Python<'_>,
    model: &NativeModel,
    x: &Bound<'_, PyAny>,
    y: &Bound<'_, PyAny>,
    common: ModelCommon,
    dt: f64,
    out: PathBuf,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let config = model_map_config(py, model, (x, y), common, dt, out)?;
    run(py, progress.as_ref(), |w| {
        slidemap::study::model_map::map(&config, w)
    })
    .map(|r| json(&r))
}

/// A model's ensembles against its reference into folder `out`
/// (`slidemap.validate(model=...)`); its report as JSON.
#[pyfunction]
#[pyo3(signature = (model, x, y, common, dt, rtol, out, progress=None))]
#[allow(clippy::too_many_arguments)] // The Python signature's, with `py`.
fn model_validate(
    py: Python<'_>,
    model: &NativeModel,
    x: &Bound<'_, PyAny>,
    y: &Bound<'_, PyAny>,
    common: ModelCommon,
    dt: f64,
    rtol: f64,
    out: PathBuf,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let config = model_map_config(py, model, (x, y), common, dt, out)?;
    run(py, progress.as_ref(), |w| model::validate(&config, rtol, w)).map(|r| json(&r))
}

/// The settings a model's 1-D study takes from Python (a dict).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct ModelLine {
    set: Vec<(String, f64)>,
    x0: Option<Vec<f64>>,
    transient: f64,
    window: f64,
}

impl ModelLine {
    fn setup(&self, model: &NativeModel) -> ModelSetup {
        ModelSetup {
            system: model.system.clone(),
            set: self.set.clone(),
        }
    }

    fn times(&self) -> slidemap::Times {
        slidemap::Times {
            transient: self.transient,
            window: self.window,
        }
    }
}

/// A model's bifurcation diagram by its reference into folder `out`
/// (`slidemap.bifurcation(model=...)`); its report as JSON.
#[pyfunction]
#[pyo3(signature = (model, param, line, out, progress=None))]
fn model_bifurcation(
    py: Python<'_>,
    model: &NativeModel,
    param: &Bound<'_, PyAny>,
    line: ModelLine,
    out: PathBuf,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let setup = line.setup(model);
    let config = ModelBifurcationConfig {
        param: model_axis(py, &setup, "param", param)?,
        x0: line.x0.clone(),
        times: line.times(),
        rtol: 1e-10,
        figures: Default::default(),
        out,
        model: setup,
    };
    run(py, progress.as_ref(), |w| model::bifurcation(&config, w)).map(|r| json(&r))
}

/// A model's changes of regime along one parameter into folder `out`
/// (`slidemap.boundary(model=...)`); its report as JSON.
#[pyfunction]
#[pyo3(signature = (model, param, y, line, tol, out, progress=None))]
#[allow(clippy::too_many_arguments)] // The Python signature's, with `py`.
fn model_boundary(
    py: Python<'_>,
    model: &NativeModel,
    param: &Bound<'_, PyAny>,
    y: Option<Bound<'_, PyAny>>,
    line: ModelLine,
    tol: f64,
    out: PathBuf,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let setup = line.setup(model);
    let config = ModelBoundaryConfig {
        param: model_axis(py, &setup, "param", param)?,
        y: y.map(|y| model_axis(py, &setup, "y", &y)).transpose()?,
        x0: line.x0.clone(),
        times: line.times(),
        rtol: 1e-10,
        tol,
        out,
        model: setup,
    };
    run(py, progress.as_ref(), |w| model::boundary(&config, w)).map(|r| json(&r))
}

/// A model's reference run into folder `out` (`slidemap.trace(model=...)`);
/// its report as JSON.
#[pyfunction]
#[pyo3(signature = (model, set, t_end, t_window, dt_out, x0, lyapunov, tolerances, out, progress=None))]
#[allow(clippy::too_many_arguments)] // The Python signature's, with `py`.
fn model_trace(
    py: Python<'_>,
    model: &NativeModel,
    set: Vec<(String, f64)>,
    t_end: f64,
    t_window: f64,
    dt_out: f64,
    x0: Option<Vec<f64>>,
    lyapunov: bool,
    tolerances: (f64, f64),
    out: PathBuf,
    progress: Option<Bound<'_, PyAny>>,
) -> PyResult<String> {
    let setup = ModelSetup {
        system: model.system.clone(),
        set,
    };
    let mut scratch = Vec::new();
    let period = setup
        .params()
        .map(|p| model.system.period(&p, &mut scratch))
        .map_err(|e| error(py, &e))?;
    let config = ModelTraceConfig {
        model: setup,
        x0,
        t_end,
        t_window,
        shown: period.unwrap_or(1.0) * 5.0,
        samples: 1.0 / dt_out,
        rtol: tolerances.0,
        atol: tolerances.1,
        lyapunov,
        figures: Default::default(),
        out,
    };
    run(py, progress.as_ref(), |w| model::trace(&config, w)).map(|r| json(&r))
}

/// The settings a model's map takes from Python (a dict).
#[derive(FromPyObject)]
#[pyo3(from_item_all)]
struct ModelCommon {
    backend: String,
    precision: String,
    transient: f64,
    window: f64,
    steps_per_period: i64,
    set: Vec<(String, f64)>,
    x0: Option<Vec<f64>>,
    period_max: i64,
    lyapunov: bool,
    event_cap: i64,
}

#[pyfunction]
fn version() -> &'static str {
    slidemap::VERSION
}

/// The defaults of the settings the command line's flags and the Python
/// keywords share, by keyword (`slidemap._slidemap.defaults()`).
#[pyfunction]
fn defaults(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    use slidemap::study::defaults::{table, Given};
    let out = PyDict::new(py);
    for (name, given) in table() {
        match given {
            Given::Real(v) => out.set_item(name, v)?,
            Given::Count(n) => out.set_item(name, n)?,
            Given::Text(t) => out.set_item(name, t)?,
        }
    }
    Ok(out)
}

#[pymodule]
fn _slidemap(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(sweep, m)?)?;
    m.add_function(wrap_pyfunction!(open_map, m)?)?;
    m.add_function(wrap_pyfunction!(open_map_layout, m)?)?;
    m.add_function(wrap_pyfunction!(open_model_map_layout, m)?)?;
    m.add_function(wrap_pyfunction!(trace, m)?)?;
    m.add_function(wrap_pyfunction!(bifurcation, m)?)?;
    m.add_function(wrap_pyfunction!(boundary, m)?)?;
    m.add_function(wrap_pyfunction!(validate, m)?)?;
    m.add_function(wrap_pyfunction!(devices, m)?)?;
    m.add_function(wrap_pyfunction!(explore, m)?)?;
    m.add_class::<Served>()?;
    m.add_class::<NativeModel>()?;
    m.add_function(wrap_pyfunction!(model_validate, m)?)?;
    m.add_function(wrap_pyfunction!(open_model_map, m)?)?;
    m.add_function(wrap_pyfunction!(model_bifurcation, m)?)?;
    m.add_function(wrap_pyfunction!(model_boundary, m)?)?;
    m.add_function(wrap_pyfunction!(model_sweep, m)?)?;
    m.add_function(wrap_pyfunction!(model_trace, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    m.add_function(wrap_pyfunction!(defaults, m)?)?;
    Ok(())
}
