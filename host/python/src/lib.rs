//! `sdkre._sdkre`: the native half of the `sdkre` Python package. Rewards are compiled, loaded
//! and called through the same library paths `sdkre` itself uses; every call runs in the
//! WebAssembly sandbox under its limits, with the GIL released. Errors become one Python
//! exception class per category, all under `sdkre.RewardError`.

use std::borrow::Cow;
use std::path::Path;
use std::sync::{Mutex, OnceLock};

use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use sdkre::compiler::{Compiler, Target};
use sdkre::reward::{RewardFn, RewardOutput};
use sdkre::sandbox::{Provenance, Sandbox, SandboxLimits};
use sdkre::share::{Composed, ComposedUnit, Composition, Opened};

create_exception!(
    _sdkre,
    RewardError,
    PyException,
    "Every sdkre failure; its subclass names the category."
);
create_exception!(
    _sdkre,
    ValidateError,
    RewardError,
    "error[validate]: the source was refused."
);
create_exception!(
    _sdkre,
    CompileError,
    RewardError,
    "error[compile]: rustc failed on the source."
);
create_exception!(
    _sdkre,
    LoadError,
    RewardError,
    "error[load]: the component cannot be used."
);
create_exception!(
    _sdkre,
    FuelError,
    RewardError,
    "error[fuel]: the call ran out of fuel."
);
create_exception!(
    _sdkre,
    MemoryLimitError,
    RewardError,
    "error[memory]: the memory limit was hit."
);
create_exception!(
    _sdkre,
    StackError,
    RewardError,
    "error[stack]: the guest's stack overflowed."
);
create_exception!(
    _sdkre,
    PanicError,
    RewardError,
    "error[panic]: the reward panicked or trapped."
);
create_exception!(
    _sdkre,
    NonFiniteError,
    RewardError,
    "error[non-finite]: NaN or infinite output."
);
create_exception!(
    _sdkre,
    ShapeError,
    RewardError,
    "error[shape]: the batch has the wrong shape."
);
create_exception!(
    _sdkre,
    TimeoutError,
    RewardError,
    "error[timeout]: the wall-clock limit was hit."
);
create_exception!(
    _sdkre,
    TaskError,
    RewardError,
    "error[task]: unknown task or bad task file."
);
create_exception!(
    _sdkre,
    InputError,
    RewardError,
    "error[input]: a file cannot be read."
);
create_exception!(
    _sdkre,
    SetupError,
    RewardError,
    "error[setup]: the toolchain is not usable."
);

/// The exception of a category, its message prefixed `error[CATEGORY]: `.
fn error(category: &str, message: impl std::fmt::Display) -> PyErr {
    let m = format!("error[{category}]: {message}");
    match category {
        "validate" => ValidateError::new_err(m),
        "compile" => CompileError::new_err(m),
        "load" => LoadError::new_err(m),
        "fuel" => FuelError::new_err(m),
        "memory" => MemoryLimitError::new_err(m),
        "stack" => StackError::new_err(m),
        "panic" => PanicError::new_err(m),
        "non-finite" => NonFiniteError::new_err(m),
        "shape" => ShapeError::new_err(m),
        "timeout" => TimeoutError::new_err(m),
        "task" => TaskError::new_err(m),
        "input" => InputError::new_err(m),
        "setup" => SetupError::new_err(m),
        _ => RewardError::new_err(m),
    }
}

fn sandbox() -> PyResult<&'static Sandbox> {
    static S: OnceLock<Sandbox> = OnceLock::new();
    if let Some(s) = S.get() {
        return Ok(s);
    }
    let s = Sandbox::new().map_err(|e| error("setup", e))?;
    Ok(S.get_or_init(|| s))
}

fn compiler() -> PyResult<&'static Compiler> {
    static C: OnceLock<Compiler> = OnceLock::new();
    if let Some(c) = C.get() {
        return Ok(c);
    }
    let c = Compiler::new().map_err(|e| error(e.category(), e))?;
    Ok(C.get_or_init(|| c))
}

fn task_spec(task: &str) -> PyResult<sdkre_tasks::TaskSpec> {
    sdkre_tasks::resolve(task)
        .map(|d| d.spec)
        .map_err(|e| error("task", e))
}

/// The sandbox limits from keyword arguments; `fuel` sets the fuel per env of every component.
fn limits(
    fuel: Option<u64>,
    fuel_per_call: Option<u64>,
    max_memory_bytes: Option<usize>,
    wall_clock_ms: Option<u64>,
) -> SandboxLimits {
    let mut l = SandboxLimits::default();
    if let Some(f) = fuel {
        l.set_fuel(f);
    }
    if let Some(f) = fuel_per_call {
        l.fuel_per_call = f;
    }
    if let Some(m) = max_memory_bytes {
        l.max_memory_bytes = m;
    }
    if let Some(w) = wall_clock_ms {
        l.wall_clock_ms = w;
    }
    l
}

/// A sandboxed reward: call [`Reward::compute`] with a float32 array of shape
/// `(n_envs, row_width)`.
#[pyclass(module = "sdkre", frozen)]
struct Reward {
    inner: Mutex<Box<dyn RewardFn + Send>>,
    units: Vec<String>,
    row_width: usize,
    task: String,
    provenance: Option<Provenance>,
    fuel_per_env: Option<u64>,
    nan_canonicalization: Option<bool>,
}

impl Reward {
    fn of(opened: Opened, task: String) -> Reward {
        let (provenance, fuel_per_env, nan) = match &opened {
            Opened::Plugin(p) => (
                Some(p.provenance()),
                Some(p.limits().fuel_per_env),
                Some(p.nan_canonicalized()),
            ),
            _ => (None, None, None),
        };
        let units = opened.units();
        let f = opened.into_fn();
        Reward {
            row_width: f.row_width(),
            inner: Mutex::new(f),
            units,
            task,
            provenance,
            fuel_per_env,
            nan_canonicalization: nan,
        }
    }
}

#[pymethods]
impl Reward {
    /// Totals and unit values of every row: `(total, {unit: values})`, each a float32 array of
    /// length `n_envs`. The sandbox runs with the GIL released.
    fn compute<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, Bound<'py, PyDict>)> {
        let shape = obs.shape();
        let (n, w) = (shape[0], shape[1]);
        if w != self.row_width {
            return Err(error(
                "shape",
                format!(
                    "obs has rows of {w} values, but {} rows have {} (sdkre.task_layout(\"{}\"))",
                    self.task, self.row_width, self.task
                ),
            ));
        }
        // C-contiguous arrays are read in place; others are copied once.
        let rows: Cow<'_, [f32]> = match obs.as_slice() {
            Ok(s) => Cow::Borrowed(s),
            Err(_) => Cow::Owned(obs.as_array().iter().copied().collect()),
        };
        let out = py.detach(|| {
            let mut out = RewardOutput::default();
            let mut f = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            f.compute(&rows, n, &mut out).map(|_| out)
        });
        let out = out.map_err(|e| error(e.category(), e))?;
        let units = PyDict::new(py);
        for (u, name) in self.units.iter().enumerate() {
            units.set_item(name, PyArray1::from_slice(py, out.unit(u)))?;
        }
        Ok((PyArray1::from_vec(py, out.total), units))
    }

    /// Microseconds per call of the reward on `obs`, `iters` calls made from Rust with the GIL
    /// released: the cost without the Python layer (for `bench.py`).
    fn _rust_call_us(
        &self,
        py: Python<'_>,
        obs: PyReadonlyArray2<'_, f32>,
        iters: usize,
    ) -> PyResult<f64> {
        let n = obs.shape()[0];
        let rows: Vec<f32> = obs.as_array().iter().copied().collect();
        py.detach(|| {
            let mut out = RewardOutput::default();
            let mut f = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            let t = std::time::Instant::now();
            for _ in 0..iters.max(1) {
                f.compute(&rows, n, &mut out)?;
            }
            Ok(t.elapsed().as_secs_f64() / iters.max(1) as f64 * 1e6)
        })
        .map_err(|e: sdkre::reward::RewardError| error(e.category(), e))
    }

    /// Unit names, in the order the component reports them.
    #[getter]
    fn units(&self) -> Vec<String> {
        self.units.clone()
    }

    /// Values per row.
    #[getter]
    fn row_width(&self) -> usize {
        self.row_width
    }

    /// The task it was opened for.
    #[getter]
    fn task(&self) -> String {
        self.task.clone()
    }

    /// `"sdkre"` (compiled by sdkre from validated source), `"foreign"`, or None for a
    /// composition of unit plugins.
    #[getter]
    fn provenance(&self) -> Option<&'static str> {
        self.provenance.map(|p| match p {
            Provenance::Sdkre => "sdkre",
            Provenance::Foreign => "foreign",
        })
    }

    /// The fuel per env of each call (None for a composition).
    #[getter]
    fn fuel_per_env(&self) -> Option<u64> {
        self.fuel_per_env
    }

    /// Whether NaNs are canonicalised (foreign components; None for a composition).
    #[getter]
    fn nan_canonicalization(&self) -> Option<bool> {
        self.nan_canonicalization
    }

    /// Fuel the last call used (None for a composition).
    #[getter]
    fn last_fuel_used(&self) -> Option<u64> {
        self.inner
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .last_fuel_used()
    }

    fn __repr__(&self) -> String {
        format!(
            "Reward(task={:?}, units={:?}, provenance={})",
            self.task,
            self.units,
            self.provenance().unwrap_or("composition")
        )
    }
}

/// Validates and compiles reward source (or a reply with a fenced block) for `task`.
#[pyfunction]
#[pyo3(signature = (source, task, *, fuel=None, fuel_per_call=None, max_memory_bytes=None, wall_clock_ms=None))]
fn compile(
    py: Python<'_>,
    source: &str,
    task: &str,
    fuel: Option<u64>,
    fuel_per_call: Option<u64>,
    max_memory_bytes: Option<usize>,
    wall_clock_ms: Option<u64>,
) -> PyResult<Reward> {
    let spec = task_spec(task)?;
    let limits = limits(fuel, fuel_per_call, max_memory_bytes, wall_clock_ms);
    let compiler = compiler()?;
    let sandbox = sandbox()?;
    let source = source.to_string();
    let plugin = py.detach(|| {
        let c = compiler
            .compile_text(&source, &Target::of(&spec))
            .map_err(|e| (e.category(), e.to_string()))?;
        let p = sandbox
            .load_as(&c.wasm, limits, Provenance::Sdkre)
            .map_err(|e| (e.category(), e.to_string()))?;
        let layout = spec.layout();
        p.check_layout(&spec.name, &layout.hash, layout.row_width)
            .map_err(|e| (e.category(), e.to_string()))?;
        Ok::<_, (&str, String)>(p)
    });
    let plugin = plugin.map_err(|(c, m)| error(c, m))?;
    Ok(Reward::of(Opened::Plugin(plugin), spec.name.to_string()))
}

/// Opens a reward: a component (`.wasm`, its task read from it when not given), a unit plugin
/// (`.wasm` with its `.json` manifest, as a reward of that one unit), a composition (`.toml`),
/// or a source (`.rs`, `task` required).
#[pyfunction]
#[pyo3(signature = (path, task=None, *, fuel=None, fuel_per_call=None, max_memory_bytes=None, wall_clock_ms=None))]
fn load(
    py: Python<'_>,
    path: &str,
    task: Option<&str>,
    fuel: Option<u64>,
    fuel_per_call: Option<u64>,
    max_memory_bytes: Option<usize>,
    wall_clock_ms: Option<u64>,
) -> PyResult<Reward> {
    let limits = limits(fuel, fuel_per_call, max_memory_bytes, wall_clock_ms);
    let sandbox = sandbox()?;
    let p = Path::new(path);
    let manifest = sdkre::share::manifest_path(p);
    let is_wasm = p.extension().is_some_and(|e| e == "wasm");
    // Only sources need the compiler (and its toolchain).
    let source_compiler = if is_wasm || path.ends_with(".toml") {
        None
    } else {
        Some(compiler()?)
    };
    let opened = py.detach(|| -> Result<(Opened, String), (String, String)> {
        let fail = |c: &str, m: String| (c.to_string(), m);
        if is_wasm && manifest.is_file() {
            // A unit plugin: a reward whose one unit it is.
            let (m, _) = sdkre::share::read_manifest(p).map_err(|e| fail("load", e.to_string()))?;
            let c = Composition {
                task: m.task.clone(),
                unit: vec![ComposedUnit {
                    path: p.to_path_buf(),
                    weight: 1.0,
                }],
            };
            let base = p.parent().unwrap_or(Path::new("."));
            let composed = Composed::open(&c, base, sandbox, limits)
                .map_err(|e| fail("load", e.to_string()))?;
            return Ok((Opened::Composed(composed), m.task));
        }
        let task = match task {
            Some(t) => t.to_string(),
            None if path.ends_with(".toml") => Composed::open_file(p, sandbox, limits.clone())
                .map_err(|e| fail("load", e.to_string()))?
                .task()
                .to_string(),
            None if is_wasm => {
                let bytes = std::fs::read(p)
                    .map_err(|e| fail("input", format!("cannot read {path}: {e}")))?;
                sandbox
                    .load(&bytes, limits.clone())
                    .map_err(|e| fail(e.category(), e.to_string()))?
                    .info()
                    .task
                    .clone()
            }
            None => {
                return Err(fail(
                    "input",
                    format!("{path}: give the task of a reward source (task=...)"),
                ));
            }
        };
        let opened = sdkre::share::open_reward(
            path,
            &task,
            false,
            sandbox,
            || {
                source_compiler.cloned().ok_or_else(|| {
                    sdkre::compiler::CompileError::Io("no compiler for this file".into())
                })
            },
            limits,
        )
        .map_err(|e| fail(e.category(), e.to_string()))?;
        Ok((opened, task))
    });
    let (opened, task) = opened.map_err(|(c, m)| error(&c, m))?;
    let name = task_spec(&task)?.name;
    Ok(Reward::of(opened, name.to_string()))
}

/// The row layout of a task, as JSON: hash, row width, fields with offsets.
#[pyfunction]
fn task_layout_json(task: &str) -> PyResult<String> {
    Ok(serde_json::to_string(&task_spec(task)?.layout()).expect("a layout serialises"))
}

/// The built-in task names.
#[pyfunction]
fn task_names() -> Vec<&'static str> {
    sdkre_tasks::names()
}

/// Reward rows of `steps` steps of `task` with uniformly random actions, as one float32 array
/// of shape `(steps, n_envs, row_width)`: the rollouts `sdkre eval` uses for the same seed.
#[pyfunction]
#[pyo3(signature = (task, n_envs, steps, seed=0))]
fn random_rows<'py>(
    py: Python<'py>,
    task: &str,
    n_envs: usize,
    steps: usize,
    seed: u64,
) -> PyResult<Bound<'py, numpy::PyArray3<f32>>> {
    let width = task_spec(task)?.row_width();
    let mut roll =
        sdkre_tasks::RandomRollout::new(task, n_envs, seed).map_err(|e| error("task", e))?;
    let mut all = Vec::with_capacity(steps * n_envs * width);
    for _ in 0..steps {
        all.extend_from_slice(&roll.step().map_err(|e| error("task", e))?.rows);
    }
    PyArray1::from_vec(py, all).reshape([steps, n_envs, width])
}

#[pymodule]
fn _sdkre(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<Reward>()?;
    m.add_function(wrap_pyfunction!(compile, m)?)?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(task_layout_json, m)?)?;
    m.add_function(wrap_pyfunction!(task_names, m)?)?;
    m.add_function(wrap_pyfunction!(random_rows, m)?)?;
    m.add("RewardError", py.get_type::<RewardError>())?;
    m.add("ValidateError", py.get_type::<ValidateError>())?;
    m.add("CompileError", py.get_type::<CompileError>())?;
    m.add("LoadError", py.get_type::<LoadError>())?;
    m.add("FuelError", py.get_type::<FuelError>())?;
    m.add("MemoryLimitError", py.get_type::<MemoryLimitError>())?;
    m.add("StackError", py.get_type::<StackError>())?;
    m.add("PanicError", py.get_type::<PanicError>())?;
    m.add("NonFiniteError", py.get_type::<NonFiniteError>())?;
    m.add("ShapeError", py.get_type::<ShapeError>())?;
    m.add("TimeoutError", py.get_type::<TimeoutError>())?;
    m.add("TaskError", py.get_type::<TaskError>())?;
    m.add("InputError", py.get_type::<InputError>())?;
    m.add("SetupError", py.get_type::<SetupError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
