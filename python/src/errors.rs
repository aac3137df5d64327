//! The library's errors as instances of the exception classes of `ogr_rs.errors`
//! (plain Python classes, so that they carry their fields as attributes and pickle).

use ogr_sandbox::{CompileError, EvalError, RegistryErrors};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// An exception of class `class` from `ogr_rs.errors`, made with `message` and the
/// keyword arguments `fields`.
pub fn raise(py: Python<'_>, class: &str, message: &str, fields: &Bound<'_, PyDict>) -> PyErr {
    let made = py
        .import("ogr_rs.errors")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.call((message,), Some(fields)));
    match made {
        Ok(e) => PyErr::from_value(e),
        Err(e) => e,
    }
}

/// A script that does not compile: `CompileError` with `file`, `line`, `column` and the
/// caret excerpt (`rendered`) when the script is text.
pub fn compile_error(py: Python<'_>, e: &CompileError, text: Option<&str>) -> PyErr {
    let fields = PyDict::new(py);
    let set = || -> PyResult<()> {
        fields.set_item("file", &e.origin)?;
        fields.set_item("line", known(e.pos.line))?;
        fields.set_item("column", known(e.pos.col))?;
        fields.set_item("reason", &e.message)?;
        fields.set_item(
            "rendered",
            text.map_or_else(|| format!("error: {e}\n"), |t| e.render(t)),
        )?;
        Ok(())
    };
    if let Err(err) = set() {
        return err;
    }
    raise(py, "CompileError", &e.to_string(), &fields)
}

/// A failed evaluation: `EvalError` with its class (`kind`), `component`, `file`,
/// `line`, `column`, and `row` for a batch.
pub fn eval_error(py: Python<'_>, e: &EvalError, file: &str, row: Option<usize>) -> PyErr {
    let fields = PyDict::new(py);
    let set = || -> PyResult<()> {
        fields.set_item("kind", e.kind.as_str())?;
        fields.set_item("component", e.component.as_deref())?;
        fields.set_item("file", file)?;
        fields.set_item("line", known(e.pos.line))?;
        fields.set_item("column", known(e.pos.col))?;
        fields.set_item("row", row)?;
        Ok(())
    };
    if let Err(err) = set() {
        return err;
    }
    let message = match row {
        Some(r) => format!("{file}: row {r}: {e}"),
        None => format!("{file}: {e}"),
    };
    raise(py, "EvalError", &message, &fields)
}

/// Observation values a reward cannot be evaluated on: `ObservationError` with every
/// problem and the variable (`field`) of the first.
pub fn observation_error(py: Python<'_>, problems: &[String], row: Option<usize>) -> PyErr {
    let field = problems
        .first()
        .and_then(|p| p.strip_prefix("obs."))
        .and_then(|p| p.split([':', ' ']).next())
        .map(str::to_string);
    let fields = PyDict::new(py);
    let set = || -> PyResult<()> {
        fields.set_item("problems", PyList::new(py, problems)?)?;
        fields.set_item("field", field)?;
        fields.set_item("row", row)?;
        Ok(())
    };
    if let Err(err) = set() {
        return err;
    }
    let at = row.map(|r| format!("row {r}: ")).unwrap_or_default();
    raise(
        py,
        "ObservationError",
        &format!("{at}{}", problems.join("; ")),
        &fields,
    )
}

/// An invalid registry: `RegistryError` with every problem (file, line, variable,
/// field, message) and the first one's `file`, `line` and `field`.
pub fn registry_error(py: Python<'_>, e: &RegistryErrors) -> PyErr {
    let fields = PyDict::new(py);
    let set = || -> PyResult<()> {
        let problems = PyList::empty(py);
        for p in &e.0 {
            let d = PyDict::new(py);
            d.set_item("file", &p.file)?;
            d.set_item("line", p.line)?;
            d.set_item("variable", p.variable.as_deref())?;
            d.set_item("field", &p.field)?;
            d.set_item("message", &p.message)?;
            problems.append(d)?;
        }
        fields.set_item("problems", problems)?;
        if let Some(first) = e.0.first() {
            fields.set_item("file", &first.file)?;
            fields.set_item("line", first.line)?;
            fields.set_item("field", &first.field)?;
        }
        Ok(())
    };
    if let Err(err) = set() {
        return err;
    }
    raise(py, "RegistryError", e.to_string().trim_end(), &fields)
}

/// Any other failure of the library, as `OgrError`.
pub fn other(py: Python<'_>, message: impl std::fmt::Display) -> PyErr {
    raise(py, "OgrError", &message.to_string(), &PyDict::new(py))
}

/// A 1-based position, or `None` where it is unknown (0).
fn known(n: u32) -> Option<u32> {
    (n > 0).then_some(n)
}
