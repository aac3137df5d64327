//! The sandbox from Python: registries, reward sources, `check` (what `ogr reward
//! check` reports), evaluation of one observation or a batch of them, the audit.

use crate::errors::{compile_error, eval_error, observation_error, other, registry_error};
use numpy::{PyArray1, PyReadonlyArray2};
use ogr_agents::glue::{RegistryLoadError, RegistrySource};
use ogr_engine::audit::{audit, Library};
use ogr_engine::train_config::Target;
use ogr_sandbox::cases::{parse_cases, run_cases, ObsFrames};
use ogr_sandbox::review::proposals;
use ogr_sandbox::{
    check_and_compile, check_and_compile_on, Limits, ObsRead, ReviewStore, RewardProgram,
    ScriptSource, Trial,
};
use ogr_sim::env::Controller;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use toml::Value;

/// An observation registry validated against the simulator's signals.
#[pyclass(frozen, module = "ogr_rs._native")]
pub struct Registry {
    pub(crate) inner: Arc<ogr_sandbox::Registry>,
}

fn loaded(py: Python<'_>, source: RegistrySource) -> PyResult<Registry> {
    match source.load() {
        Ok(r) => Ok(Registry { inner: Arc::new(r) }),
        Err(RegistryLoadError::Invalid(e)) => Err(registry_error(py, &e)),
        Err(e) => Err(other(py, e)),
    }
}

impl Registry {
    /// The embedded registry, loaded once per process.
    pub(crate) fn embedded_arc(py: Python<'_>) -> PyResult<Arc<ogr_sandbox::Registry>> {
        static EMBEDDED: std::sync::OnceLock<Arc<ogr_sandbox::Registry>> =
            std::sync::OnceLock::new();
        if let Some(r) = EMBEDDED.get() {
            return Ok(r.clone());
        }
        let r = loaded(py, RegistrySource::Embedded)?.inner;
        Ok(EMBEDDED.get_or_init(|| r).clone())
    }
}

#[pymethods]
impl Registry {
    /// The registry compiled into the package (the repository's
    /// `observation_registry.toml`).
    #[staticmethod]
    fn embedded(py: Python<'_>) -> PyResult<Registry> {
        Ok(Registry {
            inner: Registry::embedded_arc(py)?,
        })
    }

    /// The registry file at `path`; every problem is reported at once (`RegistryError`).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Registry> {
        loaded(py, RegistrySource::File(path))
    }

    /// The file it was read from (`embedded` for the embedded one).
    #[getter]
    fn file(&self) -> &str {
        self.inner.file()
    }

    /// Every variable: name, type, unit, range, default and description.
    fn variables<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let out = PyList::empty(py);
        for v in self.inner.variables() {
            let d = PyDict::new(py);
            d.set_item("name", &v.name)?;
            d.set_item("type", v.ty.to_string())?;
            d.set_item("unit", &v.unit)?;
            d.set_item("range", v.range)?;
            d.set_item("default", v.default)?;
            d.set_item("description", &v.description)?;
            out.append(d)?;
        }
        Ok(out)
    }
}

/// A reward script: Rhai text, or a WebAssembly module (`.wat` text or `.wasm` bytes).
#[pyclass(frozen, module = "ogr_rs._native")]
pub struct Source {
    pub(crate) inner: ScriptSource,
}

#[pymethods]
impl Source {
    /// The script file at `path` (`.wat` and `.wasm` are WebAssembly, anything else Rhai).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Source> {
        ScriptSource::load(&path)
            .map(|inner| Source { inner })
            .map_err(|e| compile_error(py, &e, None))
    }

    /// A Rhai script named `origin`.
    #[staticmethod]
    fn rhai(text: String, origin: String) -> Source {
        Source {
            inner: ScriptSource::rhai(origin, text),
        }
    }

    /// A WebAssembly module (text or binary) named `origin`.
    #[staticmethod]
    fn wasm(bytes: Vec<u8>, origin: String) -> Source {
        Source {
            inner: ScriptSource::wasm(origin, bytes),
        }
    }

    /// Where it came from.
    #[getter]
    fn origin(&self) -> &str {
        &self.inner.origin
    }

    /// `rhai` or `wasm`.
    #[getter]
    fn kind(&self) -> String {
        self.inner.kind.to_string()
    }

    /// SHA-256 of its bytes, hex.
    #[getter]
    fn sha256(&self) -> String {
        self.inner.hash()
    }
}

/// The limits a JSON object gives (the fields of a run configuration's `[limits]`
/// table; those left out keep their defaults), or the defaults.
pub(crate) fn limits(py: Python<'_>, json: Option<&str>) -> PyResult<Limits> {
    match json {
        None => Ok(Limits::default()),
        Some(j) => serde_json::from_str(j).map_err(|e| other(py, format!("limits: {e}"))),
    }
}

/// The controller named `name` (`mpc` or `pure-pursuit`).
pub(crate) fn controller(py: Python<'_>, name: &str) -> PyResult<Controller> {
    match name {
        "mpc" => Ok(Controller::Mpc),
        "pure-pursuit" => Ok(Controller::PurePursuit),
        other_name => Err(other(
            py,
            format!("unknown controller `{other_name}`; expected mpc or pure-pursuit"),
        )),
    }
}

/// The reference episodes of `scenario` under `controller` (recorded once per process).
fn library(py: Python<'_>, scenario: &str, controller_name: &str) -> PyResult<Arc<Library>> {
    let target = Target::parse(scenario).map_err(|e| other(py, e))?;
    let c = controller(py, controller_name)?;
    Library::cached(&target, c).map_err(|e| other(py, e))
}

fn reads<'py>(py: Python<'py>, reads: &[ObsRead]) -> PyResult<Bound<'py, PyList>> {
    let out = PyList::empty(py);
    for r in reads {
        out.append((&r.name, r.pos.line, r.pos.col))?;
    }
    Ok(out)
}

/// `ogr reward check`: the script checked (and compiled) against `registry`, judged on
/// the reference frames of `scenario` under `controller` (none: on the registry's
/// defaults only). Returns the report as a dict and the compiled reward, or `None` when
/// variables are missing; a script that does not compile raises `CompileError`.
#[pyfunction]
#[pyo3(signature = (source, registry, scenario = Some("overtaking"), controller = "pure-pursuit", limits_json = None))]
pub fn check<'py>(
    py: Python<'py>,
    source: &Source,
    registry: &Registry,
    scenario: Option<&str>,
    controller: &str,
    limits_json: Option<&str>,
) -> PyResult<(Bound<'py, PyDict>, Option<Reward>)> {
    let lim = limits(py, limits_json)?;
    let src = &source.inner;
    let reg = &registry.inner;
    let trial: Option<Trial> = match scenario {
        Some(s) => Some(library(py, s, controller)?.trial(reg).map_err(|e| {
            other(
                py,
                format!("the registry fails on a reference episode: {e}"),
            )
        })?),
        None => None,
    };
    let checked = match &trial {
        Some(t) => check_and_compile_on(src, reg, &lim, t),
        None => check_and_compile(src, reg, &lim),
    };
    let (checked, program) = checked.map_err(|e| compile_error(py, &e, src.text()))?;
    let report = PyDict::new(py);
    report.set_item("origin", &src.origin)?;
    report.set_item("kind", src.kind.to_string())?;
    report.set_item("sha256", src.hash())?;
    report.set_item("reads", reads(py, &checked.reads)?)?;
    let names: Vec<&str> = reg.variables().iter().map(|v| v.name.as_str()).collect();
    let missing = PyList::empty(py);
    for m in &checked.missing {
        let suggestion =
            ogr_engine::suggest::did_you_mean(&m.name, names.iter().copied()).to_string();
        missing.append((&m.name, m.pos.line, m.pos.col, suggestion))?;
    }
    report.set_item("missing", missing)?;
    let warnings = PyList::empty(py);
    for w in &checked.warnings {
        let rendered = src
            .text()
            .map_or_else(|| format!("{w}\n"), |t| w.render(t))
            .replacen("error: ", "warning: ", 1);
        warnings.append((&w.origin, w.pos.line, w.pos.col, &w.message, rendered))?;
    }
    report.set_item("warnings", warnings)?;
    report.set_item("cost", checked.cost.as_ref().map(|c| c.to_string()))?;
    report.set_item("cost_mean", checked.cost.as_ref().map(|c| c.mean))?;
    report.set_item("cost_budget", checked.cost.as_ref().map(|c| c.budget))?;
    let reward = match program {
        Some(p) => {
            report.set_item("components", p.components().to_vec())?;
            report.set_item("runtime", p.runtime_name())?;
            report.set_item("not_compiled", p.not_compiled().map(|w| w.to_string()))?;
            Some(Reward::new(p, src.clone(), reg.clone()))
        }
        None => None,
    };
    Ok((report, reward))
}

/// Files a review request for every variable `source` reads that `registry` lacks, in
/// the review directory `dir` (what `ogr reward check --request` does). Returns
/// `(variable, request id, newly filed)` for each.
#[pyfunction]
#[pyo3(signature = (source, registry, dir, origin = "ogr_rs (Python)"))]
pub fn request_reviews<'py>(
    py: Python<'py>,
    source: &Source,
    registry: &Registry,
    dir: PathBuf,
    origin: &str,
) -> PyResult<Bound<'py, PyList>> {
    let src = &source.inner;
    let (checked, _) = check_and_compile(src, &registry.inner, &Limits::default())
        .map_err(|e| compile_error(py, &e, src.text()))?;
    let store = ReviewStore::new(&dir);
    let proposed = src.text().map(proposals).unwrap_or_default();
    let out = PyList::empty(py);
    for m in &checked.missing {
        let proposal = proposed
            .iter()
            .find(|(n, _)| *n == m.name)
            .map(|(_, p)| p.clone())
            .unwrap_or_default();
        let (r, new) = store
            .file(m, proposal, &src.origin, &src.hash(), origin)
            .map_err(|e| other(py, e))?;
        out.append((&m.name, r.id, new))?;
    }
    Ok(out)
}

/// A compiled reward: evaluated on observations given by variable name, as a case of
/// `ogr reward test` gives them.
#[pyclass(unsendable, module = "ogr_rs._native")]
pub struct Reward {
    program: RewardProgram,
    source: ScriptSource,
    registry: Arc<ogr_sandbox::Registry>,
    frames: Option<ObsFrames>,
}

impl Reward {
    fn new(
        program: RewardProgram,
        source: ScriptSource,
        registry: Arc<ogr_sandbox::Registry>,
    ) -> Self {
        Reward {
            program,
            source,
            registry,
            frames: None,
        }
    }

    fn frames(&mut self, py: Python<'_>) -> PyResult<&mut ObsFrames> {
        if self.frames.is_none() {
            let f = ObsFrames::new(&self.program, &self.registry)
                .map_err(|e| eval_error(py, &e, &self.source.origin, None))?;
            self.frames = Some(f);
        }
        Ok(self.frames.as_mut().expect("just set"))
    }

    fn components_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (n, v) in self.program.components().iter().zip(self.program.values()) {
            d.set_item(n, v)?;
        }
        Ok(d)
    }
}

/// A batch's totals and each component's values.
type Batch<'py> = (
    Bound<'py, PyArray1<f64>>,
    Vec<(String, Bound<'py, PyArray1<f64>>)>,
);

/// A Python value as the TOML value a case's `obs` table would hold.
fn toml_value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<Value> {
    use pyo3::types::{PyBool, PyFloat};
    if v.is_instance_of::<PyBool>() {
        return Ok(Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(Value::Float(v.extract()?));
    }
    if let Ok(i) = v.extract::<i64>() {
        return Ok(Value::Integer(i));
    }
    match v.extract::<f64>() {
        Ok(f) => Ok(Value::Float(f)),
        Err(_) => Err(pyo3::exceptions::PyTypeError::new_err(format!(
            "obs.{key}: expected a bool, int or float, got {}",
            v.get_type().name()?
        ))),
    }
}

#[pymethods]
impl Reward {
    /// Compiles `source` against `registry` under `limits_json` (a JSON object of
    /// limits; defaults otherwise).
    #[staticmethod]
    #[pyo3(signature = (source, registry, limits_json = None))]
    fn compile(
        py: Python<'_>,
        source: &Source,
        registry: &Registry,
        limits_json: Option<&str>,
    ) -> PyResult<Reward> {
        let lim = limits(py, limits_json)?;
        let src = &source.inner;
        let program = RewardProgram::compile(src, &registry.inner, &lim).map_err(|e| match e {
            ogr_sandbox::PrepareError::Compile(c) => compile_error(py, &c, src.text()),
            other_error => other(py, format!("{}: {other_error}", src.origin)),
        })?;
        Ok(Reward::new(program, src.clone(), registry.inner.clone()))
    }

    /// The component names (for a reward evaluated by call, known after evaluations).
    #[getter]
    fn components(&self) -> Vec<String> {
        self.program.components().to_vec()
    }

    /// Which runtime evaluates it (`rhai (compiled wasm)`, `rhai (lowered)`, `wasm`, …).
    #[getter]
    fn runtime(&self) -> &'static str {
        self.program.runtime_name()
    }

    /// The variables it reads: `(name, line, column)`.
    fn reads<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        reads(py, self.program.reads())
    }

    /// Where the script came from.
    #[getter]
    fn origin(&self) -> &str {
        &self.source.origin
    }

    /// The total and each component on one observation (variable name → value; left
    /// out: the registry default; derived variables computed).
    fn evaluate<'py>(
        &mut self,
        py: Python<'py>,
        obs: &Bound<'py, PyDict>,
    ) -> PyResult<(f64, Bound<'py, PyDict>)> {
        let mut map = BTreeMap::new();
        for (k, v) in obs.iter() {
            let key: String = k.extract()?;
            let value = toml_value(&key, &v)?;
            map.insert(key, value);
        }
        let registry = self.registry.clone();
        let frame = self
            .frames(py)?
            .frame(&registry, &map)
            .map_err(|p| observation_error(py, &p, None))?;
        let total = self
            .program
            .evaluate(&frame)
            .map_err(|e| eval_error(py, &e, &self.source.origin, None))?;
        Ok((total, self.components_dict(py)?))
    }

    /// The totals and each component on every row of `columns` (rows × variables,
    /// float64), the variables `names` whose values are of the kinds `kinds` (`b`
    /// bool, `i` int, `f` float): one evaluation per row, each under the limits.
    fn evaluate_batch<'py>(
        &mut self,
        py: Python<'py>,
        names: Vec<String>,
        kinds: Vec<char>,
        columns: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Batch<'py>> {
        let data = columns.as_array();
        if data.ncols() != names.len() || kinds.len() != names.len() {
            return Err(other(
                py,
                "evaluate_batch: one column and one kind per name",
            ));
        }
        let registry = self.registry.clone();
        let rows = data.nrows();
        let mut totals = Vec::with_capacity(rows);
        let mut comps: Vec<Vec<f64>> = Vec::new();
        let mut map = BTreeMap::new();
        for r in 0..rows {
            for (c, name) in names.iter().enumerate() {
                let x = data[[r, c]];
                let v = match kinds[c] {
                    'b' => Value::Boolean(x != 0.0),
                    'i' => Value::Integer(x as i64),
                    _ => Value::Float(x),
                };
                map.insert(name.clone(), v);
            }
            let frame = self
                .frames(py)?
                .frame(&registry, &map)
                .map_err(|p| observation_error(py, &p, Some(r)))?;
            let total = self
                .program
                .evaluate(&frame)
                .map_err(|e| eval_error(py, &e, &self.source.origin, Some(r)))?;
            totals.push(total);
            let values = self.program.values();
            if comps.len() < values.len() {
                // A reward evaluated by call names a component when it first returns it.
                comps.resize(values.len(), vec![0.0; r]);
            }
            for (col, v) in comps.iter_mut().zip(values) {
                col.push(*v);
            }
        }
        let names = self.program.components().to_vec();
        let comps = names
            .into_iter()
            .zip(comps)
            .map(|(n, c)| (n, PyArray1::from_vec(py, c)))
            .collect();
        Ok((PyArray1::from_vec(py, totals), comps))
    }

    /// `ogr reward test`: the cases of the TOML text `cases` (named `file`), each as
    /// `(name, passed, [(component, value)] with total first, failures)`.
    fn test<'py>(
        &mut self,
        py: Python<'py>,
        cases: &str,
        file: &str,
    ) -> PyResult<Bound<'py, PyList>> {
        let parsed = parse_cases(cases, file).map_err(|e| other(py, e))?;
        let out = PyList::empty(py);
        for r in run_cases(&mut self.program, &self.registry, &parsed) {
            out.append((r.name.clone(), r.passed(), r.values, r.failures))?;
        }
        Ok(out)
    }

    /// `ogr reward audit`: the mean return by outcome on the reference episodes of
    /// `scenario` under `controller`, and whether it orders them success > timeout >
    /// stopped > collision.
    #[pyo3(signature = (scenario = "overtaking", controller = "mpc"))]
    fn audit<'py>(
        &mut self,
        py: Python<'py>,
        scenario: &str,
        controller: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let lib = library(py, scenario, controller)?;
        let a = audit(&mut self.program, &self.registry, &lib)
            .map_err(|e| eval_error(py, &e, &self.source.origin, None))?;
        let d = PyDict::new(py);
        d.set_item("target", &a.target)?;
        d.set_item("components", a.components.clone())?;
        let classes = PyList::empty(py);
        for c in &a.classes {
            let cd = PyDict::new(py);
            cd.set_item("outcome", c.class.name())?;
            cd.set_item("episodes", c.episodes)?;
            cd.set_item("mean", c.mean)?;
            cd.set_item("min", c.min)?;
            cd.set_item("max", c.max)?;
            let comps = PyDict::new(py);
            for (n, v) in a.components.iter().zip(&c.components) {
                comps.set_item(n, v)?;
            }
            cd.set_item("components", comps)?;
            classes.append(cd)?;
        }
        d.set_item("classes", classes)?;
        let violations: Vec<String> = a.violations.iter().map(|v| v.to_string()).collect();
        d.set_item("violations", violations)?;
        d.set_item("ordered", a.ordered())?;
        d.set_item("markdown", a.markdown())?;
        Ok(d)
    }
}
