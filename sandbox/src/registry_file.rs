//! Reading and validating `observation_registry.toml` (the format is described in
//! [`crate::registry`]): [`Registry::load`] and [`Registry::parse`] report every
//! problem at once, each with file, line and field. A derived variable's `expr` is
//! compiled here with the sandbox's Rhai engine to find what it reads; the registry's
//! types themselves know nothing of Rhai.

use crate::analysis::expression_reads;
use crate::error::{RegistryError, RegistryErrors};
use crate::limits::Limits;
use crate::registry::{
    is_identifier, Derivation, Registry, SignalCatalogue, SignalInfo, VarIndex, VarType, Variable,
};
use crate::rhai_engine::{sandboxed_engine, WallClock};
use crate::script_log::ScriptLog;
use crate::source_text::LineCol;
use serde::Deserialize;
use std::collections::HashMap;
use std::path::Path;
use std::sync::{Arc, Mutex};
use toml::{Spanned, Value};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    #[serde(default)]
    variable: Vec<Spanned<RawVariable>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVariable {
    name: Option<Spanned<Value>>,
    #[serde(rename = "type")]
    ty: Option<Spanned<Value>>,
    unit: Option<Spanned<Value>>,
    range: Option<Spanned<Value>>,
    description: Option<Spanned<Value>>,
    default: Option<Spanned<Value>>,
    source: Option<Spanned<Value>>,
    expr: Option<Spanned<Value>>,
}

impl Registry {
    /// Reads and validates the registry at `path` against the host's `catalogue`.
    pub fn load(path: &Path, catalogue: &SignalCatalogue) -> Result<Self, RegistryErrors> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| {
            RegistryErrors(vec![RegistryError {
                file: file.clone(),
                line: 0,
                variable: None,
                field: String::new(),
                message: format!("cannot read the registry: {e}"),
            }])
        })?;
        Self::parse(&text, &file, catalogue)
    }

    /// Validates registry `text` (named `file` in messages) against `catalogue`,
    /// returning every problem found.
    pub fn parse(
        text: &str,
        file: &str,
        catalogue: &SignalCatalogue,
    ) -> Result<Self, RegistryErrors> {
        let raw: RawFile = toml::from_str(text).map_err(|e| {
            let line = e
                .span()
                .map_or(0, |s| LineCol::of_offset(text, s.start).line);
            RegistryErrors(vec![RegistryError {
                file: file.into(),
                line,
                variable: None,
                field: String::new(),
                message: format!("not valid registry TOML: {}", e.message().trim()),
            }])
        })?;
        let mut checker = Checker {
            text,
            file,
            errors: Vec::new(),
            expr_engine: expression_engine(),
        };
        let mut variables: Vec<Variable> = Vec::new();
        let mut by_name: HashMap<String, VarIndex> = HashMap::new();
        for entry in &raw.variable {
            if let Some(var) = checker.variable(entry, &variables, &by_name, catalogue) {
                by_name.insert(var.name.clone(), VarIndex(variables.len()));
                variables.push(var);
            }
        }
        if checker.errors.is_empty() {
            Ok(Self::from_parts(file.into(), variables))
        } else {
            Err(RegistryErrors(checker.errors))
        }
    }
}

/// The engine registry expressions are compiled with (also used to evaluate them).
pub(crate) fn expression_engine() -> rhai::Engine {
    let limits = Limits::default();
    let log = Arc::new(Mutex::new(ScriptLog::new(0, 0)));
    sandboxed_engine(&limits, log, Arc::new(WallClock::default()))
}

struct Checker<'a> {
    text: &'a str,
    file: &'a str,
    errors: Vec<RegistryError>,
    expr_engine: rhai::Engine,
}

impl Checker<'_> {
    fn line(&self, offset: usize) -> u32 {
        LineCol::of_offset(self.text, offset).line
    }

    fn error(&mut self, line: u32, variable: Option<&str>, field: &str, message: String) {
        self.errors.push(RegistryError {
            file: self.file.into(),
            line,
            variable: variable.map(str::to_string),
            field: field.into(),
            message,
        });
    }

    /// A required string field; records an error and returns `None` when absent or not a string.
    fn string(
        &mut self,
        value: &Option<Spanned<Value>>,
        table_line: u32,
        var: Option<&str>,
        field: &str,
    ) -> Option<(String, u32)> {
        match value {
            None => {
                self.error(table_line, var, field, "missing (it is required)".into());
                None
            }
            Some(v) => {
                let line = self.line(v.span().start);
                match v.get_ref() {
                    Value::String(s) => Some((s.clone(), line)),
                    other => {
                        self.error(
                            line,
                            var,
                            field,
                            format!("must be a string, found {}", other.type_str()),
                        );
                        None
                    }
                }
            }
        }
    }

    fn variable(
        &mut self,
        entry: &Spanned<RawVariable>,
        earlier: &[Variable],
        by_name: &HashMap<String, VarIndex>,
        catalogue: &SignalCatalogue,
    ) -> Option<Variable> {
        let table_line = self.line(entry.span().start);
        let raw = entry.get_ref();

        let name = self.string(&raw.name, table_line, None, "name");
        let var = name.as_ref().map(|(n, _)| n.clone());
        let var = var.as_deref();
        if let Some((n, line)) = &name {
            if !is_identifier(n) {
                self.error(
                    *line,
                    var,
                    "name",
                    "must be an identifier: a letter or `_`, then letters, digits or `_`".into(),
                );
            } else if let Some(first) = by_name.get(n) {
                let first_line = earlier[first.0].line;
                self.error(
                    *line,
                    var,
                    "name",
                    format!("duplicate: `{n}` is already defined at line {first_line}"),
                );
            }
        }

        let ty = self
            .string(&raw.ty, table_line, var, "type")
            .and_then(|(t, line)| {
                let parsed = VarType::parse(&t);
                if parsed.is_none() {
                    self.error(
                        line,
                        var,
                        "type",
                        format!("unknown type `{t}` (expected float, int or bool)"),
                    );
                }
                parsed
            });
        let derivation = self.derivation(raw, table_line, var, by_name, catalogue);
        // The host's signal, for a `source` variable: the source of truth for what it
        // means, which the variable's fields must agree with.
        let signal = match &derivation {
            Some(Derivation::Source { index, .. }) => catalogue.signals().get(*index),
            _ => None,
        };
        let unit = match (&raw.unit, signal) {
            (None, Some(sig)) => Some((sig.unit.clone(), table_line)),
            _ => self.string(&raw.unit, table_line, var, "unit"),
        };
        let description = match (&raw.description, signal) {
            (None, Some(sig)) if !sig.description.is_empty() => {
                Some((sig.description.clone(), table_line))
            }
            _ => self.string(&raw.description, table_line, var, "description"),
        };
        if let Some((d, line)) = &description {
            if d.trim().is_empty() {
                self.error(
                    *line,
                    var,
                    "description",
                    "must say what the variable means".into(),
                );
            }
        }
        let range = match (&raw.range, signal.and_then(|s| s.range)) {
            (None, Some(r)) if ty.is_some() => Some(Some(r)),
            _ => self.range(raw, ty, table_line, var),
        };
        let default = self.default(raw, ty, range, var);
        let default = match (&raw.default, signal.and_then(|s| s.none)) {
            (None, Some(none)) if default.is_some() => Some(Some(none)),
            _ => default,
        };
        if let Some(sig) = signal {
            self.agrees_with_signal(raw, sig, var, ty, &unit, range, default);
        }

        Some(Variable {
            name: name?.0,
            ty: ty?,
            unit: unit?.0,
            range: range?,
            description: description?.0,
            default: default?,
            derivation: derivation?,
            line: table_line,
        })
    }

    /// Records every way a `source` variable's type, unit, range and default disagree
    /// with its signal (the host's catalogue is the source of truth).
    #[allow(clippy::too_many_arguments)]
    fn agrees_with_signal(
        &mut self,
        raw: &RawVariable,
        sig: &SignalInfo,
        var: Option<&str>,
        ty: Option<VarType>,
        unit: &Option<(String, u32)>,
        range: Option<Option<(f64, f64)>>,
        default: Option<Option<f64>>,
    ) {
        if sig.description.is_empty() {
            return;
        }
        let at = |checker: &Self, field: &Option<Spanned<Value>>, table: u32| {
            field
                .as_ref()
                .map_or(table, |f| checker.line(f.span().start))
        };
        let table = self.line(raw.source.as_ref().map_or(0, |s| s.span().start));
        if let Some(t) = ty.filter(|t| *t != sig.ty) {
            let line = at(self, &raw.ty, table);
            self.error(
                line,
                var,
                "type",
                format!(
                    "`{t}` disagrees with signal `{}`, which is {}",
                    sig.name, sig.ty
                ),
            );
        }
        if let Some((u, line)) = unit {
            if !same_unit(u, &sig.unit) {
                let (line, shown) = (
                    *line,
                    if sig.unit.is_empty() {
                        "dimensionless".to_string()
                    } else {
                        format!("`{}`", sig.unit)
                    },
                );
                self.error(
                    line,
                    var,
                    "unit",
                    format!(
                        "`{u}` disagrees with signal `{}`, whose unit is {shown}",
                        sig.name
                    ),
                );
            }
        }
        if let (Some(Some((lo, hi))), Some((slo, shi))) = (range, sig.range) {
            if (lo, hi) != (slo, shi) && sig.ty != VarType::Bool {
                let line = at(self, &raw.range, table);
                self.error(
                    line,
                    var,
                    "range",
                    format!(
                        "[{lo}, {hi}] disagrees with signal `{}`, which takes values in [{slo}, {shi}]",
                        sig.name
                    ),
                );
            }
        }
        if let (Some(Some(d)), Some(none)) = (default, sig.none) {
            if d != none {
                let line = at(self, &raw.default, table);
                self.error(
                    line,
                    var,
                    "default",
                    format!(
                        "{d} disagrees with signal `{}`, which reports {none} when there is nothing to measure",
                        sig.name
                    ),
                );
            }
        }
    }

    /// `Some(None)` is a valid absent range (booleans); `None` means an error was recorded.
    fn range(
        &mut self,
        raw: &RawVariable,
        ty: Option<VarType>,
        table_line: u32,
        var: Option<&str>,
    ) -> Option<Option<(f64, f64)>> {
        let Some(range) = &raw.range else {
            return match ty {
                Some(VarType::Bool) => Some(None),
                Some(_) => {
                    self.error(
                        table_line,
                        var,
                        "range",
                        "missing (required for float and int variables)".into(),
                    );
                    None
                }
                None => None,
            };
        };
        let line = self.line(range.span().start);
        let bounds = match range.get_ref() {
            Value::Array(items) if items.len() == 2 => {
                match (number(&items[0]), number(&items[1])) {
                    (Some(lo), Some(hi)) => Some((lo, hi)),
                    _ => None,
                }
            }
            _ => None,
        };
        let Some((lo, hi)) = bounds else {
            self.error(
                line,
                var,
                "range",
                "must be a pair of numbers `[min, max]`".into(),
            );
            return None;
        };
        if lo > hi {
            self.error(
                line,
                var,
                "range",
                format!("min {lo} is greater than max {hi}"),
            );
            return None;
        }
        if ty == Some(VarType::Int) && (lo.fract() != 0.0 || hi.fract() != 0.0) {
            self.error(
                line,
                var,
                "range",
                "bounds of an int variable must be whole numbers".into(),
            );
            return None;
        }
        Some(Some((lo, hi)))
    }

    /// `Some(None)`: no default; `None`: an error was recorded.
    fn default(
        &mut self,
        raw: &RawVariable,
        ty: Option<VarType>,
        range: Option<Option<(f64, f64)>>,
        var: Option<&str>,
    ) -> Option<Option<f64>> {
        let Some(default) = &raw.default else {
            return Some(None);
        };
        let line = self.line(default.span().start);
        let ty = ty?;
        let value = match (ty, default.get_ref()) {
            (VarType::Bool, Value::Boolean(b)) => f64::from(u8::from(*b)),
            (VarType::Int, Value::Integer(i)) => *i as f64,
            (VarType::Float, v) if number(v).is_some() => number(v)?,
            (_, v) => {
                self.error(
                    line,
                    var,
                    "default",
                    format!("must be a {ty} value, found {}", v.type_str()),
                );
                return None;
            }
        };
        if let Some(Some((lo, hi))) = range {
            if !(lo..=hi).contains(&value) {
                self.error(
                    line,
                    var,
                    "default",
                    format!("{value} is outside the range [{lo}, {hi}]"),
                );
                return None;
            }
        }
        Some(Some(value))
    }

    fn derivation(
        &mut self,
        raw: &RawVariable,
        table_line: u32,
        var: Option<&str>,
        by_name: &HashMap<String, VarIndex>,
        catalogue: &SignalCatalogue,
    ) -> Option<Derivation> {
        match (&raw.source, &raw.expr) {
            (Some(_), Some(_)) => {
                self.error(
                    table_line,
                    var,
                    "source",
                    "give exactly one of `source` and `expr`, not both".into(),
                );
                None
            }
            (None, None) => {
                self.error(table_line, var, "source", "missing: give exactly one of `source` (a host signal) and `expr` (a Rhai expression)".into());
                None
            }
            (Some(_), None) => {
                let (signal, line) = self.string(&raw.source, table_line, var, "source")?;
                match catalogue.index_of(&signal) {
                    Some(index) => Some(Derivation::Source { signal, index }),
                    None => {
                        self.error(line, var, "source", format!("unknown source signal `{signal}` (the host provides {} signals; `ogr registry signals` lists them)", catalogue.len()));
                        None
                    }
                }
            }
            (None, Some(_)) => {
                let (text, line) = self.string(&raw.expr, table_line, var, "expr")?;
                let ast = match self.expr_engine.compile_expression(&text) {
                    Ok(ast) => ast,
                    Err(e) => {
                        self.error(
                            line,
                            var,
                            "expr",
                            format!("does not compile: {}", e.err_type()),
                        );
                        return None;
                    }
                };
                let mut reads = Vec::new();
                let mut ok = true;
                for (name, _) in expression_reads(&ast) {
                    match by_name.get(&name) {
                        Some(i) => reads.push(*i),
                        None => {
                            ok = false;
                            let later = self.later_definition(&name);
                            let message = match later {
                                Some(l) => format!("reads `{name}`, which is defined later (line {l}); an expression may only read earlier variables"),
                                None if Some(name.as_str()) == var => format!("reads `{name}`, itself"),
                                None => format!("reads `{name}`, which the registry does not define"),
                            };
                            self.error(line, var, "expr", message);
                        }
                    }
                }
                ok.then_some(Derivation::Expr { text, reads })
            }
        }
    }

    /// The line where a not-yet-seen variable `name` is defined further down, if anywhere.
    fn later_definition(&self, name: &str) -> Option<u32> {
        let needle = format!("\"{name}\"");
        let mut offset = 0;
        for line in self.text.lines() {
            let t = line.trim_start();
            if t.starts_with("name") && t.contains(&needle) {
                return Some(self.line(offset));
            }
            offset += line.len() + 1;
        }
        None
    }
}

fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Float(f) => Some(*f),
        Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// Whether two unit strings name the same unit (`""`, `"-"` and `"1"` are all
/// dimensionless).
fn same_unit(a: &str, b: &str) -> bool {
    fn norm(u: &str) -> &str {
        match u.trim() {
            "" | "-" | "1" => "",
            u => u,
        }
    }
    norm(a) == norm(b)
}
